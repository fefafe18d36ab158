"""graphnav's extensions of the paper's EKF (graphnav/estimators/ekf_extensions.py): the
history mode (late samples rewound and re-applied), the out-of-order horizon, the known
stamp offsets and the Mahalanobis gates."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

import graphnav.config as gconfig
from graphnav.core.measurements import EncoderSample, GyroSample, SampleError, VisionSample
from graphnav.estimators.ekf import build_ekf, ekf_noise_from_config
from graphnav.estimators.ekf_extensions import EkfExtensions, GraphnavEkf
from graphnav.sim.calibration import calibrated_copy
from tests.ekf_reference.ekf_figures import NOISE as LOOSE_NOISE
from tests.ekf_reference.ekf_figures import OPTIONS
from tests.ekf_reference.ekf_testgen import generate

CFG = gconfig.from_dict({"vision": {"mode": "ideal"}})
NOISE = ekf_noise_from_config(CFG)
SCRIPT = [(2.0, 0.2, 0.3), (2.0, 0.15, -0.4), (2.0, 0.1, 0.2)]
# One manoeuvre: a step of the yaw rate beyond the process model (q_omega) makes every
# sensor's innovation large at once, which a Mahalanobis gate rejects (a known hazard of
# gating all sensors); the gating tests drive a smooth arc.
ARC = [(7.0, 0.2, 0.3)]  # driven for 6 s (ARC_S): no stop at the end
ARC_S = 6.0


def _samples(seed: int = 5, script=SCRIPT, duration_s: float | None = None) -> list:
    samples, _ = generate(CFG, seed=seed, script=script, duration_s=duration_s)
    return samples


_EXTENSION_FIELDS = {f.name for f in dataclasses.fields(EkfExtensions)}
_OFF = EkfExtensions(
    history_length_s=0.0,
    out_of_order_horizon_s=0.5,
    time_offsets_s=(0.0, 0.0, 0.0),
    gyro_rejection_threshold=math.inf,
    encoder_rejection_threshold=math.inf,
    vision_velocity_rejection_threshold=math.inf,
    vision_pose_rejection_threshold=math.inf,
    max_gap_s=0.0,
    twist_from_first_sample=False,
)


def _options(**kw) -> dict:
    """Options of the paper's filter and of the extensions (all off), ``kw`` replaced."""
    ext = {k: v for k, v in kw.items() if k in _EXTENSION_FIELDS}
    opt = {k: v for k, v in kw.items() if k not in _EXTENSION_FIELDS}
    base = dataclasses.replace(OPTIONS, d_star_m=CFG.world.d_star_m, history="all")
    return {
        "options": dataclasses.replace(base, **opt),
        "extensions": dataclasses.replace(_OFF, **ext),
    }


def make_ekf(noise, opts: dict) -> GraphnavEkf:
    """The wrapped filter with the options and extensions of :func:`_options`."""
    return GraphnavEkf(noise, opts["options"], opts["extensions"])


def _state(ekf: GraphnavEkf) -> tuple:
    return ekf.x, ekf.P, ekf.t_s, ekf.d_star_m, ekf.d_star_var_m2, ekf.estimate().mode


def _smoothed_array(ekf: GraphnavEkf) -> np.ndarray:
    return np.array(
        [[e.t_s, e.x_m, e.y_m, e.theta_rad, e.v_mps, e.omega_radps, e.d_star_m]
         for e in ekf.smoothed()]
    )  # fmt: skip


def _delayed(samples: list, delay_s, rng=None) -> list:
    """Arrival order when each sample is held for ``delay_s(sample)`` after its stamp
    (ties in arrival time keep the stamp order)."""
    keyed = [(s.t_s + delay_s(s), i, s) for i, s in enumerate(samples)]
    return [s for _, _, s in sorted(keyed, key=lambda k: (k[0], k[1]))]


