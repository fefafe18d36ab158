"""``graphnav identify RUNDIR --out noise.toml``: the encoders' and the gyro's figures
from a run log with ground truth, as a config overlay.

Truth is the log's ``groundtruth`` stream (poses; a simulated or motion-capture log),
else its ``gps`` stream (positions only: the encoder speed's scale from GPS chords and
the gyro at standstill). :func:`identify` fits (graphnav/evaluation/identify_fits.py):
the encoder's scale and offset per field, the residual std as the paper's (16) or a
constant (the lower AIC), the lateral velocity, the gyro's scale, bias, white noise,
bias instability and random walk (Allan deviation), and each error's correlation time
with its white-equivalent std. :func:`overlay_text` writes the figures an estimator is
told as a noise file, ``[estimator.noise.encoder]`` and ``[estimator.noise.gyro]`` keys
(:data:`OVERLAY_KEYS`), read with ``[estimator.noise] noise_from = "file"`` or as a
config overlay; the rest is in its comments and in the report
(graphnav/evaluation/identify_report.py). Methods and criteria:
docs/design/identify.md; figures on logs: docs/results/identify.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graphnav.core.errors import UserError
from graphnav.evaluation.identify_fits import (
    EncoderFieldFit,
    GpsScaleFit,
    GyroFit,
    fit_encoder_field,
    fit_gyro,
    fit_gyro_standstill,
    gps_speed_scale,
    standstill_mask,
    still_segments,
)
from graphnav.evaluation.noise_fit import WhiteEquivalent, interval_velocities, white_equivalent

__all__ = [
    "OVERLAY_KEYS",
    "Identification",
    "identify",
    "overlay_text",
    "overlay_values",
    "write_overlay",
]

#: noise-file key -> what identify puts there: the keys of [estimator.noise.encoder|gyro]
#: (graphnav/config/noise.py), a figure left out when it was not identified
OVERLAY_KEYS = {
    "encoder.delta_v": "(16) coefficient of v (0 when a constant std fits better)",
    "encoder.v_std_floor_mps": "(16) floor of v [m/s] (the constant std when delta_v = 0)",
    "encoder.delta_omega": "(16) coefficient of omega (0 when a constant std fits better)",
    "encoder.omega_std_floor_radps": "(16) floor of omega [rad/s]",
    "encoder.v_scale": "true / reported forward speed (the v fit's 1 / scale, or the GPS chords')",
    "gyro.noise_density_radps_sqrthz": "white rate noise N (Allan deviation)",
    "gyro.rate_hz": "the gyro's sample rate (per-sample std = N sqrt(rate))",
    "gyro.bias_rw_density_radps_sqrts": "bias random walk K (Allan), when the record shows it",
}


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found in one run log: the ``truth`` used ("groundtruth" |
    "gps"), the encoder fits per field (empty with GPS truth), the ``gps_scale`` of
    the encoder speed (GPS truth), the lateral velocity's mean and white equivalent
    (pose truth), the gyro fit, and notes on what could not be identified."""

    run_dir: Path
    truth: str
    duration_s: float
    encoder: dict[str, EncoderFieldFit] = field(default_factory=dict)
    gps_scale: GpsScaleFit | None = None
    lateral_mean_mps: float = math.nan
    lateral: WhiteEquivalent | None = None
    gyro: GyroFit | None = None
    notes: tuple[str, ...] = ()


