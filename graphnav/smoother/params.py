"""[estimator.smoother] config section: structural settings of the smoother only."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class SmootherParams:
    kind: Literal["incremental", "batch"] = "incremental"
    lag_s: float = field(default=2.0, metadata={"gt": 0.0})
    keyframe_rate_hz: float = field(default=30.0, metadata={"gt": 0.0})
    relinearize_threshold: float = field(default=0.01, metadata={"gt": 0.0})
    relinearize_skip: int = field(default=1, metadata={"ge": 1})
    robust_kernel: Literal["none", "huber", "cauchy"] = "none"
    robust_k: float = field(default=1.345, metadata={"gt": 0.0})
