"""The EKF back-end: a graphnav Config -> the paper's EKF with graphnav's extensions.

Every field of ``EkfNoise``, ``EkfOptions`` and ``EkfExtensions`` is taken by its name
from the config section that holds it (:func:`fields_by_name`), so each figure and each
default has one home:

* [sensors.encoder]: delta_v, delta_omega, v_std_floor_mps, omega_std_floor_radps (16);
  [vision]: the sigma_* of the vision rows; [estimator.ekf]: the rest.
* Derived: the gyro's per-sample std = noise_density * sqrt(rate_hz); the bias
  random-walk intensity q_bias = bias_rw_density**2 (unless ekf.bias_q_from_gyro =
  false); the depth from [estimator.depth] (estimate, initial_m, initial_std_m) or,
  known, the CALIBRATED d*; a gate threshold of 0 (off) -> inf; the stamp offsets of
  the calibrated copy when ekf.correct_time_offsets.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ekf_reference.params import EkfNoise, EkfOptions
from graphnav.config import Config
from graphnav.core.calibration import Calibration, default_calibration, vision_time_offset_s
from graphnav.estimators.ekf_extensions import EkfExtensions, GraphnavEkf

__all__ = [
    "build_ekf",
    "ekf_extensions_from_config",
    "ekf_noise_from_config",
    "ekf_options_from_config",
    "fields_by_name",
]


def fields_by_name(cls: type, sources: tuple[object, ...], **derived: Any) -> Any:
    """An instance of the dataclass ``cls`` whose fields are ``derived`` where given,
    else the attribute of that name of the one section in ``sources`` that has it, else
    the field's default. TypeError when a field is in more than one section (the
    mapping must not depend on their order) or, without a default, in none."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name in derived:
            values[f.name] = derived[f.name]
            continue
        found = [s for s in sources if hasattr(s, f.name)]
        if len(found) > 1:
            raise TypeError(f"{cls.__name__}.{f.name}: in more than one config section")
        if found:
            values[f.name] = getattr(found[0], f.name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: in no config section")
    return cls(**values)


def ekf_noise_from_config(cfg: Config) -> EkfNoise:
    """The EKF's noise figures from the shared config sections."""
    gyro, ekf = cfg.sensors.gyro, cfg.estimator.ekf
    q_bias = gyro.bias_rw_density_radps_sqrts**2 if ekf.bias_q_from_gyro else ekf.q_bias
    # A zero-noise gyro config would make R singular; keep a tiny floor.
    gyro_std = max(gyro.noise_density_radps_sqrthz * math.sqrt(gyro.rate_hz), 1e-6)
    return fields_by_name(
        EkfNoise,
        (cfg.sensors.encoder, cfg.vision, ekf),
        gyro_std_radps=gyro_std,
        q_bias=max(q_bias, 1e-15),
    )


def ekf_options_from_config(cfg: Config, calibration: Calibration | None = None) -> EkfOptions:
    """The EKF's structural options from [estimator.ekf] and [estimator.depth]; the
    known d* from ``calibration`` (default: ``default_calibration(cfg)``)."""
    dep = cfg.estimator.depth
    calib = default_calibration(cfg) if calibration is None else calibration
    return fields_by_name(
        EkfOptions,
        (cfg.estimator.ekf,),
        estimate_depth=dep.estimate,
        d_star_m=dep.initial_m if dep.estimate else calib.d_star_m,
        d_star_std_m=dep.initial_std_m,
    )


def ekf_extensions_from_config(
    cfg: Config, calibration: Calibration | None = None
) -> EkfExtensions:
    """History, stamp offsets and gates from [estimator.ekf] and [estimator], max_gap_s
    from [estimator.smoother]; the stamp offsets (gyro, encoder, vision) from
    ``calibration`` (default: ``default_calibration``)."""
    ekf = cfg.estimator.ekf
    offsets = (0.0, 0.0, 0.0)
    if ekf.correct_time_offsets:
        calib = default_calibration(cfg) if calibration is None else calibration
        offsets = (
            calib.gyro_time_offset_s,
            calib.encoder_time_offset_s,
            vision_time_offset_s(calib, cfg.estimator.vision_time_before_frame_end_s),
        )
    thresholds = {
        f.name: _threshold(getattr(ekf, f.name))
        for f in dataclasses.fields(EkfExtensions)
        if f.name.endswith("_rejection_threshold")
    }
    return fields_by_name(
        EkfExtensions,
        (ekf, cfg.estimator),
        time_offsets_s=offsets,
        max_gap_s=cfg.estimator.smoother.max_gap_s,  # one figure: both restart alike
        **thresholds,
    )


def _threshold(k_sigma: float) -> float:
    """A config gate threshold: 0 (off) -> inf, robot_localization's "off"."""
    return k_sigma if k_sigma > 0.0 else math.inf


def build_ekf(cfg: Config, calibration: Calibration | None = None) -> GraphnavEkf:
    """The paper's EKF with graphnav's extensions, from a Config and the calibrated copy
    (default: :func:`~graphnav.core.calibration.default_calibration`)."""
    calib = default_calibration(cfg) if calibration is None else calibration
    return GraphnavEkf(
        ekf_noise_from_config(cfg),
        ekf_options_from_config(cfg, calib),
        ekf_extensions_from_config(cfg, calib),
    )
