"""Error norms."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_pin import norms

E = np.array([[3.0, -4.0], [0.0, 1.0]])


def test_eq15_is_the_mean_over_samples_of_the_squared_error_sum():
    assert norms.eq15(E) == pytest.approx((25 + 1) / 2)


def test_table1_is_the_mean_l1_norm():
    assert norms.table1(E) == pytest.approx((7 + 1) / 2)


def test_max_and_rms():
    assert norms.max_error(E) == pytest.approx(5.0)
    assert norms.rms(E) == pytest.approx(np.sqrt(13.0))


def test_single_sample_vector_is_accepted():
    assert norms.table1(np.array([0.1, -0.2])) == pytest.approx(0.3)
