"""Sensor timestamp errors (docs/design/simulator.md "Time stamps"): camera, encoder and
gyro stamps late by a constant offset plus jitter; the measurement is that of the true
tick time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import make_cfg

from graphnav.core.measurements import CameraFrame, ControlCommand, EncoderSample, GyroSample
from graphnav.logs.runlog import read_npz
from graphnav.sim.runner import simulate
from graphnav.sim.stamps import stamp_delay_s
from graphnav.sim.world import World


def _drive(world: World, duration_s: float) -> list:
    out, k = [], 0
    while (k + 1) / 30.0 <= duration_s + 1e-9:
        k += 1
        out += world.advance(k / 30.0, ControlCommand(k / 30.0, 0.2, 0.3, 0.0))
    return out


def test_stamp_delay_clips_to_a_quarter_period_and_never_negative() -> None:
    assert stamp_delay_s(0.03, 0.0, 5.0, 30.0) == 0.03
    assert stamp_delay_s(0.03, 0.002, 1.0, 30.0) == pytest.approx(0.032)
    assert stamp_delay_s(0.03, 1.0, 10.0, 30.0) == pytest.approx(0.03 + 0.25 / 30.0)
    assert stamp_delay_s(0.0, 0.002, -1.0, 30.0) == 0.0


@pytest.mark.parametrize("jitter_std_s", [0.0, 0.003])
def test_camera_stamp_minus_true_tick_time_is_the_offset(jitter_std_s: float) -> None:
    offset = 0.04
    cfg = make_cfg(
        {"sensors": {"camera": {"time_offset_s": offset, "stamp_jitter_std_s": jitter_std_s}}}
    )
    samples = _drive(World(cfg, seed=1, render=False), 20.0)
    frames = [s for s in samples if isinstance(s, CameraFrame)]
    assert len(frames) > 500
    delay = np.array([f.t_s - f.index / cfg.sensors.camera.rate_hz for f in frames])
    if jitter_std_s == 0.0:
        np.testing.assert_allclose(delay, offset, atol=1e-12)
    else:
        assert abs(delay.mean() - offset) < 4 * jitter_std_s / math.sqrt(delay.size)
        assert delay.std() == pytest.approx(jitter_std_s, rel=0.1)
        assert np.all(np.abs(delay - offset) <= 0.25 / 30.0 + 1e-12)


def test_encoder_and_gyro_clock_offsets_move_only_the_stamps() -> None:
    base = make_cfg({})
    late = make_cfg(
        {"sensors": {"encoder": {"time_offset_s": 0.006}, "gyro": {"time_offset_s": 0.011}}}
    )
    ref = _drive(World(base, seed=2, render=False), 6.0)
    got = _drive(World(late, seed=2, render=False), 6.0)
    for cls, offset in ((EncoderSample, 0.006), (GyroSample, 0.011)):
        a = [s for s in ref if isinstance(s, cls)]
        b = [s for s in got if isinstance(s, cls)]
        # the last samples of the late world are still in flight at the end
        assert len(a) - 3 <= len(b) < len(a) and len(b) > 200
        for sa, sb in zip(a, b):
            assert sb.t_s - sa.t_s == pytest.approx(offset, abs=1e-12)
            fields = [f for f in sa.__dataclass_fields__ if f != "t_s"]
            assert all(_same(getattr(sa, f), getattr(sb, f)) for f in fields)


def test_stamp_jitter_of_encoder_and_gyro_has_its_std() -> None:
    cfg = make_cfg(
        {
            "sensors": {
                "encoder": {"time_offset_s": 0.005, "stamp_jitter_std_s": 0.002},
                "gyro": {"time_offset_s": 0.005, "stamp_jitter_std_s": 0.001},
            }
        }
    )
    out = _drive(World(cfg, seed=4, render=False), 30.0)
    for cls, rate, std in ((EncoderSample, 50.0, 0.002), (GyroSample, 100.0, 0.001)):
        t = np.array([s.t_s for s in out if isinstance(s, cls)])
        k = np.arange(1, t.size + 1)
        delay = t - k / rate  # no sampling jitter or dropouts: tick k at k / rate
        assert delay.mean() == pytest.approx(0.005, abs=4 * std / math.sqrt(t.size))
        assert delay.std() == pytest.approx(std, rel=0.1)


def test_advance_returns_samples_in_stamp_order_across_calls() -> None:
    cfg = make_cfg(
        {
            "sensors": {
                "camera": {"time_offset_s": 0.05, "stamp_jitter_std_s": 0.004},
                "encoder": {"time_offset_s": 0.004, "stamp_jitter_std_s": 0.004},
                "gyro": {"time_offset_s": 0.0, "stamp_jitter_std_s": 0.002, "jitter_std_s": 0.001},
            }
        }
    )
    world = World(cfg, seed=5, render=False)
    last = 0.0
    for k in range(1, 300):
        for s in world.advance(k / 30.0, ControlCommand(k / 30.0, 0.2, 0.1, 0.0)):
            assert last <= s.t_s <= k / 30.0 + 1e-12
            last = s.t_s


def test_camera_offset_shows_in_the_run_log(tmp_path) -> None:
    cfg = make_cfg({"run": {"duration_s": 3.0}, "sensors": {"camera": {"time_offset_s": 0.025}}})
    out = simulate(cfg, tmp_path / "log", progress=False)
    cam = read_npz(out / "camera.npz")
    tilt = read_npz(out / "camera_tilt.npz")  # true tick times, by camera index
    true_t = dict(zip(tilt["index"].tolist(), tilt["t_s"].tolist()))
    delay = np.array([t - true_t[i] for t, i in zip(cam["t_s"], cam["index"].tolist())])
    assert delay.size > 80
    np.testing.assert_allclose(delay, 0.025, atol=1e-12)


def _same(a: object, b: object) -> bool:
    """Equal, NaN equal to NaN (the samples' unset message variances)."""
    return a == b or (a != a and b != b)


def test_a_clock_without_jitter_or_dropout_ticks_at_k_over_rate() -> None:
    """Jitter and dropout off: tick k at exactly k / rate, none dropped (the values
    the draws give: a draw times 0 std adds +-0.0, a uniform is never below 0)."""
    from graphnav.sim.streams import StreamClock, stream_rng

    clock = StreamClock(30.0, stream_rng(0, "camera.timing"))
    ticks = [clock.pop() for _ in range(500)]
    assert ticks == [(k, k / 30.0, False) for k in range(1, 501)]
