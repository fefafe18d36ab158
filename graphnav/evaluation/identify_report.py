"""The report of ``graphnav identify``: Markdown tables and one figure (the gyro's Allan
deviation with its fitted terms; the encoder residual std against speed with the
chosen model), drawn on an explicit Agg canvas (no pyplot, as
graphnav/evaluation/figures.py does). What the figures mean: docs/design/identify.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from graphnav.evaluation.identify import Identification, overlay_values

__all__ = ["binned_std", "identify_figure", "report_text", "write_report"]


def binned_std(speed: np.ndarray, residual: np.ndarray, n_bins: int = 12, min_n: int = 30):
    """(bin centres, residual std per bin, count) over quantile bins of ``speed``; bins
    with fewer than ``min_n`` samples are dropped."""
    if speed.size < min_n:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=int)
    edges = np.unique(np.quantile(speed, np.linspace(0.0, 1.0, n_bins + 1)))
    idx = np.clip(np.searchsorted(edges, speed, side="right") - 1, 0, edges.size - 2)
    centres, stds, counts = [], [], []
    for k in range(edges.size - 1):
        m = idx == k
        if np.count_nonzero(m) >= min_n:
            centres.append(float(np.median(speed[m])))
            stds.append(float(np.std(residual[m])))
            counts.append(int(np.count_nonzero(m)))
    return np.asarray(centres), np.asarray(stds), np.asarray(counts)


def identify_figure(ident: Identification) -> Figure:
    """Left: the gyro error's Allan deviation and the fitted N, B, K curve; right: the
    encoder residual std per speed bin (|v| + |omega| as measured) and the chosen
    model, std = delta dt (|v| + |omega|) + floor, at the median dt."""
    fig = Figure(figsize=(11, 4.2), dpi=110)
    FigureCanvasAgg(fig)
    ax_a, ax_e = fig.subplots(1, 2)
    g = ident.gyro
    if g is not None and g.allan is not None:
        ax_a.loglog(g.allan.tau_s, g.allan.adev, "o", ms=3, label=f"gyro error ({g.source})")
        if g.noise is not None:
            n = g.noise
            ax_a.loglog(g.allan.tau_s, n.model_adev(g.allan.tau_s), "-", label=(
                f"fit: N {n.white_density:.3g}, B {n.bias_instability:.3g}, "
                f"K {n.rate_random_walk:.3g}"))  # fmt: skip
    ax_a.set_xlabel("averaging time tau [s]")
    ax_a.set_ylabel("Allan deviation [rad/s]")
    ax_a.set_title("gyro: Allan deviation")
    ax_a.grid(True, which="both", alpha=0.3)
    ax_a.legend(fontsize=8)
    for fit, colour in zip(ident.encoder.values(), ("C0", "C3")):
        x, s, _ = binned_std(fit.speed, fit.residual)
        unit = "m/s" if fit.name == "v" else "rad/s"
        ax_e.plot(x, s, "o", color=colour, label=f"{fit.name} residual std [{unit}]")
        xs = np.linspace(0.0, float(np.max(fit.speed)) if fit.speed.size else 1.0, 50)
        ax_e.plot(xs, fit.chosen.std(fit.dt_s * xs), "-", color=colour,
                  label=f"{fit.name}: {fit.chosen.name}")  # fmt: skip
    if not ident.encoder:
        ax_e.text(0.5, 0.5, "encoder residual not identified\n(position-only truth)",
                  ha="center", va="center", transform=ax_e.transAxes)  # fmt: skip
    ax_e.set_xlabel("|v| + |omega| as measured [m/s + rad/s]")
    ax_e.set_ylabel("residual std")
    ax_e.set_title("encoder: residual std vs speed")
    ax_e.grid(True, alpha=0.3)
    if ident.encoder:
        ax_e.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _g(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}" if x is not None and math.isfinite(x) else "-"


def report_text(ident: Identification, figure_name: str) -> str:
    """The Markdown report: the encoder, lateral and gyro tables and the overlay's keys."""
    out = [
        f"# Noise identification of {ident.run_dir}",
        "",
        f"Truth: the {ident.truth} stream, {ident.duration_s:.0f} s. Figure: ![]({figure_name})",
        "",
    ]
    if ident.encoder:
        out += [
            "## Encoder (measured = scale * true + coupling * v_true + offset)",
            "",
            "| field | samples | scale | coupling [rad/m] | offset | std model (AIC) | delta | "
            "floor | constant std | tau_int | correlation time [s] |",
            "|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|",
        ]
        for f in ident.encoder.values():
            out.append(
                f"| {f.name} | {f.n} | {_g(f.scale, 6)} +- {_g(f.scale_se, 2)} | "
                f"{_g(f.coupling)} | {_g(f.offset)} | {f.chosen.name} ((16) {f.model16.aic:.0f}, "
                f"constant {f.constant.aic:.0f}) | {_g(f.chosen.delta)} | {_g(f.chosen.floor)} | "
                f"{_g(f.constant.floor)} | {_g(f.white.tau_int, 3)} | "
                f"{_g(f.white.correlation_time_s, 3)} |"
            )
        out.append("")
    if ident.lateral is not None:
        lat = ident.lateral
        out += [
            f"Lateral velocity (moving): mean {_g(ident.lateral_mean_mps, 3)} m/s, std "
            f"{_g(lat.std, 3)} m/s, correlation time {_g(lat.correlation_time_s, 3)} s, "
            f"white-equivalent std {_g(lat.white_std, 3)} m/s.",
            "",
        ]
    if ident.gps_scale is not None:
        s = ident.gps_scale
        out += [f"Encoder v scale from GPS chords: {_g(s.scale, 5)} +- {_g(s.scale_se, 2)} "
                f"({s.n} windows of {s.window_s:g} s).", ""]  # fmt: skip
    g = ident.gyro
    if g is not None:
        out += ["## Gyro", "", "| figure | value |", "|---|---:|",
                f"| source | {g.source} |", f"| rate [Hz] | {_g(g.rate_hz)} |",
                f"| scale | {_g(g.scale, 6)} +- {_g(g.scale_se, 2)} |",
                f"| bias at start [rad/s] | {_g(g.bias_initial_radps)} |",
                f"| bias mean [rad/s] | {_g(g.bias_mean_radps)} |"]  # fmt: skip
        if g.noise is not None:
            n = g.noise
            out += [f"| white noise N [rad/s/sqrt(Hz)] | {_g(n.white_density)} |",
                    f"| bias instability B [rad/s] | {_g(n.bias_instability)} |",
                    f"| rate random walk K [rad/s/sqrt(s)] | {_g(n.rate_random_walk)} |",
                    f"| Allan minimum [rad/s] at tau [s] | {_g(n.adev_min)} at "
                    f"{_g(n.tau_min_s, 3)} |"]  # fmt: skip
        if g.white is not None:
            out.append(f"| white part: std, correlation time [s] | {_g(g.white.std)}, "
                       f"{_g(g.white.correlation_time_s, 3)} |")  # fmt: skip
        out.append("")
    notes = (*ident.notes, *(n for f in ident.encoder.values() for n in f.notes),
             *(ident.gyro.notes if ident.gyro else ()))  # fmt: skip
    out += [f"- {n}" for n in notes] + ([""] if notes else [])
    values = overlay_values(ident)
    out += ["## Overlay keys", "", "| key | value |", "|---|---:|"]
    out += [
        f"| estimator.noise.{sec}.{k} | {_g(v)} |" for sec in values for k, v in values[sec].items()
    ]
    return "\n".join(out) + "\n"


def write_report(ident: Identification, report_md: Path) -> tuple[Path, Path]:
    """Write the report and its figure (same stem, ``.png``); returns both paths."""
    report_md = Path(report_md)
    png = report_md.with_suffix(".png")
    report_md.parent.mkdir(parents=True, exist_ok=True)
    identify_figure(ident).savefig(png)
    report_md.write_text(report_text(ident, png.name), encoding="utf-8")
    return report_md, png