def _finite_rows(table: dict[str, np.ndarray], cols: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The rows of a stream whose ``cols`` are all finite, sorted by time."""
    ok = np.all([np.isfinite(np.asarray(table[c], dtype=float)) for c in cols], axis=0)
    order = np.argsort(np.asarray(table["t_s"])[ok], kind="stable")
    return {k: np.asarray(v)[ok][order] for k, v in table.items()}


def _load(run_dir: Path) -> tuple[dict[str, dict[str, np.ndarray]], str]:
    """(streams, truth name) of RUNDIR; UserError naming the folder when it has no
    truth, no encoder or no gyro stream."""
    from graphnav.logs.runlog import read_runlog

    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: no such run folder")
    if not (run_dir / "meta.json").is_file():
        raise UserError(f"{run_dir}: not a run log (no meta.json)")
    data = read_runlog(run_dir)
    if "groundtruth" in data and np.asarray(data["groundtruth"]["t_s"]).size >= 2:
        truth = "groundtruth"
    elif "gps" in data and np.asarray(data["gps"]["t_s"]).size >= 2:
        truth = "gps"
    else:
        raise UserError(
            f"{run_dir}: no ground truth (neither a groundtruth nor a gps stream); "
            "identify needs a log with truth"
        )
    for name in ("encoder", "gyro"):
        if name not in data or np.asarray(data[name]["t_s"]).size < 20:
            raise UserError(
                f"{run_dir}: no {name} stream (identify fits the encoders and the gyro)"
            )
    return data, truth


def _encoder_intervals(enc: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(t_end, dt) of each encoder sample: its ``dt_s``, or the stamp difference where
    that is not a positive number."""
    t = np.asarray(enc["t_s"], dtype=float)
    dt = np.asarray(enc.get("dt_s", np.full(t.size, np.nan)), dtype=float)
    bad = ~(np.isfinite(dt) & (dt > 0))
    dt[bad] = np.diff(t, prepend=np.nan)[bad]
    return t, dt


def _within_truth(t0: np.ndarray, t1: np.ndarray, t_truth: np.ndarray) -> np.ndarray:
    """Intervals inside the truth's span whose bracketing truth samples are at most
    5 median truth periods apart (no interval across a gap in the truth)."""
    step = np.diff(t_truth)
    limit = 5.0 * float(np.median(step))
    ok = np.isfinite(t0) & (t0 >= t_truth[0]) & (t1 <= t_truth[-1])
    for tt in (t0, t1):
        i = np.clip(np.searchsorted(t_truth, tt) - 1, 0, step.size - 1)
        ok &= step[i] <= limit
    return ok


def _fit_encoder(enc: dict, gt: dict) -> tuple[dict[str, EncoderFieldFit], float, WhiteEquivalent]:
    """Encoder fits per field and the lateral velocity (mean, white equivalent)."""
    t, dt = _encoder_intervals(enc)
    keep = _within_truth(t - dt, t, gt["t_s"])
    t, dt = t[keep], dt[keep]
    v_m, w_m = (np.asarray(enc[c], dtype=float)[keep] for c in ("v_mps", "omega_radps"))
    v_t, v_lat, w_t = interval_velocities(gt["t_s"], gt["x_m"], gt["y_m"], gt["theta_rad"], t, dt)
    still = standstill_mask(v_m, w_m)
    rate = 1.0 / float(np.median(dt))
    motion = dt * (np.abs(w_m) + np.abs(v_m))
    speed = np.abs(w_m) + np.abs(v_m)
    med_dt = float(np.median(dt))
    fits = {
        name: fit_encoder_field(name, meas, true, v_t, motion, speed, still, rate, med_dt)
        for name, meas, true in (("v", v_m, v_t), ("omega", w_m, w_t))
    }
    moving = ~still
    return fits, float(np.mean(v_lat[moving])), white_equivalent(v_lat[moving], rate)


def _true_yaw_rate(gt: dict, t_s: np.ndarray) -> np.ndarray:
    """The true yaw rate at ``t_s``: the truth's omega column when it is given
    everywhere, else the heading change over one sample period about each stamp."""
    w = np.asarray(gt.get("omega_radps", np.full(gt["t_s"].size, np.nan)), dtype=float)
    if np.all(np.isfinite(w)):
        return np.interp(t_s, gt["t_s"], w)
    h = float(np.median(np.diff(t_s)))
    dt = np.full(t_s.size, h)
    return interval_velocities(gt["t_s"], gt["x_m"], gt["y_m"], gt["theta_rad"], t_s + h / 2, dt)[2]


def identify(run_dir: Path) -> Identification:
    """Identify the encoders' and the gyro's figures of RUNDIR (module docstring);
    UserError (one line naming the folder) for a log without truth or sensors."""
    run_dir = Path(run_dir)
    data, truth = _load(run_dir)
    enc = _finite_rows(data["encoder"], ("t_s", "v_mps", "omega_radps"))
    gyr = _finite_rows(data["gyro"], ("t_s", "omega_radps"))
    if truth == "groundtruth":
        gt = _finite_rows(data["groundtruth"], ("t_s", "x_m", "y_m", "theta_rad"))
        try:
            fits, lat_mean, lat = _fit_encoder(enc, gt)
            m = (gyr["t_s"] >= gt["t_s"][0]) & (gyr["t_s"] <= gt["t_s"][-1])
            tg, wg = gyr["t_s"][m], gyr["omega_radps"][m]
            gyro = fit_gyro(tg, wg, _true_yaw_rate(gt, tg))
        except ValueError as exc:
            raise UserError(f"{run_dir}: {exc}") from None
        span = float(gt["t_s"][-1] - gt["t_s"][0])
        return Identification(run_dir, truth, span, fits, None, lat_mean, lat, gyro)
    return _identify_gps(run_dir, data["gps"], enc, gyr)


def _identify_gps(run_dir: Path, gps: dict, enc: dict, gyr: dict) -> Identification:
    """Position-only truth: the gyro at standstill, then the encoder speed's scale from
    GPS chords with the heading integrated from the bias-corrected gyro."""
    fixes = _finite_rows(gps, ("t_s", "x_m", "y_m"))
    if "status" in fixes:
        fixes = {k: v[np.asarray(fixes["status"]) >= 0] for k, v in fixes.items()}
    if fixes["t_s"].size < 2:
        raise UserError(f"{run_dir}: the gps stream has fewer than 2 valid fixes")
    t_e, _ = _encoder_intervals(enc)
    still = standstill_mask(enc["v_mps"], enc["omega_radps"])
    notes = ["encoder residual std and lateral velocity not identified: position-only truth"]
    try:
        gyro = fit_gyro_standstill(gyr["t_s"], gyr["omega_radps"], still_segments(t_e, still))
        rate = gyr["omega_radps"] - gyro.bias_mean_radps
        tg = gyr["t_s"]
        heading = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(tg))])
        xy = np.column_stack([fixes["x_m"], fixes["y_m"]])
        nan = np.full(xy.shape[0], np.nan)
        var = np.asarray(fixes.get("var_x_m2", nan), dtype=float) + np.asarray(
            fixes.get("var_y_m2", nan), dtype=float
        )
        scale = gps_speed_scale(
            fixes["t_s"], xy, var, t_e, enc["v_mps"], np.interp(t_e, tg, heading)
        )
    except ValueError as exc:
        raise UserError(f"{run_dir}: {exc}") from None
    span = float(fixes["t_s"][-1] - fixes["t_s"][0])
    return Identification(run_dir, "gps", span, {}, scale, math.nan, None, gyro, tuple(notes))


