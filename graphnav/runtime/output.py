"""A run's outputs: what it collects per control tick and what it writes at the end.

:class:`Trace` holds the truth, estimates and commands at the control ticks.
:func:`write_outputs` writes the run folder from it: ``estimate.npz`` / ``.tum`` (with
the smoother's online-calibration columns), ``truth_at_control.npz`` / ``.tum``,
``smoothed.tum``, ``path_error.npz``, ``path.npz``, ``vision_delivery.npz`` (when a
vision latency delayed a sample), ``latency.npz`` and ``metrics.json``; without ground
truth (a replay of such a log) the same without the accuracy figures, or with position
figures only against ``gps.npz`` when the folder holds one.
:func:`evaluate_run_dir` computes the accuracy figures from the files written, after the
``[evaluation] align`` alignment (graphnav/runtime/align.py);
:func:`json_safe` makes metrics JSON-safe. The file formats: docs/design/runtime.md.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graphnav.config import Config
from graphnav.core.measurements import (
    ControlCommand,
    Estimator,
    EstimatorMode,
    GroundTruthSample,
    StateEstimate,
)
from graphnav.core.provenance import code_version
from graphnav.runtime.align import Alignment, fit_alignment, interpolate_positions
from graphnav.runtime.feed import FeedStats
from graphnav.runtime.metrics import (
    accuracy_summary,
    after_first_circuit,
    associate,
    latency_stats_us,
    nees,
    rms,
)
from graphnav.runtime.path_metrics import driven_clearance_m, lateral_errors, path_points

__all__ = [
    "Trace",
    "estimates_array",
    "evaluate_positions_dir",
    "evaluate_run_dir",
    "json_safe",
    "write_outputs",
]


@dataclass
class Trace:
    """Everything a run produces for evaluation (arrays built at the end)."""

    truth: list[tuple] = field(default_factory=list)  # (t, x, y, theta, v, omega, bias)
    estimates: list[StateEstimate] = field(default_factory=list)
    commands: list[ControlCommand] = field(default_factory=list)

    def add(
        self, est: StateEstimate, command: ControlCommand, truth: GroundTruthSample | None
    ) -> None:
        """One control tick: the estimate the controller used, its command and, when
        there is ground truth, the true state at the same time."""
        self.estimates.append(est)
        self.commands.append(command)
        if truth is not None:
            self.truth.append(
                (
                    truth.t_s,
                    truth.x_m,
                    truth.y_m,
                    truth.theta_rad,
                    truth.v_mps,
                    truth.omega_radps,
                    truth.gyro_bias_radps,
                )
            )


def _write_smoothed(out_dir: Path, estimator: Estimator) -> None:
    """smoothed.tum: the back-end's final value of each keyframe."""
    from graphnav.logs.runlog import write_tum

    smoothed = estimates_array(estimator.smoothed())
    write_tum(
        out_dir / "smoothed.tum",
        smoothed["t_s"], smoothed["x_m"], smoothed["y_m"], smoothed["theta_rad"],
    )  # fmt: skip


def estimates_array(estimates: Iterable[StateEstimate]) -> dict[str, np.ndarray]:
    """The estimates as columns (the fields of :class:`StateEstimate`, ``P_pose`` (N, 3, 3))."""
    ests = list(estimates)
    cols = {
        "t_s": [e.t_s for e in ests],
        "x_m": [e.x_m for e in ests],
        "y_m": [e.y_m for e in ests],
        "theta_rad": [e.theta_rad for e in ests],
        "v_mps": [e.v_mps for e in ests],
        "omega_radps": [e.omega_radps for e in ests],
        "gyro_bias_radps": [e.gyro_bias_radps for e in ests],
        "d_star_m": [e.d_star_m for e in ests],
        "d_star_var_m2": [e.d_star_var_m2 for e in ests],
        "reduced": [e.mode is EstimatorMode.REDUCED for e in ests],
    }
    out = {k: np.asarray(v) for k, v in cols.items()}
    out["P_pose"] = (
        np.stack([np.asarray(e.P_pose, dtype=float) for e in ests]) if ests else np.zeros((0, 3, 3))
    )
    return out


