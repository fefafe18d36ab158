"""GTSAM sliding-window smoother back-end (the only package that imports gtsam).

``graphnav.config`` imports ``graphnav.config.smoother``, so this package imports
nothing heavy (no gtsam, no config) at import time: ``build_smoother``, ``Smoother``,
``gtsam_version`` and ``minimal_update_step`` load gtsam on first use.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from graphnav.config import Config
    from graphnav.core.calibration import Calibration
    from graphnav.estimators.smoother.smoother import Smoother

__all__ = ["Smoother", "build_smoother", "gtsam_version", "minimal_update_step"]


def build_smoother(cfg: Config, calibration: Calibration | None = None) -> Smoother:
    """The smoother configured by ``cfg`` ([estimator.smoother] plus the shared noise
    figures) and told the calibrated copy ``calibration`` (default:
    ``graphnav.core.calibration.default_calibration(cfg)``)."""
    from graphnav.estimators.smoother.smoother import Smoother

    return Smoother(cfg, calibration)


def gtsam_version() -> str:
    """The version of the GTSAM Python package the smoother runs on (its distribution's
    version; the module's ``__version__`` when it is not installed as one)."""
    from importlib import metadata

    import gtsam

    try:
        return metadata.version("gtsam")
    except metadata.PackageNotFoundError:
        return str(getattr(gtsam, "__version__", "unknown"))


def minimal_update_step(lag_s: float, keyframe_rate_hz: float) -> Callable[[], None]:
    """:func:`graphnav.estimators.smoother.floor.minimal_update_step` (the cheapest
    fixed-lag update with this lag and keyframe rate, for the latency floor)."""
    from graphnav.estimators.smoother.floor import minimal_update_step as step

    return step(lag_s, keyframe_rate_hz)


def __getattr__(name: str) -> Any:
    if name == "Smoother":
        from graphnav.estimators.smoother.smoother import Smoother

        return Smoother
    raise AttributeError(f"module 'graphnav.estimators.smoother' has no attribute {name!r}")
