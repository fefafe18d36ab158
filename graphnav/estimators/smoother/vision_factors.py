"""A vision sample's factors on a keyframe: the feature set's anchor, the chain link
and the chained-pose fallback, revisits, the time of the twist, and the chi-square
test at insertion (a mixin of :class:`graphnav.estimators.smoother.smoother.Smoother`, whose
``__init__`` holds the state; the models are in the docstring of
graphnav/estimators/smoother/smoother.py, the factor maths in
:mod:`graphnav.estimators.smoother.factors`
and :mod:`graphnav.estimators.smoother.calibration`).
"""

from __future__ import annotations

import bisect

import gtsam
import numpy as np

from graphnav.core.measurements import VisionSample
from graphnav.core.se2 import compose, inverse
from graphnav.estimators.smoother import calibration as calibvars
from graphnav.estimators.smoother import factors
from graphnav.estimators.smoother.calibration import TIME_OFFSET
from graphnav.estimators.smoother.keys import key_index, key_kind, pose_key, velocity_key

__all__ = ["VisionFactorsMixin"]

_ANCHOR_MATCH_S = 1e-6


class VisionFactorsMixin:
    """:meth:`_vision_factors` and its helpers (called by Smoother's :meth:`_update`)."""

    def _vision_factors(
        self,
        s: VisionSample,
        k: int,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values | None = None,
    ) -> bool:
        """Add the vision factors of ``s`` on keyframe ``k``; True if any was added.
        ``values``: this update's new variables (initial values), for the chi-square
        test at insertion (:meth:`_add_vision`)."""
        self._new_values = values if values is not None else gtsam.Values()
        vis, sp = self._vis, self._sp
        builtin = self._builtin
        d_star, kern, kw = self._d_star_known_m, sp.robust_kernel, sp.robust_k
        xk, vk = pose_key(k), velocity_key(k)
        # Discrete homography: (anchor key or None for the chained fallback, z) or None.
        pose_meas: tuple[int | None, tuple[float, float, float]] | None = None
        link: tuple[int | None, tuple[float, float, float]] | None = None
        revisit = None
        if not s.pose_valid:
            self._set_world = None  # continuity of the chain broken (gap / lost set)
        else:
            if s.anchor_id != self._anchor_id:
                link = self._chain_link(s, xk)
                if self._anchor_id is None:
                    self._anchor_id_first = s.anchor_id
                self._anchor_id = s.anchor_id
                self._anchor_key = self._find_anchor(s, k)
                if self._anchor_key != xk:  # this frame gets its own rel / chained factor
                    link = None
                elif (s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad) != (0.0, 0.0, 0.0):
                    # the set opened on a sample moved to this keyframe's time
                    # (samples.shift_to_keyframe): its rel is now T(t_image)^-1 T(t_kf)
                    self._anchor_shift[xk] = (s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad)
                if self._keep_anchors and self._anchor_key is not None:
                    self._kept_anchors[s.anchor_id] = self._anchor_key
                    revisit = self._revisit_factor(s)
                self._set_world = compose(
                    (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad),
                    inverse((s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad)),
                )
            if self._anchor_key is None:
                pose_meas = (None, (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad))
            elif self._anchor_key != xk:  # at the anchor frame itself rel = identity
                rel = (s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad)
                pose_meas = (self._anchor_key, self._from_anchor_keyframe(self._anchor_key, rel))
        if link is not None and self._anchor_id_first == s.anchor_id:
            # The first set's anchor defines the world frame: as tight as x_0's prior.
            z = gtsam.Pose2(link[1][0] * self._depth, link[1][1] * self._depth, link[1][2])
            model = factors.gaussian([sp.initial_pose_std_m] * 2 + [sp.initial_pose_std_rad])
            self._add(graph, gtsam.PriorFactorPose2(xk, z, model), "prior")
        elif link is not None:
            z = link[1] if link[0] is None else self._from_anchor_keyframe(link[0], link[1])
            self._add_vision(graph, self._pose_factor(link[0], xk, z), "discrete_homography")
        if revisit is not None and self._add_vision(graph, revisit, "revisit"):
            self.revisits["added"] += 1
        vel = s.velocity_valid
        # where the twist applies: V_k, or between the keyframes around t - half a frame
        vk, at = self._velocity_at(s.t_s - self._velocity_back_s, k) if vel else (vk, None)
        offset = TIME_OFFSET in self._calib_priors
        mount = self._mount_keys != (None, None)
        if (
            not builtin
            and kern == "none"
            and vel
            and pose_meas is not None
            and not offset
            and not mount
        ):
            # One CustomFactor for both (exactly their sum): half the Python calls.
            sig = [vis.sigma_xy_d_over_d] * 2 + [vis.sigma_theta_d_rad]
            sig += [vis.sigma_omega_c_radps, vis.sigma_v_c_over_d_per_s]
            f = factors.vision_factor(
                pose_meas[0],
                xk,
                vk,
                self._dkey,
                pose_meas[1],
                s.omega_radps,
                s.v_over_d_per_s,
                factors.gaussian(sig),
                at,
            )
            self._add_vision(graph, f, "vision")
            return True
        if vel:
            if builtin:
                f = factors.continuous_homography_factor_known_depth(
                    vk,
                    s.omega_radps,
                    s.v_over_d_per_s,
                    d_star,
                    vis.sigma_omega_c_radps,
                    vis.sigma_v_c_over_d_per_s,
                    kern,
                    kw,
                    at,
                )
            else:
                f = factors.continuous_homography_factor(
                    vk, self._dkey, s.omega_radps, s.v_over_d_per_s, self._m_continuous, at
                )
            self._add_vision(graph, f, "continuous_homography")
        if pose_meas is not None:
            anchor, z = pose_meas
            self._add_vision(graph, self._pose_factor(anchor, xk, z), "discrete_homography")
        return vel or s.pose_valid

    def _velocity_at(self, t_s: float, k: int) -> tuple[int, factors.VelocityAt]:
        """(velocity key, factors.VelocityAt) of the twist at ``t_s`` for a vision sample on
        keyframe ``k``: V_k itself when [estimator.smoother] vision_velocity_time is
        "frame"; else the keyframes around ``t_s`` (at most up to k), interpolated
        linearly as the odometry factors are, V(t) = (1 - w) V_j + w V_j+1. At or after
        keyframe k, before the first keyframe, or when V_j has left the window: the
        nearest keyframe's velocity alone."""
        if self._velocity_back_s == 0.0:
            return velocity_key(k), factors.AT_KEYFRAME
        hi = bisect.bisect_left(self._kf_t, t_s, 0, k + 1)
        if hi > k:
            return velocity_key(k), factors.AT_KEYFRAME
        if hi == 0:
            return velocity_key(0), factors.AT_KEYFRAME
        key_prev = velocity_key(hi - 1)
        w = factors.interpolation_weight(t_s, self._kf_t[hi - 1], self._kf_t[hi])
        if w >= 1.0 or not (key_prev in self._stamps or self._new_values.exists(key_prev)):
            return velocity_key(hi), factors.AT_KEYFRAME
        return velocity_key(hi), (key_prev, w)

    def _add_vision(self, graph: gtsam.NonlinearFactorGraph, factor, kind: str) -> bool:
        """Add a vision factor unless the chi-square test at insertion rejects it
        ([estimator.smoother] vision_rejection_threshold, robot_localization's
        convention: the Mahalanobis distance of the factor's whitened residual at the
        current estimate, the new keyframe at its odometry prediction; counted per kind
        in ``vision_rejected``). Returns True if added."""
        threshold = self._sp.vision_rejection_threshold
        if threshold is not None:
            vals = gtsam.Values()
            for key in list(factor.keys()):  # noqa: SIM118 (a GTSAM KeyVector)
                if self._new_values.exists(key):
                    value = (
                        self._new_values.atPose2(key)
                        if key_kind(key) == "pose"
                        else self._new_values.atVector(key)
                    )
                elif key_kind(key) == "pose":
                    value = self._fls.calculateEstimatePose2(key)
                else:
                    value = self._fls.calculateEstimateVector(key)
                vals.insert(key, value)
            model = factor.noiseModel()
            if isinstance(model, gtsam.noiseModel.Robust):
                model = model.noise()
            distance = float(np.linalg.norm(model.whiten(factor.unwhitenedError(vals))))
            if distance > threshold:
                self.vision_rejected[kind] = self.vision_rejected.get(kind, 0) + 1
                return False
        self._add(graph, factor, kind)
        return True

    def _pose_factor(self, anchor: int | None, xk: int, z: tuple[float, float, float]):
        """Discrete-homography factor anchor -> x_k (rel z), or the chained world pose z
        on x_k when ``anchor`` is None."""
        vis, sp = self._vis, self._sp
        if TIME_OFFSET in self._calib_priors:
            v_anchor = None if anchor is None else velocity_key(key_index(anchor))
            if v_anchor is None or v_anchor in self._stamps:
                return calibvars.offset_pose_factor(
                    anchor,
                    v_anchor,
                    xk,
                    velocity_key(key_index(xk)),
                    self._dkey,
                    TIME_OFFSET,
                    self._calib.camera_time_offset_s,
                    z,
                    self._m_discrete,
                )
            # The anchor's twist left the window (only after a window reset): no offset.
        if anchor is not None and self._mount_keys != (None, None):
            return calibvars.mount_pose_factor(
                anchor, xk, self._dkey, *self._mount_keys, z, self._m_discrete
            )
        builtin = self._builtin
        d_star = self._d_star_known_m
        sig2 = (vis.sigma_xy_d_over_d, vis.sigma_theta_d_rad, sp.robust_kernel, sp.robust_k)
        if anchor is None and builtin:
            return factors.chained_pose_factor_known_depth(xk, z, d_star, *sig2)
        if anchor is None:
            return factors.chained_pose_factor(xk, self._dkey, z, self._m_discrete)
        if builtin:
            return factors.discrete_homography_factor_known_depth(anchor, xk, z, d_star, *sig2)
        return factors.discrete_homography_factor(anchor, xk, self._dkey, z, self._m_discrete)

    def _revisit_factor(self, s: VisionSample):
        """The revisit factor (module docstring) old anchor -> this set's anchor, or
        None (no revisit on ``s``, or the old anchor's key is no longer in the window:
        only after a window reset; counted)."""
        if not s.has_revisit:
            return None
        old = self._kept_anchors.get(s.revisit_anchor_id)
        if old is None or old not in self._stamps or old == self._anchor_key:
            self.revisits["old_anchor_not_kept"] += 1
            return None
        z = (s.revisit_rel_x_over_d, s.revisit_rel_y_over_d, s.revisit_rel_theta_rad)
        z = self._from_anchor_keyframe(old, z)
        B_new = self._anchor_shift.get(self._anchor_key)
        if B_new is not None:  # the new anchor's keyframe, from its image
            z = compose(z, B_new)
        return self._pose_factor(old, self._anchor_key, z)

    def _from_anchor_keyframe(
        self, anchor: int, z: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        """A pose ``z`` measured from the anchor IMAGE, expressed from the anchor KEYFRAME.

        A sample that opens a feature set can be attached to an existing keyframe at
        another time (samples.shift_to_keyframe): a late one to the nearest keyframe
        (:meth:`_insert_late_vision`), up to a keyframe period from its capture time,
        and one within min_keyframe_interval_s of the newest keyframe to that keyframe
        (:meth:`_feed_in_order`). That keyframe becomes the set's anchor key. Every
        later measurement of the set is relative to the anchor image, T(t_image)^-1 T(t),
        so it is re-expressed from the keyframe: T(t_kf)^-1 T(t) = B^-1 z, with B = T(t_image)^-1
        T(t_kf) the opening sample's shifted rel (the WNOA mean, second-order error).
        Without it the set's whole chain is rotated by omega (t_kf - t_image)
        (docs/results/estimators.md "Late opening frame"). Identity for an anchor
        keyframe made at its image's time, the usual case.
        """
        B = self._anchor_shift.get(anchor)
        return z if B is None else compose(inverse(B), z)

    def _chain_link(
        self, s: VisionSample, xk: int
    ) -> tuple[int | None, tuple[float, float, float]] | None:
        """The pose measurement that ties the first frame of a new feature set, when it
        is the set's anchor keyframe (rel = identity carries no information there), to
        the rest of the graph. Called before the smoother switches to the new set.

        * First feature set: its world pose (world_*, the identity at t = 0 by the
          sample contract; the front-end sets it, it is not measured): it defines
          the world frame, so it is a prior as tight as the first keyframe's
          (initial_pose_std_*), not a vision-noise factor. With only the vision
          sigma, the start transient (velocity step at the first command, which the
          WNOA prior smooths) rotates the first anchor by ~3 sigma_theta and every
          later relative measurement inherits that heading offset.
        * Chain event continuing the previous set (previous vision sample pose-valid):
          world_* is the old set's chained (17) pose at the switch frame, so the old
          set's relative measurement there is inv(W_old_anchor) world_* (translation
          over d*): a discrete-homography factor old anchor -> x_k (or the chained
          pose if the old set was in the chained fallback). Without it the new anchor
          hangs on one frame period of odometry, and that error is frozen into every
          later relative measurement (a random walk over chain events).
        * After a gap (reacquired: the new anchor's world pose is a re-seed, not a
          measurement): None.
        Returns (anchor key or None, z) or None.
        """
        world = (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad)
        if self._anchor_id is None:
            return (None, world)
        if self._set_world is None:
            return None
        old = self._anchor_key
        if old is None:
            # The old set was in the chained fallback (its anchor frame not in the
            # window): its measurement at the switch frame is the chained world pose
            # itself, not a pose relative to the set's world pose (a rejected chain-event
            # frame leaves the set without an anchor key; docs/design/estimators.md).
            return (None, world)
        if old == xk:
            return None
        return (old, compose(inverse(self._set_world), world))

    def _find_anchor(self, s: VisionSample, k: int) -> int | None:
        """Pose key of the anchor frame of a new feature set, or None if not in the window."""
        if s.chain_event or abs(s.anchor_t_s - self._kf_t[k]) <= _ANCHOR_MATCH_S:
            return pose_key(k)
        for j in range(k - 1, -1, -1):
            tj = self._kf_t[j]
            if abs(tj - s.anchor_t_s) <= _ANCHOR_MATCH_S:
                key = pose_key(j)
                return key if key in self._stamps else None
            if tj < s.anchor_t_s:
                break
        return None
