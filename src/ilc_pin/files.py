"""Atomic file writes: a result is either fully written or not there at all."""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import OutputError

__all__ = [
    "ensure_dir",
    "sha256_hex",
    "temporary_target",
    "to_jsonable",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]

_TEMPORARY = re.compile(r"\.(?P<target>.+)\.[a-z0-9_]+\.tmp")
"""Name of :func:`write_bytes_atomic`'s temporary for ``target``: ``.{target}.{random}.tmp`` (the
random part is :func:`tempfile.mkstemp`'s, lower-case letters, digits and ``_``)."""


def _sha256_constructor():
    """CPython's own SHA-256 (``_sha256`` to 3.11, ``_sha2`` from 3.12), else :mod:`hashlib`'s.

    The same digest (FIPS 180-4; ``tests/test_rundir.py`` checks them against each other), but
    :mod:`hashlib` loads OpenSSL's ``libcrypto`` to give it: 5-9 ms of a 0.3 s ``ilc-pin run`` on
    this machine, for the few small files a run hashes."""
    for module in ("_sha2", "_sha256"):
        try:
            return __import__(module).sha256
        except (ImportError, AttributeError):
            continue
    import hashlib  # pragma: no cover - an interpreter without CPython's own modules

    return hashlib.sha256  # pragma: no cover


_SHA256 = _sha256_constructor()


def sha256_hex(data: bytes) -> str:
    """The hex SHA-256 of ``data`` (64 lower-case hex digits)."""
    return _SHA256(data).hexdigest()


def ensure_dir(path: str | Path) -> Path:
    """Create ``path`` (and parents) and check it is writable; :class:`OutputError` otherwise."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output directory {path}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"output directory {path} is not writable")
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temporary_target(name: str) -> str | None:
    """The file name a temporary of :func:`write_bytes_atomic` was written for, else ``None``.

    ``".theta_learnt.csv.k3j_x9a2.tmp"`` -> ``"theta_learnt.csv"``. A process killed between
    creating the temporary and renaming it (``kill -9``) leaves such a file behind.
    """
    match = _TEMPORARY.fullmatch(name)
    return match["target"] if match else None


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to a temporary file beside ``path``, fsync it, then rename it into place.

    The temporary is ``.{name}.{random}.tmp`` (see :func:`temporary_target`); it is removed when
    writing fails or is interrupted by an exception, but not when the process is killed.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    return write_bytes_atomic(path, text.encode())


def to_jsonable(obj: Any) -> Any:
    """numpy arrays/scalars -> lists/floats; non-finite floats -> ``None`` (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented strict JSON, atomically."""
    return write_text_atomic(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")
