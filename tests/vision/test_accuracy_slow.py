"""Slow: front-end accuracy on the sim's rendered 60 s scripted drive.

Run with ``.venv/bin/python -m pytest tests/vision -m slow -q``; the same numbers are
printed by ``experiments/vision_accuracy.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.vision_accuracy import metrics, run_drive
from vision.params import VisionParams


@pytest.mark.slow
@pytest.mark.parametrize("method", ["known_normal", "planar"])
def test_scripted_drive_accuracy(method):
    m = metrics(run_drive(60.0, seed=0, params=VisionParams(continuous_method=method)))
    print(m)
    assert m["omega_rms_radps"] < 0.01
    assert m["v_rms_mps"] < 0.01
    assert m["pos_err_max_pct"] < 1.0
    assert m["theta_err_max_deg"] < 1.0
    assert m["pose_valid_frac"] == 1.0 and m["velocity_valid_frac"] > 0.99
    assert 1.0 < m["chains_per_m"] < 6.0


@pytest.mark.slow
def test_sim_textureless_patch_invalid_then_valid():
    # Texture-less patch x in [0.9, 2.6] m across the first straight (x up to 2.1 m at
    # t = 16 s, then a left arc of radius 1.25 m).
    run = run_drive(30.0, seed=1, patches_m=((0.9, -1.5, 2.6, 1.5),))
    s = run["samples"]
    x = run["truth"][:, 0]
    valid = np.array([q.pose_valid for q in s])
    assert valid[x < 1.8].all() and valid[-300:].all()
    invalid = np.flatnonzero(~valid)
    assert invalid.size > 30 and (invalid == np.arange(invalid[0], invalid[-1] + 1)).all()
    assert all(s[i].reason.startswith("pose:") for i in invalid)
    back = invalid[-1] + 1
    assert s[back].chain_event and math.isfinite(s[back].world_x_over_d)
    assert s[back].reason.startswith("reacquired")
