"""Revisits: the front-end's loop closures against older anchors (graphnav addition).

Not in the paper, whose chain (17) only ever links an anchor to the one before it, so
its error is a random walk over chain events (docs/results/error_budget.md). On a path that
comes back (the Lissajous of Tables I and II runs three circuits) a new anchor frame
often sees the ceiling of an older anchor again. With ``[vision.revisit] enabled`` the
front-end keeps every anchor's image and feature points (:class:`AnchorStore`), and at
each chain event (not after a feature loss) it looks for the stored anchor nearest to
the new anchor's chained world pose (older than ``min_age_s``, within
``max_offset_over_d`` and ``max_heading_deg``). The old anchor's points are tracked into
the current image from its appearance warped by the homography PREDICTED from the two
chained poses (:func:`predicted_pixel_homography`; ``lk_levels`` pyramid levels absorb
the chain's drift, tens of pixels) and fitted and decomposed exactly like the set's own
anchor (:meth:`vision.frontend.Frontend._pose`). The result, the robot at the new anchor
frame relative to the robot at the old anchor frame, is reported on the chain-event
sample (``VisionSample.revisit_*``) when at least ``min_inliers`` points agree and it is
within ``max_offset_over_d`` of the prediction (a repeating ceiling, e.g. the ``tiles``
texture's 600 mm grid, could otherwise match a neighbouring tile).

The chained world pose (17) is NOT changed by a revisit: the paper's EKF (and any
back-end that ignores the fields) sees exactly the samples it saw before. The smoother
adds it as a discrete-homography factor between the two anchor keyframes
(graphnav/estimators/smoother/vision_factors.py, ``_revisit_factor``), which it keeps in its window.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from vision.chain import Pose2
from vision.params import RevisitParams

__all__ = [
    "N_CEILING_CAM",
    "StoredAnchor",
    "relative_pose",
    "predicted_pixel_homography",
    "AnchorStore",
]

N_CEILING_CAM = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class StoredAnchor:
    anchor_id: int
    t_s: float
    image: np.ndarray  # raw (distorted) grey image of the anchor frame
    pts_px: np.ndarray  # (N, 2) raw feature points detected at the anchor frame
    world: Pose2  # the chained world pose (17) of the anchor frame (x/d*, y/d*, theta)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def relative_pose(a: Pose2, b: Pose2) -> Pose2:
    """Pose b in the frame of pose a: inv(a) * b (translations in the same units)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, _wrap(b[2] - a[2]))


def predicted_pixel_homography(rel: Pose2, K: np.ndarray, R_robot_camera: np.ndarray) -> np.ndarray:
    """Pixel homography anchor -> current of the ceiling plane (normal e3, at unit depth)
    for the robot pose ``rel`` (the current robot in the anchor robot frame, translation
    over d*): the inverse of :func:`vision.chain.relative_robot_pose`.

    R_anchor_robot = Rz(theta) = Rrc R^T Rrc^T gives R = (Rrc^T Rz Rrc)^T; p / d* =
    Rrc (-R^T T / d*) gives T / d* = -R Rrc^T p; then H = R + (T / d*) n^T (3) and
    G = K H K^-1. The lever arm is ignored (a few cm: a prediction, not a measurement).
    """
    x, y, th = rel
    c, s = math.cos(th), math.sin(th)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    Rrc = np.asarray(R_robot_camera, dtype=float)
    R = (Rrc.T @ Rz @ Rrc).T
    t_over_d = -R @ (Rrc.T @ np.array([x, y, 0.0]))
    H = R + np.outer(t_over_d, N_CEILING_CAM)  # (3)
    K = np.asarray(K, dtype=float)
    return K @ H @ np.linalg.inv(K)


class AnchorStore:
    """Anchors kept for revisits, oldest first (at most ``params.max_anchors``)."""

    def __init__(self, params: RevisitParams) -> None:
        self.params = params
        self._anchors: OrderedDict[int, StoredAnchor] = OrderedDict()

    def __len__(self) -> int:
        return len(self._anchors)

    def add(self, anchor: StoredAnchor) -> None:
        self._anchors[anchor.anchor_id] = anchor
        while len(self._anchors) > self.params.max_anchors:
            self._anchors.popitem(last=False)

    def candidate(self, world: Pose2, t_s: float) -> StoredAnchor | None:
        """The stored anchor nearest to ``world`` (in position) that is older than
        ``min_age_s`` and within ``max_offset_over_d`` and ``max_heading_deg``."""
        p = self.params
        max_heading = math.radians(p.max_heading_deg)
        best, best_d = None, math.inf
        for a in self._anchors.values():
            if a.t_s > t_s - p.min_age_s:
                continue
            d = math.hypot(world[0] - a.world[0], world[1] - a.world[1])
            heading_ok = abs(_wrap(world[2] - a.world[2])) <= max_heading
            if d <= p.max_offset_over_d and heading_ok and d < best_d:
                best, best_d = a, d
        return best
