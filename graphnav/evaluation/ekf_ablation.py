"""The EKF part of issue 13's ablation: the filter with history and gating off and on,
collected from run folders (``metrics.json`` + the config in ``meta.json``).

Pure functions of the files a run writes; nothing is re-run. The report
(graphnav/evaluation/report.py) can call :func:`ablation_rows` on the run folders of an
experiment and :func:`ablation_table` for the Markdown table. The keys read:

* ``metrics.json``: ``backend``, ``seed``, ``rms_l2_m``, ``rms_theta_deg``,
  ``nees_pose_mean``, ``cpu_time_s``, ``faults``, ``late_vision_samples``,
  ``vision_lateness_ms_mean``, ``rejected_samples``; the EKF's counters
  (ekf_reference/ekf.py ``Ekf.extra_metrics``): ``out_of_order`` {accepted,
  accepted_as_current, rejected_too_old, rejected_out_of_order,
  rejected_before_history}, ``gating`` {gyro, encoder, vision_velocity, vision_pose:
  {tested, rejected, threshold_sigma}}, ``ekf_history`` {history_length_s, rewinds,
  reapplied_samples, max_history_samples}. Missing keys (a run older than issue 13, or
  another back-end) read as 0 / None.
* ``meta.json`` ``config``: ``estimator.ekf.history_length_s``, the four
  ``*_rejection_threshold`` keys, ``estimator.ekf.correct_time_offsets``,
  ``sensors.camera.time_offset_s`` and ``vision.processing_latency_s`` (the latency case
  of the row).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path

GATE_KEYS = (
    "gyro_rejection_threshold",
    "encoder_rejection_threshold",
    "vision_velocity_rejection_threshold",
    "vision_pose_rejection_threshold",
)
GATE_GROUPS = ("gyro", "encoder", "vision_velocity", "vision_pose")


def ekf_variant(config: dict) -> str:
    """The EKF variant a run's config selects: "paper", "history", "gating",
    "history+gating", with "+offsets" when the calibrated stamp offsets are applied."""
    ekf = config.get("estimator", {}).get("ekf", {})
    history = float(ekf.get("history_length_s", 0.0)) > 0.0
    gating = any(float(ekf.get(k, 0.0)) > 0.0 for k in GATE_KEYS)
    name = {(False, False): "paper", (True, False): "history", (False, True): "gating",
            (True, True): "history+gating"}[(history, gating)]  # fmt: skip
    return name + ("+offsets" if ekf.get("correct_time_offsets", False) else "")


def latency_case(config: dict) -> str:
    """The camera timing of a run: stamp offset and processing latency, in ms."""
    cam = float(config.get("sensors", {}).get("camera", {}).get("time_offset_s", 0.0))
    proc = float(config.get("vision", {}).get("processing_latency_s", 0.0))
    return f"camera +{1e3 * cam:.0f} ms, processing {1e3 * proc:.0f} ms"


def ablation_row(run_dir: Path) -> dict:
    """One run folder -> one flat row (module doc lists the keys)."""
    run_dir = Path(run_dir)
    m = json.loads((run_dir / "metrics.json").read_text())
    meta_path = run_dir / "meta.json"
    config = json.loads(meta_path.read_text()).get("config", {}) if meta_path.exists() else {}
    ooo = m.get("out_of_order") or {}
    gating = m.get("gating") or {}
    hist = m.get("ekf_history") or {}
    row = {
        "run": run_dir.name,
        "backend": m.get("backend"),
        "seed": m.get("seed"),
        "variant": ekf_variant(config),
        "latency": latency_case(config),
        "faults": ", ".join(m.get("faults") or []) or "none",
        "rms_l2_mm": _mm(m.get("rms_l2_m")),
        "rms_theta_deg": m.get("rms_theta_deg"),
        "nees_pose_mean": m.get("nees_pose_mean"),
        "cpu_time_s": m.get("cpu_time_s"),
        "late_vision_samples": m.get("late_vision_samples", 0),
        "vision_lateness_ms_mean": m.get("vision_lateness_ms_mean"),
        "rejected_samples": m.get("rejected_samples", 0),
        "rewinds": hist.get("rewinds", 0),
        "reapplied_samples": hist.get("reapplied_samples", 0),
        "max_history_samples": hist.get("max_history_samples", 0),
    }
    for key in ("accepted", "accepted_as_current", "rejected_too_old", "rejected_out_of_order",
                "rejected_before_history"):  # fmt: skip
        row[f"out_of_order_{key}"] = ooo.get(key, 0)
    for g in GATE_GROUPS:
        row[f"gated_{g}"] = (gating.get(g) or {}).get("rejected", 0)
        row[f"tested_{g}"] = (gating.get(g) or {}).get("tested", 0)
    return row


def ablation_rows(run_dirs: Iterable[Path]) -> list[dict]:
    """Rows of every run folder holding a metrics.json (others are skipped)."""
    return [ablation_row(Path(d)) for d in run_dirs if (Path(d) / "metrics.json").exists()]


def _mm(x: float | None) -> float | None:
    return None if x is None else 1e3 * float(x)


def _mean(values: list) -> float:
    v = [float(x) for x in values if x is not None]
    return sum(v) / len(v) if v else math.nan


# A gate that rejects more than this fraction of a sensor's tested measurements is
# flagged under the table: the filter's covariance is then smaller than its errors
# (NEES far above the band), so valid measurements fail the test and the filter can lock
# itself out of a sensor (measured: 0.1-58 % of the chained vision poses per run on the
# realistic Table I's ekf_rechain_history_mid, table1_filters_vs_graph.toml, NEES ~1000).
LOCKOUT_FRACTION = 0.10


def _gate_counts(rs: list[dict], g: str) -> tuple[int, int]:
    """(rejected, tested) of gate group ``g`` summed over the runs ``rs``."""
    return sum(r[f"gated_{g}"] for r in rs), sum(r.get(f"tested_{g}", 0) for r in rs)


def _gated(rejected: int, tested: int) -> str:
    """ "rejected" or "rejected (p %)" of a gate's counts."""
    return f"{rejected} ({100.0 * rejected / tested:.1f} %)" if tested else str(rejected)


