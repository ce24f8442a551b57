"""Settings files: same keys as the flags, relative paths from the file, wrong keys and types refused."""

from __future__ import annotations

import pytest

from ilc_pin.errors import ConfigurationError
from ilc_pin.runs.settings import KEYS, load_config, merge, normalise


def test_toml_values_are_normalised(tmp_path):
    path = tmp_path / "sub" / "exp.toml"
    path.parent.mkdir()
    path.write_text(
        'nominal = "robots/arm.urdf"\nmax-trials = 6\ngamma = 1\nradius = 1\n'
        'limits = { joint1 = [-1, 1] }\nlock = ["j5=0.25"]\ncenter = [0.1, 0.2, 0.3]\nreference = "circle"\n'
    )
    cfg = load_config(path)
    assert cfg["nominal"] == str(tmp_path / "sub" / "robots" / "arm.urdf")
    assert cfg["max_trials"] == 6 and cfg["gamma"] == "1" and cfg["radius"] == 1.0
    assert cfg["limits"] == ["joint1=-1:1"] and cfg["lock"] == ["j5=0.25"]
    assert cfg["center"] == [0.1, 0.2, 0.3] and cfg["reference"] == "circle"


def test_later_layers_win_and_none_overrides_nothing():
    merged = merge({"gamma": "0.5", "tol": 1e-3}, {"gamma": "1", "tol": None})
    assert merged["gamma"] == "1" and merged["tol"] == 1e-3 and set(merged) == set(KEYS)


@pytest.mark.parametrize(
    "text",
    [
        "bogus = 1",
        'max_trials = "many"',
        'task = "joint"',
        'no_limits = "yes"',
        'center = "middle"',
        "tol = [1]",
        "x =",
    ],
)
def test_bad_files_raise_configuration_error(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(ConfigurationError) as info:
        load_config(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_missing_file_and_vector_parsing(tmp_path):
    with pytest.raises(ConfigurationError, match="does not exist"):
        load_config(tmp_path / "none.toml")
    assert normalise("start", "0.1,0.2") == [0.1, 0.2]
    assert normalise("start", "auto") == "auto"
    with pytest.raises(ConfigurationError):
        normalise("start", "0.1,nan")
