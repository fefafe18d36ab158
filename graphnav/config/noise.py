"""[estimator.noise] and [estimator.fuse]: what the back-ends are told of their sensors.

[sensors.*] is the simulator's truth; [estimator.noise] holds every figure the
estimators use instead: the encoder model (16) (coefficients and floors), the gyro's
white-noise density and rate, its bias random walk and prior, and the vision sigmas.
Every figure is unset (absent) by default, and ``noise_from`` says where an unset one
comes from; a figure set here wins over every source (its source is "config"):

* "sensors" (default): [sensors.encoder], [sensors.gyro] and [vision] sigma_*, so that
  in the simulated lab both back-ends are told the figures the simulator draws from;
* "message": each sample's own variance where it gives one (floored at
  ``message_var_floor``; NaN: the model figure, counted), the model as "sensors";
* "file": the TOML fragment ``file`` (written by ``graphnav identify``: tables
  [estimator.noise.encoder|gyro|vision] with these keys), then "sensors";
* "config": nothing: every figure (but the bias prior) must be set here.

[estimator.fuse] says which fields of each sensor the back-ends fuse. Resolution:
graphnav.estimators.noise; rationale: docs/design/sensor_model.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Literal

from graphnav.config.fieldmeta import meta

__all__ = [
    "EncoderField",
    "EncoderNoiseParams",
    "EncoderTwistTime",
    "FuseParams",
    "GyroField",
    "GyroNoiseParams",
    "NoiseFrom",
    "NoiseParams",
    "VisionField",
    "VisionNoiseParams",
    "unset_figures",
]

NoiseFrom = Literal["sensors", "message", "file", "config"]
EncoderTwistTime = Literal["interval_midpoint", "stamp"]
EncoderField = Literal["v", "omega"]
GyroField = Literal["omega"]
VisionField = Literal["pose", "velocity"]
# Figures that noise_from = "config" does not require (each has a stated fallback).
_OPTIONAL = ("bias_prior_std_radps", "v_scale")


@dataclass(frozen=True)
class EncoderNoiseParams:
    """[estimator.noise.encoder]: (16) std = delta dt (|omega_w| + |v_w|) + floor
    (erratum 7); unset = from ``noise_from`` ([sensors.encoder] has the same keys)."""

    delta_v: float | None = field(
        default=None,
        metadata=meta(
            "1/s",
            "(16) coefficient of the v std told to the estimators; unset = from noise_from",
            ge=0.0,
        ),
    )
    delta_omega: float | None = field(
        default=None,
        metadata=meta(
            "1/s",
            "(16) coefficient of the omega std told to estimators; unset = from noise_from",
            ge=0.0,
        ),
    )
    v_std_floor_mps: float | None = field(
        default=None,
        metadata=meta(
            "m/s",
            "floor of the encoder v std told to the estimators; unset = from noise_from",
            gt=0.0,
        ),
    )
    omega_std_floor_radps: float | None = field(
        default=None,
        metadata=meta(
            "rad/s",
            "floor of the encoder omega std told to the estimators; unset = from noise_from",
            gt=0.0,
        ),
    )
    # The forward speed the back-ends take is v_scale x the reported one (a wheel radius
    # or a slip the odometry does not know). Unset: 1, the speed as reported ([sensors.*]
    # has no such figure). On a real log: graphnav identify's "encoder v scale" against
    # ground truth. Dead reckoning, the raw baseline, ignores it.
    v_scale: float | None = field(
        default=None,
        metadata=meta(
            "dimensionless",
            "scale on the encoder's forward speed told to the estimators; unset = 1",
            gt=0.0,
        ),
    )


@dataclass(frozen=True)
class GyroNoiseParams:
    """[estimator.noise.gyro]: per-sample std = noise density x sqrt(rate); bias random
    walk intensity = density^2 [rad^2/s^3]; unset = from ``noise_from`` ([sensors.gyro]
    has the first three keys)."""

    noise_density_radps_sqrthz: float | None = field(
        default=None,
        metadata=meta(
            "rad/s/sqrt(Hz)",
            "gyro white-noise density told to the estimators; unset = from noise_from",
            ge=0.0,
        ),
    )
    rate_hz: float | None = field(
        default=None,
        metadata=meta(
            "Hz",
            "rate of the per-sample std, density x sqrt(rate); unset = from noise_from",
            gt=0.0,
        ),
    )
    bias_rw_density_radps_sqrts: float | None = field(
        default=None,
        metadata=meta(
            "rad/s/sqrt(s)",
            "gyro bias random-walk density told to the estimators; unset = from noise_from",
            ge=0.0,
        ),
    )
    # The bias's start-up prior std [rad/s] for both back-ends. Unset: each back-end's
    # own start-up prior ([estimator.ekf] / [estimator.smoother] initial_bias_std_radps),
    # an initial-state setting like the pose's; [sensors.gyro] has no such figure.
    bias_prior_std_radps: float | None = field(
        default=None,
        metadata=meta(
            "rad/s",
            "start-up bias prior std of both back-ends; unset = initial_bias_std_radps",
            gt=0.0,
        ),
    )


@dataclass(frozen=True)
class VisionNoiseParams:
    """[estimator.noise.vision]: the vision rows' stds; unset = from ``noise_from``
    ([vision] has the same keys: theta_d [rad], x_d/y_d [d*], omega_c [rad/s],
    v_c [1/s])."""

    sigma_theta_d_rad: float | None = field(
        default=None,
        metadata=meta(
            "rad", "std of the anchor-relative heading theta_d; unset = from noise_from", gt=0.0
        ),
    )
    sigma_xy_d_over_d: float | None = field(
        default=None,
        metadata=meta(
            "d*", "std of the anchor-relative translation x_d, y_d; unset = from noise_from", gt=0.0
        ),
    )
    sigma_omega_c_radps: float | None = field(
        default=None,
        metadata=meta(
            "rad/s", "std of the vision yaw rate omega_c; unset = from noise_from", gt=0.0
        ),
    )
    sigma_v_c_over_d_per_s: float | None = field(
        default=None,
        metadata=meta("1/s", "std of the vision speed v_c / d*; unset = from noise_from", gt=0.0),
    )


def unset_figures(section: object, optional: tuple[str, ...] = ()) -> list[str]:
    """The names of the figures of a noise subsection that are unset (None), but those
    in ``optional``."""
    return [
        f.name
        for f in fields(section)  # type: ignore[arg-type]
        if getattr(section, f.name) is None and f.name not in optional
    ]


@dataclass(frozen=True)
class NoiseParams:
    """[estimator.noise] (module docstring)."""

    noise_from: NoiseFrom = field(
        default="sensors",
        metadata=meta(
            "dimensionless", "where unset noise figures come from: sensors, message, file or config"
        ),
    )
    # noise_from = "file": the fragment's path, relative to the config file's folder.
    file: str = field(
        default="",
        metadata=meta(
            "dimensionless",
            'noise_from = "file": noise file of graphnav identify (relative to config)',
        ),
    )
    # The smallest variance a message may claim (in its own SI unit squared): 1e-9,
    # robot_localization's floor of a measurement variance (src/ekf.cpp, "Adding some
    # noise to maintain filter stability").
    message_var_floor: float = field(
        default=1e-9,
        metadata=meta(
            "SI unit^2",
            "smallest variance a message may claim (robot_localization's floor)",
            gt=0.0,
        ),
    )
    # When an encoder sample's twist holds: "interval_midpoint", t - dt / 2 (a mean over
    # its interval (t - dt, t], as the simulated encoders give it); "stamp", t (a twist
    # already placed in time, e.g. an imported odometry whose lag behind the gyro was
    # measured from its stamps: graphnav/io/stream_lag.py). Read by the smoother; the
    # EKF reads every sample at its stamp.
    encoder_twist_time: EncoderTwistTime = field(
        default="interval_midpoint",
        metadata=meta(
            "dimensionless",
            "time of an encoder sample's twist in the smoother: interval_midpoint or stamp",
        ),
    )
    encoder: EncoderNoiseParams = field(default_factory=EncoderNoiseParams)
    gyro: GyroNoiseParams = field(default_factory=GyroNoiseParams)
    vision: VisionNoiseParams = field(default_factory=VisionNoiseParams)

    def __post_init__(self) -> None:
        if self.noise_from == "file" and not self.file:
            raise ValueError('file: noise_from = "file" needs file = "PATH" (graphnav identify)')
        if self.noise_from != "file" and self.file:
            raise ValueError(f'file: {self.file!r} is read only with noise_from = "file"')
        if self.noise_from == "config":
            for name in ("encoder", "gyro", "vision"):
                unset = unset_figures(getattr(self, name), _OPTIONAL)
                if unset:
                    raise ValueError(
                        f'{name}.{unset[0]}: not set (noise_from = "config" takes every '
                        "figure from [estimator.noise.*])"
                    )


@dataclass(frozen=True)
class FuseParams:
    """[estimator.fuse]: which fields of each sensor both back-ends fuse.

    ``["v"]`` for the encoder of a skid-steer robot that has a gyro (its odometry's
    yaw rate is the wheels' slip, not the body's rotation). A mask under which nothing
    measures v or omega is an error; so is a repeated field.
    """

    encoder: tuple[EncoderField, ...] = field(
        default=("v", "omega"),
        metadata=meta("dimensionless", 'encoder fields both back-ends fuse ("v", "omega")'),
    )
    gyro: tuple[GyroField, ...] = field(
        default=("omega",),
        metadata=meta("dimensionless", 'gyro fields both back-ends fuse ("omega")'),
    )
    vision: tuple[VisionField, ...] = field(
        default=("pose", "velocity"),
        metadata=meta("dimensionless", 'vision fields both back-ends fuse ("pose", "velocity")'),
    )

    def __post_init__(self) -> None:
        for name in ("encoder", "gyro", "vision"):
            mask = getattr(self, name)
            if len(set(mask)) != len(mask):
                raise ValueError(f"{name}: a field is listed twice in {list(mask)}")
        vision = bool(self.vision)  # pose or velocity: both give v and omega over time
        if not ("omega" in self.encoder or "omega" in self.gyro or vision):
            raise ValueError(
                'encoder: nothing measures omega (add "omega" to estimator.fuse.encoder '
                "or estimator.fuse.gyro, or fuse vision)"
            )
        if not ("v" in self.encoder or vision):
            raise ValueError(
                'encoder: nothing measures v (add "v" to estimator.fuse.encoder, or fuse vision)'
            )
