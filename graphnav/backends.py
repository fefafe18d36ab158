"""Back-end registry: name -> estimator factory.

``[estimator] backend = "ekf" | "smoother" | "oracle" | "deadreckoning"`` selects one;
``graphnav run --backend NAME`` overrides it. Factories import lazily so that, e.g.,
an EKF run never imports gtsam.
"""

from __future__ import annotations

from collections.abc import Callable

from graphnav.config import Config
from graphnav.errors import UserError
from graphnav.measurements import Estimator


def _ekf(cfg: Config) -> Estimator:
    from graphnav.backend_ekf import build_ekf

    return build_ekf(cfg)


def _smoother(cfg: Config) -> Estimator:
    from graphnav.smoother import build_smoother

    return build_smoother(cfg)


def _oracle(cfg: Config) -> Estimator:
    from graphnav.baselines import OracleEstimator

    return OracleEstimator(cfg.world.d_star_m)


def _deadreckoning(cfg: Config) -> Estimator:
    from graphnav.baselines import DeadReckoningEstimator

    return DeadReckoningEstimator(cfg.world.d_star_m)


BACKENDS: dict[str, Callable[[Config], Estimator]] = {
    "ekf": _ekf,
    "smoother": _smoother,
    "oracle": _oracle,
    "deadreckoning": _deadreckoning,
}


def build_estimator(cfg: Config, name: str | None = None) -> Estimator:
    """Build the back-end ``name`` (default: ``cfg.estimator.backend``)."""
    name = name or cfg.estimator.backend
    try:
        factory = BACKENDS[name]
    except KeyError:
        raise UserError(
            f"unknown back-end {name!r}; choose one of {', '.join(sorted(BACKENDS))}"
        ) from None
    return factory(cfg)
