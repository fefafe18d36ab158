"""Truth and calibration, split: the one place the calibrated copy is drawn.

The simulator renders and samples from the TRUE parameters ([sensors.camera],
[sensors.encoder], [sensors.gyro], [robot], [world]); the front-end and every
estimator are built from the :class:`~graphnav.core.calibration.Calibration` that
:func:`calibrated_copy` returns. No module outside ``graphnav/sim/`` reads a true
calibration parameter (tests/sim/test_calibration.py greps for it).

For each parameter p of :data:`~graphnav.core.calibration.SCALAR_NAMES`:

    p_cal = [calibration.value].<name>                   if set explicitly,
            p_base + std * n,  n ~ N(0, 1)               otherwise,

n drawn from ``stream_rng(run.seed, "calibration.<name>")`` (one draw per parameter),
std from [calibration] (relative stds times p_base). The wheel radii are drawn jointly
(a common scale and a differential error), and so are the radial distortion
coefficients k1, k2, k3 (``distortion_radial_corr``). p_base is the truth, except for
the odometry and the gyro scale, whose base ``calibration.odometry_from`` /
``gyro_scale_from`` chooses: "nominal" (the spec sheet's values, an uncalibrated robot)
or "truth" (a calibration measured them, leaving the configured std). The true time
offsets are the timing model's ``time_offset_s`` of each sensor section (0 when
absent). Why these models: docs/design/estimators.md "The calibrated copy".
"""

from __future__ import annotations

import math

import numpy as np

from graphnav.config import Config
from graphnav.core.calibration import (
    DISTORTION_NAMES,
    SCALAR_NAMES,
    Calibration,
    CalibrationSource,
    assemble,
    set_calibration_source,
)
from graphnav.sim.streams import stream_rng

__all__ = ["calibrated_copy", "calibration_report", "true_calibration", "true_values"]


def _true_time_offset(section: object) -> float:
    # The timing model's true clock offset of a stream; absent = 0 (no offset modelled).
    return float(getattr(section, "time_offset_s", 0.0))


def true_values(cfg: Config) -> dict[str, float]:
    """The TRUE value of every parameter of :data:`SCALAR_NAMES`."""
    cam, enc, gyro, rob = cfg.sensors.camera, cfg.sensors.encoder, cfg.sensors.gyro, cfg.robot
    out = {
        "fx_px": cam.fx_px,
        "fy_px": cam.fy_px,
        "cx_px": cam.cx_px,
        "cy_px": cam.cy_px,
        **{name: getattr(cam, name) for name in DISTORTION_NAMES},
        "mount_roll_rad": cam.mount_roll_rad,
        "mount_pitch_rad": cam.mount_pitch_rad,
        "mount_yaw_rad": cam.mount_yaw_rad,
        "lever_arm_x_m": cam.lever_arm_x_m,
        "lever_arm_y_m": cam.lever_arm_y_m,
        "wheel_radius_left_m": rob.wheel_radius_m * (1.0 + enc.wheel_radius_error_left),
        "wheel_radius_right_m": rob.wheel_radius_m * (1.0 + enc.wheel_radius_error_right),
        "axle_track_m": rob.axle_track_m * (1.0 + enc.axle_track_error),
        "gyro_scale": 1.0 + gyro.scale_factor_error,
        "d_star_m": cfg.world.d_star_m,
        "camera_time_offset_s": _true_time_offset(cam),
        "encoder_time_offset_s": _true_time_offset(enc),
        "gyro_time_offset_s": _true_time_offset(gyro),
    }
    return {k: float(v) for k, v in out.items()}


def _bases_and_stds(cfg: Config) -> dict[str, tuple[float, float]]:
    """(base, absolute std) of each parameter of the calibrated copy."""
    c, truth = cfg.calibration, true_values(cfg)
    base = dict(truth)
    if c.odometry_from == "nominal":
        base["wheel_radius_left_m"] = base["wheel_radius_right_m"] = cfg.robot.wheel_radius_m
        base["axle_track_m"] = cfg.robot.axle_track_m
    if c.gyro_scale_from == "nominal":
        base["gyro_scale"] = 1.0
    std = {
        "fx_px": c.fx_rel_std * base["fx_px"],
        "fy_px": c.fy_rel_std * base["fy_px"],
        "cx_px": c.cx_std_px,
        "cy_px": c.cy_std_px,
        "distortion_k1": c.distortion_k1_std,
        "distortion_k2": c.distortion_k2_std,
        "distortion_p1": c.distortion_p1_std,
        "distortion_p2": c.distortion_p2_std,
        "distortion_k3": c.distortion_k3_std,
        "mount_roll_rad": c.mount_tilt_std_rad,
        "mount_pitch_rad": c.mount_tilt_std_rad,
        "mount_yaw_rad": c.mount_yaw_std_rad,
        "lever_arm_x_m": c.lever_arm_std_m,
        "lever_arm_y_m": c.lever_arm_std_m,
        "wheel_radius_left_m": 0.0,  # drawn jointly by _wheel_radii
        "wheel_radius_right_m": 0.0,
        "axle_track_m": c.axle_track_rel_std * base["axle_track_m"],
        "gyro_scale": c.gyro_scale_rel_std * base["gyro_scale"],
        "d_star_m": c.d_star_std_m,
        "camera_time_offset_s": c.camera_time_offset_std_s,
        "encoder_time_offset_s": c.encoder_time_offset_std_s,
        "gyro_time_offset_s": c.gyro_time_offset_std_s,
    }
    return {name: (base[name], std[name]) for name in SCALAR_NAMES}


