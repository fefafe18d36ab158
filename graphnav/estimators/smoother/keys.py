"""GTSAM keys of the smoother's variables and their display names.

``x_k`` pose, ``v_k`` twist, ``b_k`` gyro bias of keyframe k; ``d_j`` depth of
ceiling plane j (one plane in this project: ``d0``).

A key is GTSAM's ``Symbol`` encoding, character in the top 8 bits and index in the
low 56 (``gtsam.symbol(c, j) == ord(c) << 56 | j``, tests/estimators/smoother/test_keys.py),
computed here in plain integers: the smoother makes ~20 keys per keyframe, and a
``gtsam.symbol`` / ``gtsam.Symbol`` call costs a pybind11 dispatch each.
"""

from __future__ import annotations

__all__ = [
    "KIND_OF_CHAR",
    "bias_key",
    "depth_key",
    "key_index",
    "key_kind",
    "key_name",
    "pose_key",
    "velocity_key",
]

KIND_OF_CHAR = {"x": "pose", "v": "velocity", "b": "bias", "d": "depth", "c": "calibration"}

_INDEX_BITS = 56  # gtsam::Symbol: 8 bits of character, 56 of index
_INDEX_MASK = (1 << _INDEX_BITS) - 1
_X, _V, _B, _D = (ord(c) << _INDEX_BITS for c in "xvbd")
_KIND_OF_CODE = {ord(c): kind for c, kind in KIND_OF_CHAR.items()}


def pose_key(k: int) -> int:
    return _X | k


def velocity_key(k: int) -> int:
    return _V | k


def bias_key(k: int) -> int:
    return _B | k


def depth_key(plane: int = 0) -> int:
    return _D | plane


def key_name(key: int) -> str:
    """'x12' for pose_key(12), etc."""
    return f"{chr(key >> _INDEX_BITS)}{key & _INDEX_MASK}"


def key_kind(key: int) -> str:
    """'pose' | 'velocity' | 'bias' | 'depth' | 'calibration'."""
    return _KIND_OF_CODE[key >> _INDEX_BITS]


def key_index(key: int) -> int:
    return key & _INDEX_MASK
