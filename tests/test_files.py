"""Atomic writes: complete or absent, ordinary permissions, strict JSON."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from ilc_pin.errors import OutputError
from ilc_pin.files import ensure_dir, write_json_atomic, write_text_atomic


def test_written_file_has_umask_permissions_and_no_temporary_is_left(tmp_path):
    path = write_text_atomic(tmp_path / "a.txt", "hello")
    assert path.read_text() == "hello"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_json_is_strict_with_numpy_and_non_finite_values(tmp_path):
    path = write_json_atomic(
        tmp_path / "r.json", {"a": np.arange(3), "b": np.float64("nan"), "c": np.bool_(True)}
    )
    assert json.loads(path.read_text()) == {"a": [0, 1, 2], "b": None, "c": True}


def test_a_failed_write_leaves_the_old_file_intact(tmp_path):
    path = write_text_atomic(tmp_path / "r.json", "old")
    with pytest.raises(TypeError):
        write_json_atomic(path, {"x": object()})
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_ensure_dir_refuses_a_path_below_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="cannot create"):
        ensure_dir(tmp_path / "f" / "out")
