"""Test helper: drive the simulator (ideal vision) and feed a smoother; truth vs estimates."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graphnav.config import Config, from_dict
from graphnav.core.measurements import (
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    StateEstimate,
    VisionSample,
)
from graphnav.estimators.smoother import build_smoother
from graphnav.sim.runner import command_at as script_command_at
from graphnav.sim.world import World


def make_cfg(extra: dict[str, Any] | None = None, duration_s: float = 20.0) -> Config:
    """Ideal vision, a scripted drive of straight line and arcs (chain events every 0.5 m)."""
    table: dict[str, Any] = {
        "run": {
            "duration_s": duration_s,
            "seed": 3,
            "script": [
                {"duration_s": 1.0, "v_mps": 0.0, "omega_radps": 0.0},
                {"duration_s": 6.0, "v_mps": 0.2, "omega_radps": 0.0},
                {"duration_s": 6.0, "v_mps": 0.2, "omega_radps": 0.3},
                {"duration_s": 100.0, "v_mps": 0.2, "omega_radps": -0.2},
            ],
        },
        "vision": {"mode": "ideal"},
    }
    for section, values in (extra or {}).items():
        node = table
        parts = section.split(".")
        for p in parts:
            node = node.setdefault(p, {})
        node.update(values)
    return from_dict(table)


@dataclass
class RunResult:
    truth: list[GroundTruthSample] = field(default_factory=list)
    estimates: list[StateEstimate] = field(default_factory=list)  # estimate(t) at each truth t
    vision: list[VisionSample] = field(default_factory=list)
    fed: list[Any] = field(default_factory=list)  # every sample fed, in order
    smoother: Any = None


def command_at(cfg: Config, t_s: float) -> ControlCommand:
    """The scripted command at ``t_s`` (graphnav.sim.runner.command_at; (0, 0) after it)."""
    v_mps, omega_radps, _ = script_command_at(cfg.run.script, t_s)
    return ControlCommand(t_s, v_mps, omega_radps)


def run(cfg: Config, vision_filter=None, step_s: float = 1.0 / 30.0, estimator=None) -> RunResult:
    """Open-loop scripted run; ``vision_filter(sample) -> sample | None`` may edit (or,
    returning None, drop) vision samples. ``estimator``: another back-end to feed
    (default: a smoother built from ``cfg``)."""
    world = World(cfg, render=False)
    est = build_smoother(cfg) if estimator is None else estimator
    res = RunResult(smoother=est)
    n = int(round(cfg.run.duration_s / step_s))
    for i in range(n):
        t_next = (i + 1) * step_s
        for s in world.advance(t_next, command_at(cfg, i * step_s)):
            if isinstance(s, GroundTruthSample):
                res.truth.append(s)
                if getattr(est, "update_latencies_s", True):
                    res.estimates.append(est.estimate(s.t_s))
                else:
                    res.estimates.append(None)
            elif isinstance(s, EncoderSample | GyroSample):
                est.feed(s)
                res.fed.append(s)
            elif isinstance(s, VisionSample):
                if vision_filter is not None:
                    s = vision_filter(s)
                    if s is None:  # dropped frame
                        continue
                res.vision.append(s)
                est.feed(s)
                res.fed.append(s)
    return res


def l2_errors(res: RunResult, t_from_s: float = 0.0, t_to_s: float = math.inf) -> np.ndarray:
    """Position error [m] of estimate(t) vs truth at truth times in [t_from, t_to)."""
    out = []
    for g, e in zip(res.truth, res.estimates, strict=True):
        if e is not None and t_from_s <= g.t_s < t_to_s:
            out.append(math.hypot(e.x_m - g.x_m, e.y_m - g.y_m))
    return np.asarray(out)


def smoothed_l2_errors(res: RunResult) -> np.ndarray:
    """Position error [m] of smoothed() keyframes vs truth interpolated at keyframe times."""
    tt = np.array([g.t_s for g in res.truth])
    xs = np.array([g.x_m for g in res.truth])
    ys = np.array([g.y_m for g in res.truth])
    out = []
    for e in res.smoother.smoothed():
        if tt[0] <= e.t_s <= tt[-1]:
            out.append(
                math.hypot(e.x_m - np.interp(e.t_s, tt, xs), e.y_m - np.interp(e.t_s, tt, ys))
            )
    return np.asarray(out)


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a))))