def write_outputs(
    cfg: Config,
    out_dir: Path,
    backend: str,
    seed: int,
    estimator: Estimator,
    trace: Trace,
    stats: FeedStats,
    *,
    scene_path,
    wall_s: float,
    scene=None,
    extra: dict | None = None,
    has_truth: bool = True,
) -> dict:
    """Write the run folder's outputs and metrics.json; returns the metrics.

    ``scene_path`` is the path followed (control/path.py), ``scene`` its context (the
    map, for the clearance), ``wall_s`` the run's wall time [s]; ``extra`` is merged
    into metrics.json last.
    """
    from graphnav.logs.runlog import write_npz, write_tum

    est = estimates_array(trace.estimates)
    if not has_truth:
        return _finish_without_truth(
            cfg, out_dir, backend, seed, estimator, est, stats, scene_path, wall_s, extra
        )
    truth_ctrl = np.asarray(trace.truth, dtype=float).reshape(-1, 7)
    est.update(_calibration_columns(estimator, est["t_s"]))
    write_npz(out_dir / "estimate.npz", est)
    write_npz(
        out_dir / "truth_at_control.npz",
        {
            "t_s": truth_ctrl[:, 0],
            "x_m": truth_ctrl[:, 1],
            "y_m": truth_ctrl[:, 2],
            "theta_rad": truth_ctrl[:, 3],
            "v_mps": truth_ctrl[:, 4],
            "omega_radps": truth_ctrl[:, 5],
            "gyro_bias_radps": truth_ctrl[:, 6],
        },
    )
    write_tum(out_dir / "estimate.tum", est["t_s"], est["x_m"], est["y_m"], est["theta_rad"])
    write_tum(
        out_dir / "truth_at_control.tum",
        truth_ctrl[:, 0],
        truth_ctrl[:, 1],
        truth_ctrl[:, 2],
        truth_ctrl[:, 3],
    )
    _write_smoothed(out_dir, estimator)
    s_lat, d_lat = lateral_errors(scene_path, truth_ctrl[:, 1:3])
    lat = np.column_stack([truth_ctrl[:, 0], s_lat, d_lat])
    write_npz(
        out_dir / "path_error.npz", {"t_s": lat[:, 0], "s_m": lat[:, 1], "lateral_m": lat[:, 2]}
    )
    write_npz(out_dir / "path.npz", {"xy_m": path_points(scene_path)})
    clearance = driven_clearance_m(scene, truth_ctrl[:, 1:3], cfg.robot.radius_m)
    late = getattr(estimator, "late_vision", None)
    timing = late.summary() if late is not None else {}
    delays_s = np.asarray(stats.delivery.delays_s() if stats.delivery else [], dtype=float)
    if delays_s.size and np.any(delays_s > 0):
        pairs = np.asarray(stats.delivery.delivered, dtype=float).reshape(-1, 2)
        write_npz(
            out_dir / "vision_delivery.npz", {"t_s": pairs[:, 0], "delivered_t_s": pairs[:, 1]}
        )
    timing["vision_delivery_delay_ms_mean"] = (
        1e3 * float(np.mean(delays_s)) if delays_s.size else float("nan")
    )
    latencies_s = np.asarray(stats.latencies_s, dtype=float)
    kinds = np.asarray(stats.kinds, dtype=str)
    write_npz(
        out_dir / "latency.npz",
        {"latency_s": latencies_s, "kind": kinds},
    )

    metrics = evaluate_run_dir(out_dir, cfg)
    # "After the first circuit" on a closed path: the controller's virtual-target
    # arclength one lap past its start (graphnav.runtime.metrics.after_first_circuit).
    # Open paths: the whole run.
    after = np.ones(lat.shape[0], dtype=bool)
    s_cmd = np.array([c.s_m for c in trace.commands], dtype=float)
    if getattr(scene_path, "closed", False) and s_cmd.size == lat.shape[0]:
        after = after_first_circuit(s_cmd, scene_path.length_m)
    metrics.update(
        {
            "backend": backend,
            "seed": seed,
            "vision_mode": cfg.vision.mode,
            "depth_estimated": cfg.estimator.depth.estimate,
            "path_rms_lateral_m": rms(lat[after, 2]) if np.any(after) else float("nan"),
            "path_rms_lateral_all_m": rms(lat[:, 2]),
            "latency_us": latency_stats_us(latencies_s),
            "latency_us_by_kind": {
                kind: latency_stats_us(latencies_s[kinds == kind])
                for kind in sorted(set(stats.kinds))
            },
            "min_obstacle_clearance_m": clearance,
            "rejected_samples": stats.rejected,
            **timing,
            **_estimator_counters(estimator),
            "chain_events": stats.chain_events,
            "revisit_samples": stats.revisits,
            "rechain": stats.rechain.counts
            if stats.rechain is not None and stats.rechain.enabled
            else None,
            "vision_valid_fraction": stats.vision_valid / stats.vision_total
            if stats.vision_total
            else float("nan"),
            "wall_time_s": wall_s,
            "code_version": code_version(),
            "realtime_factor": (float(truth_ctrl[-1, 0]) / wall_s) if truth_ctrl.size else 0.0,
            **(extra or {}),
        }
    )
    metrics = json_safe(metrics)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    if any(k.startswith("calib_") for k in est):  # the smoother's online calibration
        from graphnav.runtime.calibration_figure import write_calibration_figure

        write_calibration_figure(out_dir)
    return metrics


