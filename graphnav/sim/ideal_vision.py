"""``[vision] mode = "ideal"``: VisionSample synthesised from ground truth.

The samples follow docs/design/vision.md "Vision sample semantics", as the real
front-end's do (rationale: docs/design/simulator.md "Ideal vision"):

* rel pose = T_anchor^-1 T_now (SE(2)), translation / d*, plus white noise
  (``rel_pos_std_over_d`` per axis, ``rel_theta_std_rad``), independent per frame;
  world pose = compose(anchor world pose, noisy rel pose) (17a), (17b), / d*.
* A chain event every ``chain_distance_m`` of true path length since the anchor: the
  new anchor's world pose is the noisy chained pose of the old set at the switch frame;
  rel restarts at exactly 0. The first sample opens anchor 0 with the TRUE pose.
* omega_radps = omega + N(0, omega_std_radps); v_over_d_per_s = v / d* + N(0,
  v_std_over_d_per_s); vy_over_d_per_s = N(0, v_std_over_d_per_s).
* Robot position inside a textureless patch: pose and velocity invalid, reason
  "textureless patch", numeric fields NaN, n_features 0. On leaving it a new anchor opens
  with W_new = (W_anchor T_anchor^-1) T_now (the chain's error kept) and the reason
  "reacquired after textureless patch".
* Valid samples: n_features = 100, inlier_ratio = 1, reproj_error_px = 0.

Six normals are drawn per frame from ``rng`` (stream determinism).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from graphnav.config.sim import Patch
from graphnav.core.measurements import VisionSample, wrap_angle
from graphnav.core.se2 import Pose2, between, compose, inverse
from vision.params import VisionParams

__all__ = [
    "NOMINAL_FEATURES",
    "in_patches",
    "IdealVision",
]

NAN = float("nan")
NOMINAL_FEATURES = 100


def in_patches(x_m: float, y_m: float, patches: Sequence[Patch]) -> bool:
    """True when world point (x, y) lies inside any patch (boundaries inclusive)."""
    return any(p.x_min_m <= x_m <= p.x_max_m and p.y_min_m <= y_m <= p.y_max_m for p in patches)


class IdealVision:
    """Synthesises one VisionSample per camera frame from the true state."""

    def __init__(
        self,
        vision: VisionParams,
        d_star_m: float,
        patches: Sequence[Patch],
        rng: np.random.Generator,
    ) -> None:
        if not d_star_m > 0:
            raise ValueError(f"d_star_m: must be > 0, got {d_star_m!r}")
        self.params = vision.ideal
        self.d_star_m = float(d_star_m)
        self.patches = tuple(patches)
        self._rng = rng
        self._anchor_id = -1
        self._anchor_t_s = NAN
        self._anchor_true: Pose2 = (0.0, 0.0, 0.0)
        self._anchor_world_m: Pose2 = (0.0, 0.0, 0.0)
        self._path_m = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._lost = False

    def _open_anchor(self, t_s: float, true_now: Pose2, world_m: Pose2) -> None:
        self._anchor_id += 1
        self._anchor_t_s = t_s
        self._anchor_true = true_now
        self._anchor_world_m = world_m
        self._path_m = 0.0

    def observe(
        self,
        t_s: float,
        x_m: float,
        y_m: float,
        theta_rad: float,
        v_mps: float,
        omega_radps: float,
    ) -> VisionSample:
        """The vision sample of the frame at t_s, from the true pose and twist."""
        p = self.params
        d = self.d_star_m
        # Fixed number of draws per frame (stream determinism).
        n = self._rng.standard_normal(6).tolist()
        true_now: Pose2 = (x_m, y_m, wrap_angle(theta_rad))
        if self._last_xy is not None:
            self._path_m += math.hypot(x_m - self._last_xy[0], y_m - self._last_xy[1])
        self._last_xy = (x_m, y_m)

        if in_patches(x_m, y_m, self.patches):
            self._lost = True
            return VisionSample(
                t_s=t_s, anchor_id=self._anchor_id, anchor_t_s=self._anchor_t_s,
                chain_event=False, rel_x_over_d=NAN, rel_y_over_d=NAN, rel_theta_rad=NAN,
                world_x_over_d=NAN, world_y_over_d=NAN, world_theta_rad=NAN,
                omega_radps=NAN, v_over_d_per_s=NAN, vy_over_d_per_s=NAN,
                pose_valid=False, velocity_valid=False, reason="textureless patch",
                n_features=0, inlier_ratio=NAN, reproj_error_px=NAN,
            )  # fmt: skip

        reason = ""
        chain = False
        if self._anchor_id < 0:
            self._open_anchor(t_s, true_now, true_now)
            chain = True
        elif self._lost:
            error = compose(self._anchor_world_m, inverse(self._anchor_true))
            self._open_anchor(t_s, true_now, compose(error, true_now))
            chain = True
            reason = "reacquired after textureless patch"
        self._lost = False

        if chain:
            rel_m: Pose2 = (0.0, 0.0, 0.0)
        else:
            rel_true = between(self._anchor_true, true_now)
            rel_m = (
                rel_true[0] + d * p.rel_pos_std_over_d * n[0],
                rel_true[1] + d * p.rel_pos_std_over_d * n[1],
                wrap_angle(rel_true[2] + p.rel_theta_std_rad * n[2]),
            )
            if self._path_m >= p.chain_distance_m:
                # Chain event: the new anchor's world pose is the chained (17) pose now.
                world_switch = compose(self._anchor_world_m, rel_m)  # (17a), (17b)
                self._open_anchor(t_s, true_now, world_switch)
                rel_m = (0.0, 0.0, 0.0)
                chain = True
        world_m = compose(self._anchor_world_m, rel_m)  # (17a), (17b)
        return VisionSample(
            t_s=t_s,
            anchor_id=self._anchor_id,
            anchor_t_s=self._anchor_t_s,
            chain_event=chain,
            rel_x_over_d=rel_m[0] / d,
            rel_y_over_d=rel_m[1] / d,
            rel_theta_rad=rel_m[2],
            world_x_over_d=world_m[0] / d,
            world_y_over_d=world_m[1] / d,
            world_theta_rad=world_m[2],
            omega_radps=omega_radps + p.omega_std_radps * n[3],
            v_over_d_per_s=v_mps / d + p.v_std_over_d_per_s * n[4],
            vy_over_d_per_s=p.v_std_over_d_per_s * n[5],
            pose_valid=True,
            velocity_valid=True,
            reason=reason,
            n_features=NOMINAL_FEATURES,
            inlier_ratio=1.0,
            reproj_error_px=0.0,
        )
