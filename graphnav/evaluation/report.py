"""Summary statistics and the paper-style report of a comparison experiment.

Layout of Tables I/II (Tick et al. 2013): per-run RMS of X, Y, theta and the L2
position error, as mean and STD over the runs; the RMS of the "average path" (the
runs averaged sample by sample); and percentages: L2 RMS / distance travelled and
theta RMS / total rotation. The paper's own figures (its Tables I and II give only the
L2 and theta ones) are printed beside ours, labelled as the paper's, only when the run
follows one of the paper's protocols (:func:`protocol_of`: Table I's for known d*, Table
II's for estimated d*); other runs get no paper column. A STD over one run is "n/a".

Consistency: the average NEES of the pose (x, y, theta; 3 dof) over all control
ticks and runs, against the two-sided 95 % band of the average of ``n_runs``
chi-square(3) variables at one time step (Bar-Shalom's Monte-Carlo test). Above
the band = over-confident, below = under-confident.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from graphnav.config import Config
from graphnav.core.provenance import describe
from graphnav.evaluation.figure_data import average_path
from graphnav.evaluation.report_variants import variants_table
from graphnav.runtime.metrics import chi2_band, latency_stats_us, rms, wrap

__all__ = [
    "ABLATION_COUNTERS",
    "NO_PAPER_TABLE",
    "PAPER",
    "PER_RUN_KEYS",
    "ablation_summary",
    "ablation_table",
    "average_path_errors",
    "build_summary",
    "consistency_table",
    "depth_convergence_s",
    "header",
    "paired_difference",
    "paired_stats",
    "paper_figures",
    "paired_text",
    "paper_table",
    "protocol_of",
    "sensor_model_table",
    "side_by_side",
    "write_report",
]

# The paper's figures (Tables I and II of Tick et al. 2013); X and Y are not in the text.
PAPER = {
    "known": {
        "table": "Table I (known d*)",
        "rms_l2_mm": 124.147,
        "avg_path_rms_l2_mm": 89.186,
        "rms_theta_deg": 9.231,
        "avg_path_rms_theta_deg": 7.448,
        "pct_l2": 0.69,
        "pct_avg_l2": 0.50,
        "pct_theta": 0.85,
        "pct_avg_theta": 0.69,
    },
    "estimated": {
        "table": "Table II (estimated d*)",
        "rms_l2_mm": 227.903,
        "avg_path_rms_l2_mm": 168.386,
        "rms_theta_deg": 16.869,
        "avg_path_rms_theta_deg": 9.629,
        "pct_l2": 1.26,
        "pct_avg_l2": 0.94,
        "pct_theta": 1.56,
        "pct_avg_theta": 0.89,
    },
}
# A run that is not on the paper's Table I / II path (another path kind, a map, another
# number of circuits: the depth and deployment experiments) has no paper column.
NO_PAPER_TABLE = {"table": "none (not the paper's Table I / II path)"}

PER_RUN_KEYS = ("rms_x_m", "rms_y_m", "rms_theta_deg", "rms_l2_m")


def _load_run(run_dir: Path) -> dict:
    from graphnav.logs.runlog import read_npz

    est = read_npz(run_dir / "estimate.npz")
    tru = read_npz(run_dir / "truth_at_control.npz")
    lat_path = run_dir / "latency.npz"
    lat = read_npz(lat_path) if lat_path.exists() else {}
    return {
        "est": est,
        "truth": tru,
        "latency_s": lat.get("latency_s", np.zeros(0)),
        "latency_kind": lat.get("kind", np.zeros(0, dtype=str)),
    }


def average_path_errors(runs: list[dict]) -> dict[str, np.ndarray]:
    """Errors of the average path: estimates and truths averaged over runs, per tick.

    Runs are truncated to the shortest; angles are averaged as unit vectors
    (:func:`graphnav.evaluation.figure_data.average_path`, the same average the figures draw).
    Returns ``ex_m``, ``ey_m`` (m) and ``etheta_rad`` (wrapped to (-pi, pi]), shape (n,).
    """
    avg = average_path([{"estimate": r["est"], "truth": r["truth"]} for r in runs])
    est, tru = avg["estimate"], avg["truth"]
    return {
        "ex_m": est["x_m"] - tru["x_m"],
        "ey_m": est["y_m"] - tru["y_m"],
        "etheta_rad": wrap(est["theta_rad"] - tru["theta_rad"]),
    }


def depth_convergence_s(t_s: np.ndarray, d_m: np.ndarray, truth_m: float, tol: float) -> float:
    """First time after which |d - truth| <= tol * truth holds for the rest of the run."""
    bad = np.abs(d_m - truth_m) > tol * truth_m
    if not bad.any():
        return float(t_s[0]) if t_s.size else float("nan")
    last_bad = int(np.nonzero(bad)[0][-1])
    return float(t_s[last_bad + 1]) if last_bad + 1 < t_s.size else float("nan")


def _mean_std(values: list[float | None]) -> tuple[float, float]:
    a = np.asarray([math.nan if v is None else v for v in values], dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return math.nan, math.nan
    return float(np.mean(a)), float(np.std(a, ddof=1)) if a.size > 1 else 0.0


def build_summary(cfg: Config, outcomes, backends: list[str], seeds: list[int]) -> dict:
    """summary.json content: per back-end statistics over the successful runs."""
    out: dict = {"backends": {}, "failed_runs": [], "protocol": protocol_of(cfg)}
    for o in outcomes:
        if not o.ok:
            out["failed_runs"].append({"backend": o.backend, "seed": o.seed, "error": o.error})
    for b in backends:
        ok = sorted((o for o in outcomes if o.backend == b and o.ok), key=lambda o: o.seed)
        entry: dict = {"runs_ok": len(ok), "seeds_ok": [o.seed for o in ok]}
        if not ok:
            out["backends"][b] = entry
            continue
        ms = [o.metrics for o in ok]
        nees_keys = ("nees_pose_mean", "nees_x_mean", "nees_y_mean", "nees_theta_mean")
        for key in (*PER_RUN_KEYS, "path_rms_lateral_m", "smoothed_rms_l2_m", *nees_keys):
            mean, std = _mean_std([m.get(key, math.nan) for m in ms])
            entry[f"{key}_mean"], entry[f"{key}_std"] = mean, std
        runs = [_load_run(o.run_dir) for o in ok]
        avg = average_path_errors(runs)
        dist = float(np.mean([m["distance_m"] for m in ms]))
        rot = float(np.mean([m["rotation_deg"] for m in ms]))
        entry.update(
            {
                "distance_m_mean": dist,
                "rotation_deg_mean": rot,
                "avg_path_rms_x_m": rms(avg["ex_m"]),
                "avg_path_rms_y_m": rms(avg["ey_m"]),
                "avg_path_rms_l2_m": rms(np.hypot(avg["ex_m"], avg["ey_m"])),
                "avg_path_rms_theta_deg": math.degrees(rms(avg["etheta_rad"])),
            }
        )
        entry["pct_l2_of_distance"] = 100 * entry["rms_l2_m_mean"] / dist
        entry["pct_theta_of_rotation"] = 100 * entry["rms_theta_deg_mean"] / rot
        entry["pct_avg_path_l2_of_distance"] = 100 * entry["avg_path_rms_l2_m"] / dist
        entry["pct_avg_path_theta_of_rotation"] = 100 * entry["avg_path_rms_theta_deg"] / rot
        lat_all = np.concatenate([r["latency_s"] for r in runs])
        kinds = np.concatenate([r["latency_kind"] for r in runs])
        entry["latency_us"] = latency_stats_us(lat_all)
        entry["latency_us_by_kind"] = {
            str(k): latency_stats_us(lat_all[kinds == k]) for k in sorted(set(kinds.tolist()))
        }
        lo, hi = chi2_band(3, len(ok))
        entry["nees_band_95"] = [lo, hi]
        entry["nees_verdict"] = _verdict(entry["nees_pose_mean_mean"], lo, hi)
        clear = [m.get("min_obstacle_clearance_m") for m in ms]
        clear = [c for c in clear if c is not None]
        entry["min_obstacle_clearance_m"] = float(min(clear)) if clear else None
        d_true = cfg.world.d_star_m
        finals = [m["depth_final_m"] for m in ms]
        entry["depth_final_m_mean"] = float(np.mean(finals))
        entry["depth_final_error_pct_mean"] = float(
            np.mean([100 * abs(d - d_true) / d_true for d in finals])
        )
        t5 = [
            depth_convergence_s(r["est"]["t_s"], r["est"]["d_star_m"], d_true, 0.05) for r in runs
        ]
        t2 = [
            depth_convergence_s(r["est"]["t_s"], r["est"]["d_star_m"], d_true, 0.02) for r in runs
        ]
        entry["depth_within_5pct_s_max"] = float(np.max(t5))
        entry["depth_within_2pct_s_max"] = float(np.max(t2))
        entry["depth_within_2pct_s_mean"] = float(np.mean(t2))
        if isinstance(ms[0].get("sensor_model"), dict):
            entry["sensor_model"] = ms[0]["sensor_model"]
        out["backends"][b] = entry
    if "ekf" in out["backends"] and "smoother" in out["backends"]:
        e, s = out["backends"]["ekf"], out["backends"]["smoother"]
        if e.get("runs_ok") and s.get("runs_ok"):
            out["smoother_over_ekf_rms_l2"] = s["rms_l2_m_mean"] / e["rms_l2_m_mean"]
            paired = paired_difference(outcomes, "smoother", "ekf", "rms_l2_m")
            if paired is not None:
                out["smoother_minus_ekf_rms_l2_m"] = paired
    return out


def paired_difference(outcomes, backend_a: str, backend_b: str, key: str) -> dict | None:
    """Per-seed difference a - b of one metric over the seeds both back-ends completed.

    Both back-ends run on the same seeds (same noise draws), so the paired difference
    says whether a gap between the means is larger than the seed-to-seed spread:
    mean, its standard error (std / sqrt(n)), n, and on how many seeds a is lower.
    """
    by_seed: dict[str, dict[int, float]] = {backend_a: {}, backend_b: {}}
    for o in outcomes:
        if o.ok and o.backend in by_seed and math.isfinite(o.metrics.get(key, math.nan)):
            by_seed[o.backend][o.seed] = float(o.metrics[key])
    return paired_stats(by_seed[backend_a], by_seed[backend_b])


def paired_stats(a_by_seed: dict[int, float], b_by_seed: dict[int, float]) -> dict | None:
    """mean, standard error, n and count of a < b of a - b over the seeds in both;
    None when no seed is in both."""
    seeds = sorted(set(a_by_seed) & set(b_by_seed))
    if not seeds:
        return None
    d = np.array([a_by_seed[k] - b_by_seed[k] for k in seeds])
    sem = float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan
    return {
        "mean": float(np.mean(d)),
        "sem": sem,
        "n": int(d.size),
        "a_lower": int(np.sum(d < 0.0)),
    }


def protocol_of(cfg: Config) -> str:
    """ "known" / "estimated" for a config that follows the paper's Table I / II
    (``[evaluation] paper_table``, three circuits of the Lissajous path, d* known /
    estimated as that table's), else the path it ran ("map", "waypoints", "lissajous x3"
    ...), which the paper has no table for."""
    path = cfg.path
    depth = "estimated" if cfg.estimator.depth.estimate else "known"
    table = {"I": "known", "II": "estimated"}.get(cfg.evaluation.paper_table)
    if path.kind == "lissajous" and path.circuits == 3 and table == depth:
        return depth
    return path.kind if path.kind != "lissajous" else f"lissajous x{path.circuits}"


def paper_figures(protocol: str) -> dict:
    """The paper's figures of a protocol (:data:`PAPER`), or :data:`NO_PAPER_TABLE`."""
    return PAPER.get(protocol, NO_PAPER_TABLE)