def _estimator_counters(estimator: Estimator) -> dict:
    """``smoother_resets``: window re-initialisations after a GTSAM failure (smoother only);
    plus the back-end's ``extra_metrics()`` (the EKF's ``out_of_order``, ``gating``,
    ``ekf_history``; the smoother's online calibration and late / out-of-order /
    rejected counters, graphnav/estimators/smoother/readout.py)."""
    resets = getattr(estimator, "resets", None)
    out: dict = {} if resets is None else {"smoother_resets": int(resets)}
    extra = getattr(estimator, "extra_metrics", None)
    if callable(extra):
        out.update(extra())
    return out


def _calibration_columns(estimator: Estimator, t_s: np.ndarray) -> dict[str, np.ndarray]:
    """Online-calibration columns for estimate.npz (smoother with calibration on)."""
    columns = getattr(estimator, "calibration_columns", None)
    return columns(t_s) if callable(columns) else {}


def _finish_without_truth(
    cfg: Config,
    out_dir: Path,
    backend: str,
    seed: int,
    estimator: Estimator,
    est: dict,
    stats: FeedStats,
    scene_path,
    wall_s: float,
    extra: dict | None,
) -> dict:
    """Outputs of a replay of a log without ground truth: the estimate, the smoothed
    trajectory, latencies and metrics.json without accuracy figures (it says so)."""
    from graphnav.logs.runlog import write_npz, write_tum

    est.update(_calibration_columns(estimator, est["t_s"]))
    write_npz(out_dir / "estimate.npz", est)
    write_tum(out_dir / "estimate.tum", est["t_s"], est["x_m"], est["y_m"], est["theta_rad"])
    _write_smoothed(out_dir, estimator)
    write_npz(out_dir / "path.npz", {"xy_m": path_points(scene_path)})
    latencies_s = np.asarray(stats.latencies_s, dtype=float)
    kinds = np.asarray(stats.kinds, dtype=str)
    write_npz(out_dir / "latency.npz", {"latency_s": latencies_s, "kind": kinds})
    t = est["t_s"]
    xy = np.column_stack([est["x_m"], est["y_m"]]) if t.size else np.zeros((0, 2))
    metrics = {
        "backend": backend,
        "seed": seed,
        "ground_truth": False,
        "accuracy": "not computed: the log has no ground truth",
        "duration_s": float(t[-1]) if t.size else 0.0,
        "estimated_distance_m": float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))),
        "final_x_m": float(est["x_m"][-1]) if t.size else float("nan"),
        "final_y_m": float(est["y_m"][-1]) if t.size else float("nan"),
        "final_theta_rad": float(est["theta_rad"][-1]) if t.size else float("nan"),
        "depth_final_m": float(est["d_star_m"][-1]) if t.size else float("nan"),
        "reduced_fraction": float(np.mean(est["reduced"])) if t.size else 0.0,
        "vision_mode": cfg.vision.mode,
        "latency_us": latency_stats_us(latencies_s),
        "rejected_samples": stats.rejected,
        **_estimator_counters(estimator),
        "chain_events": stats.chain_events,
        "revisit_samples": stats.revisits,
        "vision_valid_fraction": stats.vision_valid / stats.vision_total
        if stats.vision_total
        else float("nan"),
        "wall_time_s": wall_s,
        **evaluate_positions_dir(out_dir, cfg),
        **(extra or {}),
    }
    metrics = json_safe(metrics)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    return metrics