def test_history_mode_on_time_equals_paper_mode_exactly() -> None:
    samples = _samples()
    paper = make_ekf(NOISE, _options())
    hist = make_ekf(NOISE, _options(history_length_s=0.5))
    for s in samples:
        paper.feed(s)
        hist.feed(s)
        for a, b in zip(_state(paper), _state(hist), strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(_smoothed_array(paper), _smoothed_array(hist))
    assert hist.rewinds == 0 and hist.out_of_order["accepted"] == 0


@pytest.mark.parametrize(
    "opts",
    [{}, {"estimate_depth": True, "d_star_m": 2.0}, {"estimate_depth": True, "depth_filter": True}],
    ids=["known_depth", "depth_state", "depth_kf"],
)
def test_late_vision_in_history_mode_equals_time_order(opts: dict) -> None:
    samples = _samples()
    ordered = make_ekf(NOISE, _options(**opts))
    for s in samples:
        ordered.feed(s)
    # vision delivered 53 ms after its stamp (the realistic lab's 33 ms of processing
    # plus 20 ms): every vision sample is late, after gyro/encoder samples stamped later
    late = make_ekf(NOISE, _options(history_length_s=0.5, **opts))
    arrivals = _delayed(samples, lambda s: 0.053 if isinstance(s, VisionSample) else 0.0)
    assert arrivals != samples
    for s in arrivals:
        late.feed(s)
    n_vision = sum(isinstance(s, VisionSample) for s in samples)
    assert late.late_vision.count == late.out_of_order["accepted"] == late.rewinds
    assert late.rewinds > 0.9 * n_vision
    np.testing.assert_allclose(late.x, ordered.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(late.P, ordered.P, rtol=0, atol=1e-9)
    assert late.t_s == ordered.t_s
    np.testing.assert_allclose(_smoothed_array(late), _smoothed_array(ordered), atol=1e-9)
    # the paper mode on the same arrivals applies vision as current: a different answer
    paper = make_ekf(NOISE, _options(**opts))
    for s in arrivals:
        paper.feed(s)
    assert paper.out_of_order["accepted_as_current"] == late.rewinds
    assert np.max(np.abs(paper.x[:6] - ordered.x[:6])) > 1e-6


def test_samples_shuffled_within_100ms_equal_time_order() -> None:
    samples = _samples(seed=8)
    ordered = make_ekf(NOISE, _options())
    for s in samples:
        ordered.feed(s)
    rng = np.random.default_rng(1)
    delays = {id(s): float(rng.uniform(0.0, 0.1)) for s in samples}
    arrivals = _delayed(samples, lambda s: delays[id(s)])
    late = make_ekf(NOISE, _options(history_length_s=0.5))
    for s in arrivals:
        late.feed(s)
    newest, kinds = -math.inf, set()
    for s in arrivals:
        if s.t_s < newest:
            kinds.add(type(s))
        newest = max(newest, s.t_s)
    assert kinds == {GyroSample, EncoderSample, VisionSample}
    assert late.out_of_order["accepted"] > len(samples) / 3
    np.testing.assert_allclose(late.x, ordered.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(late.P, ordered.P, rtol=0, atol=1e-9)


@pytest.mark.parametrize("history_length_s", [0.0, 0.5])
def test_sample_beyond_horizon_rejected_with_reason_state_unchanged(
    history_length_s: float,
) -> None:
    ekf = make_ekf(NOISE, _options(history_length_s=history_length_s, out_of_order_horizon_s=0.2))
    samples = _samples()
    for s in samples[:200]:
        ekf.feed(s)
    old = next(s for s in samples if isinstance(s, VisionSample) and s.t_s < ekf.t_s - 0.25)
    before, n_smoothed = _state(ekf), len(ekf.smoothed())
    with pytest.raises(SampleError, match=r"vision sample at t=.* beyond the out-of-order horizon"):
        ekf.feed(old)
    for a, b in zip(before, _state(ekf), strict=True):
        np.testing.assert_array_equal(a, b)
    assert len(ekf.smoothed()) == n_smoothed
    assert ekf.out_of_order["rejected_too_old"] == 1
    assert ekf.extra_metrics()["out_of_order"]["rejected_too_old"] == 1
    # within the horizon: accepted (inserted, or as current in the paper mode)
    recent = next(s for s in samples if isinstance(s, VisionSample) and s.t_s > ekf.t_s - 0.1)
    ekf.feed(dataclasses.replace(recent))
    assert ekf.out_of_order["accepted" if history_length_s else "accepted_as_current"] == 1


def test_paper_mode_rejects_late_encoder_history_mode_inserts_it() -> None:
    samples = _samples()
    enc = [i for i, s in enumerate(samples) if isinstance(s, EncoderSample)][10]
    held = samples[enc]
    rest = samples[:enc] + samples[enc + 1 : enc + 6]
    paper = make_ekf(NOISE, _options())
    hist = make_ekf(NOISE, _options(history_length_s=0.5))
    for s in rest:
        paper.feed(s)
        hist.feed(s)
    with pytest.raises(SampleError, match=r"encoder sample .*\(out of order"):
        paper.feed(held)
    assert paper.out_of_order["rejected_out_of_order"] == 1
    hist.feed(held)
    ordered = make_ekf(NOISE, _options())
    for s in samples[: enc + 6]:
        ordered.feed(s)
    np.testing.assert_allclose(hist.x, ordered.x, atol=1e-12)


def test_late_sample_older_than_history_rejected() -> None:
    ekf = make_ekf(NOISE, _options(history_length_s=0.05, out_of_order_horizon_s=0.5))
    samples = _samples()
    for s in samples[:300]:
        ekf.feed(s)
    old = next(s for s in samples if isinstance(s, GyroSample) and 0.2 < ekf.t_s - s.t_s < 0.4)
    x0 = ekf.x
    with pytest.raises(SampleError, match="older than the EKF's history"):
        ekf.feed(old)
    np.testing.assert_array_equal(ekf.x, x0)
    assert ekf.out_of_order["rejected_before_history"] == 1


def test_history_is_bounded_by_time() -> None:
    samples = _samples(script=[(12.0, 0.2, 0.3)])
    ekf = make_ekf(NOISE, _options(history_length_s=0.3, history="none"))
    arrivals = _delayed(samples, lambda s: 0.05 if isinstance(s, VisionSample) else 0.0)
    rate = 50 + 100 + 30  # samples per second of the generator (encoder, gyro, vision)
    bound = int(0.3 * rate) + 3
    for s in arrivals:
        ekf.feed(s)
        assert ekf.history_samples <= bound
    assert ekf.max_history_samples <= bound
    assert ekf.rewinds > 300
    # a rewind re-applies the samples stamped in the lateness (50 ms: ~9), not the run
    assert ekf.reapplied_samples / ekf.rewinds <= 0.05 * rate + 2


# ----------------------------------------------------------------------------- gating


def _gated(**k) -> dict:
    return _options(
        gyro_rejection_threshold=k.get("gyro", 5.0),
        encoder_rejection_threshold=k.get("encoder", 5.0),
        vision_velocity_rejection_threshold=k.get("vision_velocity", 5.0),
        vision_pose_rejection_threshold=k.get("vision_pose", 5.0),
    )


def _corrupt(samples: list) -> tuple[list, dict[str, int]]:
    """Outliers: every 20th vision pose 0.3 d* and 0.3 rad off (5 % of frames, the
    fault catalogue's wrong homography), one gyro spike of 2 rad/s, one encoder jump of
    0.5 m/s."""
    out, n = [], {"vision_pose": 0, "gyro": 0, "encoder": 0}
    k_vis = 0
    for s in samples:
        if isinstance(s, VisionSample) and s.pose_valid and s.t_s > 1.0:
            k_vis += 1
            if k_vis % 20 == 0:
                s = dataclasses.replace(
                    s,
                    world_x_over_d=s.world_x_over_d + 0.3,
                    world_theta_rad=s.world_theta_rad + 0.3,
                )
                n["vision_pose"] += 1
        elif isinstance(s, GyroSample) and abs(s.t_s - 3.0) < 1e-9:
            s = dataclasses.replace(s, omega_radps=s.omega_radps + 2.0)
            n["gyro"] += 1
        elif isinstance(s, EncoderSample) and abs(s.t_s - 4.0) < 1e-9:
            s = dataclasses.replace(s, v_mps=s.v_mps + 0.5)
            n["encoder"] += 1
        out.append(s)
    return out, n


def test_gating_rejects_injected_outliers_and_keeps_good_samples() -> None:
    samples, truth = generate(CFG, seed=5, script=ARC, duration_s=ARC_S)
    bad, injected = _corrupt(samples)
    assert all(v > 0 for v in injected.values())
    clean = make_ekf(NOISE, _options())
    gated = make_ekf(NOISE, _gated())
    ungated = make_ekf(NOISE, _options())
    for s, b in zip(samples, bad, strict=True):
        clean.feed(s)
        gated.feed(b)
        ungated.feed(b)
    counts = gated.gate_counts()
    for group, n in injected.items():
        assert counts[group]["rejected"] == n, (group, counts)
    assert counts["vision_velocity"]["rejected"] == 0
    assert counts["vision_pose"]["tested"] > 150
    assert gated.estimate().mode.value == "full"

    def pos_err(e: GraphnavEkf) -> np.ndarray:
        est = e.smoothed()
        i = [truth.at(s.t_s) for s in est]
        return np.hypot([s.x_m for s in est] - truth.x_m[i], [s.y_m for s in est] - truth.y_m[i])

    rms = {k: float(np.sqrt(np.mean(pos_err(e) ** 2))) for k, e in
           {"clean": clean, "gated": gated, "ungated": ungated}.items()}  # fmt: skip
    assert rms["gated"] < 1.1 * rms["clean"]
    assert rms["ungated"] > 2.0 * rms["clean"]
    m = gated.extra_metrics()["gating"]
    assert m["vision_pose"]["threshold_sigma"] == 5.0
    assert ungated.extra_metrics()["gating"]["gyro"]["threshold_sigma"] is None


def test_gating_counts_survive_rewinds_once() -> None:
    bad, injected = _corrupt(_samples(script=ARC, duration_s=ARC_S))
    opts = _gated()
    opts["extensions"] = dataclasses.replace(opts["extensions"], history_length_s=0.5)
    late = make_ekf(NOISE, opts)
    for s in _delayed(bad, lambda s: 0.06 if isinstance(s, VisionSample) else 0.0):
        late.feed(s)
    ordered = make_ekf(NOISE, _gated())
    for s in bad:
        ordered.feed(s)
    assert late.gate_counts() == ordered.gate_counts()
    assert late.gate_counts()["vision_pose"]["rejected"] == injected["vision_pose"]
    np.testing.assert_allclose(late.x, ordered.x, atol=1e-9)


# Prior of a fresh filter (the loose test options): diagonal P of the initial stds.
_P0 = OPTIONS


def _draw(group: str, rng: np.random.Generator):
    """One sample of ``group`` at the prior (t0 = 0: no predict), its innovation drawn
    from N(0, S) with S = H P0 H' + R (15b) computed here by hand."""
    n = LOOSE_NOISE
    if group == "gyro":
        s = math.sqrt(_P0.initial_bias_std_radps**2 + _P0.initial_velocity_std**2
                      + n.gyro_std_radps**2)  # fmt: skip
        return GyroSample(0.0, s * rng.standard_normal())
    if group == "encoder":
        # at rest the std (16) is the floor: R = floor^2
        sw = math.sqrt(_P0.initial_velocity_std**2 + n.omega_std_floor_radps**2)
        sv = math.sqrt(_P0.initial_velocity_std**2 + n.v_std_floor_mps**2)
        w, v = sw * rng.standard_normal(), sv * rng.standard_normal()
        # (16) depends on the measured values: keep them tiny against the prior so that
        # R stays the floor to < 1 %
        return EncoderSample(0.0, 0, 0, 1e-4, v, w)
    d = _P0.d_star_m
    sxy = math.sqrt(_P0.initial_pose_std_m**2 + (n.sigma_xy_d_over_d * d) ** 2)
    sth = math.sqrt(_P0.initial_theta_std_rad**2 + n.sigma_theta_d_rad**2)
    xy, th = sxy * rng.standard_normal(2), sth * rng.standard_normal()
    nan = float("nan")
    return VisionSample(
        t_s=0.0, anchor_id=0, anchor_t_s=0.0, chain_event=False, rel_x_over_d=0.0,
        rel_y_over_d=0.0, rel_theta_rad=0.0, world_x_over_d=xy[0] / d, world_y_over_d=xy[1] / d,
        world_theta_rad=th, omega_radps=nan, v_over_d_per_s=nan, vy_over_d_per_s=nan,
        pose_valid=True, velocity_valid=False,
    )  # fmt: skip


@settings(max_examples=12, deadline=None)
@given(
    group=st.sampled_from(["gyro", "encoder", "vision_pose"]),
    k_sigma=st.floats(0.5, 3.5),
    seed=st.integers(0, 2**32 - 1),
)
def test_gate_passes_chi_square_fraction_of_consistent_innovations(
    group: str, k_sigma: float, seed: int
) -> None:
    """With a correct model, y'S^-1 y ~ chi2(m): a fraction chi2.cdf(k^2, m) passes."""
    m = {"gyro": 1, "encoder": 2, "vision_pose": 3}[group]
    rng = np.random.default_rng(seed)
    n = 1000
    ext = dataclasses.replace(_OFF, **{f"{group}_rejection_threshold": k_sigma})
    rejected = 0
    for _ in range(n):
        ekf = GraphnavEkf(LOOSE_NOISE, OPTIONS, ext)
        ekf.feed(_draw(group, rng))
        c = ekf.gate_counts()[group]
        assert c["tested"] == 1
        rejected += c["rejected"]
    p = chi2.cdf(k_sigma**2, m)
    tol = 5.0 * math.sqrt(p * (1.0 - p) / n) + 0.01  # 5 binomial sigmas + R's (16) slack
    assert abs((n - rejected) / n - p) <= tol


def test_config_keys_build_history_and_gates() -> None:
    cfg = gconfig.apply_overrides(
        CFG,
        [
            "estimator.ekf.history_length_s=0.5",
            "estimator.ekf.vision_pose_rejection_threshold=4.03",
            "estimator.out_of_order_horizon_s=0.3",
        ],
    )
    ekf = build_ekf(cfg, calibrated_copy(cfg))
    assert ekf.extensions.history_length_s == 0.5
    assert ekf.extensions.out_of_order_horizon_s == 0.3
    assert ekf.extensions.vision_pose_rejection_threshold == 4.03
    assert ekf.extensions.gyro_rejection_threshold == math.inf  # 0 in the config = off
    paper = build_ekf(CFG, calibrated_copy(CFG))
    assert paper.extensions.history_length_s == 0.0
    assert math.isinf(paper.extensions.encoder_rejection_threshold)
    with pytest.raises(gconfig.ConfigError, match="history_length_s"):
        gconfig.apply_overrides(CFG, ["estimator.ekf.history_length_s=-1"])


def test_known_stamp_offsets_place_samples_at_capture_time() -> None:
    """Stamps late by per-stream offsets (arrival stamping, graphnav/sim/stamps.py), fed
    in stamp order: with the offsets known the history EKF equals the EKF fed capture
    times; without them it does not (it can only fix delivery lateness)."""
    samples = _samples()
    offsets = {GyroSample: 0.009, EncoderSample: 0.012, VisionSample: 0.030}

    def stamped(s):
        o = offsets[type(s)]
        if isinstance(s, VisionSample):
            return dataclasses.replace(s, t_s=s.t_s + o, anchor_t_s=s.anchor_t_s + o)
        return dataclasses.replace(s, t_s=s.t_s + o)

    arrivals = sorted((stamped(s) for s in samples), key=lambda s: s.t_s)
    ordered = make_ekf(NOISE, _options())
    for s in samples:
        ordered.feed(s)
    known = make_ekf(NOISE, _options(history_length_s=0.5, time_offsets_s=(0.009, 0.012, 0.030)))
    unknown = make_ekf(NOISE, _options(history_length_s=0.5))
    for s in arrivals:
        known.feed(s)
        unknown.feed(s)
    assert known.rewinds > 0 and unknown.rewinds == 0
    np.testing.assert_allclose(known.x, ordered.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(known.P, ordered.P, rtol=0, atol=1e-9)
    assert np.max(np.abs(unknown.x[:6] - ordered.x[:6])) > 1e-4
    with pytest.raises(ValueError, match="history_length_s"):
        make_ekf(NOISE, _options(time_offsets_s=(0.0, 0.0, 0.03)))
    with pytest.raises(gconfig.ConfigError, match="correct_time_offsets"):
        gconfig.apply_overrides(CFG, ["estimator.ekf.correct_time_offsets=true"])


def test_vision_time_before_frame_end_adds_to_the_camera_offset():
    """[estimator] vision_time_before_frame_end_s moves the EKF's corrected vision stamps
    back by that much more than the camera's calibrated offset."""
    from graphnav.estimators.ekf import ekf_extensions_from_config

    cfg = gconfig.apply_overrides(
        CFG,
        [
            "sensors.camera.time_offset_s=0.03",
            "estimator.ekf.history_length_s=0.5",
            "estimator.ekf.correct_time_offsets=true",
            "estimator.vision_time_before_frame_end_s=0.02",
        ],
    )
    offsets = ekf_extensions_from_config(cfg, calibrated_copy(cfg)).time_offsets_s
    assert offsets[2] == pytest.approx(calibrated_copy(cfg).camera_time_offset_s + 0.02)
