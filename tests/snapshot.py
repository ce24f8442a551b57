"""The one helper for "bad input writes nothing": a snapshot of a directory (or a file) before and
after a command, and the check of a refused command (exit 2, one error line naming the problem, no
traceback, nothing written)."""

from __future__ import annotations

import hashlib
from pathlib import Path


def snapshot(root: Path) -> dict[str, str] | None:
    """``None`` when ``root`` is absent; ``{".": sha256}`` for a file; else relative path -> SHA-256
    of every file below ``root`` (folders map to ``"dir"``), so that added, removed and changed
    files and folders all show."""
    root = Path(root)
    if not root.exists():
        return None
    if root.is_file():
        return {".": hashlib.sha256(root.read_bytes()).hexdigest()}
    return {
        str(p.relative_to(root)): "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
    }


def one_error_line(err: str, *needles: str, start: str = "ilc-pin") -> str:
    """``err`` is one line beginning with ``start``, holding every needle and no traceback;
    returns it."""
    assert err.count("\n") == 1 and err.endswith("\n"), f"not one line: {err!r}"
    assert err.startswith(start), err
    assert "Traceback" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


def refused(argv: list[str], capsys, watched: Path, *needles: str, start: str = "ilc-pin") -> str:
    """Run ``ilc-pin ARGV`` in this process; check exit 2, one error line on stderr holding every
    needle, and ``watched`` (a folder or a file, present or absent) byte for byte as it was.
    Returns the error line."""
    from ilc_pin.cli import main

    before = snapshot(watched)
    capsys.readouterr()
    code = main(list(argv))
    err = capsys.readouterr().err
    assert code == 2, err
    one_error_line(err, *needles, start=start)
    assert_unchanged(watched, before)
    return err


def assert_unchanged(watched: Path, before: dict[str, str] | None) -> None:
    """``watched`` as :func:`snapshot` saw it in ``before``: still absent, or the same files with
    the same bytes (the message says which differs)."""
    after = snapshot(watched)
    if before is None:
        assert after is None, f"{watched} was created: {sorted(after)}"
    else:
        assert after is not None, f"{watched} was removed"
        assert sorted(after) == sorted(before), f"files of {watched} changed"
        assert after == before, f"contents of {watched} changed"


def with_flags(argv: list[str], pairs: list[str]) -> list[str]:
    """``argv`` with each ``FLAG VALUE`` of ``pairs`` set: the value of a flag already there
    replaced, a new flag appended."""
    argv = list(argv)
    for flag, value in zip(pairs[::2], pairs[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    return argv