def json_safe(obj):
    """Non-finite floats -> None (JSON null), numpy scalars -> Python, recursively."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def evaluate_run_dir(out_dir: Path, cfg: Config) -> dict:
    """Accuracy figures from the TUM files a run wrote.

    The estimate the controller used (``estimate.tum``, at the control ticks) is
    compared with the exact truth at the same ticks (``truth_at_control.tum``), so
    timestamps match exactly (association tolerance 1 us). The smoother's final
    trajectory (``smoothed.tum``, at keyframe times) is compared with the 100 Hz
    ``groundtruth.tum`` by nearest timestamp within half its period (evo's rule).
    """
    from graphnav.logs.runlog import read_npz, read_tum

    truth_tum = read_tum(out_dir / "truth_at_control.tum")
    es = read_tum(out_dir / "estimate.tum")
    kind = cfg.evaluation.align
    align = _fit_pose_alignment(kind, truth_tum, es, 1e-6)
    acc = accuracy_summary(truth_tum, align.apply(es), 1e-6)
    acc["alignment"] = align.as_dict("groundtruth")
    est = read_npz(out_dir / "estimate.npz")
    sm = read_tum(out_dir / "smoothed.tum")
    gt = read_tum(out_dir / "groundtruth.tum")
    max_diff = 0.5 / cfg.sensors.groundtruth.rate_hz + 1e-9
    sm = _fit_pose_alignment(kind, gt, sm, max_diff).apply(sm) if sm.shape[0] else sm
    acc["smoothed_rms_l2_m"] = (
        accuracy_summary(gt, sm, max_diff)["rms_l2_m"] if sm.shape[0] else float("nan")
    )
    # NEES of (x, y, theta) at the estimate times against truth at the same times.
    truth = read_npz(out_dir / "truth_at_control.npz")
    if kind != "none":
        est = _aligned_columns(est, align)
    e = np.stack(
        [
            est["x_m"] - truth["x_m"],
            est["y_m"] - truth["y_m"],
            np.angle(np.exp(1j * (est["theta_rad"] - truth["theta_rad"]))),
        ],
        axis=1,
    )
    n = nees(e, est["P_pose"])
    acc["nees_pose_mean"] = float(np.nanmean(n)) if np.any(np.isfinite(n)) else float("nan")
    # per axis (1 dof each): which part of the pose the (in)consistency is in
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.diagonal(np.asarray(est["P_pose"], dtype=float), axis1=1, axis2=2)
        per_axis = np.square(e) / var  # (N, 3)
    for col, name in zip(per_axis.T, ("x", "y", "theta"), strict=True):
        ok = np.isfinite(col)
        acc[f"nees_{name}_mean"] = float(np.mean(col[ok])) if np.any(ok) else float("nan")
    acc["duration_s"] = float(truth["t_s"][-1]) if truth["t_s"].size else 0.0
    acc["depth_final_m"] = float(est["d_star_m"][-1]) if est["d_star_m"].size else float("nan")
    acc["depth_true_m"] = cfg.world.d_star_m
    acc["reduced_fraction"] = float(np.mean(est["reduced"])) if est["reduced"].size else 0.0
    return acc


def _fit_pose_alignment(kind: str, truth: np.ndarray, est: np.ndarray, max_diff_s: float):
    """The :class:`Alignment` of ``[evaluation] align`` between two TUM arrays, on the
    pairs that :func:`associate` makes (nearest stamp within ``max_diff_s``)."""
    if kind == "none":
        return Alignment("none")
    i_ref, i_est = associate(truth[:, 0], est[:, 0], max_diff_s)
    return fit_alignment(kind, est[i_est], truth[i_ref])


def _aligned_columns(est: dict[str, np.ndarray], align: Alignment) -> dict[str, np.ndarray]:
    """estimate.npz's pose columns moved by ``align``, the pose covariance rotated with
    them (P' = A P A^T, A = diag(R, 1)), so that the NEES is that of the aligned error."""
    out = dict(est)
    traj = np.column_stack([est["t_s"], est["x_m"], est["y_m"], est["theta_rad"]])
    moved = align.apply(traj)
    out["x_m"], out["y_m"], out["theta_rad"] = moved[:, 1], moved[:, 2], moved[:, 3]
    A = np.eye(3)
    A[:2, :2] = align.R
    out["P_pose"] = A @ np.asarray(est["P_pose"], dtype=float) @ A.T
    return out


def evaluate_positions_dir(out_dir: Path, cfg: Config) -> dict:
    """Position figures against a position-only truth, ``gps.npz`` in the run folder
    (the gps stream of the log: fixes with status >= 0), {} without one. Each estimate
    (estimate.tum; smoothed.tum) is paired with the fixes interpolated at its stamp,
    between fixes at most 3 median fix intervals apart, aligned by ``[evaluation]
    align``; "first_pose" needs a heading, so those figures are not computed then."""
    from graphnav.logs.runlog import read_npz, read_tum

    path = out_dir / "gps.npz"
    if not path.is_file():
        return {}
    fix = read_npz(path)
    ok = np.isfinite(fix["x_m"]) & np.isfinite(fix["y_m"])
    if "status" in fix:
        ok &= np.asarray(fix["status"]) >= 0
    t, xy = np.asarray(fix["t_s"], dtype=float)[ok], np.column_stack([fix["x_m"], fix["y_m"]])[ok]
    kind = cfg.evaluation.align
    out: dict = {"truth_stream": "gps", "position_truth_fixes": int(t.size)}
    if kind == "first_pose":
        out["position_accuracy"] = (
            "not computed: align = 'first_pose' needs the truth's heading and the gps "
            "stream has positions only (use 'se2')"
        )
        return out
    max_gap_s = 3.0 * float(np.median(np.diff(t))) if t.size > 1 else 0.0
    for prefix, name in (("", "estimate.tum"), ("smoothed_", "smoothed.tum")):
        traj = read_tum(out_dir / name) if (out_dir / name).is_file() else np.zeros((0, 4))
        idx, truth_xy = interpolate_positions(t, xy, traj[:, 0], max_gap_s)
        pairs = traj[idx]
        truth = np.column_stack([pairs[:, 0], truth_xy])
        align = fit_alignment(kind, pairs, truth) if idx.size >= 2 else Alignment("none")
        e = align.apply(pairs)[:, 1:3] - truth_xy
        out[f"{prefix}rms_x_m"] = rms(e[:, 0])
        out[f"{prefix}rms_y_m"] = rms(e[:, 1])
        out[f"{prefix}rms_l2_m"] = rms(np.hypot(e[:, 0], e[:, 1]))
        out[f"{prefix}final_l2_m"] = float(np.hypot(*e[-1])) if idx.size else float("nan")
        out[f"{prefix}n_associated"] = int(idx.size)
        out[f"{prefix}alignment"] = align.as_dict("gps")
    return out
