"""The calibrated copy: what the front-end and the estimators are told about the robot.

:class:`Calibration` holds the camera, mount, odometry, gyro, depth and clock
parameters in one frozen set. The simulator draws the calibrated copy from the truth
(``calibrated_copy`` of its calibration module), a real robot reads it from its
calibration; the estimators only ever see this type. :func:`default_calibration` is
the copy a back-end builds itself from when it is given none (see its docstring).
Conventions: ``docs/design/conventions.md`` "Truth and the calibrated copy".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "DISTORTION_NAMES",
    "SCALAR_NAMES",
    "Calibration",
    "CalibrationSource",
    "assemble",
    "calibration_source",
    "default_calibration",
    "set_calibration_source",
    "vision_time_offset_s",
]

#: OpenCV's radial-tangential coefficients (k1, k2, p1, p2, k3), in its order.
DISTORTION_NAMES = ("distortion_k1", "distortion_k2", "distortion_p1", "distortion_p2",
                    "distortion_k3")  # fmt: skip
#: Every scalar parameter of a :class:`Calibration` by name (K by its four entries).
SCALAR_NAMES = (
    "fx_px", "fy_px", "cx_px", "cy_px", *DISTORTION_NAMES,
    "mount_roll_rad", "mount_pitch_rad", "mount_yaw_rad", "lever_arm_x_m", "lever_arm_y_m",
    "wheel_radius_left_m", "wheel_radius_right_m", "axle_track_m", "gyro_scale", "d_star_m",
    "camera_time_offset_s", "encoder_time_offset_s", "gyro_time_offset_s",
)  # fmt: skip
_MATRIX_NAMES = ("fx_px", "fy_px", "cx_px", "cy_px", *DISTORTION_NAMES)


@dataclass(frozen=True)
class Calibration:
    """Camera, mount, odometry, gyro, depth and clock parameters in one set.

    The same class holds the truth and the calibrated copy. K is (3, 3) [px],
    dist_coeffs (5,) OpenCV (k1, k2, p1, p2, k3); the mount yaw is about the optical
    axis (= robot z), the lever arm is the camera centre in the robot frame relative
    to the rotation centre [m]; gyro_scale multiplies the true rate in the reading (a
    reading divided by it is the rate). Time offsets [s]: how late each stream is
    stamped after its capture (the camera's to the end of the frame's readout).
    """

    K: np.ndarray = field(repr=False)
    dist_coeffs: np.ndarray = field(repr=False)
    mount_roll_rad: float
    mount_pitch_rad: float
    mount_yaw_rad: float
    lever_arm_x_m: float
    lever_arm_y_m: float
    wheel_radius_left_m: float
    wheel_radius_right_m: float
    axle_track_m: float
    gyro_scale: float
    d_star_m: float
    camera_time_offset_s: float
    encoder_time_offset_s: float
    gyro_time_offset_s: float

    @property
    def lever_arm_m(self) -> tuple[float, float]:
        """(x, y) of the camera centre in the robot frame [m]."""
        return (self.lever_arm_x_m, self.lever_arm_y_m)

    def to_dict(self) -> dict[str, float]:
        """Plain JSON-able dict by :data:`SCALAR_NAMES` (K by entry, distortion by coefficient)."""
        d = {k: v for k, v in asdict(self).items() if k not in ("K", "dist_coeffs")}
        K, c = np.asarray(self.K, float), np.asarray(self.dist_coeffs, float)
        d.update(fx_px=K[0, 0], fy_px=K[1, 1], cx_px=K[0, 2], cy_px=K[1, 2])
        d.update(dict(zip(DISTORTION_NAMES, c.tolist(), strict=True)))
        return {k: float(v) for k, v in d.items()}


def assemble(values: dict[str, float]) -> Calibration:
    """A :class:`Calibration` from a value for every name of :data:`SCALAR_NAMES`."""
    K = np.array(
        [
            [values["fx_px"], 0.0, values["cx_px"]],
            [0.0, values["fy_px"], values["cy_px"]],
            [0.0, 0.0, 1.0],
        ]
    )
    dist = np.array([values[n] for n in DISTORTION_NAMES], dtype=float)
    rest = {k: float(v) for k, v in values.items() if k not in _MATRIX_NAMES}
    return Calibration(K=K, dist_coeffs=dist, **rest)


def vision_time_offset_s(calib: Calibration, before_frame_end_s: float) -> float:
    """How far before its stamp a vision sample's measurement lies [s], for back-ends
    that correct stamps: the calibrated camera offset (to the frame end) plus
    ``before_frame_end_s`` ([estimator] vision_time_before_frame_end_s: from the frame
    end to the image's mid-exposure)."""
    return calib.camera_time_offset_s + before_frame_end_s


class CalibrationSource(NamedTuple):
    """Where calibrations come from: ``calibrated(cfg)`` the calibrated copy of a config,
    ``truth(cfg)`` its truth (only for the oracle baseline, which reports the truth)."""

    calibrated: Callable[[Any], Calibration]
    truth: Callable[[Any], Calibration]


_SOURCE: list[CalibrationSource] = []


def set_calibration_source(source: CalibrationSource) -> None:
    """Set where :func:`calibration_source` takes calibrations from.

    The simulator's calibration module (sim/calibration.py) sets its
    ``calibrated_copy`` and ``true_calibration`` when it is imported, so that the
    estimators (which must not import the simulator) can still be built from a config
    alone; a later call replaces the source.
    """
    _SOURCE[:] = [source]


def calibration_source() -> CalibrationSource:
    """The source :func:`set_calibration_source` set; RuntimeError when none is set."""
    if not _SOURCE:
        raise RuntimeError(
            "no calibration given and no calibration source set: pass calibration= "
            "(the simulator's calibrated_copy(cfg))"
        )
    return _SOURCE[0]


def default_calibration(cfg: Any) -> Calibration:
    """The calibrated copy of ``cfg`` (a ``graphnav.config.Config``) from the
    :func:`calibration_source`. Back-ends use it when they are given no calibration;
    the run loop always passes one."""
    return calibration_source().calibrated(cfg)
