"""Shared helpers of the simulator tests (imported by name, like tests/vision/ceiling_render.py)."""

from __future__ import annotations

from typing import Any

from graphnav import config

NOISE_FREE: dict[str, Any] = {
    "robot": {"actuation_v_std_mps": 0.0, "actuation_omega_std_radps": 0.0},
    "sensors": {
        "encoder": {
            "slip_std": 0.0,
            "wheel_radius_error_left": 0.0,
            "wheel_radius_error_right": 0.0,
        },
        "gyro": {"noise_density_radps_sqrthz": 0.0, "bias_rw_density_radps_sqrts": 0.0},
        "camera": {"pixel_noise_std": 0.0, "blur_sigma_px": 0.0},
    },
    "vision": {
        "ideal": {
            "rel_pos_std_over_d": 0.0,
            "rel_theta_std_rad": 0.0,
            "omega_std_radps": 0.0,
            "v_std_over_d_per_s": 0.0,
        }
    },
}


def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Recursive dict merge (b wins)."""
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def make_cfg(*tables: dict[str, Any]) -> config.Config:
    table: dict[str, Any] = {}
    for t in tables:
        table = merge(table, t)
    return config.from_dict(table)
