"""graphnav.evaluation.figures: the average path (maths) and the PNGs of a fake compare folder."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graphnav.core.errors import UserError
from graphnav.evaluation.figures import (
    average_path,
    circular_mean,
    fig_errors_vs_time,
    fig_latency_hist,
    fig_xy_theta_vs_time,
    latency_by_kind,
    load_run,
    make_figures,
    unwrap_nan,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
BACKENDS = ["ekf", "smoother"]
SEEDS = [0, 1, 2]
TRUE_DEPTH_M = 2.22


def _figure_eight(n: int, dt_s: float = 0.1) -> dict[str, np.ndarray]:
    """Truth along a 1:2 Lissajous (A = 1.0 m, 0.5 m); heading crosses +-pi."""
    t = np.arange(n) * dt_s
    w = 2 * np.pi / 30.0
    x, y = np.sin(w * t), 0.5 * np.sin(2 * w * t)
    dx, dy = w * np.cos(w * t), w * np.cos(2 * w * t)
    theta = np.arctan2(dy, dx)
    v = np.hypot(dx, dy)
    omega = np.gradient(np.unwrap(theta), t)
    return {
        "t_s": t,
        "x_m": x,
        "y_m": y,
        "theta_rad": theta,
        "v_mps": v,
        "omega_radps": omega,
        "gyro_bias_radps": np.full(n, 0.01),
    }


def _write_run(d: Path, rng: np.random.Generator, n: int, *, latency: bool) -> None:
    d.mkdir(parents=True)
    truth = _figure_eight(n)
    est = {k: v + rng.normal(0.0, 0.02, n) for k, v in truth.items() if k != "t_s"}
    est["t_s"] = truth["t_s"]
    est["theta_rad"] = np.angle(np.exp(1j * est["theta_rad"]))
    est["d_star_m"] = TRUE_DEPTH_M + 0.5 * np.exp(-truth["t_s"] / 2.0) + rng.normal(0, 0.01, n)
    est["d_star_var_m2"] = np.full(n, 1e-3)
    est["reduced"] = np.zeros(n, dtype=bool)
    est["P_pose"] = np.tile(np.eye(3) * 1e-3, (n, 1, 1))
    np.savez(d / "estimate.npz", **est)
    np.savez(d / "truth_at_control.npz", **truth)
    s = np.linspace(0, 30.0, 600)
    w = 2 * np.pi / 30.0
    np.savez(d / "path.npz", xy_m=np.column_stack([np.sin(w * s), 0.5 * np.sin(2 * w * s)]))
    np.savez(d / "path_error.npz", t_s=truth["t_s"], s_m=truth["t_s"], lateral_m=np.zeros(n))
    metrics = {"depth_true_m": TRUE_DEPTH_M, "latency_us": {"median": 100.0, "n": 10}}
    (d / "metrics.json").write_text(json.dumps(metrics))
    if latency:
        kind = np.where(np.arange(500) % 3 == 0, "vision", "encoder")  # as pipeline writes
        np.savez(d / "latency.npz", latency_s=rng.lognormal(np.log(2e-4), 0.5, 500), kind=kind)


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("compare")
    rng = np.random.default_rng(7)
    for b in BACKENDS:
        for i, s in enumerate(SEEDS):
            # Runs of different lengths; the smoother has no latency.npz for seed 2.
            _write_run(
                root / "runs" / b / str(s),
                rng,
                n=300 + 10 * i,
                latency=not (b == "smoother" and s == 2),
            )
    return root


def _assert_png(p: Path) -> None:
    assert p.exists(), p
    assert p.stat().st_size > 10_000, (p, p.stat().st_size)
    assert p.read_bytes()[:8] == PNG_SIGNATURE, p


def test_make_figures_writes_all_pngs(compare_dir: Path) -> None:
    walls = [((-1.5, -1.0), (1.5, -1.0)), ((-1.5, 1.0), (1.5, 1.0))]
    regions = [np.array([[-0.3, 0.6], [0.3, 0.6], [0.3, 0.9], [-0.3, 0.9]])]
    paths = make_figures(compare_dir, BACKENDS, SEEDS, walls=walls, regions=regions)
    names = {p.name for p in paths}
    expected = {"path_xy.png", "path_xy_average.png", "depth_vs_time.png", "map_path.png"}
    expected |= {"latency_hist.png", "errors_vs_time.png"}
    for b in BACKENDS:
        expected |= {f"xy_theta_vs_time_{b}.png", f"xy_theta_average_{b}.png"}
        expected |= {f"velocities_{b}.png"}
    assert names == expected
    for p in paths:
        assert p.parent == compare_dir / "figures"
        _assert_png(p)


def test_optional_figures_skipped(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    _write_run(tmp_path / "runs" / "ekf" / "0", rng, n=200, latency=False)
    # seed 5 has no run folder: left out, not an error
    paths = make_figures(tmp_path, ["ekf"], [0, 5])
    names = {p.name for p in paths}
    assert "latency_hist.png" not in names and "map_path.png" not in names
    assert "xy_theta_vs_time_ekf.png" in names
    with pytest.raises(UserError, match="no run"):
        make_figures(tmp_path, ["ekf"], [9])


def test_load_run_names_bad_file(tmp_path: Path) -> None:
    d = tmp_path / "run"
    d.mkdir()
    np.savez(d / "estimate.npz", t_s=np.zeros(3))
    np.savez(d / "truth_at_control.npz", **_figure_eight(3))
    with pytest.raises(UserError, match=r"estimate\.npz: missing column"):
        load_run(d)


def test_load_run_pairs_rows_by_time(tmp_path: Path, compare_dir: Path) -> None:
    """A replay may lack truth for the first tick: rows are paired by t_s."""
    src = load_run(compare_dir / "runs" / "ekf" / "0")
    d = tmp_path / "run"
    d.mkdir()
    np.savez(d / "estimate.npz", **src["estimate"])
    np.savez(d / "truth_at_control.npz", **{k: v[1:] for k, v in src["truth"].items()})
    run = load_run(d)
    np.testing.assert_array_equal(run["estimate"]["t_s"], run["truth"]["t_s"])
    np.testing.assert_array_equal(run["estimate"]["x_m"], src["estimate"]["x_m"][1:])
    assert run["estimate"]["P_pose"].shape[0] == run["truth"]["t_s"].shape[0]


def test_average_of_identical_runs_is_the_run(compare_dir: Path) -> None:
    run = load_run(compare_dir / "runs" / "ekf" / "0")
    avg = average_path([run, run, run])
    assert avg["n_runs"] == 3 and avg["n_samples"] == run["truth"]["t_s"].size
    for part in ("estimate", "truth"):
        for k, v in avg[part].items():
            ref = run[part][k].astype(float)
            if k.endswith("_rad"):
                np.testing.assert_allclose(np.angle(np.exp(1j * (v - ref))), 0.0, atol=1e-12)
            else:
                np.testing.assert_allclose(v, ref, atol=1e-12)
    assert "P_pose" not in avg["estimate"]


def test_average_truncates_and_takes_arithmetic_mean() -> None:
    a = {"estimate": {"t_s": np.arange(5.0), "x_m": np.zeros(5)}, "truth": {"t_s": np.arange(5.0)}}
    b = {
        "estimate": {"t_s": np.arange(3.0), "x_m": np.full(3, 2.0)},
        "truth": {"t_s": np.arange(3.0)},
    }
    avg = average_path([a, b])
    assert avg["n_samples"] == 3
    np.testing.assert_allclose(avg["estimate"]["x_m"], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="no runs"):
        average_path([])


def test_angles_near_pi_average_to_pi() -> None:
    th = np.array([math.pi - 0.1, -math.pi + 0.1, math.pi - 0.05, -math.pi + 0.05])
    runs = [
        {
            "estimate": {"t_s": np.zeros(1), "theta_rad": np.array([x])},
            "truth": {"t_s": np.zeros(1)},
        }
        for x in th
    ]
    m = average_path(runs)["estimate"]["theta_rad"][0]
    assert abs(np.angle(np.exp(1j * (m - math.pi)))) < 1e-12  # naive mean would give 0
    assert -math.pi < m <= math.pi


@settings(max_examples=50, deadline=None)
@given(
    centre=st.floats(-math.pi, math.pi),
    spread=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=6),
)
def test_circular_mean_of_symmetric_offsets_is_centre(centre: float, spread: list[float]) -> None:
    offs = np.array(spread + [-s for s in spread])
    m = circular_mean(centre + offs)
    assert abs(np.angle(np.exp(1j * (m - centre)))) < 1e-9


def test_unwrap_nan_keeps_nans_local() -> None:
    th = np.array([3.0, 3.1, np.nan, -3.1, -3.0])
    u = unwrap_nan(th)
    assert np.isnan(u[2])
    np.testing.assert_allclose(u[[0, 1, 3, 4]], [3.0, 3.1, 2 * math.pi - 3.1, 2 * math.pi - 3.0])


def test_figure_function_is_pure_and_titled() -> None:
    tr = _figure_eight(50)
    fig = fig_xy_theta_vs_time(tr, tr, title="X, Y and heading vs time: test")
    assert fig._suptitle.get_text().startswith("X, Y and heading")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["X position [m]", "Y position [m]", "orientation theta [deg]"]
    assert fig.axes[-1].get_xlabel() == "time t [s]"


def _one_run_dir(root: Path, *, flat_depth: bool) -> Path:
    for b in BACKENDS:
        d = root / "runs" / b / "0"
        _write_run(d, np.random.default_rng(3), n=200, latency=True)
        if flat_depth:  # d* known: the estimate's d* column is a constant
            est = dict(np.load(d / "estimate.npz"))
            est["d_star_m"] = np.full(200, TRUE_DEPTH_M)
            np.savez(d / "estimate.npz", **est)
    return root


def test_one_run_known_depth_skips_average_and_depth(tmp_path: Path) -> None:
    names = {p.name for p in make_figures(_one_run_dir(tmp_path, flat_depth=True), BACKENDS, [0])}
    assert "errors_vs_time.png" in names and "latency_hist.png" in names
    assert "depth_vs_time.png" not in names  # flat lines when d* is known
    assert "path_xy_average.png" not in names  # the average of one run is that run
    assert not any(n.startswith("xy_theta_average_") for n in names)


def test_estimated_depth_of_one_run_is_drawn(tmp_path: Path) -> None:
    names = {p.name for p in make_figures(_one_run_dir(tmp_path, flat_depth=False), BACKENDS, [0])}
    assert "depth_vs_time.png" in names


def test_errors_vs_time_has_one_line_per_backend_in_each_panel() -> None:
    t = np.linspace(0.0, 5.0, 50)
    errors = {b: (t, np.full(50, 3.0), np.full(50, 0.5)) for b in BACKENDS}
    fig = fig_errors_vs_time(errors, title="Position and heading error vs time (seed 0)")
    l2, th = fig.axes
    assert [len(ax.get_lines()) for ax in (l2, th)] == [2, 2]
    assert l2.get_ylabel() == "position error (L2) [mm]"
    assert th.get_ylabel() == "heading error |theta| [deg]"
    assert "ekf: RMS 3.0 mm" in [x.get_text() for x in l2.get_legend().get_texts()]


def test_latency_hist_in_microseconds_by_kind(compare_dir: Path) -> None:
    runs = {b: [(s, load_run(compare_dir / "runs" / b / str(s))) for s in SEEDS] for b in BACKENDS}
    lat = latency_by_kind(runs)
    assert set(lat) == {f"{b}: {k}" for b in BACKENDS for k in ("encoder", "vision")}
    assert lat["smoother: vision"].size == 2 * 167  # seed 2 has no latency.npz
    fig = fig_latency_hist(lat, title="latency")
    assert fig.axes[0].get_xlabel() == "estimator update latency [µs] (log scale)"
    texts = [x.get_text() for x in fig.legends[0].get_texts()]
    assert all(" µs (n=" in x and " us " not in x for x in texts), texts


def test_titles_say_what_is_plotted(tmp_path: Path, monkeypatch) -> None:
    import graphnav.evaluation.figures as figures_module

    titles: list[str] = []
    save = figures_module._save

    def record(fig, path, written) -> None:
        sup = fig._suptitle.get_text() if fig._suptitle else ""
        titles.append(" ".join([sup] + [ax.get_title() for ax in fig.axes]))
        for leg in fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]:
            titles.extend(x.get_text() for x in leg.get_texts())
        save(fig, path, written)

    monkeypatch.setattr(figures_module, "_save", record)
    make_figures(_one_run_dir(tmp_path, flat_depth=False), BACKENDS, [0])
    assert len(titles) > 8
    text = "\n".join(titles)
    assert "analogue" not in text and "1 runs" not in text and " us " not in text, text