def _fmt(x: float) -> str:
    return f"{x:.6g}" if math.isfinite(x) else "nan"


def overlay_values(ident: Identification) -> dict[str, dict[str, float]]:
    """{"encoder"|"gyro": {key: value}}: the identified figures of :data:`OVERLAY_KEYS`,
    white-equivalent (each encoder std times sqrt(tau_int) of its normalised residual);
    a figure not identified is left out."""
    out: dict[str, dict[str, float]] = {"encoder": {}, "gyro": {}}
    keys = {"v": ("delta_v", "v_std_floor_mps"), "omega": ("delta_omega", "omega_std_floor_radps")}
    for name, fit in ident.encoder.items():
        delta_key, floor_key = keys[name]
        inflate = math.sqrt(fit.white.tau_int)
        out["encoder"][delta_key] = fit.chosen.delta * inflate
        out["encoder"][floor_key] = fit.chosen.floor * inflate
    if "v" in ident.encoder and ident.encoder["v"].scale > 0.0:
        out["encoder"]["v_scale"] = 1.0 / ident.encoder["v"].scale  # measured = scale * true
    elif ident.gps_scale is not None:
        out["encoder"]["v_scale"] = ident.gps_scale.scale  # |chord_gps| = scale * |chord_enc|
    g = ident.gyro
    if g is not None and g.noise is not None:
        out["gyro"]["noise_density_radps_sqrthz"] = g.noise.white_density
        out["gyro"]["rate_hz"] = g.rate_hz
        if g.bias_terms_identified:
            out["gyro"]["bias_rw_density_radps_sqrts"] = g.noise.rate_random_walk
    return out


