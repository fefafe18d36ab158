"""Self-contained sample generator for the EKF tests (no dependency on graphnav.sim).

Unicycle truth integrated at 600 Hz from a script of (duration_s, v_mps, omega_radps)
segments with white actuation noise held per 30 Hz control tick; encoders at 50 Hz
(per-wheel multiplicative slip, (2a)/(2b) with the CCW sign of erratum 1, no tick
quantisation); gyro at 100 Hz, omega + b + n with a random-walk bias; ideal vision at
30 Hz following the VisionSample semantics of the brief: relative pose since the anchor
(+ noise, units of d*), world pose = noisy anchor world pose composed with the noisy
relative pose, chain event when the robot is chain_distance_m from the anchor (the
new anchor's world pose = the chained pose at the switch frame, relative pose zero).
During a blackout the vision chain continues internally but the samples are invalid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graphnav.config import Config
from graphnav.config.sim import ScriptSegment
from graphnav.core.measurements import EncoderSample, GyroSample, VisionSample
from graphnav.sim.runner import command_at

RATE_HZ = 600  # integration; multiple of 30, 50, 100


@dataclass
class Truth:
    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    v_mps: np.ndarray
    omega_radps: np.ndarray
    bias_radps: np.ndarray

    def at(self, t_s: float) -> int:
        return int(round(t_s * RATE_HZ))


def _compose(a: tuple[float, float, float], b: tuple[float, float, float]):
    """SE(2) a * b with poses (x, y, theta)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def _between(a: tuple[float, float, float], b: tuple[float, float, float]):
    """a^-1 * b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], 2 * math.pi))


def generate(
    cfg: Config,
    seed: int,
    script: list[tuple[float, float, float]] | None = None,
    duration_s: float | None = None,
    blackout_s: tuple[float, float] | None = None,
    odometry_scale: float = 1.0,
) -> tuple[list, Truth]:
    """Samples in time order (gyro, encoder, vision at equal times in that order) and truth.

    ``odometry_scale``: systematic encoder scale error (a miscalibrated wheel radius),
    which makes dead reckoning drift during a vision blackout.
    """
    rng = np.random.default_rng(seed)
    if script is None:
        script = [(s.duration_s, s.v_mps, s.omega_radps) for s in cfg.run.script]
    total = sum(s[0] for s in script)
    duration_s = total if duration_s is None else duration_s
    n = int(round(duration_s * RATE_HZ))
    rob, enc, gyr, vis = cfg.robot, cfg.sensors.encoder, cfg.sensors.gyro, cfg.vision.ideal
    d = cfg.world.d_star_m
    dt = 1.0 / RATE_HZ
    segments = tuple(ScriptSegment(*s) for s in script)

    def command(t: float) -> tuple[float, float]:
        return command_at(segments, t)[:2]

    arr = {k: np.zeros(n + 1) for k in ("x", "y", "th", "v", "w", "b")}
    x = y = th = 0.0
    b = gyr.bias_initial_radps
    v_exec = w_exec = 0.0
    samples: list = []
    travel_l = travel_r = 0.0  # since last encoder sample
    gyro_std = gyr.noise_density_radps_sqrthz * math.sqrt(gyr.rate_hz)
    anchor_true = (0.0, 0.0, 0.0)
    anchor_world = (0.0, 0.0, 0.0)  # metres (noisy chained)
    anchor_id, anchor_t = 0, 0.0
    for k in range(n + 1):
        t = k * dt
        if k % (RATE_HZ // 30) == 0:  # control tick: executed twist with actuation noise
            vc, wc = command(t)
            v_exec = vc + (rob.actuation_v_std_mps * rng.standard_normal() if vc or wc else 0.0)
            w_exec = wc + (
                rob.actuation_omega_std_radps * rng.standard_normal() if vc or wc else 0.0
            )
        if k > 0:  # integrate the step (t - dt, t] exactly on an arc
            dth = w_exec * dt
            th_m = th + 0.5 * dth
            x += v_exec * dt * math.cos(th_m)
            y += v_exec * dt * math.sin(th_m)
            th = math.remainder(th + dth, 2 * math.pi)
            travel_l += (v_exec - 0.5 * rob.axle_track_m * w_exec) * dt
            travel_r += (v_exec + 0.5 * rob.axle_track_m * w_exec) * dt
        arr["x"][k], arr["y"][k], arr["th"][k] = x, y, th
        arr["v"][k], arr["w"][k] = v_exec, w_exec
        if k > 0 and k % (RATE_HZ // 100) == 0:
            b += gyr.bias_rw_density_radps_sqrts * math.sqrt(0.01) * rng.standard_normal()
            samples.append(GyroSample(t, w_exec + b + gyro_std * rng.standard_normal()))
        arr["b"][k] = b
        if k > 0 and k % (RATE_HZ // 50) == 0:
            dl = odometry_scale * travel_l * (1.0 + enc.slip_std * rng.standard_normal())
            dr = odometry_scale * travel_r * (1.0 + enc.slip_std * rng.standard_normal())
            travel_l = travel_r = 0.0
            samples.append(
                EncoderSample(
                    t, 0, 0, 0.02, (dl + dr) / 2 / 0.02, (dr - dl) / rob.axle_track_m / 0.02
                )
            )
        if k % (RATE_HZ // 30) == 0:
            now = (x, y, th)
            rel = _between(anchor_true, now)
            rel_n = (
                rel[0] / d + vis.rel_pos_std_over_d * rng.standard_normal(),
                rel[1] / d + vis.rel_pos_std_over_d * rng.standard_normal(),
                rel[2] + vis.rel_theta_std_rad * rng.standard_normal(),
            )
            world = _compose(anchor_world, (rel_n[0] * d, rel_n[1] * d, rel_n[2]))
            chain = math.hypot(rel[0], rel[1]) >= vis.chain_distance_m
            if chain:
                anchor_true, anchor_world = now, world
                anchor_id, anchor_t = anchor_id + 1, t
                rel_n = (0.0, 0.0, 0.0)
            om = w_exec + vis.omega_std_radps * rng.standard_normal()
            vd = v_exec / d + vis.v_std_over_d_per_s * rng.standard_normal()
            valid = not (blackout_s and blackout_s[0] <= t < blackout_s[1])
            nan = float("nan")
            samples.append(
                VisionSample(
                    t_s=t,
                    anchor_id=anchor_id,
                    anchor_t_s=anchor_t,
                    chain_event=chain,
                    rel_x_over_d=rel_n[0] if valid else nan,
                    rel_y_over_d=rel_n[1] if valid else nan,
                    rel_theta_rad=rel_n[2] if valid else nan,
                    world_x_over_d=world[0] / d if valid else nan,
                    world_y_over_d=world[1] / d if valid else nan,
                    world_theta_rad=math.remainder(world[2], 2 * math.pi) if valid else nan,
                    omega_radps=om if valid else nan,
                    v_over_d_per_s=vd if valid else nan,
                    vy_over_d_per_s=0.0,
                    pose_valid=valid,
                    velocity_valid=valid,
                    reason="" if valid else "blackout",
                    n_features=100 if valid else 0,
                )
            )
    t_arr = np.arange(n + 1) * dt
    truth = Truth(t_arr, arr["x"], arr["y"], arr["th"], arr["v"], arr["w"], arr["b"])
    return samples, truth
