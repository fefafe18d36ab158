"""GTSAM keys of the smoother's variables and their display names.

``x_k`` pose, ``v_k`` twist, ``b_k`` gyro bias of keyframe k; ``d_j`` depth of
ceiling plane j (one plane in this project: ``d0``).
"""

from __future__ import annotations

import gtsam

KIND_OF_CHAR = {"x": "pose", "v": "velocity", "b": "bias", "d": "depth", "c": "calibration"}


def pose_key(k: int) -> int:
    return gtsam.symbol("x", k)


def velocity_key(k: int) -> int:
    return gtsam.symbol("v", k)


def bias_key(k: int) -> int:
    return gtsam.symbol("b", k)


def depth_key(plane: int = 0) -> int:
    return gtsam.symbol("d", plane)


def key_name(key: int) -> str:
    """'x12' for pose_key(12), etc."""
    sym = gtsam.Symbol(key)
    return f"{chr(sym.chr())}{sym.index()}"


def key_kind(key: int) -> str:
    """'pose' | 'velocity' | 'bias' | 'depth'."""
    return KIND_OF_CHAR[chr(gtsam.Symbol(key).chr())]


def key_index(key: int) -> int:
    return int(gtsam.Symbol(key).index())
