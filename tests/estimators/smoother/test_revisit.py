"""Revisit factors (loop closures) in the smoother: a circle driven twice with a chain
that drifts (a rotation-scale error on every relative pose, as a focal-length error
gives); revisits of the first lap's anchors bound the drift, the old anchors stay in
the window, and a revisit to an anchor the smoother never kept is counted, not used."""

from __future__ import annotations

import dataclasses
import math

import pytest

from graphnav.core.measurements import VisionSample
from vision.revisit import relative_pose

from .scenario import l2_errors, make_cfg, rms, run

LAP_S = 2 * math.pi / 0.4  # v = 0.2 m/s, omega = 0.4 rad/s: radius 0.5 m


def _compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


class DriftingChainWithRevisits:
    """Vision filter: rel theta scaled by (1 + eps) (the chain drifts in heading); at a
    chain event within ``radius`` (units of d*) of an anchor older than ``min_age_s``,
    the revisit fields from the UNBIASED poses (a revisit spans a small rotation)."""

    def __init__(self, eps: float, revisits: bool, min_age_s: float = 4.0, radius: float = 0.1):
        self.eps, self.revisits, self.min_age_s, self.radius = eps, revisits, min_age_s, radius
        self.anchor_true = self.anchor_biased = None
        self.stored: list[tuple[int, float, tuple]] = []
        self.n_revisits = 0

    def _bias(self, rel):
        return (rel[0], rel[1], rel[2] * (1.0 + self.eps))

    def __call__(self, s: VisionSample) -> VisionSample:
        if not s.pose_valid:
            return s
        world = (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad)
        fields = {}
        if s.chain_event:
            if self.anchor_true is None:
                self.anchor_true = self.anchor_biased = world
            else:
                rel_old = relative_pose(self.anchor_true, world)
                self.anchor_biased = _compose(self.anchor_biased, self._bias(rel_old))
                self.anchor_true = world
            if self.revisits:
                for aid, t_a, w_a in self.stored:
                    near = math.hypot(world[0] - w_a[0], world[1] - w_a[1]) < self.radius
                    if near and s.t_s - t_a >= self.min_age_s:
                        r = relative_pose(w_a, world)
                        fields = dict(
                            revisit_anchor_id=aid, revisit_anchor_t_s=t_a,
                            revisit_rel_x_over_d=r[0], revisit_rel_y_over_d=r[1],
                            revisit_rel_theta_rad=r[2],
                        )  # fmt: skip
                        self.n_revisits += 1
                        break
            self.stored.append((s.anchor_id, s.anchor_t_s, world))
        rel = self._bias((s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad))
        w = _compose(self.anchor_biased, rel)
        return dataclasses.replace(
            s, rel_x_over_d=rel[0], rel_y_over_d=rel[1], rel_theta_rad=rel[2],
            world_x_over_d=w[0], world_y_over_d=w[1], world_theta_rad=w[2], **fields,
        )  # fmt: skip


def revisit_cfg(enabled: bool):
    return make_cfg(
        {
            "run": {
                "script": [
                    {"duration_s": 1.0, "v_mps": 0.0, "omega_radps": 0.0},
                    {"duration_s": 100.0, "v_mps": 0.2, "omega_radps": 0.4},
                ]
            },
            "vision.revisit": {"enabled": enabled},
        },
        duration_s=1.0 + 2.2 * LAP_S,
    )


@pytest.fixture(scope="module")
def laps():
    out = {}
    for enabled in (False, True):
        filt = DriftingChainWithRevisits(eps=0.03, revisits=enabled)
        out[enabled] = (run(revisit_cfg(enabled), vision_filter=filt), filt)
    return out


def test_revisits_bound_the_drift_of_the_second_lap(laps) -> None:
    (plain, _), (closed, filt) = laps[False], laps[True]
    assert filt.n_revisits >= 3
    metrics = closed.smoother.extra_metrics()["revisits"]
    assert metrics["added"] == filt.n_revisits
    assert metrics["old_anchor_not_kept"] == 0
    assert "revisits" not in plain.smoother.extra_metrics()
    t0 = 1.0 + 1.2 * LAP_S  # from a fifth into the second lap on
    e_plain, e_closed = rms(l2_errors(plain, t0)), rms(l2_errors(closed, t0))
    assert e_closed < 0.5 * e_plain, (e_closed, e_plain)


def test_old_anchors_stay_in_the_window(laps) -> None:
    closed, _ = laps[True]
    sm = closed.smoother
    live = set(sm.fixed_lag_smoother.timestamps().keys())
    kept = set(sm._kept_anchors.values())
    assert len(kept) >= 10
    assert kept <= live
    # the Rerun factor-graph view draws them (graphnav/recording/layout.py FACTOR_TYPES)
    _, edges = sm.graph_snapshot()
    revisit_edges = [keys for kind, keys in edges if kind == "revisit"]
    assert len(revisit_edges) == sm.extra_metrics()["revisits"]["added"]
    assert all(len(keys) == 2 for keys in revisit_edges)


def test_a_revisit_to_an_unknown_anchor_is_counted_not_used() -> None:
    cfg = revisit_cfg(True)
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, duration_s=6.0))

    def unknown_revisit(s: VisionSample) -> VisionSample:
        if s.chain_event and s.anchor_id > 0:
            return dataclasses.replace(
                s, revisit_anchor_id=999, revisit_anchor_t_s=0.0, revisit_rel_x_over_d=0.0,
                revisit_rel_y_over_d=0.0, revisit_rel_theta_rad=0.0,
            )  # fmt: skip
        return s

    res = run(cfg, vision_filter=unknown_revisit)
    m = res.smoother.extra_metrics()["revisits"]
    assert m["added"] == 0 and m["old_anchor_not_kept"] >= 1
