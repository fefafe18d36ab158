"""Path and map geometry of a run: pure functions of the scene, the path and positions.

The scene's walls and forbidden regions (:func:`scene_geometry`, for the recorder and
the comparison figures), the path's points (:func:`path_points`, ``path.npz``), the
controller's target point (:func:`target_xy`), the arclength and lateral distance of
true positions to the path (:func:`lateral_errors`, ``path_error.npz``) and the
smallest clearance of the driven trajectory to the map (:func:`driven_clearance_m`,
metrics.json ``min_obstacle_clearance_m``). World frame, metres.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["driven_clearance_m", "lateral_errors", "path_points", "scene_geometry", "target_xy"]


def scene_geometry(scene) -> tuple[list, list]:
    """Walls as ((x0, y0), (x1, y1)) and forbidden regions as (K, 2) arrays, world [m]."""
    map_data = getattr(scene, "map", None)
    if map_data is None:
        return [], []
    walls = [(tuple(w.p0), tuple(w.p1)) for w in map_data.walls]
    regions = [np.asarray(r.polygon_xy_m, dtype=float) for r in map_data.regions]
    return walls, regions


def driven_clearance_m(scene, xy_m: np.ndarray, robot_radius_m: float) -> float | None:
    """Smallest distance between the robot's disc along the TRUE trajectory and any
    wall or forbidden region (negative = collision); None without a map."""
    from control.maps import point_segment_distance, signed_polygon_distance

    map_data = getattr(scene, "map", None)
    if map_data is None or xy_m.size == 0:
        return None
    d = [np.inf]
    if map_data.walls:
        a = np.array([w.p0 for w in map_data.walls])
        b = np.array([w.p1 for w in map_data.walls])
        d.append(float(np.min(point_segment_distance(xy_m, a, b))))
    for r in map_data.regions:
        d.append(float(np.min(signed_polygon_distance(xy_m, r.polygon_xy_m))))
    return float(min(d)) - robot_radius_m


def path_points(path) -> np.ndarray:
    """(600, 2) points [m] of the path at equally spaced arclengths, for path.npz."""
    return np.asarray(path.position(np.linspace(0.0, path.length_m, 600)), dtype=float)


def target_xy(path, s_m: float) -> tuple[float, float]:
    """The path point [m] at arclength ``s_m`` (NaN, NaN before the first command)."""
    if not math.isfinite(s_m):
        return float("nan"), float("nan")
    p = path.position(s_m)
    return float(p[0]), float(p[1])


def lateral_errors(path, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arclength [m] of the nearest path point and the distance [m] to it, for (N, 2)
    true positions: one vectorised global projection at the end of a run."""
    xy_m = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    if xy_m.shape[0] == 0:
        return np.zeros(0), np.zeros(0)
    s_m = np.asarray(path.project(xy_m), dtype=float).reshape(-1)
    p = np.asarray(path.position(s_m), dtype=float).reshape(-1, 2)
    return s_m, np.hypot(xy_m[:, 0] - p[:, 0], xy_m[:, 1] - p[:, 1])