def _paper_fig(paper: dict, key: str) -> str:
    """A paper figure as the tables print it (percentages to 2 decimals, else 3), "-" when
    the protocol has no such figure."""
    fig = paper.get(key) if key else None
    return "-" if fig is None else f"{fig:.{2 if key.startswith('pct') else 3}f}"


def _verdict(value: float, lo: float, hi: float) -> str:
    if not math.isfinite(value):
        return "no covariance"
    if value > hi:
        return "over-confident"
    if value < lo:
        return "under-confident"
    return "consistent"


def _f(x: float | None, scale: float = 1.0, digits: int = 1) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x * scale:.{digits}f}"


def _std(e: dict, key: str, scale: float, digits: int) -> str:
    """The STD over runs as the tables print it: "n/a" for one run (no spread to state)."""
    return "n/a" if e.get("runs_ok", 0) < 2 else _f(e.get(key), scale, digits)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def paper_table(name: str, e: dict, paper: dict) -> list[str]:
    """One back-end's table in the layout of Tables I/II (mm and degrees); the paper's
    columns only when the protocol is one of the paper's tables (``paper`` has figures)."""
    with_paper = "rms_l2_mm" in paper

    def cells(*keys: str) -> str:
        if not with_paper:
            return ""
        return "".join(f" {_paper_fig(paper, k) if k else '-'} |" for k in keys)

    head = "| | X [mm] | Y [mm] | theta [deg] | L2 [mm] |"
    head += " paper theta [deg] | paper L2 [mm] |" if with_paper else ""
    rows = [
        f"### {name}: average RMS error and RMS error of the average path",
        "",
        head,
        "|---|" + "---:|" * (6 if with_paper else 4),
        f"| mean of per-run RMS | {_f(e['rms_x_m_mean'], 1000, 2)} "
        f"| {_f(e['rms_y_m_mean'], 1000, 2)} "
        f"| {_f(e['rms_theta_deg_mean'], 1, 3)} | {_f(e['rms_l2_m_mean'], 1000, 2)} |"
        + cells("rms_theta_deg", "rms_l2_mm"),
        f"| STD of per-run RMS | {_std(e, 'rms_x_m_std', 1000, 2)} "
        f"| {_std(e, 'rms_y_m_std', 1000, 2)} | {_std(e, 'rms_theta_deg_std', 1, 3)} "
        f"| {_std(e, 'rms_l2_m_std', 1000, 2)} |" + cells("", ""),
        f"| RMS of the average path | {_f(e['avg_path_rms_x_m'], 1000, 2)} "
        f"| {_f(e['avg_path_rms_y_m'], 1000, 2)} | {_f(e['avg_path_rms_theta_deg'], 1, 3)} "
        f"| {_f(e['avg_path_rms_l2_m'], 1000, 2)} |"
        + cells("avg_path_rms_theta_deg", "avg_path_rms_l2_mm"),
        f"| % (mean RMS / distance or rotation) | | | {_f(e['pct_theta_of_rotation'], 1, 3)} "
        f"| {_f(e['pct_l2_of_distance'], 1, 3)} |" + cells("pct_theta", "pct_l2"),
        f"| % (average path) | | | {_f(e['pct_avg_path_theta_of_rotation'], 1, 3)} "
        f"| {_f(e['pct_avg_path_l2_of_distance'], 1, 3)} |" + cells("pct_avg_theta", "pct_avg_l2"),
        "",
        f"Runs: {e['runs_ok']}; distance travelled {_f(e['distance_m_mean'], 1, 2)} m, "
        f"total rotation {_f(e['rotation_deg_mean'], 1, 0)} deg (means over runs).",
        "",
    ]
    return rows


