"""The smoother's keys are GTSAM's Symbol encoding (keys.py computes it in integers)."""

from __future__ import annotations

import gtsam
import pytest

from graphnav.estimators.smoother.calibration import calib_key
from graphnav.estimators.smoother.keys import (
    bias_key,
    depth_key,
    key_index,
    key_kind,
    key_name,
    pose_key,
    velocity_key,
)


@pytest.mark.parametrize("index", [0, 1, 7, 12345, 2**40, 2**56 - 1])
def test_keys_are_gtsam_symbols(index: int) -> None:
    for make, c, kind in (
        (pose_key, "x", "pose"),
        (velocity_key, "v", "velocity"),
        (bias_key, "b", "bias"),
        (depth_key, "d", "depth"),
    ):
        key = make(index)
        assert key == gtsam.symbol(c, index)
        assert key_index(key) == gtsam.Symbol(key).index() == index
        assert key_kind(key) == kind
        assert key_name(key) == f"{c}{index}"


def test_calibration_keys_decode() -> None:
    key = calib_key(3)
    assert (key_kind(key), key_index(key), key_name(key)) == ("calibration", 3, "c3")
