"""GTSAM sliding-window smoother back-end (the only package that imports gtsam).

``graphnav.config`` imports ``graphnav.config.smoother``, so this package imports
nothing heavy (no gtsam, no config) at import time: ``build_smoother`` and ``Smoother``
load gtsam on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from graphnav.config import Config
    from graphnav.core.calibration import Calibration
    from graphnav.estimators.noise import SensorModel
    from graphnav.estimators.smoother.smoother import Smoother

__all__ = ["Smoother", "build_smoother"]


def build_smoother(
    cfg: Config, calibration: Calibration | None = None, model: SensorModel | None = None
) -> Smoother:
    """The smoother configured by ``cfg`` ([estimator.smoother]), told the calibrated
    copy ``calibration`` (default: ``graphnav.core.calibration.default_calibration(cfg)``)
    and the sensor model ``model`` (default: resolved from ``cfg``, as the EKF's)."""
    from graphnav.estimators.smoother.smoother import Smoother

    return Smoother(cfg, calibration, model)


def __getattr__(name: str) -> Any:
    if name == "Smoother":
        from graphnav.estimators.smoother.smoother import Smoother

        return Smoother
    raise AttributeError(f"module 'graphnav.estimators.smoother' has no attribute {name!r}")