def side_by_side(summary: dict) -> list[str]:
    bs = [b for b, e in summary["backends"].items() if e.get("runs_ok")]
    paper = paper_figures(summary["protocol"])
    with_paper = "rms_l2_mm" in paper  # the paper's column only for its own protocols
    lines = [
        "## Side by side",
        "",
        "| metric | " + " | ".join(bs) + (f" | paper, {paper['table']} |" if with_paper else " |"),
        "|---|" + "---:|" * (len(bs) + with_paper),
    ]

    def row(label: str, key: str, scale: float, digits: int, paper_key: str = "") -> str:
        fmt = _std if key.endswith("_std") else (lambda e, k, s, d: _f(e.get(k), s, d))
        vals = " | ".join(fmt(summary["backends"][b], key, scale, digits) for b in bs)
        tail = f" {_paper_fig(paper, paper_key)} |" if with_paper else ""
        return f"| {label} | {vals} |{tail}"

    lines += [
        row("mean RMS X [mm]", "rms_x_m_mean", 1000, 2),
        row("mean RMS Y [mm]", "rms_y_m_mean", 1000, 2),
        row("mean RMS theta [deg]", "rms_theta_deg_mean", 1, 3, "rms_theta_deg"),
        row("mean RMS L2 [mm]", "rms_l2_m_mean", 1000, 2, "rms_l2_mm"),
        row("STD RMS L2 [mm]", "rms_l2_m_std", 1000, 2),
        row(
            "average-path RMS L2 [mm]",
            "avg_path_rms_l2_m",
            1000,
            2,
            "avg_path_rms_l2_mm",
        ),
        row(
            "average-path RMS theta [deg]",
            "avg_path_rms_theta_deg",
            1,
            3,
            "avg_path_rms_theta_deg",
        ),
        row("L2 % of distance", "pct_l2_of_distance", 1, 3, "pct_l2"),
        row("theta % of rotation", "pct_theta_of_rotation", 1, 3, "pct_theta"),
        row("smoothed-window RMS L2 [mm]", "smoothed_rms_l2_m_mean", 1000, 2),
        row("path following, lateral RMS after lap 1 [mm]", "path_rms_lateral_m_mean", 1000, 1),
        row("final depth [m]", "depth_final_m_mean", 1, 3),
        row("final depth error [%]", "depth_final_error_pct_mean", 1, 2),
        row("depth within 5 % after [s] (worst run)", "depth_within_5pct_s_max", 1, 2),
        row("depth within 2 % after [s] (worst run)", "depth_within_2pct_s_max", 1, 2),
        row("average NEES (x, y, theta)", "nees_pose_mean_mean", 1, 2),
    ]
    if any(summary["backends"][b].get("min_obstacle_clearance_m") is not None for b in bs):
        lines.append(
            row(
                "min clearance robot disc to walls/regions [mm] (all runs)",
                "min_obstacle_clearance_m",
                1000,
                0,
            )
        )
    lines.append("")
    return lines