def _comments(ident: Identification) -> list[str]:
    """The fits behind the figures, one comment line each."""
    lines = []
    for name, fit in ident.encoder.items():
        lines.append(
            f"# encoder {name}: measured = {fit.scale:.6g} * true + {fit.coupling:.4g} * v_true "
            f"+ {fit.offset:.4g}; std {fit.chosen.name} (AIC (16) {fit.model16.aic:.0f}, "
            f"constant {fit.constant.aic:.0f}: constant std {fit.constant.floor:.4g}); "
            f"tau_int {fit.white.tau_int:.2f}"
        )
    if ident.gps_scale is not None:
        s = ident.gps_scale
        lines.append(f"# encoder v scale from GPS chords: {s.scale:.5g} +- {s.scale_se:.2g}")
    if ident.lateral is not None:
        lat = ident.lateral
        lines.append(
            f"# lateral velocity: mean {ident.lateral_mean_mps:.3g} m/s, std {lat.std:.3g} m/s, "
            f"correlation time {lat.correlation_time_s:.3g} s, white-equivalent {lat.white_std:.3g}"
        )
    g = ident.gyro
    if g is not None:
        lines.append(
            f"# gyro ({g.source}): scale {_fmt(g.scale)}, bias at start "
            f"{_fmt(g.bias_initial_radps)} rad/s, mean {_fmt(g.bias_mean_radps)} rad/s"
        )
        if g.noise is not None:
            lines.append(
                f"# gyro Allan: N {g.noise.white_density:.4g}, B {g.noise.bias_instability:.4g}, "
                f"K {g.noise.rate_random_walk:.4g} (minimum {g.noise.adev_min:.3g} at "
                f"{g.noise.tau_min_s:.3g} s)"
            )
    gyro_notes = ident.gyro.notes if ident.gyro is not None else ()
    for note in (*ident.notes, *(n for f in ident.encoder.values() for n in f.notes), *gyro_notes):
        lines.append(f"# note: {note}")
    return lines


def overlay_text(ident: Identification) -> str:
    """The noise file: ``[estimator.noise.encoder]`` and ``[estimator.noise.gyro]`` with
    the identified keys (no other table, docs/design/sensor_model.md "The noise
    file"); the fits behind them as comments."""
    values = overlay_values(ident)
    lines = [
        f"# graphnav identify {ident.run_dir} ({ident.truth} truth, {ident.duration_s:.0f} s).",
        "# A noise file: --set estimator.noise.noise_from=file --set estimator.noise.file=THIS",
        "# (its figures then count as 'file'), or an overlay: --overlay THIS ('config').",
        "# Each std is white-equivalent (std * sqrt(tau_int)).",
        *_comments(ident),
    ]
    for section in ("encoder", "gyro"):
        if values[section]:
            lines += ["", f"[estimator.noise.{section}]"]
            lines += [f"{k} = {_fmt(v)}" for k, v in values[section].items()]
    return "\n".join(lines) + "\n"


def write_overlay(ident: Identification, out: Path) -> Path:
    """Write :func:`overlay_text` to ``out`` (its folder created); returns ``out``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(overlay_text(ident), encoding="utf-8")
    return out
