"""The Rerun recording: a 3 s made-up session is written, verified and read back.

Never spawns a viewer (spawn tests remove the display variables first).
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recording_session import BACKENDS, D_STAR_M, estimate_at, graph_window, run_session, truth_at

from graphnav.core.measurements import EstimatorMode
from graphnav.recording.recorder import (
    FACTOR_TYPES,
    NullRecorder,
    Recorder,
    RecordingOptions,
    covariance_ellipse_xy,
    default_blueprint,
    factor_label,
    graph_drawing,
    list_entity_paths,
    open_recorder,
    pose_errors,
    read_component,
    rerun_cli_path,
    verify_rrd,
    viewer_status,
)

DURATION_S = 3.0


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> tuple[Path, object]:
    path = tmp_path_factory.mktemp("rec") / "session.rrd"
    # No image byte budget here (exact decimation); test_image_budget covers it.
    options = RecordingOptions(image_kbytes_per_s=0.0)
    with Recorder.create(path, recording_name="test session", options=options) as rec:
        counts = run_session(rec, DURATION_S)
    return path, counts


# ------------------------------------------------------------------ the written file


def test_recording_verifies(session) -> None:
    path, _ = session
    assert path.stat().st_size > 0
    verify_rrd(path)


def test_entity_paths_present(session) -> None:
    path, _ = session
    expected = {
        "/world/walls", "/world/regions", "/world/path", "/world/truth/trail",
        "/world/target/trail", "/world/current", "/camera/image", "/camera/features",
        "/camera/roi/inner", "/camera/roi/outer", "/camera/chain", "/graph/window",
        "/series/features_tracked", "/series/depth_m/truth", "/series/gyro_bias_radps/truth",
        "/events",
    }  # fmt: skip
    for b in BACKENDS:
        expected |= {
            f"/world/estimate/{b}/trail", f"/world/estimate/{b}/ellipse",
            f"/series/position_error_m/{b}", f"/series/heading_error_rad/{b}",
            f"/series/depth_m/{b}", f"/series/gyro_bias_radps/{b}", f"/series/latency_ms/{b}",
        }  # fmt: skip
    found = list_entity_paths(path)
    assert expected <= found, sorted(expected - found)


def test_graph_nodes_and_edges_carry_factor_types(session) -> None:
    path, counts = session
    labels = read_component(path, "/graph/window", "GraphNodes:labels")
    ids = read_component(path, "/graph/window", "GraphNodes:node_ids")
    edges = read_component(path, "/graph/window", "GraphEdges:edges")
    assert len(labels) == len(ids) == len(edges) == counts.graph_logged
    # 2 Hz (graph_period_s) over 3 s of 30 Hz calls: about 7 snapshots, not 91.
    period_s = RecordingOptions().graph_period_s
    assert counts.graph_logged == pytest.approx(DURATION_S / period_s + 1, abs=1.0)
    last_labels, last_ids, last_edges = labels[-1], ids[-1], edges[-1]
    for ftype in ("motion", "encoder", "gyro", "continuous_homography", "discrete_homography"):
        assert factor_label(ftype) in last_labels
        assert any(i.startswith(f"{ftype}[") for i in last_ids)
    assert {"prior", "marg", "DH", "CH", "enc"} <= set(last_labels)
    (legend,) = read_component(path, "/graph/legend", "TextDocument:text")
    assert "| DH | discrete homography |" in legend[0]
    # Every edge joins one factor node to one variable node of the same snapshot.
    nodes, _ = graph_window(counts.graph_last_t_s)
    variables = {k for k, _, _ in nodes}
    factor_nodes = set(last_ids) - variables
    assert variables <= set(last_ids)
    for e in last_edges:
        assert e["first"] in factor_nodes and e["second"] in variables
    # Every discrete-homography factor ties its keyframe to the anchor (the oldest pose).
    poses = sorted((t, k) for k, kind, t in nodes if kind == "pose")
    anchor, newest = poses[0][1], poses[-1][1]
    dh = [
        e["second"]
        for e in last_edges
        if e["first"].startswith(f"discrete_homography[{anchor},{newest},")
    ]
    assert sorted(dh) == sorted(["D0", anchor, newest])


def test_one_timeline_of_sim_seconds(session) -> None:
    import rerun.chunk as rrc

    path, _ = session
    for chunk in rrc.RrdReader(path).stream():
        if not chunk.is_static and not chunk.entity_path.startswith("/__"):
            assert list(chunk.timeline_names) == ["sim_time"], chunk.entity_path


def test_trails_are_incremental_points(session) -> None:
    path, counts = session
    rows = read_component(path, "/world/estimate/ekf/trail", "Points2D:positions")
    assert len(rows) == counts.estimates // len(BACKENDS)
    assert all(len(r) == 1 for r in rows)
    first = truth_at(0.0)
    est0 = estimate_at("ekf", 0.0, EstimatorMode.FULL)
    assert rows[0][0] == pytest.approx([est0.x_m, est0.y_m], abs=1e-6)
    truth_rows = read_component(path, "/world/truth/trail", "Points2D:positions")
    assert truth_rows[0][0] == pytest.approx([first.x_m, first.y_m], abs=1e-6)
    assert len(truth_rows) == pytest.approx(DURATION_S / 0.05 + 1, abs=2)  # 20 Hz of 100 Hz


def test_error_series_match_truth(session) -> None:
    path, _ = session
    values = [r[0] for r in read_component(path, "/series/position_error_m/ekf", "Scalars:scalars")]
    t_s = 1.0  # the 31st camera frame
    est = estimate_at("ekf", t_s, EstimatorMode.FULL)
    assert values[30] == pytest.approx(pose_errors(est, truth_at(t_s))[0], rel=1e-9)
    depth_truth = read_component(path, "/series/depth_m/truth", "Scalars:scalars")
    assert depth_truth == [[D_STAR_M]]


def test_images_are_jpeg_at_reduced_rate(session) -> None:
    path, counts = session
    media = read_component(path, "/camera/image", "EncodedImage:media_type")
    blobs = read_component(path, "/camera/image", "EncodedImage:blob")
    n_expected = math.ceil(counts.camera_frames / 2)  # image_every = 2 ...
    assert n_expected <= len(media) <= n_expected + counts.chain_events  # ... plus chain frames
    assert all(m == ["image/jpeg"] for m in media)
    blob = bytes(blobs[0][0])
    assert blob[:2] == b"\xff\xd8"  # JPEG SOI marker
    assert len(blob) < 640 * 480 / 3
    # Tracked points carry their feature-set id (the session's sets: anchor, anchor + 7).
    class_ids = read_component(path, "/camera/features", "Points2D:class_ids")
    assert len(class_ids) == len(media) and sorted(set(class_ids[0])) == [0, 7]
    assert class_ids[0].count(0) == 40 and class_ids[0].count(7) == 10


def test_image_budget_caps_jpeg_bytes(tmp_path) -> None:
    path = tmp_path / "budget.rrd"
    budget_kb, duration_s = 300.0, 2.0
    with Recorder.create(path, options=RecordingOptions(image_kbytes_per_s=budget_kb)) as rec:
        counts = run_session(rec, duration_s, chain_every_s=100.0)
    blobs = [bytes(r[0]) for r in read_component(path, "/camera/image", "EncodedImage:blob")]
    total_b = sum(len(b) for b in blobs)
    # 1 s of initial allowance + duration, overdrawn by at most one image.
    assert total_b <= 1000 * budget_kb * (1.0 + duration_s) + max(len(b) for b in blobs)
    assert len(blobs) < math.ceil(counts.camera_frames / 2)  # the budget did skip frames
    assert len(blobs) > 0


def test_events_and_chain_marker(session) -> None:
    path, counts = session
    texts = [r[0] for r in read_component(path, "/events", "TextLog:text")]
    levels = [r[0] for r in read_component(path, "/events", "TextLog:level")]
    chains = [t for t in texts if t.startswith("chain event: anchor")]
    assert len(chains) == counts.chain_events == 2
    assert "ekf: mode full -> reduced" in texts and "ekf: mode reduced -> full" in texts
    assert levels[texts.index("ekf: mode full -> reduced")] == "WARN"
    boxes = read_component(path, "/camera/chain", "Boxes2D:labels")
    assert [b for b in boxes if b] == [["CHAIN -> set 1"], ["CHAIN -> set 2"]]


def test_gyro_bias_truth_once_per_truth_time(session) -> None:
    path, counts = session
    rows = read_component(path, "/series/gyro_bias_radps/truth", "Scalars:scalars")
    assert len(rows) == counts.camera_frames  # two back-ends, one truth row per time
    assert rows[0][0] == pytest.approx(truth_at(0.0).gyro_bias_radps)


def test_ellipses_at_reduced_rate(session) -> None:
    path, _ = session
    rows = read_component(path, "/world/estimate/smoother/ellipse", "LineStrips2D:strips")
    assert len(rows) == pytest.approx(DURATION_S / 0.5 + 1, abs=1)


# ------------------------------------------------------------------ pure helpers


@settings(max_examples=50, deadline=None)
@given(
    sx=st.floats(1e-3, 10.0),
    sy=st.floats(1e-3, 10.0),
    rho=st.floats(-0.95, 0.95),
    mx=st.floats(-100, 100),
    my=st.floats(-100, 100),
)
def test_ellipse_lies_on_the_two_sigma_contour(sx, sy, rho, mx, my) -> None:
    P = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
    m = np.array([mx, my])
    pts = covariance_ellipse_xy(m, P, n_sigma=2.0)
    d = pts - m
    mahal2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(P), d)
    np.testing.assert_allclose(mahal2, 4.0, rtol=1e-6)
    np.testing.assert_allclose(pts[0], pts[-1], atol=1e-9)  # closed


def test_pose_errors_wrap_heading() -> None:
    tr = truth_at(0.0)
    est = estimate_at("ekf", 0.0, EstimatorMode.FULL)
    est = type(est)(**{**{f: getattr(est, f) for f in est.__slots__}, "theta_rad": math.pi - 0.1})
    tr = type(tr)(**{**{f: getattr(tr, f) for f in tr.__slots__}, "theta_rad": -math.pi + 0.1})
    _, dtheta = pose_errors(est, tr)
    assert dtheta == pytest.approx(-0.2)


def test_graph_drawing_layout_and_ids() -> None:
    nodes, edges = graph_window(3.0)
    d = graph_drawing(nodes, edges, "time")
    assert len(d.node_ids) == len(set(d.node_ids)) == len(nodes) + len(edges)
    assert d.labels[len(nodes) :] == [factor_label(e[0]) for e in edges]
    assert factor_label("discrete_homography") == "DH" and factor_label("new_kind") == "new_kind"
    pos = dict(zip(d.node_ids, d.positions.tolist(), strict=True))
    assert pos["x6"][0] == 0.0 and pos["x2"][0] < pos["x5"][0] < pos["x6"][0]  # newest at x = 0
    assert pos["v6"][0] == pos["x6"][0] and pos["v6"][1] > pos["x6"][1]  # same column, row below
    # Repeated factors of one type on the same keys get distinct, stable ids.
    assert "encoder[v6]#0" in d.node_ids and "encoder[v6]#1" in d.node_ids
    again = graph_drawing(nodes, edges, "force")
    assert again.node_ids == d.node_ids and again.positions is None
    assert set(FACTOR_TYPES) >= {e[0] for e in edges}


def test_graph_drawing_places_calibration_variables_like_the_depth() -> None:
    # The smoother's online calibration keys are window-wide like d*: one
    # node, centred, its own row; an encoder factor ties a twist to the wheel radii.
    nodes, edges = graph_window(3.0)
    nodes = [*nodes, ("c2", "calibration", nodes[-1][2])]
    edges = [*edges, ("encoder", ["v6", "c2"])]
    d = graph_drawing(nodes, edges, "time")
    pos = dict(zip(d.node_ids, d.positions.tolist(), strict=True))
    depth = next(k for k, kind, _ in nodes if kind == "depth")
    assert pos["c2"][0] == pos[depth][0] and pos["c2"][1] > pos[depth][1]
    assert "encoder[v6,c2]#0" in d.node_ids


@pytest.mark.parametrize(
    ("nodes", "edges", "message"),
    [
        ([("x0", "pose", 0.0)], [("motion", ["x0", "x9"])], "unknown key 'x9'"),
        ([("x0", "landmark", 0.0)], [], "kind 'landmark'"),
        ([("x0", "pose", 0.0), ("x0", "pose", 1.0)], [], "duplicate key 'x0'"),
        ([("x0", "pose", 0.0)], [("", ["x0"])], "factor type"),
        ([("x0", "pose", 0.0)], [("prior", [])], "no keys"),
    ],
)
def test_graph_drawing_rejects_bad_snapshots(nodes, edges, message) -> None:
    with pytest.raises(ValueError, match=message):
        graph_drawing(nodes, edges)


def test_viewer_status() -> None:
    exe = Path("/bin/rerun")
    assert viewer_status({}, "linux", None)[0] is False
    ok, reason = viewer_status({}, "linux", exe)
    assert not ok and "no display" in reason
    assert viewer_status({"DISPLAY": ":0"}, "linux", exe)[0]
    assert viewer_status({"WAYLAND_DISPLAY": "wayland-0"}, "linux", exe)[0]
    assert viewer_status({}, "darwin", exe)[0] and viewer_status({}, "win32", exe)[0]


def test_cli_is_found() -> None:
    cli = rerun_cli_path()
    assert cli is not None and cli.is_file()


def test_blueprint_is_stored_with_the_recording(session) -> None:
    import rerun.chunk as rrc

    assert default_blueprint() is not None
    path, _ = session
    reader = rrc.RrdReader(path)
    (blueprint,) = reader.blueprints()
    paths = {c.entity_path for c in reader.stream(store=blueprint)}
    assert any(p.endswith("/overrides/world/current/visualizers") for p in paths)
    assert sum(p.startswith("/view/") and p.count("/") == 2 for p in paths) >= 9  # views


# ------------------------------------------------------------------ off, spawn, bad input


def test_null_recorder_has_the_same_api_and_does_nothing(tmp_path, monkeypatch) -> None:
    public = {n for n in dir(Recorder) if not n.startswith("_") and callable(getattr(Recorder, n))}
    public -= {"create"}
    null_public = {
        n for n in dir(NullRecorder) if not n.startswith("_") and callable(getattr(NullRecorder, n))
    }
    assert public == null_public
    for name in public:
        assert inspect.signature(getattr(Recorder, name)) == inspect.signature(
            getattr(NullRecorder, name)
        ), name
    monkeypatch.chdir(tmp_path)
    null = open_recorder(None)
    assert isinstance(null, NullRecorder) and not null.enabled
    counts = run_session(null, 0.5)
    null.close()
    assert counts.graph_logged == 0 and list(tmp_path.iterdir()) == []


def test_spawn_without_display_writes_the_file(tmp_path, monkeypatch, caplog) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    path = tmp_path / "sub" / "spawn.rrd"
    with caplog.at_level("WARNING"):
        rec = open_recorder(path, spawn=True)
    assert isinstance(rec, Recorder) and not rec.spawned
    assert "not spawning a viewer" in rec.spawn_message
    assert "not spawning a viewer" in caplog.text
    rec.log_event(0.0, "hello")
    rec.close()
    rec.close()  # idempotent
    verify_rrd(path)
    assert "/events" in list_entity_paths(path)


def test_bad_inputs_raise_clear_errors(tmp_path) -> None:
    with pytest.raises(ValueError, match="must end in .rrd"):
        Recorder.create(tmp_path / "x.txt")
    with pytest.raises(ValueError, match="image_every"):
        RecordingOptions(image_every=0)
    with pytest.raises(ValueError, match="jpeg_quality"):
        RecordingOptions(jpeg_quality=101)
    with Recorder.create(tmp_path / "bad.rrd") as rec:
        with pytest.raises(ValueError, match="image must be uint8"):
            rec.log_camera(0.0, np.zeros((4, 4)), {})
        with pytest.raises(ValueError, match="points of feature set 3"):
            rec.log_camera(0.0, np.zeros((4, 4), np.uint8), {3: np.zeros((5, 3))})
        with pytest.raises(ValueError, match="inner_roi"):
            rec.log_camera(0.0, np.zeros((4, 4), np.uint8), {}, inner_roi=(5, 5, 1, 1))
        with pytest.raises(ValueError, match="does not match"):
            rec.log_estimate("ekf", estimate_at("ekf", 1.0, EstimatorMode.FULL), truth_at(2.0))
        with pytest.raises(ValueError, match="backend 'e k f'"):
            rec.log_estimate("e k f", estimate_at("ekf", 1.0, EstimatorMode.FULL))
        with pytest.raises(ValueError, match="not finite"):
            rec.log_scalar("latency_ms/ekf", math.nan, 1.0)
        with pytest.raises(ValueError, match="level"):
            rec.log_event(0.0, "x", level="LOUD")
        with pytest.raises(ValueError, match="region 0"):
            rec.log_map([], [np.zeros((2, 2))])


def test_robust_to_run_time_glitches(tmp_path) -> None:
    """A bad graph snapshot, an empty ROI and a NaN target do not end a run."""
    path = tmp_path / "glitch.rrd"
    with Recorder.create(path) as rec:
        bad = rec.log_graph(1.0, [("x0", "pose", 0.0)], [("motion", ["x0", "x9"])])
        assert bad is False
        assert rec.log_graph(1.0, *graph_window(1.0)) is False  # the failed one used the slot
        assert rec.log_graph(1.5, *graph_window(1.5)) is True
        rec.log_camera(1.0, np.zeros((8, 8), np.uint8), {}, (0, 0, 0, 0), (1, 1, 7, 7))
        rec.log_target(1.0, math.nan, math.nan)
        rec.log_target(1.1, 0.5, 0.25)
    texts = [r[0] for r in read_component(path, "/events", "TextLog:text")]
    levels = [r[0] for r in read_component(path, "/events", "TextLog:level")]
    assert levels == ["ERROR"] and "unknown key 'x9'" in texts[0]
    assert read_component(path, "/world/target/trail", "Points2D:positions") == [[[0.5, 0.25]]]
    assert "/camera/roi/outer" in list_entity_paths(path)
    assert read_component(path, "/camera/roi/inner", "Boxes2D:half_sizes") == []


def test_verify_rejects_a_corrupt_file(tmp_path) -> None:
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not an rrd file at all" * 10)
    with pytest.raises(RuntimeError, match="rrd verify"):
        verify_rrd(bad)
    with pytest.raises(FileNotFoundError):
        verify_rrd(tmp_path / "missing.rrd")


@pytest.mark.parametrize("view", ["world", "camera", "graph", "series"])
def test_single_view_blueprint_hides_the_viewers_chrome(view) -> None:
    from graphnav.recording.recorder import single_view_blueprint

    bp = single_view_blueprint(view)
    panels = (bp.top_panel, bp.blueprint_panel, bp.selection_panel, bp.time_panel)
    assert [p.state for p in panels] == ["hidden"] * 4  # no notices, latency, timeline
    with pytest.raises(ValueError, match="expected world"):
        single_view_blueprint("map")
