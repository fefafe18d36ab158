"""Fault injection: the ``[[faults]]`` catalogue applied to a closed-loop run.

Most faults are filters on the sample stream between :meth:`World.advance` and the
estimator (like the camera blackouts of ``world.camera_blackouts_s``); the kidnap moves
the true pose (:meth:`World.displace`); the depth prior changes what the estimators
are told (:func:`estimator_config`). The pipeline calls, per control tick:

1. :meth:`FaultInjector.before_advance` (world-level faults: the kidnap);
2. :meth:`FaultInjector.sensor_stage` on the samples of the tick, before the vision
   front-end: image faults on :class:`CameraFrame` (or, in ``vision.mode = "ideal"``,
   their effect on the :class:`VisionSample`), gyro and encoder faults, dropped frames
   and the sample faults on the encoder and gyro streams; bursts hold samples back;
3. :meth:`FaultInjector.vision_stage` on each VisionSample the front-end produced:
   the wrong homography and the sample faults (NaN/inf, duplicates, stamps) on vision.

Ground truth is never faulted (it is the evaluation's reference). Randomness (the
dropped frames) comes from the stream ``"faults.<index>"`` of the run seed.

Simplifications, stated where they matter: the kidnap is instantaneous and the gyro
sees no rate during it (a worst case: a real push over ~1 s shows in the gyro); a
frozen camera in ideal mode repeats the last pose with zero velocity (what the
front-end reports for identical images).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from graphnav.config import Config
from graphnav.config.faults import FaultSpec
from graphnav.core.measurements import (
    CameraFrame,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    VisionSample,
    wrap_angle,
)
from graphnav.sim.sensors import twist_from_ticks
from graphnav.sim.streams import stream_rng

__all__ = [
    "estimator_config",
    "FaultInjector",
]

# Float fields the NaN/inf fault cycles through, per stream (integer fields stay
# integers: a counter cannot hold NaN).
_FLOAT_FIELDS = {
    EncoderSample: ("t_s", "dt_s", "v_mps", "omega_radps"),
    GyroSample: ("t_s", "omega_radps"),
    VisionSample: (
        "t_s",
        "anchor_t_s",
        "rel_x_over_d",
        "rel_y_over_d",
        "rel_theta_rad",
        "world_x_over_d",
        "world_y_over_d",
        "world_theta_rad",
        "omega_radps",
        "v_over_d_per_s",
        "vy_over_d_per_s",
    ),
}
_BAD_VALUES = (math.nan, math.inf, -math.inf)
_SAMPLE_KINDS = ("samples_nan_inf", "samples_duplicated", "samples_backwards", "samples_clock_jump")


def estimator_config(cfg: Config) -> Config:
    """The config the estimators are built from: ``depth_prior`` faults make them
    estimate d* from a prior ``depth_factor`` x the true d* (the other faults leave
    ``cfg`` unchanged)."""
    from graphnav import config as config_mod

    for f in cfg.faults:
        if f.kind == "depth_prior":
            cfg = config_mod.override(cfg, "estimator.depth.estimate", True)
            cfg = config_mod.override(
                cfg, "estimator.depth.initial_m", f.depth_factor * cfg.world.d_star_m
            )
    return cfg


class FaultInjector:
    """Applies ``faults`` to one run; see the module docstring."""

    def __init__(self, faults: Sequence[FaultSpec], cfg: Config, seed: int) -> None:
        self.faults = tuple(faults)
        self._cfg = cfg
        self._ideal = cfg.vision.mode == "ideal"
        self._rngs = [stream_rng(seed, f"faults.{i}") for i in range(len(self.faults))]
        self._counters = [0] * len(self.faults)
        self._kidnapped = [False] * len(self.faults)
        self._last_image: np.ndarray | None = None
        self._frozen_image: list[np.ndarray | None] = [None] * len(self.faults)
        self._last_vision: VisionSample | None = None
        self._frozen_vision: list[VisionSample | None] = [None] * len(self.faults)
        self._burst: list = []
        # Encoder counter state: offsets added to the true counters, and the last
        # reported counters (for the driver's tick differences).
        self._tick_offset = [0, 0]
        self._slip_extra = [0.0, 0.0]
        self._last_true_ticks = (0, 0)
        self._last_reported = (0, 0)
        self._reset_done = [False] * len(self.faults)
        self.events: list[tuple[float, str]] = []
        self._announced: set[tuple[int, str]] = set()

    @property
    def enabled(self) -> bool:
        return bool(self.faults)

    # ------------------------------------------------------------------ world level
    def before_advance(self, world, t_k: float) -> None:
        """Kidnap faults whose onset falls in (t_prev, t_k]: displace the true pose."""
        for i, f in enumerate(self.faults):
            if f.kind == "kidnap" and not self._kidnapped[i] and t_k >= f.onset_s:
                world.displace(f.kidnap_dx_m, f.kidnap_dy_m, f.kidnap_dtheta_rad)
                self._kidnapped[i] = True
                self.events.append((t_k, f"fault {f.label}: robot displaced (wheels locked)"))

    # ------------------------------------------------------------------ sensor stage
    def sensor_stage(self, samples: Sequence) -> list:
        """The samples of one tick after the pre-front-end faults (see module doc)."""
        if not self.faults:
            return list(samples)
        out: list = []
        for s in samples:
            self._announce(s.t_s)
            if isinstance(s, GroundTruthSample):
                out.append(s)
                continue
            faulted = self._sensor_one(s)
            for fs in faulted:
                if isinstance(fs, EncoderSample | GyroSample):
                    out.extend(self._sample_faults(fs))
                else:
                    out.append(fs)
        return self._bursts(out)

    def flush(self) -> list:
        """Samples still held back by a burst (at the end of the run)."""
        held, self._burst = self._burst, []
        return held

    def _sensor_one(self, s) -> list:
        if isinstance(s, CameraFrame):
            return self._camera(s)
        if isinstance(s, VisionSample):  # ideal vision
            return self._ideal_vision(s)
        if isinstance(s, GyroSample):
            return [self._gyro(s)]
        if isinstance(s, EncoderSample):
            return [self._encoder(s)]
        return [s]

    def _camera(self, frame: CameraFrame) -> list:
        image = frame.image
        for i, f in enumerate(self.faults):
            if not f.active(frame.t_s):
                if f.kind == "vision_frozen":
                    self._frozen_image[i] = None
                continue
            if f.kind == "vision_drop" and self._rngs[i].random() < f.drop_fraction:
                return []
            if f.kind == "vision_blackout":
                image = np.zeros_like(image)
            elif f.kind == "vision_textureless":
                image = np.full_like(image, f.textureless_grey)
            elif f.kind == "vision_lights":
                image = np.clip(np.rint(image.astype(np.float32) * f.lights_gain), 0, 255).astype(
                    image.dtype
                )
            elif f.kind == "vision_frozen":
                if self._frozen_image[i] is None:
                    self._frozen_image[i] = (
                        self._last_image if self._last_image is not None else image
                    )
                image = self._frozen_image[i]
        if image is frame.image:
            self._last_image = frame.image
            return [frame]
        return [CameraFrame(frame.t_s, frame.index, image)]

    def _ideal_vision(self, vs: VisionSample) -> list:
        out = vs
        for i, f in enumerate(self.faults):
            if not f.active(vs.t_s):
                if f.kind == "vision_frozen":
                    self._frozen_vision[i] = None
                continue
            if f.kind == "vision_drop" and self._rngs[i].random() < f.drop_fraction:
                return []
            if f.kind in ("vision_blackout", "vision_textureless", "vision_lights"):
                out = dataclasses.replace(
                    out, pose_valid=False, velocity_valid=False, reason=f.kind, n_features=0
                )
            elif f.kind == "vision_frozen":
                if self._frozen_vision[i] is None:
                    self._frozen_vision[i] = self._last_vision or vs
                out = dataclasses.replace(
                    self._frozen_vision[i],
                    t_s=vs.t_s,
                    chain_event=False,
                    omega_radps=0.0,
                    v_over_d_per_s=0.0,
                    vy_over_d_per_s=0.0,
                )
        if out is vs:
            self._last_vision = vs
        return [out]

    def _gyro(self, s: GyroSample) -> GyroSample:
        w = s.omega_radps
        for f in self.faults:
            if not f.active(s.t_s):
                continue
            if f.kind == "gyro_bias_step":
                w = w + f.bias_step_radps
            elif f.kind == "gyro_saturation":
                w = min(max(w, -f.saturation_radps), f.saturation_radps)
            elif f.kind == "gyro_spike":
                w = w + f.spike_radps
        return s if w == s.omega_radps else GyroSample(s.t_s, w)

    def _encoder(self, s: EncoderSample) -> EncoderSample:
        d_left = s.ticks_left - self._last_true_ticks[0]
        d_right = s.ticks_right - self._last_true_ticks[1]
        self._last_true_ticks = (s.ticks_left, s.ticks_right)
        changed = False
        for i, f in enumerate(self.faults):
            if f.kind == "encoder_reset" and not self._reset_done[i] and s.t_s >= f.onset_s:
                # The counters restart from 0: from now on they report true - offset.
                # (the counter read 0 at the previous sample: it now reports this
                # interval's ticks, and the driver's difference jumps by -counter).
                self._tick_offset = [
                    -(s.ticks_left - d_left) - int(round(self._slip_extra[0])),
                    -(s.ticks_right - d_right) - int(round(self._slip_extra[1])),
                ]
                self._reset_done[i] = True
                changed = True
            elif f.kind == "wheel_slip" and f.active(s.t_s):
                self._slip_extra[0] += d_left * f.slip_fraction
                changed = True
        if not changed and self._tick_offset == [0, 0] and self._slip_extra == [0.0, 0.0]:
            self._last_reported = (s.ticks_left, s.ticks_right)
            return s
        left = s.ticks_left + self._tick_offset[0] + int(round(self._slip_extra[0]))
        right = s.ticks_right + self._tick_offset[1] + int(round(self._slip_extra[1]))
        r, enc = self._cfg.robot, self._cfg.sensors.encoder
        v, w = twist_from_ticks(
            left - self._last_reported[0],
            right - self._last_reported[1],
            s.dt_s,
            r.wheel_radius_m,
            r.axle_track_m,
            enc.ticks_per_rev,
        )
        self._last_reported = (left, right)
        return EncoderSample(s.t_s, left, right, s.dt_s, v, w)

    # ------------------------------------------------------------------ vision stage
    def vision_stage(self, vs: VisionSample) -> list[VisionSample]:
        """A front-end VisionSample after the post-front-end faults (0, 1 or 2 samples)."""
        if not self.faults:
            return [vs]
        self._announce(vs.t_s)
        out = vs
        for i, f in enumerate(self.faults):
            if f.kind != "vision_wrong_homography" or not f.active(vs.t_s) or not vs.pose_valid:
                continue
            self._counters[i] += 1
            if self._counters[i] % f.every_n == 0:
                out = dataclasses.replace(
                    out,
                    rel_x_over_d=out.rel_x_over_d + f.wrong_offset_over_d,
                    rel_theta_rad=wrap_angle(out.rel_theta_rad + f.wrong_theta_rad),
                    world_x_over_d=out.world_x_over_d + f.wrong_offset_over_d,
                    world_theta_rad=wrap_angle(out.world_theta_rad + f.wrong_theta_rad),
                )
        return self._sample_faults(out)

    # ------------------------------------------------------------------ sample faults
    def _sample_faults(self, s) -> list:
        out = [s]
        for i, f in enumerate(self.faults):
            if f.kind not in _SAMPLE_KINDS or not f.active(s.t_s):
                continue
            if f.kind == "samples_duplicated":
                out = [x for x in out for _ in (0, 1)]
            elif f.kind == "samples_clock_jump":
                out = [dataclasses.replace(x, t_s=x.t_s + f.clock_jump_s) for x in out]
            else:
                self._counters[i] += 1
                n = self._counters[i]
                if n % f.every_n:
                    continue
                if f.kind == "samples_backwards":
                    out = [dataclasses.replace(x, t_s=x.t_s - f.backwards_s) for x in out]
                else:  # samples_nan_inf: cycle through fields and bad values
                    fields = _FLOAT_FIELDS[type(s)]
                    k = n // f.every_n
                    name = fields[k % len(fields)]
                    bad = _BAD_VALUES[(k // len(fields)) % len(_BAD_VALUES)]
                    out = [dataclasses.replace(x, **{name: bad}) for x in out]
        return out

    def _bursts(self, samples: list) -> list:
        bursts = [f for f in self.faults if f.kind == "samples_burst"]
        if not bursts:
            return samples
        out: list = []
        for s in samples:
            f = next((b for b in bursts if b.active(s.t_s)), None)
            if f is None or isinstance(s, GroundTruthSample):
                if self._burst and not isinstance(s, GroundTruthSample):
                    out.extend(self.flush())  # the window ended: release what is held
                out.append(s)
                continue
            self._burst.append(s)
            if len(self._burst) >= f.burst_size:
                out.extend(self.flush())
        return out

    def _announce(self, t_s: float) -> None:
        if not math.isfinite(t_s):
            return
        for i, f in enumerate(self.faults):
            for what, t in (("onset", f.onset_s), ("end", f.end_s)):
                if t_s >= t and (i, what) not in self._announced:
                    self._announced.add((i, what))
                    self.events.append((t, f"fault {f.label}: {what}"))

    def drain_events(self) -> list[tuple[float, str]]:
        """Events (t_s, text) since the last call (fault onsets and ends, the kidnap)."""
        ev, self.events = self.events, []
        return ev
