"""Paper-style figures of a comparison experiment (Section V, Figs. 7-18).

Input is a ``graphnav compare`` output folder ``DIR`` with one folder per run,
``DIR/runs/<backend>/<seed>/``, holding the outputs of a run (graphnav.runtime.output):
``estimate.npz`` and ``truth_at_control.npz`` (same control ticks), ``path.npz``
(``xy_m`` (M, 2), the intended path), ``path_error.npz``, ``metrics.json`` and, when
present, ``latency.npz`` (``latency_s``, one entry per estimator update).

Layers. :func:`load_run` and :func:`average_path` are data functions (in
:mod:`graphnav.evaluation.figure_data`, re-exported here); each ``fig_*``
function is pure (arrays in, a :class:`matplotlib.figure.Figure` out, nothing written);
:func:`make_figures` loads the runs, builds every figure and writes the PNGs into
``DIR/figures/``. Figures are built on :class:`~matplotlib.figure.Figure` with an
explicit Agg canvas (the Agg backend without touching the process-wide backend
``matplotlib.use`` sets), never through ``pyplot``: no GUI, no global figure registry.

Conventions on the plots: world frame (initial robot pose), x and y in metres, theta
in degrees unwrapped to a continuous curve, time in seconds since the run start.
Single-back-end plots follow the paper's styling (truth blue dashed, estimate red
dotted); multi-back-end plots give each back-end one colour.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from graphnav.core.errors import UserError
from graphnav.evaluation.figure_data import (
    Columns,
    average_path,
    circular_mean,
    load_run,
    rms_finite,
    unwrap_like,
    unwrap_nan,
    wrap_pi,
)
from graphnav.logs.runlog import read_npz

__all__ = [
    "DEPTH_BAND_FRACTION",
    "DPI",
    "EST_STYLE",
    "TRUTH_STYLE",
    "Columns",
    "average_path",
    "circular_mean",
    "fig_depth_vs_time",
    "fig_errors_vs_time",
    "fig_latency_hist",
    "fig_map_path",
    "fig_path_xy",
    "fig_velocities",
    "fig_xy_theta_vs_time",
    "latency_by_kind",
    "load_run",
    "make_figures",
    "new_figure",
    "unwrap_nan",
]

log = logging.getLogger(__name__)

TRUTH_STYLE = {"color": "tab:blue", "linestyle": "--", "linewidth": 1.4, "label": "truth"}
EST_STYLE = {"color": "tab:red", "linestyle": ":", "linewidth": 1.8, "label": "estimate"}
DPI = 120
DEPTH_BAND_FRACTION = 0.05  # the +-5 % band of the depth figure (Figs. 13, 14)
DEPTH_ZOOM_S = 3.0  # time span of the depth figure's zoom panel [s]


# --------------------------------------------------------------------------- figures


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty figure of that size [inch] on its own Agg canvas (no pyplot)."""
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _rms_note(ax, text: str) -> None:
    ax.text(
        0.01,
        0.97,
        text,
        transform=ax.transAxes,
        va="top",
        ha="left",
        fontsize=9,
        bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.8, "edgecolor": "0.7"},
    )


def fig_xy_theta_vs_time(estimate: Columns, truth: Columns, *, title: str) -> Figure:
    """X, Y and theta against time, estimate vs truth, one panel each (Figs. 7, 10, 15, 17).

    ``estimate``/``truth``: columns ``t_s``, ``x_m``, ``y_m``, ``theta_rad`` (same rows).
    Theta is shown unwrapped in degrees; each panel states the RMS error (theta error
    wrapped to (-180, 180] deg).
    """
    t = np.asarray(truth["t_s"], dtype=float)
    fig = new_figure(10.0, 8.0)
    axes = fig.subplots(3, 1, sharex=True)
    th_truth = unwrap_nan(truth["theta_rad"])
    th_est = unwrap_like(estimate["theta_rad"], th_truth)
    panels = [
        ("X position [m]", truth["x_m"], estimate["x_m"], 1000.0, "mm"),
        ("Y position [m]", truth["y_m"], estimate["y_m"], 1000.0, "mm"),
        ("orientation theta [deg]", np.degrees(th_truth), np.degrees(th_est), None, "deg"),
    ]
    for ax, (label, tr, es, scale, unit) in zip(axes, panels, strict=True):
        ax.plot(t, tr, **TRUTH_STYLE)
        ax.plot(np.asarray(estimate["t_s"], dtype=float), es, **EST_STYLE)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=9)
        if scale is None:
            err = np.degrees(wrap_pi(np.radians(es) - np.radians(tr)))
        else:
            err = scale * (np.asarray(es) - np.asarray(tr))
        _rms_note(ax, f"RMS error {rms_finite(err):.1f} {unit}")
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(title)
    return fig


