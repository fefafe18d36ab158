"""Camera tilt: roll and pitch of the upward-looking camera (docs/design/simulator.md).

Two sources, both in [sensors.camera]: a fixed mounting misalignment
(``mount_roll_rad``, ``mount_pitch_rad``) and chassis rocking, roll and pitch as two
independent first-order Gauss-Markov processes (std ``tilt_std_rad``, correlation time
``tilt_tau_s``) sampled once per camera tick on the nominal grid k / rate_hz.

Convention (robot frame REP-103, docs/design/conventions.md "Frames"): roll about robot
x, pitch about robot y, applied in the robot frame before R_robot_camera:

    R_tilt(roll, pitch) = Rx(roll) Ry(pitch)                          (3, 3)
    R_world_camera = Rz(theta) R_tilt(roll_k, pitch_k) R_tilt(mount_roll, mount_pitch)
                     R_robot_camera

Gauss-Markov process, exact discretisation with a = exp(-dt / tau):

    x_1 ~ N(0, sigma^2)                                 (stationary start)
    x_{k+1} = a x_k + sigma sqrt(1 - a^2) w_k,  w_k ~ N(0, 1)

Two normals (roll, pitch) are drawn per tick from the dedicated Generator (stream
"camera.tilt"), also when sigma = 0, so the draws are a function of (seed, tick). The
tilt is a nuisance: the ground truth stays the planar pose.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "R_tilt",
    "camera_tilt_rotation",
    "TiltProcess",
]


def R_tilt(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """Rx(roll) Ry(pitch) (3, 3): roll about robot x, pitch about robot y (robot frame)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return Rx @ Ry


def camera_tilt_rotation(
    roll_rad: float, pitch_rad: float, mount_roll_rad: float = 0.0, mount_pitch_rad: float = 0.0
) -> np.ndarray | None:
    """R_tilt(roll, pitch) R_tilt(mount_roll, mount_pitch) (3, 3), or None if all angles are 0.

    None means "level camera": callers then take exactly the untilted code path
    (byte-identical images to a renderer without tilt).
    """
    if roll_rad == 0.0 and pitch_rad == 0.0 and mount_roll_rad == 0.0 and mount_pitch_rad == 0.0:
        return None
    return R_tilt(roll_rad, pitch_rad) @ R_tilt(mount_roll_rad, mount_pitch_rad)


class TiltProcess:
    """Roll and pitch [rad] of the chassis as two independent Gauss-Markov processes.

    ``std_rad`` sigma, ``tau_s`` correlation time, ``dt_s`` sample period (camera
    period); ``rng`` a dedicated Generator. :meth:`step` returns (roll, pitch) of
    the next tick (the first call: a stationary draw).
    """

    def __init__(self, std_rad: float, tau_s: float, dt_s: float, rng: np.random.Generator) -> None:
        if not std_rad >= 0.0:
            raise ValueError(f"tilt_std_rad: must be >= 0, got {std_rad!r}")
        if not (tau_s > 0.0 and dt_s > 0.0):
            raise ValueError(f"tilt_tau_s / dt_s: must be > 0, got {tau_s!r} / {dt_s!r}")
        self.std_rad = float(std_rad)
        self.a = math.exp(-dt_s / tau_s)
        self._q = self.std_rad * math.sqrt(1.0 - self.a * self.a)
        self._rng = rng
        self._state: np.ndarray | None = None

    def step(self) -> tuple[float, float]:
        """(roll_rad, pitch_rad) of the next camera tick."""
        w = self._rng.standard_normal(2)
        if self._state is None:
            self._state = w * self.std_rad  # stationary start
        else:
            self._state = self.a * self._state + self._q * w
        return float(self._state[0]) + 0.0, float(self._state[1]) + 0.0  # no -0.0
