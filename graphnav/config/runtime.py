"""The run loop's guard sections: ``[estimator.lost]`` (safe stop) and ``[estimator.gate]``
(the vision-pose consistency gate)."""

from __future__ import annotations

from dataclasses import dataclass, field

from graphnav.config.fieldmeta import meta

__all__ = ["GateParams", "LostParams"]


@dataclass(frozen=True)
class LostParams:
    """``[estimator.lost]``: when the estimator counts as lost (0 = that test off)."""

    max_position_std_m: float = field(
        default=0.0,
        metadata=meta("m", "lost when the 1-sigma position std exceeds this; 0 = off", ge=0.0),
    )
    max_consecutive_rejections: int = field(
        default=0,
        metadata=meta(
            "dimensionless", "lost after this many rejected samples in a row; 0 = off", ge=0
        ),
    )
    # A camera frame byte-identical to the previous one (a frozen driver) is reported as
    # an invalid vision sample instead of being tracked (graphnav/runtime/frame_guard.py).
    reject_repeated_frames: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "report a frame byte-identical to the previous one as an invalid vision sample",
        ),
    )


@dataclass(frozen=True)
class GateParams:
    """``[estimator.gate]``: the vision-pose consistency gate (graphnav/runtime/vision_gate.py)."""

    # NIS threshold, 0 = off. A useful value is a chi-square quantile with 3 degrees of
    # freedom, e.g. 30.7 for a false-rejection probability of 1e-6 per sample of a
    # consistent estimator.
    vision_chi2: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless",
            "NIS threshold of the vision-pose gate (chi-square, 3 dof); 0 = off",
            ge=0.0,
        ),
    )
    # Gated poses in a row after which the next pose is accepted (re-localisation);
    # 0 = never.
    reaccept_after: int = field(
        default=15,
        metadata=meta(
            "dimensionless",
            "after this many gated poses in a row the next one is accepted; 0 = never",
            ge=0,
        ),
    )