def fig_errors_vs_time(
    errors: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]], *, title: str
) -> Figure:
    """Position error (L2, mm) and heading error (|wrapped|, deg) of every back-end on one
    time axis, one line per back-end in both panels.

    ``errors``: label -> (t_s (N,), L2 error (N,) mm, heading error (N,) deg). Each
    label's legend entry gives its RMS over the run.
    """
    fig = new_figure(10.0, 6.5)
    ax_l2, ax_th = fig.subplots(2, 1, sharex=True)
    colors = matplotlib.colormaps["tab10"].colors
    for i, (name, (t, l2_mm, th_deg)) in enumerate(errors.items()):
        c = colors[i % len(colors)]
        ax_l2.plot(t, l2_mm, color=c, lw=1.2, label=f"{name}: RMS {rms_finite(l2_mm):.1f} mm")
        ax_th.plot(t, th_deg, color=c, lw=1.2, label=f"{name}: RMS {rms_finite(th_deg):.3f} deg")
    ax_l2.set_ylabel("position error (L2) [mm]")
    ax_th.set_ylabel("heading error |theta| [deg]")
    for ax in (ax_l2, ax_th):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=9)
        ax.set_ylim(bottom=0.0)
    ax_th.set_xlabel("time t [s]")
    fig.suptitle(title)
    return fig


def fig_velocities(estimate: Columns, truth: Columns, *, title: str) -> Figure:
    """Linear and angular velocity, estimate vs truth (Fig. 9). Truth is the simulator's."""
    fig = new_figure(10.0, 6.0)
    axes = fig.subplots(2, 1, sharex=True)
    t_e = np.asarray(estimate["t_s"], dtype=float)
    t_t = np.asarray(truth["t_s"], dtype=float)
    panels = [
        ("linear velocity v [m/s]", "v_mps", 1000.0, "mm/s"),
        ("angular velocity omega [rad/s]", "omega_radps", 1.0, "rad/s"),
    ]
    for ax, (label, key, scale, unit) in zip(axes, panels, strict=True):
        ax.plot(t_t, truth[key], **TRUTH_STYLE)
        ax.plot(t_e, estimate[key], **EST_STYLE)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=9)
        err = scale * (np.asarray(estimate[key], dtype=float) - np.asarray(truth[key]))
        _rms_note(ax, f"RMS error {rms_finite(err):.3g} {unit}")
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(title)
    return fig


def _path_panel(ax, path_xy_m, est_xy, truth_xy, est_style=EST_STYLE) -> None:
    if path_xy_m is not None:
        ax.plot(path_xy_m[:, 0], path_xy_m[:, 1], color="black", lw=1.2, label="intended path")
    ax.plot(truth_xy[:, 0], truth_xy[:, 1], **TRUTH_STYLE)
    ax.plot(est_xy[:, 0], est_xy[:, 1], **est_style)
    ok = np.isfinite(truth_xy).all(axis=1)
    if np.any(ok):
        x0, y0 = truth_xy[np.argmax(ok)]
        ax.plot([x0], [y0], "o", color="tab:green", ms=7, label="start", zorder=5)
    ax.set_aspect("equal", adjustable="box")  # "datalim" is refused for shared axes
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.grid(True, alpha=0.3)


def _data_aspect(xys: Sequence[np.ndarray]) -> float:
    """Height / width of the finite extent of (N, 2) point sets, clamped to [0.3, 1.5]."""
    pts = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in xys] or [np.eye(2)])
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] < 2:
        return 1.0
    w, h = np.ptp(pts[:, 0]), np.ptp(pts[:, 1])
    return float(np.clip(h / w, 0.3, 1.5)) if w > 0 else 1.5