def _reused_text(exp: dict) -> str:
    """ " (N runs reused by --resume)" when some runs were read, not run, else ""."""
    n = int(exp.get("reused_runs") or 0)
    return f" ({_plural(n, 'run')} reused from earlier, --resume)" if n else ""


def header(summary: dict) -> list[str]:
    """The report's title, protocol line (with the code version) and paper note."""
    paper = paper_figures(summary["protocol"])
    exp = summary.get("experiment", {})
    return [
        f"# Comparison: {exp.get('config', '')}",
        "",
        f"Protocol: {paper['table']}; back-ends {', '.join(exp.get('backends', []))}; "
        f"seeds {exp.get('seeds', [])}; {exp.get('jobs', '?')} parallel jobs; "
        f"wall time {_f(exp.get('wall_time_s', math.nan), 1, 0)} s{_reused_text(exp)}; "
        f"date {exp.get('date', '')}; {describe(exp.get('code_version'))}.",
        "Paper columns are the paper's own figures (Tick et al. 2013, Tables I and II), "
        "measured on a real robot with Vicon; ours come from the simulator."
        if summary["protocol"] in PAPER
        else "The paper reports no table for this path, so there are no paper columns.",
        "",
    ]


def consistency_table(summary: dict) -> list[str]:
    """The report's consistency section: per back-end the average NEES of (x, y, theta)
    against its 95 % band, by how much it misses, and the per-axis NEES."""
    lines = [
        "",
        "## Consistency (average NEES of x, y, theta; 3 dof)",
        "",
        "Outside the band: by how much (the NEES over the band's nearer end) and the error "
        "against the std the back-end states (sqrt(NEES / 3)). The per-axis NEES (1 dof "
        "each, 1 when consistent) says which part of the pose carries it.",
        "",
        "| back-end | average NEES | 95 % band | verdict | misses the band by | "
        "error / stated std | NEES x / y / theta (1 dof) |",
        "|---|---:|---|---|---:|---:|---|",
    ]
    for b, e in summary["backends"].items():
        if not e.get("runs_ok"):
            continue
        lo, hi = e["nees_band_95"]
        v = e.get("nees_pose_mean_mean")
        v = math.nan if v is None else float(v)  # None: NaN through summary.json
        miss = "-"
        if math.isfinite(v) and v > hi:
            miss = f"x {v / hi:.1f}"
        elif math.isfinite(v) and 0.0 < v < lo:
            miss = f"x 1/{lo / v:.1f}"
        ratio = _f(math.sqrt(v / 3.0), 1, 2) if math.isfinite(v) and v >= 0 else "n/a"
        axes = " / ".join(
            _f(e.get(f"nees_{a}_mean_mean", math.nan), 1, 1) for a in ("x", "y", "theta")
        )
        lines.append(
            f"| {b} | {_f(v, 1, 2)} | [{lo:.2f}, {hi:.2f}] | {e['nees_verdict']} "
            f"| {miss} | {ratio} | {axes} |"
        )
    over = [b for b, e in summary["backends"].items() if e.get("nees_verdict") == "over-confident"]
    if over:
        lines += [
            "",
            f"Over-confident ({', '.join(over)}): the covariance a back-end states is smaller "
            "than its errors. Its model either understates its inputs' noise, or counts as "
            "independent errors that are not (systematic or correlated from sample to "
            "sample: calibration residuals, relief, rolling shutter, a chained pose's random "
            "walk), or lacks an error source; the axis with the largest per-axis NEES is "
            "where to look first.",
        ]
    return lines


