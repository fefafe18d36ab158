"""The smoother's online calibration over time: one panel per variable, the estimate
with its +-1 sigma band against the truth and the calibrated copy the run started from.

Input: the ``calib_<name>`` / ``calib_<name>_std`` columns of estimate.npz
(graphnav.estimators.smoother.calibration.history_columns) and metrics.json's
``calibration`` (``truth`` and ``calibrated`` by parameter name). Pure ``fig_*`` on an
Agg canvas as in :mod:`graphnav.evaluation.figures`. Nothing else of graphnav.evaluation
is imported: the figure belongs with a run folder's outputs (docs/design/layering.md).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from graphnav.logs.runlog import read_npz

__all__ = ["calibration_names", "fig_calibration_vs_time", "write_calibration_figure"]

_DPI = 120  # the canvas of graphnav.evaluation.figures; the PNG is saved at 110

# Display scale and unit per parameter (relative parameters in percent of the truth).
_UNITS = {
    "camera_time_offset_s": (1e3, "ms"),
    "d_star_m": (1e3, "mm"),
}


def calibration_names(estimate: Mapping[str, np.ndarray]) -> list[str]:
    """Parameter names that have ``calib_<name>`` columns."""
    return sorted(
        k[len("calib_") :] for k in estimate if k.startswith("calib_") and not k.endswith("_std")
    )


def fig_calibration_vs_time(
    estimate: Mapping[str, np.ndarray],
    truth: Mapping[str, float],
    calibrated: Mapping[str, float],
    *,
    title: str,
) -> Figure:
    """One panel per calibration variable: estimate (red) +-1 sigma (shaded), the truth
    (blue dashed) and the calibrated copy (grey dotted), against time [s]. Time offsets
    in ms, d* in mm, the other parameters as relative error to the truth in %."""
    names = calibration_names(estimate)
    fig = Figure(figsize=(10.0, 2.2 * max(len(names), 1)), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(max(len(names), 1), 1, sharex=True))
    t = np.asarray(estimate["t_s"], dtype=float)
    for ax, name in zip(axes, names, strict=False):
        val = np.asarray(estimate[f"calib_{name}"], dtype=float)
        std = np.asarray(estimate.get(f"calib_{name}_std", np.full_like(val, np.nan)), float)
        ref = truth.get(name)
        if name in _UNITS:
            scale, unit = _UNITS[name]
            shown, sd = val * scale, std * scale
            tru = None if ref is None else ref * scale
            cal = calibrated.get(name)
            cal = None if cal is None else cal * scale
            label = f"{name} [{unit}]"
        else:
            base = ref if ref else 1.0
            shown, sd = 100.0 * (val / base - 1.0), 100.0 * std / base
            tru = 0.0 if ref is not None else None
            cal = calibrated.get(name)
            cal = None if cal is None else 100.0 * (cal / base - 1.0)
            label = f"{name}\nerror [% of truth]"
        ax.plot(t, shown, color="tab:red", lw=1.2, label="estimate")
        ax.fill_between(t, shown - sd, shown + sd, color="tab:red", alpha=0.2, label="+-1 sigma")
        if tru is not None:
            ax.axhline(tru, color="tab:blue", ls="--", lw=1.2, label="truth")
        if cal is not None:
            ax.axhline(cal, color="0.4", ls=":", lw=1.2, label="calibrated copy (prior)")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time t [s]")
    return fig


def write_calibration_figure(run_dir: Path, out_png: Path | None = None) -> Path | None:
    """calibration_vs_time.png of a run folder (None if it has no calibration columns)."""
    run_dir = Path(run_dir)
    est = {k: np.asarray(v) for k, v in read_npz(run_dir / "estimate.npz").items()}
    if not calibration_names(est):
        return None
    metrics = json.loads((run_dir / "metrics.json").read_text())
    cal = metrics.get("calibration", {})
    fig = fig_calibration_vs_time(
        est,
        cal.get("truth", {}),
        cal.get("calibrated", {}),
        title=f"Online calibration, smoother - {run_dir.name}, seed {metrics.get('seed')}",
    )
    out = out_png or run_dir / "calibration_vs_time.png"
    fig.savefig(out, dpi=110)
    return out
