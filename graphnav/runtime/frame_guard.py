"""A frozen camera detector at the vision input ("the same image repeated").

A camera driver that hangs often keeps delivering its last buffer with fresh stamps.
The front-end would then report a valid pose that does not move (identical images:
zero motion) while the robot drives, and the estimators would believe it; when the
driver recovers, the view has jumped and the next feature set is chained to the
wrong state. A real sensor's pixel noise (and the simulated one, ``pixel_noise_std``)
makes two consecutive frames byte-identical only when the driver repeated a buffer,
so such a frame is not given to the front-end: the closed loop reports an invalid
VisionSample instead (reason "frozen camera ..."), like a blackout. Ideal vision (no
images): a sample whose poses repeat the previous sample's exactly is treated the same.

Off by default (``[estimator.lost] reject_repeated_frames``): a noise-free simulated
camera at rest repeats its frames legitimately.
"""

from __future__ import annotations

import math

import numpy as np

from graphnav.core.measurements import CameraFrame, VisionSample

_NAN = math.nan


def invalid_vision(t_s: float, like: VisionSample | None, reason: str) -> VisionSample:
    """An invalid VisionSample at ``t_s`` keeping the anchor of ``like`` (if any)."""
    if like is None:
        return VisionSample.invalid(t_s, -1, _NAN, reason)
    return VisionSample.invalid(t_s, like.anchor_id, like.anchor_t_s, reason)


class FrozenFrameGuard:
    """Remembers the last frame (or ideal sample) and flags exact repeats."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._last_image: np.ndarray | None = None
        self._last_pose: tuple | None = None
        self.last_sample: VisionSample | None = None
        self.repeats = 0

    def frame_repeated(self, frame: CameraFrame) -> bool:
        """True when ``frame``'s image is byte-identical to the previous frame's."""
        if not self.enabled or frame.image.size == 0:
            return False
        same = (
            self._last_image is not None
            and self._last_image.shape == frame.image.shape
            and np.array_equal(self._last_image, frame.image)
        )
        self._last_image = frame.image
        self.repeats = self.repeats + 1 if same else 0
        return same

    def sample_repeated(self, vs: VisionSample) -> bool:
        """Ideal vision: True when the poses repeat the previous valid sample's exactly."""
        if not self.enabled or not vs.pose_valid:
            return False
        pose = (
            vs.rel_x_over_d,
            vs.rel_y_over_d,
            vs.rel_theta_rad,
            vs.world_x_over_d,
            vs.world_y_over_d,
            vs.world_theta_rad,
        )
        same = pose == self._last_pose
        self._last_pose = pose
        return same

    def frozen_sample(self, t_s: float) -> VisionSample:
        return invalid_vision(t_s, self.last_sample, "frozen camera: frame repeats the previous")

    def remember(self, vs: VisionSample) -> VisionSample:
        self.last_sample = vs
        return vs


__all__ = ["FrozenFrameGuard", "invalid_vision"]
