"""Loop closures for a filter: re-chain the vision world pose at revisits.

A graphnav addition, not in the paper, off by default (``[estimator]
rechain_at_revisits``). The paper's EKF reads only the chained world pose (17); at a
revisit (vision/revisit.py) this adapter re-derives the new anchor's world pose from
the OLD anchor's instead of from the chain,

    W_new = W_old * rel_revisit,     C = W_new * inv(world_chain)          (SE(2))

(``rel_revisit`` = the robot at the new anchor frame in the frame of the robot at the
old anchor, ``revisit_rel_*``; the product is (17)'s, :func:`vision.chain.chain_pose`),
and delivers every later vision pose of the chain as C * world_chain until the next
revisit replaces C. Each anchor's corrected world pose is stored at its chain event,
so a revisit of a corrected anchor inherits that correction. After a gap (a sample
with reason "reacquired ...") C is reset to the identity. Translations are in units
of d* like world_*. Not a pose graph: docs/design/estimators.md "Loop closures for a
filter (rechain)".
"""

from __future__ import annotations

import dataclasses
import math

from graphnav.core.measurements import VisionSample
from vision.chain import Pose2, chain_pose
from vision.revisit import relative_pose

__all__ = ["MAX_STORED_ANCHORS", "Rechainer"]

_IDENTITY: Pose2 = (0.0, 0.0, 0.0)
MAX_STORED_ANCHORS = 100_000  # a memory bound, not a tuning figure (a Table I run has ~75)


class Rechainer:
    """Stateful adapter on vision samples (module docstring); ``enabled`` False passes
    every sample through unchanged. ``counts``: revisits applied, revisits of an anchor
    never seen (its chain event not delivered), corrections reset after a gap."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._C: Pose2 = _IDENTITY
        self._anchors: dict[int, Pose2] = {}
        self.counts = {"applied": 0, "unknown_anchor": 0, "reset_after_gap": 0}

    @property
    def correction(self) -> Pose2:
        """The current correction C (x_over_d, y_over_d, theta_rad)."""
        return self._C

    def apply(self, s: VisionSample) -> VisionSample:
        """``s`` with its world pose corrected (pose-valid samples only)."""
        if not self.enabled or not isinstance(s, VisionSample) or not s.pose_valid:
            return s
        if not all(map(math.isfinite, (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad))):
            return s  # refused downstream with its own reason
        raw: Pose2 = (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad)
        if s.reason.startswith("reacquired"):
            if self._C != _IDENTITY:
                self.counts["reset_after_gap"] += 1
            self._C = _IDENTITY
        if s.has_revisit:
            old = self._anchors.get(s.revisit_anchor_id)
            if old is None:
                self.counts["unknown_anchor"] += 1
            else:
                rel = (s.revisit_rel_x_over_d, s.revisit_rel_y_over_d, s.revisit_rel_theta_rad)
                w_new = chain_pose(old, rel)
                # C * raw = w_new: C = w_new * inv(raw)
                inv_raw = relative_pose(raw, _IDENTITY)
                self._C = chain_pose(w_new, inv_raw)
                self.counts["applied"] += 1
        world = chain_pose(self._C, raw) if self._C != _IDENTITY else raw
        if s.chain_event and len(self._anchors) < MAX_STORED_ANCHORS:
            self._anchors.setdefault(s.anchor_id, world)
        if world is raw:
            return s
        return dataclasses.replace(
            s, world_x_over_d=world[0], world_y_over_d=world[1], world_theta_rad=world[2]
        )