def sensor_model_table(summary: dict) -> list[str]:
    """The report's sensor-model section: per back-end, from its first run's
    metrics.json ``sensor_model`` (graphnav.estimators.noise.SensorModel.report):
    noise_from, each figure with its value and source, and the fusion masks."""
    models = {b: e["sensor_model"] for b, e in summary["backends"].items() if e.get("sensor_model")}
    if not models:
        return []
    lines = ["", "## Where each noise figure came from (first run of each back-end)"]
    for b, m in models.items():
        lines += [
            "",
            f"### {b}: noise_from = {m.get('noise_from', '?')}",
            "",
            "| figure | value | source |",
            "|---|---:|---|",
        ]
        sources = m.get("noise_source", {})
        for name, value in m.get("figures", {}).items():
            shown = _g(float(value)) if isinstance(value, (int, float)) else "-"
            source = str(sources.get(name, "-")).replace("|", "\\|")  # a table cell
            lines.append(f"| {name} | {shown} | {source} |")
        fuse = m.get("fuse", {})
        masks = "; ".join(f"{k}: {', '.join(v) or 'none'}" for k, v in fuse.items())
        lines += ["", f"Fused: {masks or '-'}."]
    return lines


def paired_text(paired: dict | None) -> list[str]:
    """The report's sentence on the paired smoother - EKF RMS L2 difference (mm); no
    standard error for one seed; [] without a paired difference."""
    if not paired:
        return []
    if paired["n"] < 2:
        return [
            f"One seed both completed: smoother - EKF RMS L2 = {_f(paired['mean'], 1000, 2)} mm "
            "(no standard error from one seed).",
            "",
        ]
    return [
        f"Paired over the {paired['n']} seeds both completed: smoother - EKF RMS L2 = "
        f"{_f(paired['mean'], 1000, 2)} +- {_f(paired['sem'], 1000, 2)} mm "
        f"(mean +- standard error); the smoother is lower on {paired['a_lower']} of "
        f"{paired['n']} seeds.",
        "",
    ]


