"""Scenario runs for the EKF tests: the project simulator (graphnav.sim.World, ideal
vision) when it is importable, else the self-contained generator in ekf_testgen.

Test-side perturbations (not simulator features): a vision blackout (vision samples in
[t0, t1) replaced by invalid ones with NaN fields; the chain itself continues) and an
encoder scale error (v and omega of every encoder sample multiplied by
``odometry_scale``), which makes dead reckoning drift during the blackout.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from graphnav.config import Config
from graphnav.core.measurements import (
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    StateEstimate,
    VisionSample,
)

try:
    from graphnav.sim.runner import command_at
    from graphnav.sim.world import World

    HAVE_SIM = True
except ImportError:  # the simulator is written in parallel; fall back to our generator
    HAVE_SIM = False


@dataclass
class TruthTrack:
    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    bias_radps: np.ndarray

    def interp(self, name: str, t_s: np.ndarray | float) -> np.ndarray:
        return np.interp(t_s, self.t_s, getattr(self, name))


def _run_sim(cfg: Config, seed: int) -> tuple[list, TruthTrack]:
    world = World(cfg, seed, render=False)
    samples: list = []
    gt: list[GroundTruthSample] = [world.truth()]
    step = 1.0 / cfg.sensors.camera.rate_hz
    t, k, dur = 0.0, 0, cfg.run.duration_s
    while t < dur - 1e-9:
        v, w, end = command_at(cfg.run.script, t)
        k += 1
        t_next = min(k * step, end, dur)
        if t_next <= t:
            continue
        for s in world.advance(t_next, ControlCommand(t, v, w)):
            (gt if isinstance(s, GroundTruthSample) else samples).append(s)
        t = t_next
    col = {f: np.array([getattr(g, f) for g in gt]) for f in ("t_s", "x_m", "y_m", "theta_rad")}
    bias = np.array([g.gyro_bias_radps for g in gt])
    return samples, TruthTrack(
        col["t_s"], col["x_m"], col["y_m"], np.unwrap(col["theta_rad"]), bias
    )


def _run_gen(cfg: Config, seed: int) -> tuple[list, TruthTrack]:
    from ekf_testgen import generate

    samples, tr = generate(cfg, seed, duration_s=cfg.run.duration_s)
    return samples, TruthTrack(tr.t_s, tr.x_m, tr.y_m, np.unwrap(tr.theta_rad), tr.bias_radps)


def scenario(
    cfg: Config,
    seed: int,
    blackout_s: tuple[float, float] | None = None,
    odometry_scale: float = 1.0,
) -> tuple[list, TruthTrack]:
    """Samples (time order) and the truth track of one run of cfg.run.script."""
    samples, truth = (_run_sim if HAVE_SIM else _run_gen)(cfg, seed)
    out = []
    nan = float("nan")
    for s in samples:
        if isinstance(s, EncoderSample) and odometry_scale != 1.0:
            s = dataclasses.replace(
                s, v_mps=s.v_mps * odometry_scale, omega_radps=s.omega_radps * odometry_scale
            )
        if isinstance(s, VisionSample) and blackout_s and blackout_s[0] <= s.t_s < blackout_s[1]:
            s = dataclasses.replace(
                s, pose_valid=False, velocity_valid=False, world_x_over_d=nan,
                world_y_over_d=nan, world_theta_rad=nan, omega_radps=nan, v_over_d_per_s=nan,
                reason="blackout (test)",
            )  # fmt: skip
        out.append(s)
    return out, truth


def position_errors(
    history: list[StateEstimate], truth: TruthTrack
) -> tuple[np.ndarray, np.ndarray]:
    """(times, L2 position error [m]) of filtered estimates vs interpolated truth."""
    t = np.array([e.t_s for e in history])
    ex = np.array([e.x_m for e in history]) - truth.interp("x_m", t)
    ey = np.array([e.y_m for e in history]) - truth.interp("y_m", t)
    return t, np.hypot(ex, ey)


def rms(a: np.ndarray) -> float:
    return math.sqrt(float(np.mean(np.square(a))))
