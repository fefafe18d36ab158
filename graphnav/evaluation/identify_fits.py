"""The fits of ``graphnav identify``, pure functions on arrays.

- :func:`fit_encoder_field`: an encoder field (v or omega) against the true interval
  mean: scale, offset (and for omega the yaw rate per forward speed, which unequal
  wheel radii cause), the residual std as (16) or a constant, its correlation time.
- :func:`fit_gyro`: the gyro against the true yaw rate: scale and a bias that drifts
  (piecewise linear in time), the Allan deviation of the error and its noise terms.
- :func:`fit_gyro_standstill`: the gyro where the encoders report standstill (truth
  omega = 0), for logs whose truth has no heading (GPS).
- :func:`gps_speed_scale`: the encoder speed's scale from GPS chords.

Units SI, robot frame REP-103; the methods and their criteria: docs/design/identify.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from graphnav.evaluation.allan import (
    AllanCurve,
    AllanFit,
    allan_deviation,
    fit_allan,
    uniform_resample,
)
from graphnav.evaluation.noise_fit import (
    StdModel,
    WhiteEquivalent,
    pick_std_model,
    white_equivalent,
)

__all__ = [
    "EncoderFieldFit",
    "GpsScaleFit",
    "GyroFit",
    "fit_encoder_field",
    "fit_gyro",
    "fit_gyro_standstill",
    "gps_speed_scale",
    "standstill_mask",
    "still_segments",
]

#: an encoder sample reports standstill when both |v| and |omega| are at most these
STANDSTILL_V_MPS = 1e-3
STANDSTILL_OMEGA_RADPS = 1e-3


@dataclass(frozen=True)
class EncoderFieldFit:
    """One encoder field against truth: ``measured = scale * true + coupling * v_true
    + offset`` (``coupling``: omega only, [rad/m], 0 when not identifiable, see
    ``notes``), with standard errors ``*_se``; the residual's std models on the moving
    samples (``chosen`` of ``model16`` and ``constant`` by AIC), the residual's
    ``white`` equivalent (std, correlation time) after dividing by the chosen model's
    std, and ``standstill_std`` of the samples at rest. ``speed`` (|v| + |omega| as
    measured) and ``residual`` are kept for the report's figure."""

    name: str
    n: int
    scale: float
    scale_se: float
    offset: float
    offset_se: float
    coupling: float
    coupling_se: float
    chosen: StdModel
    model16: StdModel
    constant: StdModel
    white: WhiteEquivalent
    standstill_std: float
    dt_s: float
    speed: np.ndarray = field(repr=False)
    residual: np.ndarray = field(repr=False)
    notes: tuple[str, ...] = ()


def standstill_mask(v_mps: np.ndarray, omega_radps: np.ndarray) -> np.ndarray:
    """Encoder samples reporting standstill (|v| and |omega| below the thresholds)."""
    return (np.abs(v_mps) <= STANDSTILL_V_MPS) & (np.abs(omega_radps) <= STANDSTILL_OMEGA_RADPS)


