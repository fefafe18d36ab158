"""robot_localization's test bags replayed with the smoother: no window reset; and
test1.bag with a 20 s gap cut from every stream, replayed to the end by both back-ends.

test1.bag (a 395 s Husky: /imu/data 30 Hz, /husky_velocity_controller/odom 10 Hz,
/fix) is cra-ros-pkg/robot_localization's test/test1.bag. Its IMU sits in imu_link,
yaw -pi/2 and roll pi/2 from base_link (the repository's launch files), so the robot's
yaw rate is the message's angular_velocity.y: the third row of R_base_imu =
Rz(-pi/2) Rx(pi/2) is (0, 1, 0).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from graphnav.io.importer import import_log
from graphnav.runtime.replay import replay

BAGS = Path(__file__).resolve().parents[2] / "data" / "bags"
GAP_S = (100.0, 120.0)  # the cut: [start, end) of every stream


@pytest.fixture(scope="module")
def test1_log(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("test1")
    mapping = root / "test1_map.toml"
    mapping.write_text('[options]\ngyro_axis = "y"\n')
    out = root / "husky"
    import_log(BAGS / "robot_localization_test1.bag", out, mapping)
    return out


def _cut(src: Path, dst: Path, start_s: float, end_s: float) -> dict[str, tuple[int, int]]:
    """Copy the run log ``src`` to ``dst`` without the samples stamped in
    [start_s, end_s) of every stream; returns {stream: (kept, of them after end_s)}."""
    shutil.copytree(src, dst)
    meta = json.loads((dst / "meta.json").read_text())
    kept = {}
    for stream in meta["streams"]:
        data = dict(np.load(src / f"{stream}.npz"))
        t = data["t_s"]
        keep = (t < start_s) | (t >= end_s)
        np.savez(dst / f"{stream}.npz", **{k: v[keep] for k, v in data.items()})
        meta["streams"][stream] = int(keep.sum())
        kept[stream] = (int(keep.sum()), int((t >= end_s).sum()))
    (dst / "meta.json").write_text(json.dumps(meta))
    return kept


def test_test1_replays_with_the_smoother_without_a_reset(test1_log, tmp_path):
    m = replay(test1_log, "smoother", tmp_path / "smoother", progress=False)
    assert m["smoother_resets"] == 0 and m["rejected_samples"] == 0
    assert m["gap_restarts"] == 0 and m["smoother_factorization"] == "qr"
    assert m["duration_s"] == pytest.approx(395.3, abs=0.1)


def test_test2_replays_with_the_smoother_without_a_reset(tmp_path):
    out = tmp_path / "jackal"
    import_log(BAGS / "robot_localization_test2.bag", out)
    m = replay(out, "smoother", tmp_path / "smoother", progress=False)
    assert m["smoother_resets"] == 0 and m["rejected_samples"] == 0


@pytest.mark.parametrize("backend", ["smoother", "ekf"])
def test_a_20_s_gap_in_every_stream_replays_to_the_end(test1_log, tmp_path, backend):
    """Every sample after the gap is used (none rejected); the smoother restarts its
    window once (before, it rejected every later sample) and never resets."""
    gap_log = tmp_path / "gap"
    kept = _cut(test1_log, gap_log, *GAP_S)
    # the cut is inside the drive: most of every stream (the 2.5 Hz GPS fixes included)
    # comes after it
    assert all(after > 0.6 * n for n, after in kept.values()), kept
    m = replay(gap_log, backend, tmp_path / backend, progress=False)
    assert m["rejected_samples"] == 0
    assert m["duration_s"] == pytest.approx(395.3, abs=0.1)
    est = np.load(tmp_path / backend / "estimate.npz")
    assert est["t_s"][-1] > 395.0 and np.isfinite(est["x_m"]).all()
    if backend == "smoother":
        assert m["gap_restarts"] == 1 and m["smoother_resets"] == 0
