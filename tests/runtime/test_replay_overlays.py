"""The replay's config layers (log config < import overlay < --overlay < --set), the one
line when noise figures come from default.toml, and which streams a replay feeds."""

from __future__ import annotations

import math

from graphnav import config as config_mod
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    OrientationSample,
    PositionFixSample,
)
from graphnav.io.import_overlay import IMPORT_OVERLAY
from graphnav.logs.runlog import RunLogWriter, read_meta, read_npz
from graphnav.runtime.overlays import build_replay_config, is_config_key, noise_sources
from graphnav.runtime.replay import replay

DEFAULT = CONFIG_DIR / "default.toml"
NOISE_KEYS = (
    "estimator.noise.gyro.noise_density_radps_sqrthz",
    "estimator.noise.encoder.v_std_floor_mps",
)


def _log(tmp_path, *, imported: bool = True, variances: bool = False, overlay: str = ""):
    """A 2 s log: encoder 10 Hz, gyro 30 Hz, orientation 30 Hz, gps 2 Hz."""
    cfg = config_mod.load(DEFAULT)
    w = RunLogWriter(cfg, seed=0)
    nan = math.nan
    for k in range(1, 21):
        var = 1e-3 if variances else nan
        w.add(EncoderSample(k / 10, 0, 0, 0.1, 0.5, 0.1, var, var))
    for k in range(60):
        w.add(GyroSample(k / 30, 0.1, 4e-4 if variances else nan))
        w.add(OrientationSample(k / 30, 0.1 * k / 30))
    for k in range(4):
        w.add(PositionFixSample(k / 2, 0.5 * k, 0.0, 1, 1.0, 1.0))
    if imported:
        w.extra["import"] = {"source": "drive.bag", "map": {"config": {}}}
    out = tmp_path / "log"
    w.write(out)
    if overlay:
        (out / IMPORT_OVERLAY).write_text(overlay)
    return out


OVERLAY = """\
[sensors.gyro]
rate_hz = 31.0
[estimator.noise]
noise_from = "message"
[estimator.noise.gyro]
noise_density_radps_sqrthz = 0.0036
[estimator.noise.encoder]
v_std_floor_mps = 0.0316
"""


def test_layers_in_order_and_unknown_keys_named(tmp_path) -> None:
    log = _log(tmp_path, overlay=OVERLAY)
    meta = read_meta(log)
    user = tmp_path / "identify.toml"
    user.write_text('extends = "ignored.toml"\n[sensors.gyro]\nrate_hz = 32.0\n[x]\ny = 1\n')
    cfg, layers = build_replay_config(log, meta, None)
    assert cfg.sensors.gyro.rate_hz == 31.0  # the import overlay over the log's 30 Hz
    cfg, layers = build_replay_config(log, meta, None, [user])
    assert cfg.sensors.gyro.rate_hz == 32.0
    assert layers.skipped[str(user)] == ["x.y"]
    assert any(f"{user}: 1 keys not in this graphnav's config" in n and "x.y" in n
               for n in layers.notes)  # fmt: skip
    cfg, _ = build_replay_config(log, meta, None, [user], ["sensors.gyro.rate_hz=33"])
    assert cfg.sensors.gyro.rate_hz == 33.0
    # A --config is the user's as given: the import overlay is not applied to it.
    cfg, layers = build_replay_config(log, meta, config_mod.load(DEFAULT))
    assert cfg.sensors.gyro.rate_hz == config_mod.load(DEFAULT).sensors.gyro.rate_hz
    assert layers.user_config and str(log / IMPORT_OVERLAY) not in layers.applied


def test_noise_keys_are_applied_or_named(tmp_path) -> None:
    """Every key of the import overlay is applied (an unknown key is named: above)."""
    log = _log(tmp_path, overlay=OVERLAY)
    cfg, layers = build_replay_config(log, read_meta(log), None)
    own = str(log / IMPORT_OVERLAY)
    for key in (*NOISE_KEYS, "estimator.noise.noise_from"):
        assert key in layers.applied[own] and key not in layers.skipped.get(own, []), key
    sources = noise_sources(log, read_meta(log), layers, cfg, ["encoder", "gyro"])
    assert sources == {"encoder": "messages", "gyro": "messages"}


def _fallback_lines(notes: list[str]) -> list[str]:
    return [n for n in notes if "from default.toml (the simulated Pioneer's)" in n]


def test_one_line_when_figures_come_from_default_toml(tmp_path) -> None:
    log = _log(tmp_path, overlay="[sensors.gyro]\nrate_hz = 30.0\n")  # no noise figures
    meta = read_meta(log)
    cfg, layers = build_replay_config(log, meta, None)
    streams = ["encoder", "gyro", "orientation"]
    assert noise_sources(log, meta, layers, cfg, streams) == dict.fromkeys(
        ("encoder", "gyro", "orientation"), "default.toml"
    )
    (line,) = _fallback_lines(layers.notes)
    assert line.startswith("replay: estimator noise figures (encoder, gyro, orientation)")
    assert "--set estimator.noise.noise_from=message" in line
    # The user's --config: no line.
    cfg, layers = build_replay_config(log, meta, config_mod.load(DEFAULT))
    assert set(noise_sources(log, meta, layers, cfg, streams).values()) == {"user"}
    assert _fallback_lines(layers.notes) == []


def test_no_line_for_a_simulated_log(tmp_path) -> None:
    log = _log(tmp_path, imported=False)
    meta = read_meta(log)
    cfg, layers = build_replay_config(log, meta, None)
    assert set(noise_sources(log, meta, layers, cfg, ["encoder", "gyro"]).values()) == {"log"}
    assert layers.notes == []


def test_replay_feeds_orientation_not_gps_and_copies_gps(tmp_path) -> None:
    log = _log(tmp_path, variances=True)
    m = replay(log, "deadreckoning", tmp_path / "rp", progress=False)
    fed = m["latency_us"]["n"] + m["rejected_samples"]
    assert fed == 20 + 60 + 60  # encoder + gyro + orientation; the 4 fixes are truth
    assert read_npz(tmp_path / "rp" / "gps.npz")["x_m"].tolist() == [0.0, 0.5, 1.0, 1.5]
    assert _fallback_lines(m["replay_notes"]) == m["replay_notes"][-1:]
    assert m["noise_figures_from"]["gyro"] == "default.toml"


def test_is_config_key() -> None:
    assert is_config_key("sensors.gyro.rate_hz") and not is_config_key("sensors.gyro.nope")
    assert not is_config_key("base_dir") and not is_config_key("sensors.gyro.rate_hz.x")
    assert all(is_config_key(k) for k in NOISE_KEYS)
