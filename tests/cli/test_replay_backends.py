"""`graphnav replay LOG --backend ekf,smoother --rerun both.rrd`: both back-ends on the
same samples, OUT/<backend>/ each, and ONE recording on one timeline.

The log is a 3 s `simulate` run (ground truth, ideal vision samples); the recording is
read back with Rerun's chunk reader (no viewer).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

os.environ["RERUN_TELEMETRY_ENABLED"] = "false"

from graphnav.cli.commands import main  # noqa: E402
from graphnav.config.packaged import CONFIG_DIR  # noqa: E402

DEFAULT = str(CONFIG_DIR / "default.toml")
BACKENDS = ("ekf", "smoother")


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("log") / "sim"
    assert (
        main(["simulate", DEFAULT, "--out", str(out), "--set", "run.duration_s=3", "--quiet"]) == 0
    )
    return out


@pytest.fixture(scope="module")
def both(log, tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("both")
    out, rrd = root / "out", root / "both.rrd"
    args = ["replay", str(log), "--backend", "ekf,smoother", "--out", str(out)]
    assert main([*args, "--rerun", str(rrd), "--quiet"]) == 0
    return out, rrd


def _time_range(rrd: Path, entity: str) -> tuple[float, float]:
    import rerun.chunk as rrc

    times = []
    for chunk in rrc.RrdReader(rrd).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            times += chunk.to_record_batch().column("sim_time").to_pylist()
    assert times, entity
    seconds = [t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9 for t in times]
    return min(seconds), max(seconds)


def test_two_backends_one_recording_one_timeline(both, capsys) -> None:
    import rerun.chunk as rrc

    from graphnav.recording.recorder import list_entity_paths, verify_rrd

    out, rrd = both
    verify_rrd(rrd)
    assert len(rrc.RrdReader(rrd).recordings()) == 1
    paths = list_entity_paths(rrd)
    for b in BACKENDS:
        for entity in (f"/world/estimate/{b}/trail", f"/series/position_error_m/{b}",
                       f"/series/heading_error_rad/{b}", f"/series/depth_m/{b}"):  # fmt: skip
            assert entity in paths, entity
    assert {"/world/truth/trail", "/world/current", "/world/path"} <= paths
    for chunk in rrc.RrdReader(rrd).stream():
        if not chunk.is_static and not chunk.entity_path.startswith("/__"):
            assert list(chunk.timeline_names) == ["sim_time"], chunk.entity_path
    ekf = _time_range(rrd, "/series/position_error_m/ekf")
    smoother = _time_range(rrd, "/series/position_error_m/smoother")
    assert ekf == pytest.approx(smoother, abs=0.05) and ekf[1] - ekf[0] > 2.5  # the same 3 s
    (labels,) = _last_labels(rrd)
    assert {"truth", *BACKENDS} <= set(labels)  # both arrows at the current time


def _last_labels(rrd: Path) -> list:
    from graphnav.recording.recorder import read_component

    return read_component(rrd, "/world/current", "Points2D:labels")[-1:]


def test_each_backend_has_its_run_folder(both, log, tmp_path, capsys) -> None:
    out, _ = both
    for b in BACKENDS:
        metrics = json.loads((out / b / "metrics.json").read_text())
        assert metrics["backend"] == b and metrics["replayed_from"] == str(log)
    # the same samples as a replay of one back-end: the same EKF figures
    single = tmp_path / "ekf"
    args = ["replay", str(log), "--backend", "ekf", "--out", str(single), "--rerun", "--quiet"]
    assert main(args) == 0
    one = json.loads((single / "metrics.json").read_text())
    two = json.loads((out / "ekf" / "metrics.json").read_text())
    keys = [k for k, v in one.items() if isinstance(v, float) and "rms" in k]
    assert keys and {k: one[k] for k in keys} == {k: two[k] for k in keys}
    # the truth once in the shared recording, as in a recording of one back-end
    from graphnav.recording.recorder import read_component

    for entity, column in (("/world/truth/trail", "Points2D:positions"),
                           ("/world/current", "Arrows2D:origins")):  # fmt: skip
        rows = [len(read_component(r, entity, column)) for r in (single / "run.rrd", both[1])]
        assert rows[0] == rows[1] > 10, entity


def test_two_backends_refuse_a_non_empty_out_and_force_empties_it(log, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    out.mkdir()
    stale = out / "run.rrd"
    stale.write_text("an older run's recording")
    args = ["replay", str(log), "--backend", "ekf,smoother", "--out", str(out), "--quiet"]
    assert main(args) == 2 and stale.exists()
    assert "not empty" in capsys.readouterr().err
    assert main([*args, "--force", "--rerun"]) == 0 and (out / "run.rrd").stat().st_size > 100
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == f"wrote {out / 'ekf'}" and f"wrote {out / 'smoother'}" in printed
    assert printed[-1] == f"wrote {out / 'run.rrd'} (one recording of ekf, smoother)"
    assert sorted(p.name for p in out.iterdir()) == ["ekf", "run.rrd", "smoother"]


def test_a_backend_listed_twice_is_refused(log, tmp_path, capsys) -> None:
    args = ["replay", str(log), "--backend", "ekf,ekf", "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert "give each back-end once" in capsys.readouterr().err
