"""The simulated lab: robot, sensors and camera, advanced in simulated time.

``World(cfg, seed)`` starts the robot at rest at the world origin (world frame = initial
robot pose). ``advance(until_t_s, command)`` holds the command over (t_prev, until_t_s]
and returns every sample whose stamp falls in it, sorted by (stamp, stream order: ground
truth, encoder, gyro, camera/vision), never stamped before the previous ``until_t_s``
(docs/design/simulator.md "World and time", "Random streams").

Motion: the command is saturated, actuation noise added (none while it is exactly
(0, 0)), and the twist integrated exactly (1a)-(1c) over constant-twist pieces no longer
than 1 / robot.integration_rate_hz, split at every sample time.

Samples: ground truth (no jitter, dropouts or stamp error); encoders and gyro
(graphnav.sim.sensors) with the HOST's stamp (graphnav.sim.stamps); a camera tick gives a
:class:`CameraFrame` (image from the TRUE pose and tilt; (0, 0) when ``render=False``)
or, in ``vision.mode = "ideal"``, a :class:`VisionSample`. Every camera tick (also
dropped ones) steps the tilt process: :attr:`World.camera_tilt` is the last tick's
(roll, pitch), :attr:`World.tilt_log` every tick's (index, t_s, roll_rad, pitch_rad).

Truth and calibration: the world moves and measures with the TRUE parameters and builds
the calibrated copy once (:attr:`World.calibration`, graphnav.sim.calibration, seeded from
the run seed), which the encoders' firmware conversion uses and the pipeline hands to
the front-end and the estimator. Rolling shutter or exposure: a short history of true
poses for the renderer (graphnav.sim.pose_history).
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from graphnav.config import Config
from graphnav.core.measurements import (
    CameraFrame,
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    VisionSample,
)
from graphnav.sim.calibration import calibrated_copy
from graphnav.sim.ideal_vision import IdealVision
from graphnav.sim.pose_history import PoseHistory
from graphnav.sim.render.camera import CeilingCamera
from graphnav.sim.render.tilt import TiltProcess
from graphnav.sim.sensors import EncoderModel, GyroModel
from graphnav.sim.stamps import StampModel
from graphnav.sim.streams import StreamClock, stream_rng
from graphnav.sim.unicycle import apply_limits, integrate_arc, wheel_speeds

__all__ = [
    "WorldSample",
    "STREAM_ORDER",
    "World",
]

WorldSample = GroundTruthSample | EncoderSample | GyroSample | CameraFrame | VisionSample
STREAM_ORDER = ("groundtruth", "encoder", "gyro", "camera")
# The gyro tick (bias random-walk step) is processed first so that a ground-truth
# sample at the same time reports the bias the gyro reading contains.
_PROCESS_ORDER = ("gyro", "encoder", "camera", "groundtruth")
_EMPTY_IMAGE = np.zeros((0, 0), dtype=np.uint8)


def _stamp_order(item: tuple[float, int, object]) -> tuple[float, int]:
    return item[0], item[1]


class World:
    """Closed-loop simulator; see the module docstring."""

    def __init__(self, cfg: Config, seed: int | None = None, *, render: bool = True) -> None:
        self.cfg = cfg
        self.seed = int(cfg.run.seed if seed is None else seed)
        self.render = render
        self.t_s = 0.0
        self._x = self._y = self._theta = 0.0
        self._v_exec = self._w_exec = 0.0
        s, r = cfg.sensors, cfg.robot
        self._clocks = {
            "groundtruth": StreamClock(
                s.groundtruth.rate_hz, stream_rng(self.seed, "groundtruth.timing")
            ),
            "encoder": StreamClock(
                s.encoder.rate_hz, stream_rng(self.seed, "encoder.timing"),
                s.encoder.jitter_std_s, s.encoder.dropout_prob,
            ),
            "gyro": StreamClock(
                s.gyro.rate_hz, stream_rng(self.seed, "gyro.timing"),
                s.gyro.jitter_std_s, s.gyro.dropout_prob,
            ),
            "camera": StreamClock(
                s.camera.rate_hz, stream_rng(self.seed, "camera.timing"),
                s.camera.jitter_std_s, s.camera.dropout_prob,
            ),
        }  # fmt: skip
        # The firmware converts ticks with the CALIBRATED radii and track; the wheels
        # turn with the true ones (graphnav.sim.calibration).
        calib = calibrated_copy(cfg, self.seed)
        self.calibration = calib
        self._true_axle_track_m = r.axle_track_m * (1.0 + s.encoder.axle_track_error)
        self._stamps = {
            name: StampModel(
                p.time_offset_s, p.stamp_jitter_std_s, p.rate_hz,
                stream_rng(self.seed, f"{name}.stamp"),
            )
            for name, p in (("encoder", s.encoder), ("gyro", s.gyro), ("camera", s.camera))
        }  # fmt: skip
        # Samples measured but not yet arrived: (stamp, stream order, sample).
        self._pending: list[tuple[float, int, WorldSample]] = []
        # (name, stream order, clock, stamp model or None) in processing order
        self._streams = [
            (name, STREAM_ORDER.index(name), self._clocks[name], self._stamps.get(name))
            for name in _PROCESS_ORDER
        ]
        self._clock_list = list(self._clocks.values())
        self._encoder = EncoderModel(
            s.encoder, r.wheel_radius_m, r.axle_track_m, stream_rng(self.seed, "encoder"),
            calibrated_radii_m=(calib.wheel_radius_left_m, calib.wheel_radius_right_m),
            calibrated_axle_track_m=calib.axle_track_m,
            burst_rng=stream_rng(self.seed, "encoder.slip_burst"),
        )  # fmt: skip
        self._gyro = GyroModel(s.gyro, stream_rng(self.seed, "gyro"))
        self._camera_rng = stream_rng(self.seed, "camera.pixels")
        self._tilt = TiltProcess(
            s.camera.tilt_std_rad, s.camera.tilt_tau_s, 1.0 / s.camera.rate_hz,
            stream_rng(self.seed, "camera.tilt"),
        )  # fmt: skip
        self.camera_tilt: tuple[float, float] = (0.0, 0.0)
        self.tilt_log: list[tuple[int, float, float, float]] = []
        self._act_rng = stream_rng(self.seed, "actuation")
        self._act_tick = 0
        self._act_noise = self._draw_actuation()
        self._ideal: IdealVision | None = None
        if cfg.vision.mode == "ideal":
            self._ideal = IdealVision(
                cfg.vision,
                cfg.world.d_star_m,
                cfg.world.textureless_patches,
                stream_rng(self.seed, "vision.ideal"),
            )
        self._dt_max_s = 1.0 / r.integration_rate_hz
        self._pose_history: PoseHistory | None = None
        if s.camera.readout_time_s > 0.0 or s.camera.exposure_time_s > 0.0:
            keep_s = s.camera.readout_time_s + s.camera.exposure_time_s + 0.1
            self._pose_history = PoseHistory(keep_s)
            self._pose_history.append(0.0, 0.0, 0.0, 0.0)

    @cached_property
    def camera(self) -> CeilingCamera:
        """The ceiling camera (built on first use: drawing the texture takes seconds)."""
        return CeilingCamera(
            self.cfg.world, self.cfg.sensors.camera, self.cfg.base_dir, seed=self.seed
        )

    def _draw_actuation(self) -> tuple[float, float]:
        n = self._act_rng.standard_normal(2).tolist()
        r = self.cfg.robot
        return float(n[0] * r.actuation_v_std_mps), float(n[1] * r.actuation_omega_std_radps)

    def displace(self, dx_robot_m: float, dy_robot_m: float, dtheta_rad: float) -> None:
        """Push the robot with its wheels locked (the kidnap fault, graphnav.sim.faults):
        the true pose moves by (dx, dy) in the current robot frame and turns by dtheta,
        instantly; the encoders see no travel (nothing is accumulated) and the gyro no rate."""
        c, s = math.cos(self._theta), math.sin(self._theta)
        self._x += c * dx_robot_m - s * dy_robot_m
        self._y += s * dx_robot_m + c * dy_robot_m
        self._theta = math.remainder(self._theta + dtheta_rad, 2.0 * math.pi)

    def truth(self) -> GroundTruthSample:
        """The true state now."""
        return GroundTruthSample(
            t_s=self.t_s, x_m=self._x, y_m=self._y, theta_rad=self._theta,
            v_mps=self._v_exec, omega_radps=self._w_exec, gyro_bias_radps=self._gyro.bias_radps,
        )  # fmt: skip

    def advance(self, until_t_s: float, command: ControlCommand) -> list[WorldSample]:
        """Hold ``command`` over (t_s, until_t_s]; return the samples of that interval in order."""
        if not math.isfinite(until_t_s) or until_t_s < self.t_s:
            raise ValueError(
                f"advance: until_t_s = {until_t_s!r} must be finite and >= "
                f"the current time {self.t_s!r}"
            )
        if not (math.isfinite(command.v_mps) and math.isfinite(command.omega_radps)):
            raise ValueError(f"advance: command at t={command.t_s} is not finite: {command!r}")
        r = self.cfg.robot
        v_cmd, w_cmd = apply_limits(
            command.v_mps, command.omega_radps, r.v_max_mps, r.omega_max_radps
        )
        moving = v_cmd != 0.0 or w_cmd != 0.0
        act_period = 1.0 / r.actuation_noise_rate_hz
        streams, clocks, pending = self._streams, self._clock_list, self._pending
        hist, dt_max = self._pose_history, self._dt_max_s
        encoder, track = self._encoder, self._true_axle_track_m
        # The pose in locals, written back before any stream samples it; the streams
        # are scanned only at the earliest clock event (none fires before it).
        x, y, th = self._x, self._y, self._theta
        # the wheels' travel summed here piece by piece (the encoder's own sum, in the
        # same order), handed to the encoder before it samples
        inc_l, inc_r = encoder.travel_since_tick_m
        t_s = self.t_s
        t_event = min([c.next_t_s for c in clocks])
        next_act = (self._act_tick + 1) * act_period
        while t_s < until_t_s:
            t_next = min(until_t_s, t_s + dt_max, next_act, t_event)
            if t_next < t_s:
                t_next = t_s
            if moving:
                v, w = v_cmd + self._act_noise[0], w_cmd + self._act_noise[1]
            else:
                v, w = 0.0, 0.0
            dt = t_next - t_s
            if dt > 0:
                x, y, th = integrate_arc(x, y, th, v, w, dt)
                v_left, v_right = wheel_speeds(v, w, track)
                inc_l += v_left * dt
                inc_r += v_right * dt
            t_s = t_next
            if hist is not None:
                hist.append(t_next, x, y, th)
            if t_next >= next_act:
                self._act_tick += 1
                self._act_noise = self._draw_actuation()
                next_act = (self._act_tick + 1) * act_period
            self._v_exec, self._w_exec = v, w
            if t_s >= t_event:
                self._x, self._y, self._theta = x, y, th
                self.t_s = t_s
                encoder.travel_since_tick_m = (inc_l, inc_r)
                for name, order, clock, stamps in streams:
                    while clock.next_t_s <= t_s:
                        tick, t_k, dropped = clock.pop()
                        stamp = stamps.stamp(t_k) if stamps is not None else t_k
                        sample = self._sample(name, tick, t_k, dropped, stamp)
                        if sample is not None:
                            pending.append((stamp, order, sample))
                t_event = min([c.next_t_s for c in clocks])
                inc_l, inc_r = encoder.travel_since_tick_m
        self._x, self._y, self._theta = x, y, th
        self.t_s = t_s
        encoder.travel_since_tick_m = (inc_l, inc_r)
        if not pending:
            return []
        out = [p for p in pending if p[0] <= until_t_s]
        if len(out) < len(pending):
            self._pending = [p for p in pending if p[0] > until_t_s]
        else:
            self._pending = []
        out.sort(key=_stamp_order)
        return [s for _, _, s in out]

    def _sample(
        self, name: str, tick: int, t_s: float, dropped: bool, stamp_s: float
    ) -> WorldSample | None:
        """The sample of tick ``tick`` measured at the true time ``t_s``, stamped ``stamp_s``."""
        if name == "groundtruth":
            return self.truth()
        if name == "encoder":
            return self._encoder.sample(t_s, dropped, stamp_s)
        if name == "gyro":
            return self._gyro.sample(t_s, self._w_exec, dropped, stamp_s)
        # camera tick: the tilt process steps on every tick (a function of (seed, tick))
        roll, pitch = self.camera_tilt = self._tilt.step()
        self.tilt_log.append((tick, t_s, roll, pitch))
        if dropped:
            return None
        if self._ideal is not None:
            return self._ideal.observe(
                stamp_s, self._x, self._y, self._theta, self._v_exec, self._w_exec
            )
        if self.render:
            hist = self._pose_history
            image = self.camera.render(
                self._x, self._y, self._theta, self._camera_rng, roll_rad=roll, pitch_rad=pitch,
                t_s=t_s, pose_at=hist.pose_at if hist is not None else None,
            )  # fmt: skip
        else:
            image = _EMPTY_IMAGE
        return CameraFrame(t_s=stamp_s, index=tick, image=image)
