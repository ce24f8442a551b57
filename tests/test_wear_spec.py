"""The ``--wear SPEC`` text: parsed by the core without argparse, with one-line errors."""

from __future__ import annotations

import pytest

from ilc_pin.errors import ConfigurationError
from ilc_pin.wear import WearSpec, make_wear_spec, parse_wear_spec


def test_flags_with_separate_or_inline_values_and_repeats():
    spec = parse_wear_spec("--scale=j1=1.5 --scale j2=0.5 --offset=j3=0,0,1e-3 --random 0.01 --seed=7")
    assert spec == WearSpec({"j1": 1.5, "j2": 0.5}, {"j3": (0.0, 0.0, 1e-3)}, 0.01, 7)
    assert parse_wear_spec(["--scale", "j1=1.5"]) == make_wear_spec(["j1=1.5"])
    assert parse_wear_spec("").empty


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("--scale", "--scale needs a value"),
        ("--scale --offset j=0,0,0", "--scale needs a value"),
        ("--random big", "--random 'big' is not a number"),
        ("--seed 1.5", "--seed '1.5' is not an integer"),
        ("--scal j=1", "unrecognized '--scal'"),
        ("j=1", "unrecognized 'j=1'"),
        ("--scale 'j=1", "quotation"),
    ],
)
def test_malformed_specs_name_the_problem(text, needle):
    with pytest.raises(ConfigurationError) as info:
        parse_wear_spec(text)
    message = str(info.value)
    assert needle in message and "\n" not in message