def fig_path_xy(
    path_xy_m: np.ndarray | None,
    tracks: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    title: str,
) -> Figure:
    """XY plot per back-end: intended path, truth and estimate (Figs. 8, 11, 16, 18).

    ``tracks``: back-end name -> (estimate xy (N, 2) m, truth xy (N, 2) m); one panel
    per back-end, equal axes, with the RMS of the L2 position error in each panel.
    """
    n = max(len(tracks), 1)
    panel_w = min(6.5, 20.0 / n)
    pts = [xy for pair in tracks.values() for xy in pair]
    if path_xy_m is not None:
        pts.append(path_xy_m)
    fig = new_figure(panel_w * n, panel_w * _data_aspect(pts) + 1.6)
    axes = np.atleast_1d(fig.subplots(1, n, sharex=True, sharey=True))
    for ax, (name, (est_xy, truth_xy)) in zip(axes, tracks.items(), strict=False):
        _path_panel(ax, path_xy_m, est_xy, truth_xy)
        ax.set_title(f"back-end: {name}")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=max(len(labels), 1), fontsize=9)
    for ax, (est_xy, truth_xy) in zip(axes, tracks.values(), strict=False):
        m = min(len(est_xy), len(truth_xy))
        l2_mm = 1000.0 * np.hypot(*(est_xy[:m] - truth_xy[:m]).T)
        _rms_note(ax, f"RMS L2 error {rms_finite(l2_mm):.1f} mm")
    fig.suptitle(title)
    return fig


def fig_depth_vs_time(
    depth_tracks: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
    *,
    true_depth_m: float | None,
    title: str,
) -> Figure:
    """Estimated ceiling distance d* against time, every run of every back-end (Figs. 13, 14).

    ``depth_tracks``: back-end -> list of (t_s (N,), d_star_m (N,)) per run (thin lines,
    one colour per back-end). With ``true_depth_m`` the truth line and a +-5 % band.
    """
    fig = new_figure(12.0, 5.5)
    ax, zoom = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2, 1]})
    colors = matplotlib.colormaps["tab10"].colors
    for panel in (ax, zoom):
        for i, (name, runs) in enumerate(depth_tracks.items()):
            c = colors[i % len(colors)]
            for j, (t, d) in enumerate(runs):
                label = f"{name} estimate ({len(runs)} run{'s' if len(runs) != 1 else ''})"
                panel.plot(t, d, color=c, lw=0.9, alpha=0.75, label=label if j == 0 else None)
        if true_depth_m is not None and math.isfinite(true_depth_m):
            lo = (1 - DEPTH_BAND_FRACTION) * true_depth_m
            hi = (1 + DEPTH_BAND_FRACTION) * true_depth_m
            band = f"truth +-{100 * DEPTH_BAND_FRACTION:g} %"
            panel.axhspan(lo, hi, color="0.5", alpha=0.2, label=band)
            panel.axhline(
                true_depth_m, color="black", lw=1.5, ls="--", label=f"true d* {true_depth_m:g} m"
            )
        panel.set_xlabel("time t [s]")
        panel.grid(True, alpha=0.3)
    ax.set_ylabel("ceiling distance d* [m]")
    ax.legend(loc="best", fontsize=9)
    ax.set_title(title)
    # The convergence itself takes about a second: the right panel shows the start.
    zoom.set_xlim(0.0, DEPTH_ZOOM_S)
    zoom.set_title(f"first {DEPTH_ZOOM_S:g} s")
    return fig


