"""Depth measurement (18), (20) with the T_d = 0 guard (erratum 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vision.depth import depth_measurement


@settings(max_examples=50, deadline=None)
@given(
    d=st.floats(0.5, 10.0),
    tx=st.floats(-2.0, 2.0),
    ty=st.floats(-2.0, 2.0),
)
def test_depth_recovers_d_from_consistent_translations(d, tx, ty):
    T = np.array([tx, ty, 0.0])
    if T @ T < 1e-4:
        return
    assert depth_measurement(T / d, T, eps=1e-9) == pytest.approx(d, rel=1e-12)


def test_depth_is_least_squares_for_noisy_direction():
    T_d = np.array([0.1, 0.0])
    T = np.array([0.22, 0.05])  # the component orthogonal to T_d is ignored
    assert depth_measurement(T_d, T) == pytest.approx(2.2)


def test_depth_zero_translation_guard():
    y = depth_measurement(np.zeros(3), np.array([0.01, 0.0, 0.0]), eps=1e-6)
    assert math.isfinite(y) and y == 0.0
    y = depth_measurement(np.array([1e-5, 0.0]), np.array([2e-5, 0.0]), eps=1e-6)
    assert math.isfinite(y)


def test_depth_bad_input():
    with pytest.raises(ValueError, match="shapes differ"):
        depth_measurement(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        depth_measurement(np.array([np.nan, 0.0]), np.zeros(2))
    with pytest.raises(ValueError, match="eps"):
        depth_measurement(np.ones(2), np.ones(2), eps=0.0)
