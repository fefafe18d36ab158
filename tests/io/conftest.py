"""Shared fixtures of the import/export tests: one short closed-loop run with its camera
frames stored (3 s of the default config, EKF), and its ROS 2 / ROS 1 exports."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from bag_helpers import DEFAULT

from graphnav import config as config_mod
from graphnav.io.export import export_run
from graphnav.runtime.closed_loop import run_closed_loop

# The run-log files proper (what RunLogWriter and the image writer produce), without the
# run's evaluation outputs (truth_at_control.npz, estimate.npz, ...).
RUNLOG_FILES = ("meta.json", "camera.npz", "camera_images.zip", "command.npz", "encoder.npz",
                "groundtruth.npz", "groundtruth.tum", "gyro.npz", "vision.npz")  # fmt: skip

ROUND_TRIP_MAP = """\
[topics]
encoder = "/wheel_odom"
[options]
time_origin = 0.0
groundtruth_frame = "as_recorded"
"""


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    """A 3 s closed-loop EKF run with every camera frame stored."""
    cfg = config_mod.apply_overrides(config_mod.load(DEFAULT), ["run.closed_loop_max_s=3"])
    out = tmp_path_factory.mktemp("run") / "run"
    run_closed_loop(cfg, out, progress=False, save_images_every=1)
    return out


@pytest.fixture(scope="module")
def runlog_only(short_run, tmp_path_factory) -> Path:
    """The run log of ``short_run`` alone (as ``simulate`` or ``import`` would leave it)."""
    out = tmp_path_factory.mktemp("runlog") / "log"
    out.mkdir()
    for name in RUNLOG_FILES:
        shutil.copyfile(short_run / name, out / name)
    return out


@pytest.fixture(scope="module")
def exported(short_run, tmp_path_factory) -> dict:
    """{"ros2": (path, summary), "ros1": (path, summary)} of ``short_run``."""
    d = tmp_path_factory.mktemp("export")
    out = {}
    for fmt, name in (("ros2", "run.mcap"), ("ros1", "run.bag")):
        out[fmt] = (d / name, export_run(short_run, d / name, fmt=fmt))
    return out


@pytest.fixture(scope="module")
def round_trip_map(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("map") / "roundtrip.toml"
    p.write_text(ROUND_TRIP_MAP)
    return p