_RADIAL = ("distortion_k1", "distortion_k2", "distortion_k3")


def _radial_distortion(cfg: Config, seed: int) -> dict[str, float]:
    """Calibrated k1, k2, k3: truth + D L z, z_i from "calibration.distortion_k<i>",
    L the Cholesky factor of [calibration] distortion_radial_corr, D = diag(stds)."""
    c = cfg.calibration
    bases = _bases_and_stds(cfg)
    std = np.array([bases[n][1] for n in _RADIAL])
    base = np.array([bases[n][0] for n in _RADIAL])
    if not np.any(std > 0.0):
        return dict(zip(_RADIAL, base.tolist(), strict=True))
    c12, c13, c23 = c.distortion_radial_corr
    L = np.linalg.cholesky(np.array([[1.0, c12, c13], [c12, 1.0, c23], [c13, c23, 1.0]]))
    z = np.array([float(stream_rng(seed, f"calibration.{n}").standard_normal()) for n in _RADIAL])
    return dict(zip(_RADIAL, (base + std * (L @ z)).tolist(), strict=True))


def _wheel_radii(cfg: Config, seed: int) -> tuple[float, float]:
    """Calibrated (left, right) radii: base (1 + s n_s -+ d n_d / 2), a common scale
    error s n_s and a differential one d n_d (streams "calibration.wheel_scale",
    "calibration.wheel_diff")."""
    c = cfg.calibration
    bases = _bases_and_stds(cfg)
    base_l, base_r = bases["wheel_radius_left_m"][0], bases["wheel_radius_right_m"][0]
    scale = diff = 0.0
    if c.wheel_radius_rel_std > 0.0:
        scale = c.wheel_radius_rel_std * float(
            stream_rng(seed, "calibration.wheel_scale").standard_normal()
        )
    if c.wheel_radius_diff_rel_std > 0.0:
        diff = c.wheel_radius_diff_rel_std * float(
            stream_rng(seed, "calibration.wheel_diff").standard_normal()
        )
    if scale == 0.0 and diff == 0.0:
        return base_l, base_r
    return base_l * (1.0 + scale - 0.5 * diff), base_r * (1.0 + scale + 0.5 * diff)


def true_calibration(cfg: Config) -> Calibration:
    """The truth, in the form of a :class:`Calibration` (for reports and tests)."""
    return assemble(true_values(cfg))


def calibrated_copy(cfg: Config, seed: int | None = None) -> Calibration:
    """What the front-end and the estimators are told; see the module docstring."""
    seed = cfg.run.seed if seed is None else int(seed)
    explicit = cfg.calibration.value
    values: dict[str, float] = {}
    for name, (base, std) in _bases_and_stds(cfg).items():
        set_value = getattr(explicit, name)
        if set_value is not None:
            values[name] = float(set_value)
        elif std > 0.0:
            n = float(stream_rng(seed, f"calibration.{name}").standard_normal())
            values[name] = base + std * n
        else:
            values[name] = base
    for name, value in _radial_distortion(cfg, seed).items():
        if getattr(explicit, name) is None:
            values[name] = value
    left, right = _wheel_radii(cfg, seed)
    for name, value in (("wheel_radius_left_m", left), ("wheel_radius_right_m", right)):
        if getattr(explicit, name) is None:
            values[name] = value
    for name in ("fx_px", "fy_px", "wheel_radius_left_m", "wheel_radius_right_m",
                 "axle_track_m", "gyro_scale", "d_star_m"):  # fmt: skip
        if not (values[name] > 0.0 and math.isfinite(values[name])):
            raise ValueError(f"calibration: calibrated {name} = {values[name]!r} is not positive")
    return assemble(values)


def calibration_report(cfg: Config, seed: int | None = None) -> dict[str, dict[str, float]]:
    """{"truth": ..., "calibrated": ..., "error": calibrated - truth} by parameter name,
    for meta.json / metrics.json."""
    truth = true_calibration(cfg).to_dict()
    cal = calibrated_copy(cfg, seed).to_dict()
    return {
        "truth": truth,
        "calibrated": cal,
        "error": {k: cal[k] - truth[k] for k in truth},
    }


# The estimators are built from a config alone with these (graphnav.core.calibration).
set_calibration_source(CalibrationSource(calibrated_copy, true_calibration))
