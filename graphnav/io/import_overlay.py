"""The config overlay that ``graphnav import`` writes beside the run log.

``RUNDIR/import_overlay.toml`` holds the streams' measured rates and the noise figures
read from the messages' covariances, as the sensor model's keys (``[estimator.noise]
noise_from = "message"``; ``[estimator.noise.encoder]`` (16) with delta 0 and the std as
its floor; ``[estimator.noise.gyro]`` the per-sample std as a density at the measured
rate). Each figure is the square root of the median of the stream's finite
per-message variances (the run log keeps every one, and ``noise_from = "message"``
uses them per sample); a stream whose messages give none has no figure (the config's
applies, and the import said so). ``[estimator.ekf] twist_from_first_sample``: a log
may start in motion, so the EKF's twist starts at its first measurement. When the
encoder's stamps lag the gyro's by an identified amount (graphnav/io/stream_lag.py),
that lag as the later stream's ``[calibration.value] *_time_offset_s``, read by both
back-ends (``correct_time_offsets`` with a history that spans it; the smoother's
``stamp_offsets``), and the encoder twist placed at its stamp minus the lag.
``graphnav replay`` loads the overlay above the log's config and below ``--set``
(graphnav/runtime/overlays.py; docs/design/import.md "The overlay").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from graphnav.core.errors import read_toml
from graphnav.core.measurements import EncoderSample, GyroSample, OrientationSample
from graphnav.io.stream_lag import LAG_SEGMENTS, yaw_rate_lag

__all__ = ["IMPORT_OVERLAY", "flatten", "noise_figures", "overlay_text", "read_overlay"]

IMPORT_OVERLAY = "import_overlay.toml"

# (section, key, sample type, variance field, what the variance is in the message)
_FIGURES = (
    ("encoder", "v_std_mps", EncoderSample, "v_var_m2ps2", "twist.covariance[0] (linear.x)"),
    ("encoder", "omega_std_radps", EncoderSample, "omega_var_rad2ps2",
     "twist.covariance[35] (angular.z)"),
    ("gyro", "white_std_radps", GyroSample, "omega_var_rad2ps2",
     "angular_velocity_covariance about base_link z (per-sample std)"),
    ("orientation", "yaw_std_rad", OrientationSample, "yaw_var_rad2",
     "the orientation covariance's yaw element"),
)  # fmt: skip
# Streams whose rate has a config key (the others are written as comments).
_RATE_KEYS = {"encoder": "sensors.encoder.rate_hz", "gyro": "sensors.gyro.rate_hz",
              "camera": "sensors.camera.rate_hz",
              "groundtruth": "sensors.groundtruth.rate_hz"}  # fmt: skip


def noise_figures(samples: Sequence[Any]) -> dict[tuple[str, str], dict[str, Any]]:
    """(section, key) -> {"value": std, "n": messages with a variance, "of": messages,
    "min", "max" (std), "source"} for each figure the messages give."""
    out = {}
    for section, key, cls, var_field, source in _FIGURES:
        var = np.array([getattr(s, var_field) for s in samples if type(s) is cls], dtype=float)
        finite = var[np.isfinite(var)]
        if finite.size == 0:
            continue
        out[(section, key)] = {
            "value": math.sqrt(float(np.median(finite))),
            "n": int(finite.size), "of": int(var.size),
            "min": math.sqrt(float(finite.min())), "max": math.sqrt(float(finite.max())),
            "source": source,
        }  # fmt: skip
    return out


def overlay_text(samples: Sequence[Any], record: dict[str, Any]) -> str:
    """The TOML overlay of an import (``record``: its meta.json ``extra.import``)."""
    lines = [
        "# Config overlay of a `graphnav import`: the streams' measured rates and the noise",
        "# figures read from the messages' covariances. graphnav replay loads it above the",
        "# log's config and below --set (docs/design/import.md).",
        f"# source: {record['source']}",
    ]
    rates = record.get("rates_hz", {})
    tables: dict[str, list[str]] = {}
    for stream, rate in sorted(rates.items()):
        key = _RATE_KEYS.get(stream)
        note = f"measured: (N - 1) / span of the {stream} stamps"
        if key is None:
            lines.append(f"# {stream} rate: {rate!r} Hz ({note}; no config key)")
        elif rate > 0:
            section, name = key.rsplit(".", 1)
            tables.setdefault(section, []).append(f"{name} = {float(rate)!r}  # {note}")
    tables["estimator.ekf"] = [
        "twist_from_first_sample = true  # a log may start in motion: v and omega start at"
        " their first measurement, not at rest (docs/design/estimators.md)"
    ]
    lines += _lag_rows(samples, tables)
    figures = noise_figures(samples)
    if figures:
        tables.setdefault("estimator.noise", []).insert(
            0,
            'noise_from = "message"  # the run log\'s per-message variances; NaN: '
            "the figures below",
        )
    for (section, key), f in figures.items():
        spread = f"std {f['min']:.4g}..{f['max']:.4g}" if f["min"] != f["max"] else "constant"
        why = f"sqrt(median) of {f['source']}, {f['n']} of {f['of']} messages, {spread}"
        rows = _model_keys(section, key, f["value"], rates.get(section, 0.0))
        if not rows:
            lines.append(f"# {section} {key}: {f['value']!r} ({why}; used per sample)")
        for name, value, note in rows:
            tables.setdefault(f"estimator.noise.{section}", []).append(
                f"{name} = {value!r}  # {note or why}"
            )
    for section, rows in tables.items():
        lines += ["", f"[{section}]", *rows]
    return "\n".join(lines) + "\n"


def _lag_rows(samples: Sequence[Any], tables: dict[str, list[str]]) -> list[str]:
    """The encoder-gyro stamp lag (graphnav/io/stream_lag.py): when identified, its keys
    added to ``tables``; always a comment line (returned) with the figures."""
    enc = [s for s in samples if type(s) is EncoderSample]
    lag = yaw_rate_lag(enc, [s for s in samples if type(s) is GyroSample])
    if lag is None:
        return []
    how = (
        f"peak correlation {lag.r:.3f} of the odometry's yaw rate with the gyro's at "
        f"{lag.lag_s:+.3f} s, standard error {lag.se_s:.3f} s over {LAG_SEGMENTS} segments"
    )
    if not lag.identified:
        why = (
            f"not identified: standard error >= half the encoder interval {lag.encoder_dt_s:.3g} s"
        )
        return [f"# encoder stamp lag behind the gyro: {how}; {why}; no offset applied"]
    stream = "encoder" if lag.lag_s >= 0.0 else "gyro"
    offset = round(abs(lag.lag_s), 3)
    span = round(offset + 2.0 * lag.encoder_dt_s, 3)  # the offset plus two encoder intervals
    tables.setdefault("calibration.value", []).append(
        f"{stream}_time_offset_s = {offset!r}  # measured: {how}"
    )
    tables.setdefault("estimator.ekf", []).extend(
        [
            "correct_time_offsets = true  # place each sample at stamp - its offset above",
            f"history_length_s = {max(span, 0.5)!r}  # spans the offset + 2 encoder intervals",
        ]
    )
    if span > 0.5:  # [estimator] out_of_order_horizon_s's default
        tables.setdefault("estimator", []).append(
            f"out_of_order_horizon_s = {span!r}  # the offset + 2 encoder intervals"
        )
    tables.setdefault("estimator.smoother.calibration", []).append(
        "stamp_offsets = true  # every stream's stamps moved back by its offset above"
    )
    tables.setdefault("estimator.noise", []).append(
        'encoder_twist_time = "stamp"  # the lag was measured from the stamps'
    )
    return [f"# encoder stamp lag behind the gyro: {how}; applied as {stream}_time_offset_s"]


def _model_keys(section: str, key: str, std: float, rate_hz: float) -> list[tuple[str, float, str]]:
    """The sensor model's keys (graphnav/config/noise.py) for a constant per-message std:
    the encoder's (16) as its floor alone (delta 0), the gyro's per-sample std as a noise
    density at the stream's measured rate; none for the orientation (its per-message
    variance applies, floored by [estimator.orientation])."""
    if section == "encoder":
        field = "v" if key == "v_std_mps" else "omega"
        unit = "mps" if field == "v" else "radps"
        off = "the messages give the std: (16)'s motion term off"
        return [(f"delta_{field}", 0.0, off), (f"{field}_std_floor_{unit}", std, "")]
    if section == "gyro" and rate_hz > 0:
        density = std / math.sqrt(rate_hz)
        return [
            ("noise_density_radps_sqrthz", density, "the per-sample std below / sqrt(rate_hz)"),
            ("rate_hz", rate_hz, f"measured; per-sample std {std!r} rad/s from the messages"),
        ]
    return []


def flatten(table: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """A TOML table -> (dotted key, value) pairs, in the file's order."""
    out: list[tuple[str, Any]] = []
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        out += flatten(v, key) if isinstance(v, dict) else [(key, v)]
    return out


def read_overlay(path: str | Path) -> list[tuple[str, Any]]:
    """The (dotted key, value) pairs of an overlay file (its own keys: an ``extends``
    is not followed, the base being the config the overlay is applied to); UserError
    naming the file."""
    table = read_toml(path, "overlay")
    table.pop("extends", None)  # the base is the config it is applied to
    return flatten(table)
