"""A study directory: ``study.json`` (settings, identity, versions, progress) and
``results.parquet`` (one row per finished run, :data:`~ilc_pin.studies.runner.COLUMNS`).

Results are saved as they arrive: every batch that comes back is written at once as its own
small Parquet file under ``parts/`` (atomically: a temporary beside it, fsynced, renamed:
:func:`ilc_pin.files.write_bytes_atomic`), and the parts are merged into ``results.parquet``
every few seconds and when the study stops (merged file written atomically first, then the
merged parts removed; a row stored twice is the same row). A crash, Ctrl-C or a lost worker
loses at most the batches still in flight, never a stored row, and every file on disk is a
complete Parquet table; readers of a study that is still running read both. Rerunning the same study into the
same directory reads it back and computes only the rows it lacks; a study whose identity
(:func:`study_identity`) differs from the stored one is refused, each difference named.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigurationError, OutputError
from ..files import ensure_dir, temporary_target, to_jsonable, write_bytes_atomic, write_json_atomic
from ..runs.directory import RUN_FILE, TRIALS, package_versions
from .runner import COLUMNS

__all__ = ["RESULTS_FILE", "STUDY_FILE", "StudyStore"]

STUDY_FILE = "study.json"
RESULTS_FILE = "results.parquet"
PARTS = "parts"
MERGE_EVERY = 5.0
"""Seconds between merges of the parts into results.parquet while a study runs."""
FORMAT = "ilc_pin study 1"

_INT = (
    "row",
    "robot",
    "seed",
    "trials",
    "violations",
    "active_bounds",
    "ik_converged",
    "ik_unreachable",
    "ik_iteration_cap",
)
_STR = ("law", "status", "reason")
_BOOL = ("converged",)


def _schema():
    import pyarrow as pa

    def kind(name: str):
        if name in _INT:
            return pa.int64()
        if name in _STR:
            return pa.string()
        if name in _BOOL:
            return pa.bool_()
        return pa.float64()

    return pa.schema([(name, kind(name)) for name in COLUMNS])


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _versions() -> dict[str, str | None]:
    from importlib import metadata as md

    out = package_versions()
    for name in ("dask", "distributed", "pyarrow"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:  # pragma: no cover - the study needs them
            out[name] = None
    return out


def _differences(stored: Any, now: Any, path: str = "") -> list[str]:
    """Where two identities differ: ``"design.gammas: [0.5, 1.0] -> [0.5]"``."""
    if isinstance(stored, dict) and isinstance(now, dict):
        out = []
        for key in sorted(set(stored) | set(now)):
            out += _differences(stored.get(key), now.get(key), f"{path}.{key}" if path else key)
        return out
    if stored != now:
        return [f"{path}: {_short(stored)} -> {_short(now)}"]
    return []


def _short(value: Any) -> str:
    """``value`` as JSON, cut to 50 characters."""
    text = json.dumps(value)
    return text if len(text) <= 50 else text[:47] + "..."


class StudyStore:
    """The study directory ``path``: opened (or created) for a study of ``identity``.

    Attributes:
        path: the directory.
        rows: the finished rows, by their ``row`` index.
        resumed: whether the directory held this study before.
        manifest: the content of study.json.
    """

    def __init__(self, path: Path, manifest: dict[str, Any], rows: dict[int, dict[str, Any]], resumed: bool):
        self.path, self.manifest, self.rows, self.resumed = path, manifest, rows, resumed
        self._merged = time.monotonic()
        self.started = False  # this invocation wrote study.json (start())

    @classmethod
    def open(
        cls, path: str | Path, identity: dict[str, Any], settings: dict[str, Any], total: int
    ) -> StudyStore:
        """Open ``path`` for the study; nothing is written yet (:meth:`start` writes).

        Raises:
            ConfigurationError: ``path`` holds another study (the differences listed).
            OutputError: ``path`` is a file, a run directory, a folder with other files, or its
                results cannot be read.
        """
        path = Path(path).absolute()
        identity = to_jsonable(identity)
        manifest_path = path / STUDY_FILE
        if path.exists() and not path.is_dir():
            raise OutputError(f"--out {path} exists and is not a directory")
        if manifest_path.exists():
            try:
                manifest = json.loads(manifest_path.read_text())
                if manifest.get("format") != FORMAT:
                    raise ValueError
            except (OSError, ValueError):
                raise OutputError(f"{manifest_path} is not an ilc-pin study file") from None
            diffs = _differences(manifest.get("identity"), identity)
            if diffs:
                raise ConfigurationError(
                    f"{path} holds a study with other settings ({'; '.join(diffs)}); rerun it with its "
                    "own settings, or give another --out"
                )
            rows = cls._read(path / RESULTS_FILE, total)
            for part in sorted((path / PARTS).glob("*.parquet")):
                rows.update(cls._read(part, total))
            return cls(path, manifest, rows, True)
        if path.exists() and ((path / RUN_FILE).exists() or (path / TRIALS).exists()):
            raise OutputError(f"--out {path} holds a learning run, not a study; give another directory")
        if path.exists() and any(path.iterdir()):
            raise OutputError(f"--out {path} is not empty and holds no study; give a new or empty directory")
        manifest = {
            "format": FORMAT,
            "created": _now(),
            "settings": to_jsonable(settings),
            "identity": identity,
            "versions": _versions(),
            "rows": total,
            "done": 0,
            "status": "new",
            "invocations": [],
        }
        return cls(path, manifest, {}, False)

    @staticmethod
    def _read(path: Path, total: int) -> dict[int, dict[str, Any]]:
        if not path.exists():
            return {}
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(path)
        except Exception as exc:  # noqa: BLE001 - any reader failure is a damaged file
            raise OutputError(f"{path} cannot be read ({exc}); move it away to recompute its rows") from None
        missing = [c for c in COLUMNS if c not in table.column_names]
        if missing:
            raise OutputError(f"{path} lacks the columns {', '.join(missing)}; move it away to recompute")
        rows = {int(r["row"]): r for r in table.select(list(COLUMNS)).to_pylist()}
        bad = [i for i in rows if not 0 <= i < total]
        if bad:
            raise OutputError(f"{path} holds rows outside the study's 0..{total - 1} (e.g. {bad[0]})")
        return rows

    # ------------------------------------------------------------------ writing
    def start(self, invocation: dict[str, Any]) -> None:
        """Create the directory (or note a rerun: the temporaries of a killed process removed)
        and mark the study running."""
        ensure_dir(self.path)
        for folder in (self.path, self.path / PARTS):
            for leftover in folder.glob(".*.tmp") if folder.is_dir() else ():
                if temporary_target(leftover.name) is not None:
                    leftover.unlink(missing_ok=True)
        self.manifest["invocations"].append({"started": _now(), **to_jsonable(invocation)})
        self.manifest.update(status="running", done=len(self.rows), versions=_versions())
        write_json_atomic(self.path / STUDY_FILE, self.manifest)
        self.started = True

    def add(self, rows: list[dict[str, Any]]) -> None:
        """Store the finished rows of one batch (a part file at once; merged every few seconds)."""
        if not rows:
            return
        for row in rows:
            self.rows[int(row["row"])] = row
        first, last = min(int(r["row"]) for r in rows), max(int(r["row"]) for r in rows)
        ensure_dir(self.path / PARTS)
        _write_table(self.path / PARTS / f"rows-{first:07d}-{last:07d}.parquet", rows)
        if time.monotonic() - self._merged >= MERGE_EVERY:
            self.merge()

    def merge(self) -> None:
        """Write every stored row to results.parquet and remove the parts it now holds."""
        parts = sorted((self.path / PARTS).glob("*.parquet"))
        if self.rows and (parts or not (self.path / RESULTS_FILE).exists()):
            _write_table(self.path / RESULTS_FILE, [self.rows[i] for i in sorted(self.rows)])
        for part in parts:
            part.unlink(missing_ok=True)
        if (self.path / PARTS).is_dir() and not any((self.path / PARTS).iterdir()):
            (self.path / PARTS).rmdir()
        self._merged = time.monotonic()

    def finish(self, status: str, **details: Any) -> None:
        """Merge the parts and record how this invocation ended (``complete``, ``interrupted``,
        ``failed``)."""
        self.merge()
        self.manifest.update(status=status, done=len(self.rows))
        self.manifest["invocations"][-1].update(finished=_now(), status=status, **to_jsonable(details))
        write_json_atomic(self.path / STUDY_FILE, self.manifest)


def _write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{c: r[c] for c in COLUMNS} for r in rows], schema=_schema())
    buffer = io.BytesIO()
    pq.write_table(table, buffer)
    write_bytes_atomic(path, buffer.getvalue())