def write_report(out_dir: Path, summary: dict, figures: list[Path]) -> str:
    paper = paper_figures(summary["protocol"])
    lines = header(summary)
    if summary["failed_runs"]:
        lines += ["## Failed runs", ""]
        lines += [
            f"- {f['backend']} seed {f['seed']}: {f['error']}" for f in summary["failed_runs"]
        ]
        lines.append("")
    lines += variants_table(summary)
    if "smoother_over_ekf_rms_l2" in summary:
        lines += [
            f"**Smoother / EKF mean RMS L2 ratio: {summary['smoother_over_ekf_rms_l2']:.3f}**",
            "",
        ]
    lines += paired_text(summary.get("smoother_minus_ekf_rms_l2_m"))
    lines += side_by_side(summary)
    if summary.get("ablation"):
        lines += ablation_table(summary["ablation"])
    for b, e in summary["backends"].items():
        if e.get("runs_ok"):
            lines += paper_table(b, e, paper)
        else:
            lines += [f"### {b}: no successful run", ""]
    lines += [
        "## Latency per estimator update (all runs) [µs]",
        "",
        "| back-end | median | p95 | p99 | max | updates |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for b, e in summary["backends"].items():
        if e.get("runs_ok"):
            for kind, lat in [("all samples", e["latency_us"])] + sorted(
                e.get("latency_us_by_kind", {}).items()
            ):
                lines.append(
                    f"| {b}: {kind} | {_f(lat['median'])} | {_f(lat['p95'])} | {_f(lat['p99'])} "
                    f"| {_f(lat['max'])} | {lat['n']} |"
                )
    lines += [
        "",
        "The smoother buffers encoder and gyro samples and updates the graph once per "
        "keyframe (at each vision sample), so its VisionSample row is its per-update cost.",
    ]
    lines += consistency_table(summary)
    lines += sensor_model_table(summary)
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"- [{p.name}](figures/{p.name})" for p in figures]
    for w in summary.get("warnings", []):
        lines += ["", f"Warning: {w}"]
    text = "\n".join(lines) + "\n"
    (Path(out_dir) / "report.md").write_text(text)
    return text


