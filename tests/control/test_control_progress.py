"""The path progress both controllers keep (control/progress.py)."""

import math

import numpy as np
import pytest

from control.lissajous import lissajous_path
from control.path import Path
from control.progress import PathProgress, check_pose


def test_open_path_joins_at_the_nearest_point_and_ends_at_its_length() -> None:
    path = Path(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), closed=False)
    prog = PathProgress(path)
    assert not prog.joined and math.isnan(prog.s_m) and prog.lap == 0
    s = prog.join(0.5, 0.2)
    assert s == pytest.approx(0.5, abs=1e-6) and prog.s_start_m == s
    assert prog.s_end_m == path.length_m
    assert prog.at_end(path.length_m) and not prog.at_end(path.length_m - 1e-6)


def test_closed_path_ends_total_length_after_the_joining_point() -> None:
    path = lissajous_path(circuits=2)
    prog = PathProgress(path)
    s = prog.join(0.0, 0.0)
    assert prog.s_end_m == pytest.approx(s + path.total_length_m)
    prog.s = s + path.length_m
    assert prog.lap == path.lap(s) + 1


def test_check_pose_names_the_field() -> None:
    check_pose("who", 0.0, 1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match=r"who: theta_rad = nan is not finite"):
        check_pose("who", 0.0, 1.0, 2.0, float("nan"))