def _lstsq_se(A: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(coefficients, their standard errors, residuals) of ordinary least squares."""
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    dof = max(y.size - A.shape[1], 1)
    cov = np.linalg.pinv(A.T @ A) * float(res @ res) / dof
    return coef, np.sqrt(np.clip(np.diag(cov), 0.0, None)), res


def _coupling_identifiable(v_true: np.ndarray) -> bool:
    """Whether omega's v-coupling is separable from its offset: the forward speed must
    vary (std >= 0.05 m/s and >= 20 % of its mean magnitude)."""
    sd = float(np.std(v_true))
    return sd >= 0.05 and sd >= 0.2 * float(np.mean(np.abs(v_true)))


def fit_encoder_field(
    name: str,
    measured: np.ndarray,
    true: np.ndarray,
    v_true: np.ndarray,
    motion: np.ndarray,
    speed: np.ndarray,
    still: np.ndarray,
    rate_hz: float,
    dt_s: float,
) -> EncoderFieldFit:
    """:class:`EncoderFieldFit` of one field (``name`` "v" or "omega"): ``measured`` and
    ``true`` per sample, ``v_true`` the true forward speed (omega's coupling regressor),
    ``motion`` = dt (|omega| + |v|) as measured (the motion term of (16)), ``speed`` =
    |v| + |omega| as measured, ``still`` the standstill mask, ``rate_hz`` the encoder
    rate, ``dt_s`` its median interval [s] (for the report's figure)."""
    notes: list[str] = []
    cols = [true, np.ones_like(true)]
    with_coupling = name == "omega" and _coupling_identifiable(v_true)
    if with_coupling:
        cols.insert(1, v_true)
    elif name == "omega":
        notes.append("v coupling not identified: the forward speed hardly varies")
    coef, se, res = _lstsq_se(np.column_stack(cols), measured)
    coupling, coupling_se = (float(coef[1]), float(se[1])) if with_coupling else (0.0, math.nan)
    moving = ~still
    if np.count_nonzero(moving) < 20:
        raise ValueError(f"encoder {name}: {np.count_nonzero(moving)} moving samples, need 20")
    chosen, m16, const = pick_std_model(res[moving], motion[moving])
    white = white_equivalent(res[moving] / chosen.std(motion[moving]), rate_hz)
    return EncoderFieldFit(
        name=name,
        n=int(measured.size),
        scale=float(coef[0]),
        scale_se=float(se[0]),
        offset=float(coef[-1]),
        offset_se=float(se[-1]),
        coupling=coupling,
        coupling_se=coupling_se,
        chosen=chosen,
        model16=m16,
        constant=const,
        white=white,
        standstill_std=float(np.std(res[still])) if np.any(still) else math.nan,
        dt_s=dt_s,
        speed=speed[moving],
        residual=res[moving],
        notes=tuple(notes),
    )


@dataclass(frozen=True)
class GyroFit:
    """The gyro's figures: ``scale`` (``scale_se``; NaN when not identified), the bias
    track (``bias_t_s``, ``bias_radps``: its knots) with ``bias_initial_radps`` and
    ``bias_mean_radps``, the ``allan`` curve of the error omega_g - scale * omega and
    its ``noise`` terms, the ``white`` equivalent of the error after removing the bias
    track, the sample rate, the ``source`` ("truth" or "standstill") and notes;
    ``bias_terms_identified``: the record reaches past the Allan minimum, so that B and
    K are figures (else bounds, see ``notes``)."""

    source: str
    rate_hz: float
    scale: float
    scale_se: float
    bias_t_s: np.ndarray = field(repr=False)
    bias_radps: np.ndarray = field(repr=False)
    bias_initial_radps: float = math.nan
    bias_mean_radps: float = math.nan
    allan: AllanCurve | None = field(default=None, repr=False)
    noise: AllanFit | None = None
    white: WhiteEquivalent | None = None
    notes: tuple[str, ...] = ()
    bias_terms_identified: bool = False


def _hat_basis(t_s: np.ndarray, knots_s: np.ndarray) -> np.ndarray:
    """(N, K) piecewise-linear interpolation weights of ``t_s`` on ``knots_s``."""
    eye = np.eye(knots_s.size)
    return np.column_stack([np.interp(t_s, knots_s, eye[k]) for k in range(knots_s.size)])


def _knots(t_s: np.ndarray, spacing_s: float) -> np.ndarray:
    """Knots from the first to the last stamp, at most ``spacing_s`` apart."""
    span = float(t_s[-1] - t_s[0])
    n = max(int(math.ceil(span / spacing_s)), 1)
    return np.linspace(float(t_s[0]), float(t_s[-1]), n + 1)


def _allan(t_s: np.ndarray, err: np.ndarray) -> tuple[AllanCurve | None, AllanFit | None]:
    """Allan curve and fit of ``err`` (uniformly resampled); None below 3 points."""
    x, rate = uniform_resample(t_s, err)
    if x.size < 50:
        return None, None
    curve = allan_deviation(x, rate)
    return (curve, fit_allan(curve)) if curve.tau_s.size >= 3 else (curve, None)


def _short_record_note(curve: AllanCurve | None, noise: AllanFit | None) -> list[str]:
    """A note when the curve does not reach 6 times past its minimum (the rising branch
    less than most of a decade): the record is too short to show the random walk, so K
    and B are bounds, not figures (docs/design/identify.md "Gyro")."""
    if curve is None or noise is None or 6.0 * noise.tau_min_s <= float(curve.tau_s[-1]):
        return []
    return [
        f"record too short for the bias terms: the Allan minimum is at {noise.tau_min_s:.3g} s, "
        f"the longest tau {float(curve.tau_s[-1]):.3g} s (< 6x); K and B are upper bounds"
    ]


def fit_gyro(
    t_s: np.ndarray, omega_g: np.ndarray, omega_true: np.ndarray, knot_s: float | None = None
) -> GyroFit:
    """Gyro against truth: omega_g = scale * omega_true + b(t) + n, b piecewise linear
    with knots every ``knot_s`` (default: the averaging time where the Allan deviation
    of a constant-bias fit is lowest, clipped to [10, 120] s), by least squares; then
    the Allan curve and noise terms of omega_g - scale * omega_true."""
    notes: list[str] = []
    rate = 1.0 / float(np.median(np.diff(t_s)))
    turning = float(np.std(omega_true)) >= 0.02
    if not turning:
        notes.append("scale not identified: the true yaw rate hardly varies (taken as 1)")
    if knot_s is None:
        first = (
            omega_g - (_scale_constant_bias(omega_g, omega_true) if turning else 1.0) * omega_true
        )
        curve, fit = _allan(t_s, first)
        knot_s = float(np.clip(fit.tau_min_s if fit else 30.0, 10.0, 120.0))
    knots = _knots(t_s, knot_s)
    H = _hat_basis(t_s, knots)
    if turning:
        coef, se, _ = _lstsq_se(np.column_stack([omega_true, H]), omega_g)
        scale, scale_se, bias = float(coef[0]), float(se[0]), coef[1:]
    else:
        bias, *_ = np.linalg.lstsq(H, omega_g - omega_true, rcond=None)
        scale, scale_se = 1.0, math.nan
    err = omega_g - scale * omega_true
    curve, noise = _allan(t_s, err)
    white = white_equivalent(err - H @ bias, rate)
    notes.append(f"bias piecewise linear, knots every {knots[1] - knots[0]:.1f} s")
    short = _short_record_note(curve, noise)
    return GyroFit(
        "truth", rate, scale, scale_se, knots, np.asarray(bias), float(bias[0]),
        float(np.mean(H @ bias)), curve, noise, white, tuple(notes + short),
        noise is not None and not short,
    )  # fmt: skip


def _scale_constant_bias(omega_g: np.ndarray, omega_true: np.ndarray) -> float:
    """Scale of omega_g = scale * omega_true + b (b constant), least squares."""
    A = np.column_stack([omega_true, np.ones_like(omega_true)])
    return float(np.linalg.lstsq(A, omega_g, rcond=None)[0][0])


def still_segments(
    t_enc_s: np.ndarray, still: np.ndarray, min_s: float = 5.0, trim_s: float = 0.5
) -> list[tuple[float, float]]:
    """(start, end) [s] of the encoder's standstill stretches lasting >= ``min_s`` after
    trimming ``trim_s`` at each end (the robot may still settle there)."""
    out = []
    i, n = 0, still.size
    while i < n:
        if not still[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and still[j + 1]:
            j += 1
        a, b = t_enc_s[i] + trim_s, t_enc_s[j] - trim_s
        if b - a >= min_s:
            out.append((float(a), float(b)))
        i = j + 1
    return out


def fit_gyro_standstill(
    t_s: np.ndarray, omega_g: np.ndarray, segments: list[tuple[float, float]]
) -> GyroFit:
    """Gyro at rest (truth omega = 0): the bias per stretch (at its mid time), the
    Allan curve and terms of the longest stretch; scale not identified (NaN)."""
    if not segments:
        raise ValueError("gyro: no standstill stretch of at least 5 s in the encoder stream")
    mids, biases = [], []
    for a, b in segments:
        m = (t_s >= a) & (t_s <= b)
        mids.append(0.5 * (a + b))
        biases.append(float(np.mean(omega_g[m])))
    a, b = max(segments, key=lambda s: s[1] - s[0])
    m = (t_s >= a) & (t_s <= b)
    curve, noise = _allan(t_s[m], omega_g[m])
    rate = 1.0 / float(np.median(np.diff(t_s)))
    short = tuple(_short_record_note(curve, noise))
    white = white_equivalent(omega_g[m] - np.mean(omega_g[m]), rate)
    notes = (
        f"standstill: {len(segments)} stretches, {sum(s[1] - s[0] for s in segments):.0f} s; "
        f"Allan deviation of the longest ({b - a:.0f} s)",
        "scale not identified: the truth has no heading",
        *short,
    )
    return GyroFit(
        "standstill", rate, math.nan, math.nan, np.asarray(mids), np.asarray(biases),
        biases[0], float(np.mean(biases)), curve, noise, white, notes,
        noise is not None and not short,
    )  # fmt: skip


@dataclass(frozen=True)
class GpsScaleFit:
    """Encoder speed scale from GPS: |chord_gps| = scale * |chord_encoder| over
    ``n`` windows of ``window_s``, least squares through 0, ``scale_se`` its error."""

    scale: float
    scale_se: float
    n: int
    window_s: float


def gps_speed_scale(
    t_gps_s: np.ndarray,
    xy_gps_m: np.ndarray,
    var_gps_m2: np.ndarray,
    t_enc_s: np.ndarray,
    v_enc_mps: np.ndarray,
    heading_rad: np.ndarray,
    window_s: float = 20.0,
    min_chord_m: float = 3.0,
) -> GpsScaleFit:
    """:class:`GpsScaleFit` of windows [t, t + window_s] that start and end within 1 s
    of a fix; the encoder chord integrates v along ``heading_rad`` (the gyro's, at
    the encoder stamps); windows whose encoder chord is below ``min_chord_m`` are
    left out (the GPS error would dominate them). ``var_gps_m2`` (N,): each fix's
    var_x + var_y (NaN: not given); where given, the GPS chord is debiased,
    sqrt(|chord|^2 - var_start - var_end) (noise lengthens a chord on average)."""
    dt = np.diff(t_enc_s, prepend=t_enc_s[0])
    px = np.cumsum(v_enc_mps * dt * np.cos(heading_rad))
    py = np.cumsum(v_enc_mps * dt * np.sin(heading_rad))
    g, e = [], []
    t = float(max(t_gps_s[0], t_enc_s[0]))
    while t + window_s <= min(t_gps_s[-1], t_enc_s[-1]):
        ends = np.array([t, t + window_s])
        near = np.min(np.abs(t_gps_s[None, :] - ends[:, None]), axis=1)
        if np.all(near <= 1.0):
            gx, gy = (
                np.interp(ends, t_gps_s, xy_gps_m[:, 0]),
                np.interp(ends, t_gps_s, xy_gps_m[:, 1]),
            )
            ex, ey = np.interp(ends, t_enc_s, px), np.interp(ends, t_enc_s, py)
            ce = math.hypot(ex[1] - ex[0], ey[1] - ey[0])
            var = np.interp(ends, t_gps_s, var_gps_m2).sum()
            cg2 = (gx[1] - gx[0]) ** 2 + (gy[1] - gy[0]) ** 2
            if ce >= min_chord_m:
                g.append(math.sqrt(max(cg2 - var, 0.0)) if math.isfinite(var) else math.sqrt(cg2))
                e.append(ce)
        t += window_s
    if len(e) < 3:
        raise ValueError(
            f"gps: {len(e)} windows of {window_s:g} s with >= {min_chord_m:g} m driven"
        )
    coef, se, _ = _lstsq_se(np.asarray(e)[:, None], np.asarray(g))
    return GpsScaleFit(float(coef[0]), float(se[0]), len(e), window_s)
