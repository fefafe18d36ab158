"""Re-chaining the vision world pose at revisits (graphnav/estimators/rechain.py): the algebra, the
bookkeeping, the configuration checks, and an EKF whose drifting chain it corrects."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from graphnav import config as config_mod
from graphnav.core.errors import UserError
from graphnav.core.measurements import VisionSample
from graphnav.estimators.rechain import Rechainer
from graphnav.estimators.registry import build_estimator
from graphnav.runtime.feed import make_rechain
from tests.estimators.smoother.scenario import l2_errors, rms, run
from tests.estimators.smoother.test_revisit import LAP_S, DriftingChainWithRevisits, revisit_cfg
from vision.chain import chain_pose
from vision.frontend import REACQUIRED
from vision.revisit import relative_pose

pose = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi + 1e-6, math.pi - 1e-6))


def _sample(t, world, *, anchor_id=0, chain_event=False, revisit=None, reason=""):
    fields = {}
    if revisit is not None:
        aid, rel = revisit
        fields = dict(
            revisit_anchor_id=aid, revisit_anchor_t_s=0.0, revisit_rel_x_over_d=rel[0],
            revisit_rel_y_over_d=rel[1], revisit_rel_theta_rad=rel[2],
        )  # fmt: skip
    return VisionSample(
        t_s=t, anchor_id=anchor_id, anchor_t_s=t, chain_event=chain_event, pose_valid=True,
        velocity_valid=True, rel_x_over_d=0.0, rel_y_over_d=0.0, rel_theta_rad=0.0,
        world_x_over_d=world[0], world_y_over_d=world[1], world_theta_rad=world[2],
        omega_radps=0.0, v_over_d_per_s=0.0, vy_over_d_per_s=0.0, reason=reason, **fields,
    )  # fmt: skip


def _world(s):
    return (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad)


def _close(a, b, tol=1e-9):
    d = math.remainder(a[2] - b[2], 2 * math.pi)
    return abs(a[0] - b[0]) < tol and abs(a[1] - b[1]) < tol and abs(d) < tol


@given(old=pose, drift=pose, rel=pose, later=pose)
def test_a_revisit_moves_the_new_anchor_onto_the_old_one_and_keeps_the_chain(
    old, drift, rel, later
):
    r = Rechainer(True)
    r.apply(_sample(0.0, old, anchor_id=1, chain_event=True))
    raw_new = chain_pose(drift, rel)  # the drifted chain's pose of the new anchor
    out = r.apply(_sample(20.0, raw_new, anchor_id=7, chain_event=True, revisit=(1, rel)))
    assert _close(_world(out), chain_pose(old, rel))
    # a later pose of the new set keeps its pose relative to the new anchor
    raw_later = chain_pose(raw_new, later)
    out2 = r.apply(_sample(21.0, raw_later, anchor_id=7))
    assert _close(relative_pose(_world(out), _world(out2)), later, 1e-7)
    assert r.counts["applied"] == 1


def test_disabled_passes_samples_through_unchanged():
    r = Rechainer(False)
    s = _sample(1.0, (0.3, 0.1, 0.2), chain_event=True, revisit=(0, (0.0, 0.0, 0.0)))
    assert r.apply(s) is s


def test_unknown_anchor_is_counted_and_a_gap_resets_the_correction():
    r = Rechainer(True)
    r.apply(_sample(0.0, (0.0, 0.0, 0.0), anchor_id=0, chain_event=True))
    s = r.apply(
        _sample(5.0, (1.0, 0.0, 0.0), anchor_id=3, chain_event=True, revisit=(42, (0, 0, 0)))
    )
    assert r.counts["unknown_anchor"] == 1 and _world(s) == (1.0, 0.0, 0.0)
    r.apply(_sample(9.0, (0.2, 0.1, 0.3), anchor_id=4, chain_event=True, revisit=(0, (0.1, 0, 0))))
    assert r.correction != (0.0, 0.0, 0.0)
    after_gap = _sample(12.0, (2.0, 1.0, 0.5), anchor_id=5, chain_event=True, reason=REACQUIRED)
    assert _world(r.apply(after_gap)) == (2.0, 1.0, 0.5)
    assert r.counts["reset_after_gap"] == 1 and r.correction == (0.0, 0.0, 0.0)


def test_configurations_that_cannot_use_it_are_refused_naming_the_key():
    cfg = config_mod.from_dict({"estimator": {"rechain_at_revisits": True}})
    with pytest.raises(UserError, match="vision.revisit.enabled"):
        make_rechain(cfg)
    cfg = config_mod.override(cfg, "vision.revisit.enabled", True)
    assert make_rechain(cfg).enabled
    with pytest.raises(UserError, match="smoother takes revisits as factors"):
        make_rechain(config_mod.override(cfg, "estimator.backend", "smoother"))


def test_rechaining_bounds_the_ekf_drift_of_the_second_lap():
    """The smoother's drifting-chain drive (tests/estimators/smoother/test_revisit.py), fed to the
    paper's EKF with and without re-chaining at the revisits."""
    errors = {}
    for on in (False, True):
        cfg = revisit_cfg(True)
        filt = DriftingChainWithRevisits(eps=0.03, revisits=True)
        rechain = Rechainer(on)

        def vision(s, filt=filt, rechain=rechain):
            return rechain.apply(filt(s))

        res = run(cfg, vision_filter=vision, estimator=build_estimator(cfg, "ekf"))
        errors[on] = rms(l2_errors(res, 1.0 + 1.2 * LAP_S))
        if on:
            assert rechain.counts["applied"] == filt.n_revisits >= 3
    assert errors[True] < 0.5 * errors[False], errors
