"""The bar chart of an error budget (``budget.png``), in the style of figures.py.

One row of panels per back-end, one panel per error measure (RMS L2 [mm], RMS theta
[deg]); per source two horizontal bars, the error with that source alone (light) and
with all sources but it (dark); the solid line is ``all`` (every source on), the
dashed one ``none`` (every source off); the share (marginal contribution, see
graphnav/evaluation/budget.py) is written beside each source's bars, and the caption
says what a share, a negative one included, means. Every number carries its unit.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
from matplotlib.figure import Figure

from graphnav.evaluation.figures import new_figure

__all__ = [
    "fig_budget",
]

_MEASURES = (("rms_l2_m", "RMS L2", "mm"), ("rms_theta_deg", "RMS theta", "deg"))
_CAPTION = (
    "share(X) = (E[all] - E[all but X]) / E[all], E the mean over seeds: the part of the "
    "error that goes when X alone is switched off. A negative share: the error grows "
    "when X is switched off (sources interact, e.g. one error offsets another, and a "
    "closed loop's seed-to-seed spread enters every bar)."
)


def fig_budget(summary: dict, names: list[str], backends: list[str]) -> Figure:
    """The budget chart from budget.json's content (pure: nothing is written)."""
    n = len(names)
    fig = new_figure(11.0, max(2.5, 0.45 * n + 1.5) * len(backends))
    axes = np.atleast_2d(fig.subplots(len(backends), 2, squeeze=False))
    y = np.arange(n)
    h = 0.38
    for i, b in enumerate(backends):
        bud = summary["budget"][b]
        for j, (key, name, unit) in enumerate(_MEASURES):
            ax = axes[i, j]
            rows = [bud["sources"][name] for name in names]
            alone = np.array([_num(r[f"alone_{key}"]) for r in rows])
            allbut = np.array([_num(r[f"allbut_{key}"]) for r in rows])
            ax.barh(y - h / 2, alone, h, color="tab:blue", alpha=0.45, label="alone")
            ax.barh(y + h / 2, allbut, h, color="tab:blue", label="all but")
            e_all, e_none = _num(bud["all"][key]), _num(bud["none"][key])
            if math.isfinite(e_all):
                ax.axvline(e_all, color="tab:red", lw=1.4, label=f"all ({e_all:.3g} {unit})")
            if math.isfinite(e_none):
                ax.axvline(
                    e_none, color="0.3", ls="--", lw=1.2, label=f"none ({e_none:.3g} {unit})"
                )
            xmax = np.nanmax(np.concatenate([alone, allbut, [e_all, e_none, 0.0]]))
            xmax = xmax if math.isfinite(xmax) and xmax > 0 else 1.0
            for k, r in enumerate(rows):
                share = _num(r[f"share_{key}"])
                if math.isfinite(share):
                    ax.text(xmax * 1.02, y[k], f"{100 * share:.0f} %", va="center", fontsize=8)
            ax.set_xlim(0.0, xmax * 1.18)
            ax.set_yticks(y, names, fontsize=8)
            ax.invert_yaxis()
            ax.grid(True, axis="x", alpha=0.3)
            ax.set_title(f"{b}: mean {name} [{unit}]", fontsize=10)
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, ncols=4)
    fig.suptitle(
        "Error budget: each source alone and all but it; % = share (marginal contribution)",
        fontsize=11,
    )
    fig.supxlabel("\n".join(textwrap.wrap(_CAPTION, 150)), fontsize=8)
    return fig


def _num(x) -> float:
    return float("nan") if x is None else float(x)
