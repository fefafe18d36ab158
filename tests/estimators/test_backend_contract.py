"""What every back-end shares: one sample validation, options mapped from the config by
name (each default in one place), the calibrated copy from the contract (no estimator
imports the simulator), and the smoother answering for gtsam."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from types import SimpleNamespace

import pytest

from ekf_reference.params import EkfNoise, EkfOptions
from graphnav import config as config_mod
from graphnav.core.measurements import EncoderSample, GyroSample, SampleError, VisionSample
from graphnav.estimators.ekf import build_ekf, fields_by_name
from graphnav.estimators.ekf_extensions import EkfExtensions
from graphnav.estimators.smoother import build_smoother
from graphnav.estimators.smoother.floor import cheapest_update
from graphnav.sim.calibration import calibrated_copy

CFG = config_mod.from_dict({})


def _vision(**kw) -> VisionSample:
    base = dict(
        t_s=0.1, anchor_id=0, anchor_t_s=0.0, chain_event=False, rel_x_over_d=0.0,
        rel_y_over_d=0.0, rel_theta_rad=0.0, world_x_over_d=0.0, world_y_over_d=0.0,
        world_theta_rad=0.0, omega_radps=0.0, v_over_d_per_s=0.0, vy_over_d_per_s=0.0,
        pose_valid=True, velocity_valid=True,
    )  # fmt: skip
    base.update(kw)
    return VisionSample(**base)


BAD = [
    (_vision(rel_theta_rad=math.nan), "rel_theta_rad"),  # only the smoother checked it
    (_vision(v_over_d_per_s=150.0), "v_over_d_per_s"),  # plausibility bounds
    (_vision(omega_radps=-101.0), "omega_radps"),
    (EncoderSample(0.1, 0, 0, 0.02, 10.5, 0.0), "v_mps"),
    (EncoderSample(0.1, 0, 0, 0.0, 0.1, 0.0), "dt_s"),
    (GyroSample(0.1, 150.0), "omega_radps"),
    (GyroSample(0.1, math.inf), "omega_radps"),
    (object(), "unknown sample type"),
]


@pytest.mark.parametrize(("sample", "field"), BAD, ids=[f for _, f in BAD])
def test_both_backends_reject_what_either_rejected(sample, field: str) -> None:
    calib = calibrated_copy(CFG)
    for est in (build_ekf(CFG, calib), build_smoother(CFG, calib)):
        est.feed(GyroSample(0.05, 0.01))
        before = est.estimate()
        with pytest.raises(SampleError, match=field):
            est.feed(sample)
        after = est.estimate()
        assert (after.t_s, after.x_m, after.theta_rad) == (
            before.t_s,
            before.x_m,
            before.theta_rad,
        )


def test_the_filter_types_have_no_defaults_of_their_own() -> None:
    """Every figure the config sets has its default there only."""
    for cls in (EkfNoise, EkfOptions, EkfExtensions):
        defaults = [f.name for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING]
        assert set(defaults) <= {"t0_s", "initial_state"}, (cls.__name__, defaults)


def test_ekf_figures_come_from_their_sections() -> None:
    cfg = config_mod.apply_overrides(
        CFG,
        [
            "sensors.encoder.delta_v=0.3",
            "vision.sigma_theta_d_rad=0.002",
            "estimator.noise.gyro.bias_rw_density_radps_sqrts=5e-4",
            "estimator.ekf.depth_unconverged_inflation=4.0",
            "estimator.out_of_order_horizon_s=0.25",
        ],
    )
    ekf = build_ekf(cfg, calibrated_copy(cfg))
    assert ekf.noise.delta_v == 0.3 and ekf.noise.sigma_theta_d_rad == 0.002
    assert ekf.noise.q_bias == 5e-4**2  # [estimator.noise.gyro], not [sensors.gyro]
    assert ekf.options.depth_unconverged_inflation == 4.0
    assert ekf.extensions.out_of_order_horizon_s == 0.25
    default = build_ekf(CFG, calibrated_copy(CFG))
    assert default.noise.q_bias == CFG.sensors.gyro.bias_rw_density_radps_sqrts**2


def test_fields_by_name_refuses_ambiguous_or_missing_fields() -> None:
    @dataclasses.dataclass(frozen=True)
    class Two:
        a: float
        b: float = 2.0

    assert fields_by_name(Two, (SimpleNamespace(a=1.0),)) == Two(1.0, 2.0)
    assert fields_by_name(Two, (SimpleNamespace(a=1.0, b=3.0),)) == Two(1.0, 3.0)
    assert fields_by_name(Two, (), a=5.0) == Two(5.0)
    with pytest.raises(TypeError, match="more than one"):
        fields_by_name(Two, (SimpleNamespace(a=1.0), SimpleNamespace(a=2.0)))
    with pytest.raises(TypeError, match="in no config section"):
        fields_by_name(Two, (SimpleNamespace(b=1.0),))


def test_estimators_and_the_contract_import_no_simulator() -> None:
    """Importing every estimator module, the contract and the config loads nothing of
    graphnav.sim (the calibrated copy's type lives in graphnav.core)."""
    code = (
        "import sys\n"
        "import ekf_reference.ekf, graphnav.config, graphnav.core.calibration\n"
        "import graphnav.core.measurements, graphnav.estimators.ekf\n"
        "import graphnav.estimators.registry, graphnav.estimators.baselines\n"
        "import graphnav.estimators.rechain, graphnav.estimators.smoother.smoother\n"
        "bad = sorted(m for m in sys.modules if m.startswith('graphnav.sim'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == "", f"imported: {out}"


def test_the_cheapest_update_runs_with_a_full_window() -> None:
    step = cheapest_update(lag_s=1.0, keyframe_rate_hz=10.0)
    step()  # one more keyframe, marginalising