# Sample counters of metrics.json set beside each variant in the ablation (a dict-valued
# counter is flattened one level: "out_of_order.rejected").
ABLATION_COUNTERS = (
    "late_vision_samples",
    "rejected_samples",
    "smoother_resets",
    "gap_restarts",
    # the EKF's (graphnav/estimators/ekf_extensions.py GraphnavEkf.extra_metrics)
    "out_of_order",
    "gating",
    "ekf_history",
    # the smoother's (graphnav/estimators/smoother/readout.py Smoother.extra_metrics)
    "out_of_order_accepted",
    "out_of_order_rejected",
    "vision_rejected_chi2",
    "late_vision_attached",
    # loop closures: chain events that matched an older anchor (the run loop) and the
    # smoother's revisit factors ("revisits": added, old_anchor_not_kept, anchors_kept)
    "revisit_samples",
    "revisits",
)


_FACT = "smoother_factorization"  # a setting, not a counter: listed beside the resets


def _counters(metrics: dict) -> dict[str, float]:
    """The integer counters under ABLATION_COUNTERS, nested dicts flattened with dots
    ("gating.vision_pose.rejected"); settings stored beside them (floats) are left out."""
    out: dict[str, float] = {}

    def walk(prefix: str, v: object) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                walk(f"{prefix}.{k}", x)
        elif isinstance(v, int) and not isinstance(v, bool):
            out[prefix] = float(v)

    for key in ABLATION_COUNTERS:
        walk(key, metrics.get(key))
    return out


def _calibration_rows(metrics: dict) -> dict[str, dict[str, float]]:
    """The smoother's final online calibration ``online_calibration`` {name: {"estimate",
    "std"}} beside the run's truth and calibrated copy (``calibration`` {"truth",
    "calibrated"}: graphnav.sim.calibration.calibration_report), by parameter name."""
    online = metrics.get("online_calibration")
    if not isinstance(online, dict):
        return {}
    report = metrics.get("calibration") or {}
    truth, prior = report.get("truth", {}), report.get("calibrated", {})
    rows: dict[str, dict[str, float]] = {}
    for name, row in online.items():
        if not isinstance(row, dict):
            continue
        r = {k: float(x) for k, x in row.items() if isinstance(x, (int, float))}
        if isinstance(truth.get(name), (int, float)):
            r["truth"] = float(truth[name])
        if isinstance(prior.get(name), (int, float)):
            r["prior"] = float(prior[name])
        rows[name] = r
    return rows


def ablation_summary(outcomes, variants: list[dict], reference: str) -> dict:
    """Per variant: means over its runs, the paired difference against ``reference`` on
    the seeds both completed (RMS L2 and theta), mean sample counters, and the mean
    calibration estimate, std and error against the truth of each calibrated variable."""
    rows = []
    for v in variants:
        label = v["label"]
        ok = [o for o in outcomes if o.backend == label and o.ok]
        ms = [o.metrics for o in ok]
        row: dict = {**v, "runs_ok": len(ok)}
        for key in ("rms_l2_m", "rms_theta_deg", "nees_pose_mean"):
            row[f"{key}_mean"], row[f"{key}_std"] = _mean_std([m.get(key) for m in ms])
        if label != reference:
            for key in ("rms_l2_m", "rms_theta_deg"):
                row[f"paired_{key}"] = paired_difference(outcomes, label, reference, key)
        counters = [_counters(m) for m in ms]
        names = sorted({k for c in counters for k in c})
        row["counters"] = {k: float(np.mean([c.get(k, 0.0) for c in counters])) for k in names}
        facts = sorted({str(m[_FACT]) for m in ms if _FACT in m})
        if facts:
            row[_FACT] = ", ".join(facts)
        calib = [_calibration_rows(m) for m in ms]
        params = sorted({p for c in calib for p in c})
        row["calibration"] = {}
        for p in params:
            entries = [c[p] for c in calib if p in c]
            fields = sorted({f for e in entries for f in e})
            row["calibration"][p] = {
                f: float(np.mean([e[f] for e in entries if f in e])) for f in fields
            }
            errs = [e["estimate"] - e["truth"] for e in entries if {"estimate", "truth"} <= set(e)]
            if errs:
                row["calibration"][p]["abs_error_mean"] = float(np.mean(np.abs(errs)))
            prior_errs = [e["prior"] - e["truth"] for e in entries if {"prior", "truth"} <= set(e)]
            if prior_errs:
                row["calibration"][p]["prior_abs_error_mean"] = float(np.mean(np.abs(prior_errs)))
        rows.append(row)
    ref = next((r for r in rows if r["label"] == reference), None)
    for r in rows:
        if ref and ref.get("rms_l2_m_mean") and math.isfinite(ref["rms_l2_m_mean"]):
            r["rms_l2_ratio_to_reference"] = r["rms_l2_m_mean"] / ref["rms_l2_m_mean"]
    return {"reference": reference, "variants": rows}


