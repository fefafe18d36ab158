"""``[[faults]]`` config tables: the fault catalogue, default empty.

Each table is one fault: ``kind``, ``onset_s``, ``duration_s`` and the parameters of
that kind (every parameter has a default; a kind ignores the others). The figures
below are the catalogue's definitions of the faults (a 10 s blackout, a 0.5 deg/s bias
step, a 0.3 m / 20 deg kidnap, a 5 s clock jump, bursts of 100 samples, a depth prior
3x off, 50 % of frames dropped, a wrong homography every 10th frame); they are test
inputs, not measured sensor figures. Where a figure is not the catalogue's, the
comment beside the field says where it comes from. The kinds: :data:`FaultKind`;
docs/guide/faults.md describes each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from graphnav.config.fieldmeta import meta

__all__ = ["VISION_KINDS", "FaultKind", "FaultSpec"]

#: vision_blackout: lens covered, black frames; vision_textureless: a uniform grey
#: ceiling; vision_frozen: the driver repeats its last image; vision_lights: lights off
#: and back on; vision_drop: a fraction of the frames dropped at random;
#: vision_wrong_homography: every n-th vision sample a wrong pose, flagged valid;
#: gyro_bias_step / gyro_saturation / gyro_spike: a bias jump, readings clipped, a
#: shock added; wheel_slip: one wheel's travel reads (1 + slip_fraction) x; kidnap: the
#: robot is pushed (the true pose jumps); encoder_reset: the tick counters restart;
#: samples_nan_inf / samples_duplicated / samples_backwards / samples_clock_jump /
#: samples_burst: corrupted delivery; depth_prior: the estimators' depth prior is
#: depth_factor x the true d*.
FaultKind = Literal[
    "vision_blackout",
    "vision_textureless",
    "vision_frozen",
    "vision_lights",
    "vision_drop",
    "vision_wrong_homography",
    "gyro_bias_step",
    "gyro_saturation",
    "gyro_spike",
    "wheel_slip",
    "kidnap",
    "encoder_reset",
    "samples_nan_inf",
    "samples_duplicated",
    "samples_backwards",
    "samples_clock_jump",
    "samples_burst",
    "depth_prior",
]

VISION_KINDS = frozenset(k for k in FaultKind.__args__ if k.startswith("vision_"))  # type: ignore[attr-defined]


@dataclass(frozen=True)
class FaultSpec:
    """One fault of the catalogue: ``kind`` active over [onset_s, onset_s + duration_s).

    ``kidnap`` and ``encoder_reset`` happen once, at ``onset_s`` (duration_s is the
    window over which recovery is not yet expected, for the evaluation); ``depth_prior``
    is a start-up quantity and acts from t = 0 (onset_s only marks the evaluation window).
    """

    kind: FaultKind = field(
        default="vision_blackout",
        metadata=meta("dimensionless", "the fault (docs/guide/faults.md)"),
    )
    onset_s: float = field(default=15.0, metadata=meta("s", "time the fault starts", ge=0.0))
    duration_s: float = field(
        default=10.0,
        metadata=meta(
            "s", "how long the fault lasts (kidnap, encoder_reset: the recovery window)", ge=0.0
        ),
    )
    # vision_drop: the catalogue's "50 % of frames dropped".
    drop_fraction: float = field(
        default=0.5,
        metadata=meta("dimensionless", "vision_drop: fraction of frames dropped", ge=0.0, le=1.0),
    )
    # vision_wrong_homography / samples_nan_inf / samples_backwards: every n-th sample
    # (the catalogue's "a wrong homography every 10th frame").
    every_n: int = field(
        default=10,
        metadata=meta(
            "dimensionless",
            "vision_wrong_homography, samples_nan_inf, samples_backwards: every n-th sample",
            ge=1,
        ),
    )
    # vision_wrong_homography: the corrupted anchor-relative pose error, world frame:
    # 0.3 d* and 0.3 rad (a plausible wrong RANSAC consensus on a repetitive ceiling:
    # one tile period, ~0.6 m at d* = 2.22 m, f = 500 px is ~130 px; we take half).
    wrong_offset_over_d: float = field(
        default=0.3,
        metadata=meta(
            "d*", "vision_wrong_homography: error of the corrupted anchor-relative translation"
        ),
    )
    wrong_theta_rad: float = field(
        default=0.3,
        metadata=meta(
            "rad", "vision_wrong_homography: error of the corrupted anchor-relative heading"
        ),
    )
    # vision_lights: image grey levels scaled by this gain (lights off: a room lit only
    # by daylight through a door is ~1-5 % of the lamp-lit ceiling; we take 3 %).
    lights_gain: float = field(
        default=0.03,
        metadata=meta(
            "dimensionless",
            "vision_lights: gain on the grey levels while the lights are off",
            ge=0.0,
            le=1.0,
        ),
    )
    # vision_textureless: the uniform grey level (mid-grey of an 8-bit image).
    textureless_grey: int = field(
        default=128,
        metadata=meta("grey level", "vision_textureless: the uniform grey level", ge=0, le=255),
    )
    # gyro_bias_step: the catalogue's "a bias step of 0.5 deg/s".
    bias_step_radps: float = field(
        default=math.radians(0.5), metadata=meta("rad/s", "gyro_bias_step: size of the bias step")
    )
    # gyro_saturation: the clip level; 0.05 rad/s (3 deg/s) is below the Lissajous'
    # yaw rates (up to ~0.4 rad/s) so the clip bites (a real MEMS range is +-250 deg/s;
    # the fault stands for a misconfigured range register).
    saturation_radps: float = field(
        default=0.05, metadata=meta("rad/s", "gyro_saturation: clip level of the readings", gt=0.0)
    )
    # gyro_spike: a knock (a bumper contact, a floor joint
    # under a caster) drives a consumer MEMS gyro towards its output range for the
    # samples of the shock; 2 rad/s (115 deg/s) is about half the +-250 deg/s range of
    # the lowest full-scale setting of the common InvenSense MPU-6050 (datasheet
    # PS-MPU-6000A, FS_SEL = 0), over the fault's duration_s.
    spike_radps: float = field(
        default=2.0, metadata=meta("rad/s", "gyro_spike: rate added during the shock")
    )
    # wheel_slip: the left wheel's reported travel is (1 + slip_fraction) x its true
    # travel (wheel spinning on a slippery patch: 50 % spin).
    slip_fraction: float = field(
        default=0.5,
        metadata=meta(
            "dimensionless", "wheel_slip: the left wheel reads (1 + this) x its true travel"
        ),
    )
    # kidnap: the catalogue's "pushed 0.3 m and 20 deg", in the robot frame at onset.
    kidnap_dx_m: float = field(
        default=0.3, metadata=meta("m", "kidnap: push along robot x at onset")
    )
    kidnap_dy_m: float = field(
        default=0.0, metadata=meta("m", "kidnap: push along robot y at onset")
    )
    kidnap_dtheta_rad: float = field(
        default=math.radians(20.0), metadata=meta("rad", "kidnap: heading change at onset")
    )
    # samples_backwards: how far back the stamps go (3 camera periods at 30 Hz).
    backwards_s: float = field(
        default=0.1, metadata=meta("s", "samples_backwards: how far back the stamps go", ge=0.0)
    )
    # samples_clock_jump: the catalogue's "a clock jump of 5 s".
    clock_jump_s: float = field(
        default=5.0, metadata=meta("s", "samples_clock_jump: size of the clock jump")
    )
    # samples_burst: the catalogue's "bursts of 100 samples at once".
    burst_size: int = field(
        default=100,
        metadata=meta("dimensionless", "samples_burst: samples delivered at once", ge=1),
    )
    # depth_prior: the catalogue's "a prior 3x off".
    depth_factor: float = field(
        default=3.0,
        metadata=meta(
            "dimensionless",
            "depth_prior: the estimators' depth prior is this x the true d*",
            gt=0.0,
        ),
    )
    # Label in the report (default: kind).
    name: str = field(
        default="", metadata=meta("dimensionless", "label in the report; empty = kind")
    )

    @property
    def end_s(self) -> float:
        return self.onset_s + self.duration_s

    @property
    def label(self) -> str:
        return self.name or self.kind

    def active(self, t_s: float) -> bool:
        """True inside [onset_s, end_s)."""
        return self.onset_s <= t_s < self.end_s
