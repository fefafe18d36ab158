"""The EKF back-end: a graphnav Config -> the paper's EKF with graphnav's extensions.

Every field of ``EkfNoise``, ``EkfOptions`` and ``EkfExtensions`` is taken by its name
from the config section that holds it (:func:`fields_by_name`), so each figure and each
default has one home:

* the sensor model (graphnav.estimators.noise, [estimator.noise]): delta_v,
  delta_omega, v_std_floor_mps, omega_std_floor_radps (16) and the sigma_* of the
  vision rows; [estimator.ekf]: the rest.
* Derived: the gyro's per-sample std = noise_density * sqrt(rate_hz) and the bias
  random-walk intensity q_bias = bias_rw_density**2, both of the sensor model; the
  bias prior of the sensor model when it sets one; the depth from [estimator.depth]
  (estimate, initial_m, initial_std_m) or, known, the CALIBRATED d*; a gate
  threshold of 0 (off) -> inf; the stamp offsets of the calibrated copy when
  ekf.correct_time_offsets. The fusion masks and the samples' own variances
  (noise_from = "message") act in the wrapper (graphnav.estimators.ekf_extensions).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ekf_reference.params import EkfNoise, EkfOptions
from graphnav.config import Config
from graphnav.core.calibration import Calibration, default_calibration, vision_time_offset_s
from graphnav.estimators.ekf_extensions import EkfExtensions, GraphnavEkf
from graphnav.estimators.noise import SensorModel, resolve_sensor_model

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


def ekf_noise_from_config(cfg: Config, model: SensorModel | None = None) -> EkfNoise:
    """The EKF's noise figures: the sensor model's (default: resolved from ``cfg``) and
    [estimator.ekf]'s process intensities."""
    m = resolve_sensor_model(cfg) if model is None else model
    # A zero-noise gyro config would make R singular; keep a tiny floor.
    gyro_std = max(m.gyro.std_radps, 1e-6)
    return fields_by_name(
        EkfNoise,
        (m.encoder, m.vision, cfg.estimator.ekf),
        gyro_std_radps=gyro_std,
        q_bias=max(m.gyro.bias_rw_q, 1e-15),
    )


def ekf_options_from_config(
    cfg: Config, calibration: Calibration | None = None, model: SensorModel | None = None
) -> EkfOptions:
    """The EKF's structural options from [estimator.ekf] and [estimator.depth]; the
    known d* from ``calibration`` (default: ``default_calibration(cfg)``); the bias
    prior from the sensor model ``model`` when it sets one."""
    dep = cfg.estimator.depth
    calib = default_calibration(cfg) if calibration is None else calibration
    m = resolve_sensor_model(cfg) if model is None else model
    prior = m.gyro.bias_prior_std_radps
    derived = {} if prior is None else {"initial_bias_std_radps": prior}
    return fields_by_name(
        EkfOptions,
        (cfg.estimator.ekf,),
        estimate_depth=dep.estimate,
        d_star_m=dep.initial_m if dep.estimate else calib.d_star_m,
        d_star_std_m=dep.initial_std_m,
        **derived,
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


def build_ekf(
    cfg: Config, calibration: Calibration | None = None, model: SensorModel | None = None
) -> GraphnavEkf:
    """The paper's EKF with graphnav's extensions, from a Config, the calibrated copy
    (default: :func:`~graphnav.core.calibration.default_calibration`) and the run's
    sensor model (default: resolved from ``cfg``)."""
    calib = default_calibration(cfg) if calibration is None else calibration
    m = resolve_sensor_model(cfg) if model is None else model
    return GraphnavEkf(
        ekf_noise_from_config(cfg, m),
        ekf_options_from_config(cfg, calib, m),
        ekf_extensions_from_config(cfg, calib),
        absolute=(cfg.estimator.orientation, cfg.estimator.zupt),
        sensors=m,
    )