def ablation_table(rows: list[dict]) -> list[str]:
    """Markdown: one line per (variant, latency, faults), means over the seeds; the
    ratio is to the same variant's run without camera latency and faults. Gated counts
    are summed over the seeds, with the fraction of the tested measurements; a gate
    above LOCKOUT_FRACTION is named under the table."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["variant"], r["latency"], r["faults"]), []).append(r)
    zero = "camera +0 ms, processing 0 ms"
    lines = [
        "| EKF variant | camera timing | faults | runs | RMS L2 [mm] | x zero-latency | "
        "RMS theta [deg] | late vision | rewinds | gated (gyro/enc/vis-vel/vis-pose) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    lockouts: list[str] = []
    for (variant, latency, faults), rs in sorted(groups.items()):
        l2 = _mean([r["rms_l2_mm"] for r in rs])
        base = groups.get((variant, zero, "none"))
        ratio = l2 / _mean([r["rms_l2_mm"] for r in base]) if base else math.nan
        counts = {g: _gate_counts(rs, g) for g in GATE_GROUPS}
        gated = " / ".join(_gated(*counts[g]) for g in GATE_GROUPS)
        lockouts += [
            f"{variant} ({latency}, faults {faults}): {g}"
            for g, (rejected, tested) in counts.items()
            if tested and rejected > LOCKOUT_FRACTION * tested
        ]
        lines.append(
            f"| {variant} | {latency} | {faults} | {len(rs)} | {l2:.1f} | "
            f"{ratio:.2f} | {_mean([r['rms_theta_deg'] for r in rs]):.2f} | "
            f"{sum(r['late_vision_samples'] or 0 for r in rs)} | "
            f"{sum(r['rewinds'] for r in rs)} | {gated} |"
        )
    if lockouts:
        lines += [
            "",
            f"Gates rejecting more than {100 * LOCKOUT_FRACTION:.0f} % of what they tested: "
            + "; ".join(lockouts)
            + ". A filter whose covariance is smaller than its errors (NEES far above its"
            " band) rejects valid measurements too and can lock itself out of a sensor;"
            " compare the RMS with the gates off.",
        ]
    return lines