def ablation_table(ablation: dict) -> list[str]:
    """The report's ablation: model vs method, each variant against the reference."""
    ref = ablation["reference"]
    lines = [
        "## Ablation (each variant against the reference on the same seeds)",
        "",
        f"Reference: `{ref}`. Paired: variant - reference per seed, mean +- standard error, "
        "and on how many seeds the variant is lower.",
        "",
        "| variant | back-end | overrides | runs | RMS L2 [mm] | ratio | paired L2 [mm] "
        "| RMS theta [deg] | paired theta [deg] | NEES |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def paired(p: dict | None, scale: float, digits: int) -> str:
        if not p:
            return "-"
        return (
            f"{_f(p['mean'], scale, digits)} +- {_f(p['sem'], scale, digits)} "
            f"({p['a_lower']}/{p['n']})"
        )

    for r in ablation["variants"]:
        sets = ", ".join(f"`{k}={v}`" for k, v in r.get("set", {}).items())
        if r.get("config"):
            sets = f"config `{r['config']}`" + (f"; {sets}" if sets else "")
        lines.append(
            f"| {r['label']} | {r['backend']} | {sets or '-'} | {r['runs_ok']} "
            f"| {_f(r['rms_l2_m_mean'], 1000, 2)} +- {_f(r['rms_l2_m_std'], 1000, 2)} "
            f"| {_f(r.get('rms_l2_ratio_to_reference'), 1, 3)} "
            f"| {paired(r.get('paired_rms_l2_m'), 1000, 2)} "
            f"| {_f(r['rms_theta_deg_mean'], 1, 3)} "
            f"| {paired(r.get('paired_rms_theta_deg'), 1, 3)} "
            f"| {_f(r['nees_pose_mean_mean'], 1, 2)} |"
        )
    if any(r.get("note") for r in ablation["variants"]):
        lines += ["", "What each variant is: the notes under the report's first table."]
    counter_names = sorted({k for r in ablation["variants"] for k in r["counters"]})
    if counter_names:
        labels = [r["label"] for r in ablation["variants"]]
        lines += [
            "",
            "### Late, out-of-order and rejected samples (mean per run; - : not counted)",
            "",
            "| counter | " + " | ".join(labels) + " |",
            "|---|" + "---:|" * len(labels),
        ]
        for k in counter_names:
            vals = " | ".join(
                _f(r["counters"][k], 1, 1) if k in r["counters"] else "-"
                for r in ablation["variants"]
            )
            lines.append(f"| {k} | {vals} |")
        if any("smoother_factorization" in r for r in ablation["variants"]):
            vals = " | ".join(r.get("smoother_factorization", "-") for r in ablation["variants"])
            lines.append(f"| smoother_factorization | {vals} |")
    calib_rows = [
        (r["label"], p, c) for r in ablation["variants"] for p, c in r["calibration"].items()
    ]
    if calib_rows:
        lines += [
            "",
            "### Calibration estimates against the truth (mean over runs, final values)",
            "",
            "| variant | variable | truth | calibrated copy (prior) | estimate | std "
            "| mean abs error of the prior | mean abs error of the estimate |",
            "|---|---|---:|---:|---:|---:|---:|---:|",
        ]
        for label, p, c in calib_rows:
            lines.append(
                f"| {label} | {p} | {_g(c.get('truth'))} | {_g(c.get('prior'))} "
                f"| {_g(c.get('estimate'))} | {_g(c.get('std'))} "
                f"| {_g(c.get('prior_abs_error_mean'))} | {_g(c.get('abs_error_mean'))} |"
            )
    lines.append("")
    return lines


def _g(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.6g}"
