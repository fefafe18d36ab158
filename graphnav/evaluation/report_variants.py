"""The head table of a comparison of variants (``graphnav compare --variants``): one row
per variant, all on the same seeds, with accuracy, consistency and latency side by side.

Accuracy: the mean over seeds of each run's RMS L2 position error [mm] and RMS heading
error [deg], +- its standard error (std / sqrt(n)), and the paired difference against the
reference variant (variant - reference per seed: mean +- standard error, and on how many
seeds the variant is lower). Consistency: the average NEES of the pose (x, y, theta;
3 dof) beside its 95 % band (:func:`graphnav.runtime.metrics.chi2_band`). Latency: the
median and p95 of the estimator's time per update, per update kind [µs], pooled over the
variant's runs (``latency_us_by_kind`` of :func:`graphnav.evaluation.report.build_summary`).
"""

from __future__ import annotations

import math

__all__ = ["KIND_ORDER", "variants_table"]

#: The update kinds first in the table, in this order; any other kind follows, sorted.
KIND_ORDER = ("GyroSample", "EncoderSample", "VisionSample")


def _num(x: float | None, scale: float, digits: int) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x * scale:.{digits}f}"


def _mean_sem(row: dict, key: str, scale: float, digits: int) -> str:
    """``mean +- std / sqrt(n)`` of ``key`` over the variant's runs; no SE for one run."""
    n = int(row.get("runs_ok") or 0)
    std = row.get(f"{key}_std")
    sem = std / math.sqrt(n) if n >= 2 and std is not None else None
    mean = _num(row.get(f"{key}_mean"), scale, digits)
    return f"{mean} +- {_num(sem, scale, digits)}" if sem is not None else f"{mean} (one run)"


def _paired(row: dict, key: str, scale: float, digits: int, reference: str) -> str:
    """The paired difference against the reference, "reference" in its own row."""
    if row["label"] == reference:
        return "reference"
    p = row.get(f"paired_{key}")
    if not p:
        return "n/a"
    mean = _num(p["mean"], scale, digits)
    if p.get("n", 0) < 2:
        return f"{mean} (one seed)"
    return f"{mean} +- {_num(p.get('sem'), scale, digits)} ({p['a_lower']}/{p['n']})"


def _kinds(backends: dict, labels: list[str]) -> list[str]:
    found = {k for b in labels for k in backends.get(b, {}).get("latency_us_by_kind", {})}
    return [k for k in KIND_ORDER if k in found] + sorted(found - set(KIND_ORDER))


def variants_table(summary: dict) -> list[str]:
    """The report's section of the variants side by side (the module docstring says what
    each column is); [] without an ablation in ``summary``."""
    ablation = summary.get("ablation")
    if not ablation:
        return []
    rows, backends, ref = ablation["variants"], summary["backends"], ablation["reference"]
    kinds = _kinds(backends, [r["label"] for r in rows])
    lines = [
        "## The variants side by side, on the same seeds",
        "",
        "Mean +- standard error over the seeds; paired: variant - "
        f"`{ref}` per seed, mean +- standard error (lower on k of n "
        "seeds); NEES: the average NEES of (x, y, theta) against its 95 % band; latency: "
        "median / p95 of the estimator's time per update, per update kind.",
        "",
        "| variant | back-end | runs | RMS L2 [mm] | paired L2 [mm] | RMS theta [deg] "
        "| paired theta [deg] | NEES (95 % band) |"
        + "".join(f" {k} median / p95 [µs] |" for k in kinds),
        "|---|---|---:|---:|---:|---:|---:|---:|" + "---:|" * len(kinds),
    ]
    for r in rows:
        e = backends.get(r["label"], {})
        band = e.get("nees_band_95")
        nees = _num(r.get("nees_pose_mean_mean"), 1, 2)
        if band:
            nees += f" [{band[0]:.2f}, {band[1]:.2f}]"
        lat = e.get("latency_us_by_kind", {})
        cells = [
            f"{_num(lat[k].get('median'), 1, 1)} / {_num(lat[k].get('p95'), 1, 1)}"
            if k in lat
            else "-"
            for k in kinds
        ]
        lines.append(
            f"| {r['label']} | {r['backend']} | {r['runs_ok']} "
            f"| {_mean_sem(r, 'rms_l2_m', 1000, 2)} | {_paired(r, 'rms_l2_m', 1000, 2, ref)} "
            f"| {_mean_sem(r, 'rms_theta_deg', 1, 3)} | {_paired(r, 'rms_theta_deg', 1, 3, ref)} "
            f"| {nees} |" + "".join(f" {c} |" for c in cells)
        )
    notes = [f"- `{r['label']}`: {r['note']}" for r in rows if r.get("note")]
    if any(str(r.get("backend", "")).startswith("smoother") for r in rows):
        notes.append(
            "- A smoother buffers gyro and encoder samples and updates its graph at each "
            "VisionSample: its VisionSample column is its update cost."
        )
    return lines + ([""] + notes if notes else []) + [""]
