"""Round trip: run log with frames -> ROS 2 MCAP / ROS 1 bag of raw sensor topics ->
import -> replay gives the metrics of replaying the original run log, for both
back-ends. Not bit for bit: ROS stamps are integer nanoseconds, so every time comes
back rounded to 1 ns (k/30 s is not a whole number of ns), which moves positions by
~1e-11 m and headings by ~1e-11 rad. Pose figures must agree to 1e-9 in SI units (m,
rad), NEES to 1e-7 relative."""

from __future__ import annotations

import json
import math

import pytest

from graphnav import config as config_mod
from graphnav.io.importer import import_log
from graphnav.logs.runlog import read_meta
from graphnav.runtime.replay import replay

ABS_KEYS = ("rms_x_m", "rms_y_m", "rms_l2_m", "rms_theta_deg", "smoothed_rms_l2_m",
            "depth_final_m", "duration_s", "distance_m")  # fmt: skip
EXACT_KEYS = ("chain_events", "vision_valid_fraction", "rejected_samples", "reduced_fraction")


def test_replay_on_frames_reproduces_the_closed_loop_bit_for_bit(short_run, tmp_path) -> None:
    """The front-end re-run on the stored PNG frames gives the closed loop's samples."""
    run = json.loads((short_run / "metrics.json").read_text())
    rep = replay(short_run, "ekf", tmp_path / "rp", progress=False)
    assert rep["vision_source"] == "frames"
    for k in (*ABS_KEYS, "nees_pose_mean", *EXACT_KEYS):
        assert rep[k] == run[k], k
    assert (tmp_path / "rp" / "estimate.tum").read_bytes() == (
        short_run / "estimate.tum"
    ).read_bytes()


@pytest.mark.parametrize("fmt", ["ros2", "ros1"])
@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_export_import_replay_round_trip(
    fmt, backend, runlog_only, exported, round_trip_map, tmp_path
) -> None:
    bag, _ = exported[fmt]
    imported = tmp_path / "imported"
    record = import_log(bag, imported, round_trip_map)
    assert record["mapping"]["camera"]["topic"] == "/camera/image_raw"
    assert (
        read_meta(imported)["extra"]["images"]["count"]
        == read_meta(runlog_only)["extra"]["images"]["count"]
    )
    cfg = config_mod.from_dict(read_meta(runlog_only)["config"])
    a = replay(runlog_only, backend, tmp_path / "a", progress=False)
    b = replay(imported, backend, tmp_path / "b", cfg=cfg, progress=False)
    assert a["vision_source"] == b["vision_source"] == "frames"
    for k in ABS_KEYS:
        scale = math.radians(1.0) if k.endswith("_deg") else 1.0  # compare in rad
        assert math.isclose(scale * a[k], scale * b[k], rel_tol=0.0, abs_tol=1e-9), (k, a[k], b[k])
    for k in EXACT_KEYS:
        assert a[k] == b[k], k
    assert math.isclose(a["nees_pose_mean"], b["nees_pose_mean"], rel_tol=1e-7)


# ------------------------------------------------------------------ missing streams


def _copy_without(src, dst, drop: tuple[str, ...]):
    import shutil

    dst.mkdir()
    for p in src.iterdir():
        if p.name not in drop:
            shutil.copyfile(p, dst / p.name)
    return dst


@pytest.mark.parametrize(
    ("drop", "missing", "vision_source"),
    [
        (("camera_images.zip", "camera.npz", "vision.npz"), ["camera"], "none"),
        (("gyro.npz",), ["gyro"], "frames"),
        (("camera_images.zip", "camera.npz"), [], "vision samples"),
        (("groundtruth.npz", "groundtruth.tum"), ["groundtruth"], "frames"),
        (("gyro.npz", "groundtruth.npz", "groundtruth.tum", "vision.npz", "camera_images.zip",
          "camera.npz"), ["camera", "gyro", "groundtruth"], "none"),
    ],
)  # fmt: skip
@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_every_stream_combination_gives_results(
    drop, missing, vision_source, backend, runlog_only, tmp_path
) -> None:
    log = _copy_without(runlog_only, tmp_path / "log", drop)
    m = replay(log, backend, tmp_path / "out", progress=False)
    assert m["missing_streams"] == missing and m["vision_source"] == vision_source
    assert m["ground_truth"] is ("groundtruth" not in missing)
    if "groundtruth" in missing:
        assert "no ground truth" in m["accuracy"] and "rms_l2_m" not in m
        assert math.isfinite(m["final_x_m"])
    else:
        assert math.isfinite(m["rms_l2_m"]) and m["rms_l2_m"] < 0.05
    if "camera" in missing:
        assert m["reduced_fraction"] == 1.0


def test_no_encoder_is_one_line_naming_it(runlog_only, tmp_path) -> None:
    from graphnav.core.errors import UserError

    log = _copy_without(runlog_only, tmp_path / "log", ("encoder.npz",))
    with pytest.raises(UserError, match="no encoder stream"):
        replay(log, "ekf", tmp_path / "out", progress=False)
