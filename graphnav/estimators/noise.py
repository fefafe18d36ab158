"""The estimators' sensor model: the one set of figures both back-ends are told.

:func:`resolve_sensor_model` builds a :class:`SensorModel` once per run from
[estimator.noise] and [estimator.fuse] (graphnav/config/noise.py): each figure from
[estimator.noise.*] when set ("config"), else from ``noise_from``'s source ("file":
the noise file; "sensors": [sensors.encoder], [sensors.gyro], [vision] sigma_*), and
with the source of each (``noise_source``, reported in metrics.json). With
``noise_from = "message"`` each sample's own variance replaces the model figure where
the sample gives one (:func:`message_var`); :class:`MessageCounts` counts how often
it did and did not. Rationale: docs/design/sensor_model.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from graphnav.config import Config, ConfigError, load_noise_file, resolve_path
from graphnav.core.measurements import EncoderSample, GyroSample

__all__ = [
    "EncoderModel",
    "GyroModel",
    "MessageCounts",
    "SensorModel",
    "VisionModel",
    "encoder_stds",
    "message_var",
    "resolve_sensor_model",
    "scaled_encoder",
]

# Figures with a fallback of their own when no source gives them: name -> (value, source).
_FALLBACK = {
    "v_scale": (1.0, "nominal (unset: 1, the speed as reported)"),
    "bias_prior_std_radps": (None, "estimator.ekf|estimator.smoother initial_bias_std_radps"),
}


@dataclass(frozen=True)
class EncoderModel:
    """(16): std = delta dt (|omega_w| + |v_w|) + floor (erratum 7); the forward-speed
    scale ``v_scale`` (taken speed = v_scale x reported); which fields fuse."""

    delta_v: float
    delta_omega: float
    v_std_floor_mps: float
    omega_std_floor_radps: float
    v_scale: float = 1.0
    fuse_v: bool = True
    fuse_omega: bool = True


@dataclass(frozen=True)
class GyroModel:
    """The gyro: white-noise density [rad/s/sqrt(Hz)] at ``rate_hz``, bias random-walk
    density [rad/s/sqrt(s)], the bias prior std [rad/s] (None: each back-end's own)."""

    noise_density_radps_sqrthz: float
    rate_hz: float
    bias_rw_density_radps_sqrts: float
    bias_prior_std_radps: float | None = None
    fuse: bool = True

    @property
    def std_radps(self) -> float:
        """Per-sample white-noise std: density x sqrt(rate) [rad/s]."""
        return self.noise_density_radps_sqrthz * math.sqrt(self.rate_hz)

    @property
    def bias_rw_q(self) -> float:
        """Bias random-walk intensity q_bias = density^2 [rad^2/s^3] (Q's bias entry)."""
        return self.bias_rw_density_radps_sqrts**2


@dataclass(frozen=True)
class VisionModel:
    """Vision row stds: theta_d [rad], x_d/y_d [d*], omega_c [rad/s], v_c [1/s]."""

    sigma_theta_d_rad: float
    sigma_xy_d_over_d: float
    sigma_omega_c_radps: float
    sigma_v_c_over_d_per_s: float
    fuse_pose: bool = True
    fuse_velocity: bool = True


@dataclass(frozen=True)
class SensorModel:
    """What both back-ends are told (module docstring). ``per_sample``: the samples'
    own variances are used where given (noise_from = "message"), floored at
    ``message_var_floor``; ``noise_source``: figure name -> where it came from;
    ``encoder_twist_at_stamp``: an encoder twist holds at its stamp, not at the middle of
    its interval ([estimator.noise] encoder_twist_time)."""

    encoder: EncoderModel
    gyro: GyroModel
    vision: VisionModel
    noise_from: str = "sensors"
    per_sample: bool = False
    message_var_floor: float = 1e-9
    noise_source: dict[str, str] = field(default_factory=dict)
    encoder_twist_at_stamp: bool = False

    @property
    def fuses_everything(self) -> bool:
        """Every field of every sensor is fused (the paper's filter)."""
        e, g, v = self.encoder, self.gyro, self.vision
        return e.fuse_v and e.fuse_omega and g.fuse and v.fuse_pose and v.fuse_velocity

    def report(self) -> dict[str, object]:
        """metrics.json's ``sensor_model``: noise_from, each figure and its source, the
        fusion masks."""
        figures: dict[str, object] = {}
        for name in ("encoder", "gyro", "vision"):
            part = getattr(self, name)
            for f in dataclasses.fields(part):
                if not f.name.startswith("fuse"):
                    figures[f"{name}.{f.name}"] = getattr(part, f.name)
        e, v = self.encoder, self.vision
        fuse = {
            "encoder": [n for n, on in (("v", e.fuse_v), ("omega", e.fuse_omega)) if on],
            "gyro": ["omega"] if self.gyro.fuse else [],
            "vision": [n for n, on in (("pose", v.fuse_pose), ("velocity", v.fuse_velocity)) if on],
        }
        return {
            "noise_from": self.noise_from,
            "encoder_twist_time": "stamp" if self.encoder_twist_at_stamp else "interval_midpoint",
            "figures": figures,
            "noise_source": dict(self.noise_source),
            "fuse": fuse,
        }


def message_var(var: float, floor: float) -> float | None:
    """A sample's own variance as the estimators take it: max(var, floor), or None
    (the model figure applies) when it is not given (NaN) or not a variance (negative
    or infinite)."""
    if not (math.isfinite(var) and var >= 0.0):
        return None
    return max(var, floor)


def encoder_stds(model: SensorModel, s: EncoderSample) -> tuple[float, float]:
    """(sigma_v [m/s], sigma_omega [rad/s]) of an encoder sample: (16),
    delta dt (|omega_w| + |v_w|) + floor (erratum 7), whose motion term holds the fused
    fields only (a field not fused has no effect, not even on the other's std); with
    ``per_sample`` each replaced by the sample's own std where it gives one."""
    e = model.encoder
    motion = (abs(s.omega_radps) if e.fuse_omega else 0.0) + (abs(s.v_mps) if e.fuse_v else 0.0)
    sv = e.delta_v * s.dt_s * motion + e.v_std_floor_mps
    sw = e.delta_omega * s.dt_s * motion + e.omega_std_floor_radps
    if model.per_sample:
        var_v = message_var(s.v_var_m2ps2, model.message_var_floor)
        var_w = message_var(s.omega_var_rad2ps2, model.message_var_floor)
        sv = sv if var_v is None else math.sqrt(var_v)
        sw = sw if var_w is None else math.sqrt(var_w)
    return sv, sw


def scaled_encoder(model: SensorModel, s: EncoderSample) -> EncoderSample:
    """``s`` as the back-ends take it: the forward speed times ``v_scale`` (its own
    variance times v_scale^2); ``s`` itself when the scale is 1."""
    k = model.encoder.v_scale
    if k == 1.0:
        return s
    return dataclasses.replace(s, v_mps=k * s.v_mps, v_var_m2ps2=k * k * s.v_var_m2ps2)


class MessageCounts:
    """Per sample field ("encoder.v", "encoder.omega", "gyro.omega"): samples whose own
    variance was used, and those that fell back to the model figure because it was
    NaN (not given) or invalid (negative, infinite). Counted once per arrival."""

    _FIELDS = ("encoder.v", "encoder.omega", "gyro.omega")

    def __init__(self) -> None:
        self.counts = {f: {"used": 0, "nan": 0, "invalid": 0} for f in self._FIELDS}

    def add(self, sample: object) -> None:
        """Count the variances of an encoder or gyro sample (others: nothing)."""
        if isinstance(sample, EncoderSample):
            self._one("encoder.v", sample.v_var_m2ps2)
            self._one("encoder.omega", sample.omega_var_rad2ps2)
        elif isinstance(sample, GyroSample):
            self._one("gyro.omega", sample.omega_var_rad2ps2)

    def _one(self, name: str, var: float) -> None:
        ok = math.isfinite(var) and var >= 0.0
        self.counts[name]["used" if ok else ("nan" if math.isnan(var) else "invalid")] += 1


def resolve_sensor_model(cfg: Config) -> SensorModel:
    """The run's :class:`SensorModel` from ``cfg`` (module docstring); ConfigError
    naming the file and key for a bad noise file."""
    noise, fuse = cfg.estimator.noise, cfg.estimator.fuse
    overlay = None
    if noise.noise_from == "file":
        path = resolve_path(cfg, noise.file)
        if not path.is_file():
            raise ConfigError(f"estimator.noise.file: {path}: no such noise file")
        overlay = load_noise_file(path)
    sources: dict[str, str] = {}
    truth = {"encoder": cfg.sensors.encoder, "gyro": cfg.sensors.gyro, "vision": cfg.vision}

    def figures(part: str, names: tuple[str, ...]) -> dict[str, float | None]:
        out: dict[str, float | None] = {}
        for name in names:
            key = f"{part}.{name}"
            value = getattr(getattr(noise, part), name)
            src = "config"
            if value is None and overlay is not None:
                value, src = getattr(getattr(overlay, part), name), "file"
            if value is None and hasattr(truth[part], name):
                value, src = getattr(truth[part], name), "sensors"
            if value is None:  # the bias prior, the speed scale: _FALLBACK
                value, src = _FALLBACK[name]
            out[name], sources[key] = value, src
        return out

    names = {p: tuple(f.name for f in dataclasses.fields(getattr(noise, p))) for p in truth}
    enc, gyro, vis = (figures(p, names[p]) for p in ("encoder", "gyro", "vision"))
    if noise.noise_from == "message":
        for key in MessageCounts._FIELDS:
            sources[key] = "message"
    return SensorModel(
        encoder=EncoderModel(**enc, fuse_v="v" in fuse.encoder, fuse_omega="omega" in fuse.encoder),
        gyro=GyroModel(**gyro, fuse="omega" in fuse.gyro),
        vision=VisionModel(
            **vis, fuse_pose="pose" in fuse.vision, fuse_velocity="velocity" in fuse.vision
        ),
        noise_from=noise.noise_from,
        per_sample=noise.noise_from == "message",
        message_var_floor=noise.message_var_floor,
        noise_source=sources,
        encoder_twist_at_stamp=noise.encoder_twist_time == "stamp",
    )