def fig_map_path(
    walls: Sequence | None,
    regions: Sequence | None,
    path_xy_m: np.ndarray | None,
    driven: Mapping[str, np.ndarray],
    *,
    title: str,
) -> Figure:
    """Map: walls (thick lines), forbidden regions (filled), intended and driven paths (Fig. 12).

    ``walls``: ((x0, y0), (x1, y1)) segments, m; ``regions``: (K, 2) polygons, m;
    ``driven``: back-end -> true xy (N, 2) of the run shown.
    """
    pts = [np.asarray(w, dtype=float).reshape(-1, 2) for w in walls or []]
    pts += [np.asarray(r, dtype=float).reshape(-1, 2) for r in regions or []]
    pts += list(driven.values()) + ([path_xy_m] if path_xy_m is not None else [])
    fig = new_figure(10.0, 10.0 * _data_aspect(pts) + 1.8)
    ax = fig.subplots()
    for i, poly in enumerate(regions or []):
        p = np.asarray(poly, dtype=float).reshape(-1, 2)
        ax.add_patch(
            Polygon(
                p,
                closed=True,
                facecolor="tab:pink",
                edgecolor="tab:red",
                alpha=0.5,
                label="forbidden region" if i == 0 else None,
            )
        )
    for i, w in enumerate(walls or []):
        (x0, y0), (x1, y1) = w
        ax.plot(
            [x0, x1],
            [y0, y1],
            color="0.3",
            lw=4,
            solid_capstyle="butt",
            label="wall" if i == 0 else None,
        )
    colors = matplotlib.colormaps["tab10"].colors
    for i, (name, xy) in enumerate(driven.items()):
        # Later back-ends drawn thinner on top, so overlapping paths all stay visible.
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color=colors[i % len(colors)],
            lw=max(3.0 - 0.8 * i, 1.0),
            label=f"driven path (truth), {name}",
        )
    if path_xy_m is not None:
        ax.plot(
            path_xy_m[:, 0],
            path_xy_m[:, 1],
            color="black",
            ls="--",
            lw=1.0,
            label="intended path",
            zorder=4,
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside lower center", ncol=3, fontsize=9)
    ax.set_title(title)
    return fig


def fig_latency_hist(latencies_s: Mapping[str, np.ndarray], *, title: str) -> Figure:
    """Histogram of per-update estimator latency, log-spaced bins in microseconds.

    ``latencies_s``: label (back-end and update kind) -> 1-D latencies (s) pooled over
    runs. Heights are the fraction of that label's updates per bin (labels with different
    counts compare directly). The legend gives median / p99 / max in µs and the count;
    dashed lines mark the medians.
    """
    fig = new_figure(10.0, 5.5)
    ax = fig.subplots()
    us = {k: 1e6 * np.asarray(v, dtype=float) for k, v in latencies_s.items()}
    us = {k: v[np.isfinite(v) & (v > 0)] for k, v in us.items()}
    allv = np.concatenate([v for v in us.values() if v.size] or [np.array([1.0])])
    lo, hi = max(allv.min(), 1e-3), max(allv.max(), allv.min() * 10)
    bins = np.geomspace(lo / 1.05, hi * 1.05, 60)
    colors = matplotlib.colormaps["tab10"].colors
    for i, (name, v) in enumerate(us.items()):
        if not v.size:
            continue
        c = colors[i % len(colors)]
        med, p99 = np.percentile(v, [50, 99])
        ax.hist(
            v,
            bins=bins,
            weights=np.full(v.size, 1.0 / v.size),
            histtype="step",
            lw=1.6,
            color=c,
            label=f"{name}: median {med:.0f}, p99 {p99:.0f}, max {v.max():.0f} µs (n={v.size})",
        )
        ax.axvline(med, color=c, ls="--", lw=1.0)
    ax.set_xscale("log")
    ax.set_xlabel("estimator update latency [µs] (log scale)")
    ax.set_ylabel("fraction of updates per bin [-]")
    ax.grid(True, which="both", alpha=0.3)
    fig.legend(loc="outside lower center", ncol=2, fontsize=8)
    ax.set_title(title)
    return fig


# --------------------------------------------------------------------------- writer


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _xy(cols: Columns) -> np.ndarray:
    return np.column_stack([cols["x_m"], cols["y_m"]]).astype(float)


def _save(fig: Figure, path: Path, written: list[Path]) -> None:
    fig.savefig(path, dpi=DPI)
    fig.clear()
    written.append(path)


def _load_all(compare_dir: Path, backends: Sequence[str], seeds: Sequence[int]) -> dict:
    runs: dict[str, list[tuple[int, dict]]] = {}
    for b in backends:
        for s in seeds:
            d = compare_dir / "runs" / b / str(s)
            if not (d / "estimate.npz").exists():
                log.warning("figures: %s has no estimate.npz; run %s/%s left out", d, b, s)
                continue
            runs.setdefault(b, []).append((s, load_run(d)))
    return runs


def _flat(d_m: np.ndarray) -> bool:
    """True when the finite entries of a d* track [m] are all equal (d* was not estimated)."""
    d = np.asarray(d_m, dtype=float)
    d = d[np.isfinite(d)]
    return d.size == 0 or float(np.ptp(d)) == 0.0


def _run_errors(run: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_s, L2 position error [mm], |heading error| wrapped [deg]) of one loaded run."""
    est, tru = run["estimate"], run["truth"]
    l2_mm = 1000.0 * np.hypot(*(_xy(est) - _xy(tru)).T)
    th = np.asarray(est["theta_rad"], dtype=float) - np.asarray(tru["theta_rad"], dtype=float)
    return np.asarray(tru["t_s"], dtype=float), l2_mm, np.abs(np.degrees(wrap_pi(th)))


def _errors_by_backend(runs: Mapping[str, list[tuple[int, dict]]]) -> tuple[dict, str]:
    """Per back-end the errors of :func:`_run_errors`, averaged sample by sample over its
    seeds (truncated to the shortest run); and what the lines are ("mean over seeds" or
    "seed N" when every back-end has one run)."""
    errors = {}
    for b, rs in runs.items():
        per_run = [_run_errors(r) for _, r in rs]
        m = min(len(t) for t, _, _ in per_run)
        t = per_run[0][0][:m]
        l2 = np.mean([e[1][:m] for e in per_run], axis=0)
        th = np.mean([e[2][:m] for e in per_run], axis=0)
        label = b if len(rs) == 1 else f"{b} (mean of {len(rs)} seeds)"
        errors[label] = (t, l2, th)
    seeds = {s for rs in runs.values() for s, _ in rs}
    if all(len(rs) == 1 for rs in runs.values()):
        return errors, "seed " + ", ".join(map(str, sorted(seeds)))
    return errors, "mean over seeds"


def latency_by_kind(runs: Mapping[str, list[tuple[int, dict]]]) -> dict[str, np.ndarray]:
    """ "<back-end>: <update kind>" -> latencies [s] pooled over its runs' ``latency.npz``
    (a file without a ``kind`` column counts as kind "all updates")."""
    pooled: dict[str, list[np.ndarray]] = {}
    for b, rs in runs.items():
        for _, r in rs:
            if r["latency_s"] is None:
                continue
            cols = read_npz(Path(r["dir"]) / "latency.npz")
            kinds = np.asarray(cols.get("kind", np.full(r["latency_s"].size, "all updates")))
            for k in sorted(set(kinds.astype(str).tolist())):
                pooled.setdefault(f"{b}: {k}", []).append(r["latency_s"][kinds.astype(str) == k])
    return {k: np.concatenate(v) for k, v in pooled.items()}


def make_figures(
    compare_dir: Path,
    backends: list[str],
    seeds: list[int],
    *,
    walls=None,
    regions=None,
    true_depth_m: float | None = None,
) -> list[Path]:
    """Write the comparison figures into ``compare_dir/figures/``; return the PNG paths.

    Per back-end: ``xy_theta_vs_time_<b>.png`` and ``velocities_<b>.png`` (first seed;
    Figs. 7, 9, 15), ``xy_theta_average_<b>.png`` (average path, Figs. 10, 17; only with
    >= 2 runs). All back-ends: ``errors_vs_time.png`` (L2 and heading errors on one time
    axis), ``path_xy.png`` (Figs. 8, 16), ``path_xy_average.png`` (Figs. 11, 18; back-ends
    with >= 2 runs), ``depth_vs_time.png`` (Figs. 13, 14; only when some run's d* varies,
    i.e. d* is estimated), ``map_path.png`` (Fig. 12; only with ``walls`` or ``regions``),
    ``latency_hist.png`` (by update kind; only if some run has ``latency.npz``). "First
    seed" is the first of ``seeds`` the back-end has a run for; runs without
    ``estimate.npz`` are left out with a logged warning. ``true_depth_m`` defaults to
    the ``depth_true_m`` of the first run's ``metrics.json``.

    Raises :class:`UserError` when no run folder has data.
    """
    compare_dir = Path(compare_dir)
    runs = _load_all(compare_dir, backends, seeds)
    if not runs:
        raise UserError(
            f"{compare_dir / 'runs'}: no run with estimate.npz for back-ends "
            f"{', '.join(backends)} and seeds {', '.join(map(str, seeds))}"
        )
    out = compare_dir / "figures"
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    first = {b: r[0] for b, r in runs.items()}
    path_xy = next((r["path_xy_m"] for _, r in first.values() if r["path_xy_m"] is not None), None)
    averages = {b: average_path([r for _, r in rs]) for b, rs in runs.items()}

    for b, (seed, run) in first.items():
        est, tru = run["estimate"], run["truth"]
        fig = fig_xy_theta_vs_time(
            est, tru, title=f"X, Y and heading vs time, estimate and truth: {b}, seed {seed}"
        )
        _save(fig, out / f"xy_theta_vs_time_{_safe(b)}.png", written)
        avg = averages[b]
        if avg["n_runs"] >= 2:  # the average of one run is that run
            fig = fig_xy_theta_vs_time(
                avg["estimate"],
                avg["truth"],
                title=f"Average X, Y and heading vs time over {avg['n_runs']} seeds "
                f"(circular mean for heading): {b}",
            )
            _save(fig, out / f"xy_theta_average_{_safe(b)}.png", written)
        fig = fig_velocities(
            est,
            tru,
            title=f"Linear and angular velocity, estimate and truth: {b}, seed {seed}",
        )
        _save(fig, out / f"velocities_{_safe(b)}.png", written)

    errors, what = _errors_by_backend(runs)
    fig = fig_errors_vs_time(
        errors, title=f"Position error (L2) and heading error vs time, every back-end ({what})"
    )
    _save(fig, out / "errors_vs_time.png", written)

    tracks = {
        f"{b} (seed {s})": (_xy(r["estimate"]), _xy(r["truth"])) for b, (s, r) in first.items()
    }
    fig = fig_path_xy(path_xy, tracks, title="XY path: intended, true and estimated, one seed")
    _save(fig, out / "path_xy.png", written)
    tracks = {
        f"{b} (mean of {a['n_runs']} seeds)": (_xy(a["estimate"]), _xy(a["truth"]))
        for b, a in averages.items()
        if a["n_runs"] >= 2
    }
    if tracks:
        fig = fig_path_xy(path_xy, tracks, title="XY of the average path over the seeds")
        _save(fig, out / "path_xy_average.png", written)

    if true_depth_m is None:
        true_depth_m = next(iter(first.values()))[1]["metrics"].get("depth_true_m")
    depth = {
        b: [
            (r["estimate"]["t_s"], r["estimate"]["d_star_m"])
            for _, r in rs
            if "d_star_m" in r["estimate"]
        ]
        for b, rs in runs.items()
    }
    depth = {b: v for b, v in depth.items() if v and not all(_flat(d) for _, d in v)}
    if depth:
        fig = fig_depth_vs_time(
            depth,
            true_depth_m=None if true_depth_m is None else float(true_depth_m),
            title="Estimated ceiling distance d* vs time, every run",
        )
        _save(fig, out / "depth_vs_time.png", written)
    else:
        log.info("figures: d* not estimated (no or constant d_star_m); depth_vs_time.png skipped")

    if walls or regions:
        driven = {f"{b}, seed {s}": _xy(r["truth"]) for b, (s, r) in first.items()}
        fig = fig_map_path(
            walls,
            regions,
            path_xy,
            driven,
            title="Deployment map: walls, forbidden regions, intended and driven paths",
        )
        _save(fig, out / "map_path.png", written)

    from graphnav.runtime.calibration_figure import calibration_names, fig_calibration_vs_time

    for b, (seed, run) in first.items():  # the smoother's online calibration
        if calibration_names(run["estimate"]):
            cal = run["metrics"].get("calibration", {})
            fig = fig_calibration_vs_time(
                run["estimate"],
                cal.get("truth", {}),
                cal.get("calibrated", {}),
                title=f"Online calibration vs time - back-end {b}, seed {seed}",
            )
            _save(fig, out / f"calibration_vs_time_{_safe(b)}.png", written)

    lat = latency_by_kind(runs)
    if lat:
        title = "Estimator update latency by back-end and update kind"
        if any(b.startswith("smoother") for b in runs):
            title += "\n(the smoother only buffers encoder and gyro samples; its graph update "
            title += "runs at each VisionSample)"
        fig = fig_latency_hist(lat, title=title)
        _save(fig, out / "latency_hist.png", written)
    else:
        log.warning("figures: no latency.npz in any run folder; latency_hist.png skipped")
    return written
