"""Back-end registry: name -> estimator factory.

``[estimator] backend = "ekf" | "smoother" | "oracle" | "deadreckoning"`` selects one;
``graphnav run --backend NAME`` overrides it. Factories import lazily so that, e.g.,
an EKF run never imports gtsam.

Every back-end is built from the CALIBRATED copy of the lab's parameters
(:class:`graphnav.core.calibration.Calibration`), never from the truth: the known
depth d* is ``calibration.d_star_m``, and a gyro scale factor other than 1 is divided
out of each gyro reading (:class:`GyroScaleCorrected`) as a robot's driver would apply
its calibrated sensitivity. The oracle is the exception by design: it reports the truth.
The EKF and the smoother are told one sensor model, resolved once per build
(:func:`graphnav.estimators.noise.resolve_sensor_model`, [estimator.noise] and
[estimator.fuse]).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from graphnav.config import Config
from graphnav.core.calibration import Calibration, calibration_source, default_calibration
from graphnav.core.errors import UserError
from graphnav.core.measurements import Estimator, GyroSample
from graphnav.estimators.noise import resolve_sensor_model

__all__ = ["BACKENDS", "GyroScaleCorrected", "build_estimator"]


def _ekf(cfg: Config, calib: Calibration) -> Estimator:
    from graphnav.estimators.ekf import build_ekf

    return build_ekf(cfg, calib, resolve_sensor_model(cfg))


def _smoother(cfg: Config, calib: Calibration) -> Estimator:
    from graphnav.estimators.smoother import build_smoother

    return build_smoother(cfg, calib, resolve_sensor_model(cfg))


def _oracle(cfg: Config, calib: Calibration) -> Estimator:
    from graphnav.estimators.baselines import OracleEstimator

    # The oracle reports the truth, its depth included (it is not an estimator).
    return OracleEstimator(calibration_source().truth(cfg).d_star_m)


def _deadreckoning(cfg: Config, calib: Calibration) -> Estimator:
    from graphnav.estimators.baselines import DeadReckoningEstimator

    return DeadReckoningEstimator(calib.d_star_m)


class GyroScaleCorrected:
    """An estimator fed gyro rates divided by the calibrated scale factor.

    Everything else is the wrapped estimator's (attributes are forwarded).
    """

    def __init__(self, inner: Estimator, gyro_scale: float) -> None:
        if not gyro_scale > 0.0:
            raise ValueError(f"gyro_scale: must be > 0, got {gyro_scale!r}")
        self._inner = inner
        self.gyro_scale = float(gyro_scale)
        self.name = inner.name

    def feed(self, sample) -> None:
        if isinstance(sample, GyroSample):
            sample = dataclasses.replace(sample, omega_radps=sample.omega_radps / self.gyro_scale)
        self._inner.feed(sample)

    def estimate(self, t_s: float | None = None):
        return self._inner.estimate(t_s)

    def smoothed(self):
        return self._inner.smoothed()

    def __getattr__(self, name: str):
        return getattr(self._inner, name)


BACKENDS: dict[str, Callable[[Config, Calibration], Estimator]] = {
    "ekf": _ekf,
    "smoother": _smoother,
    "oracle": _oracle,
    "deadreckoning": _deadreckoning,
}


def build_estimator(
    cfg: Config, name: str | None = None, *, calibration: Calibration | None = None
) -> Estimator:
    """Build the back-end ``name`` (default: ``cfg.estimator.backend``) from
    ``calibration`` (default: :func:`~graphnav.core.calibration.default_calibration`,
    the simulator's copy seeded from run.seed)."""
    name = name or cfg.estimator.backend
    calib = default_calibration(cfg) if calibration is None else calibration
    try:
        factory = BACKENDS[name]
    except KeyError:
        raise UserError(
            f"unknown back-end {name!r}; choose one of {', '.join(sorted(BACKENDS))}"
        ) from None
    estimator = factory(cfg, calib)
    if calib.gyro_scale != 1.0 and name != "oracle":
        estimator = GyroScaleCorrected(estimator, calib.gyro_scale)
    return estimator
