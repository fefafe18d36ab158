"""Map files (the paper's path-planning map, Section V-A, Figs. 5 and 12) and clearance.

A map is a TOML file in the world frame (= the robot's initial pose), metres, radians:
``[[walls]]`` polylines (``points``; zero-thickness segments), ``[[forbidden_regions]]``
simple polygons (``polygon``, >= 3 vertices, not closed explicitly),
``[[points_of_interest]]`` (``xy_m``) and ``[path]`` (``waypoints``, optional ``closed``,
``laps``, ``start_heading_rad``, ``end_heading_rad``); an example is
``graphnav/configs/maps/deployment_rooms.toml``. Errors are :class:`MapError` naming the
file and the key, e.g. ``rooms.toml: walls[2].points[1]: expected [x, y] numbers, got [1.0]``.

Clearance (:func:`check_clearance`): the disc of the robot (radius + margin) swept along
the path must not touch a wall or region; every contiguous arclength interval that is too
close is reported with the obstacle and its worst point (docs/design/runtime.md).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from control.path import Path, PathError

__all__ = [
    "ClearanceReport",
    "ClearanceViolation",
    "ForbiddenRegion",
    "MapData",
    "MapError",
    "PointOfInterest",
    "WallSegment",
    "check_clearance",
    "load_map",
    "parse_map",
    "point_segment_distance",
    "signed_polygon_distance",
]


class MapError(ValueError):
    """A bad map file; the message names the file and the key."""


@dataclass(frozen=True)
class WallSegment:
    """One wall segment ``p0 -> p1`` (world frame [m]); ``name`` says which wall and segment."""

    name: str
    p0: tuple[float, float]
    p1: tuple[float, float]


@dataclass(frozen=True)
class ForbiddenRegion:
    name: str
    polygon_xy_m: np.ndarray = field(repr=False)  # (N, 2)


@dataclass(frozen=True)
class PointOfInterest:
    name: str
    xy_m: tuple[float, float]


@dataclass(frozen=True)
class MapData:
    """A parsed map file; ``build_path()`` gives the waypoint path as an arclength spline."""

    source: str
    name: str
    description: str
    walls: tuple[WallSegment, ...]
    regions: tuple[ForbiddenRegion, ...]
    points_of_interest: tuple[PointOfInterest, ...]
    waypoints_xy_m: np.ndarray = field(repr=False)
    closed: bool = False
    laps: int = 1
    start_heading_rad: float | None = None
    end_heading_rad: float | None = None

    def build_path(self, waypoints_xy_m: np.ndarray | None = None) -> Path:
        """The path (optionally with replacement waypoints, e.g. for what-if checks)."""
        wp = self.waypoints_xy_m if waypoints_xy_m is None else waypoints_xy_m
        try:
            return Path(
                wp,
                closed=self.closed,
                laps=self.laps,
                start_heading_rad=self.start_heading_rad,
                end_heading_rad=self.end_heading_rad,
            )
        except PathError as exc:
            raise MapError(f"{self.source}: path.{exc}") from None


# ----------------------------------------------------------------------------- loading


def _point(value: Any, key: str, src: str) -> tuple[float, float]:
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        and all(math.isfinite(v) for v in value)
    )
    if not ok:
        raise MapError(f"{src}: {key}: expected [x, y] numbers, got {value!r}")
    return float(value[0]), float(value[1])


def _points(value: Any, key: str, src: str, min_n: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) < min_n:
        raise MapError(f"{src}: {key}: expected a list of at least {min_n} [x, y] points")
    return np.array([_point(v, f"{key}[{i}]", src) for i, v in enumerate(value)])


def _table_list(table: dict, key: str, src: str) -> list[dict]:
    items = table.get(key, [])
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise MapError(f"{src}: {key}: expected an array of tables ([[{key}]])")
    return items


def _name(item: dict, key: str, src: str) -> str:
    name = item.get("name", key)
    if not isinstance(name, str):
        raise MapError(f"{src}: {key}.name: expected a string, got {name!r}")
    return name


def _check_keys(item: dict, allowed: set[str], key: str, src: str) -> None:
    for k in item:
        if k not in allowed:
            raise MapError(f"{src}: {key}.{k}: unknown key (known: {', '.join(sorted(allowed))})")


def parse_map(table: dict[str, Any], source: str = "<map>") -> MapData:
    """Build :class:`MapData` from a parsed TOML table; errors name ``source`` and the key."""
    src = source
    _check_keys(
        table,
        {"name", "description", "walls", "forbidden_regions", "points_of_interest", "path"},
        "map",
        src,
    )
    walls: list[WallSegment] = []
    for i, w in enumerate(_table_list(table, "walls", src)):
        key = f"walls[{i}]"
        _check_keys(w, {"name", "points"}, key, src)
        name = _name(w, key, src)
        if "points" not in w:
            raise MapError(f"{src}: {key}.points: missing")
        pts = _points(w["points"], f"{key}.points", src, 2)
        for j in range(len(pts) - 1):
            walls.append(
                WallSegment(f"{name} (walls[{i}] segment {j})", tuple(pts[j]), tuple(pts[j + 1]))
            )
    regions: list[ForbiddenRegion] = []
    for i, r in enumerate(_table_list(table, "forbidden_regions", src)):
        key = f"forbidden_regions[{i}]"
        _check_keys(r, {"name", "polygon"}, key, src)
        if "polygon" not in r:
            raise MapError(f"{src}: {key}.polygon: missing")
        poly = _points(r["polygon"], f"{key}.polygon", src, 3)
        regions.append(ForbiddenRegion(f"{_name(r, key, src)} (forbidden_regions[{i}])", poly))
    pois = []
    for i, p in enumerate(_table_list(table, "points_of_interest", src)):
        key = f"points_of_interest[{i}]"
        _check_keys(p, {"name", "xy_m"}, key, src)
        if "xy_m" not in p:
            raise MapError(f"{src}: {key}.xy_m: missing")
        pois.append(PointOfInterest(_name(p, key, src), _point(p["xy_m"], f"{key}.xy_m", src)))
    path = table.get("path")
    if not isinstance(path, dict):
        raise MapError(f"{src}: path: missing [path] table with waypoints")
    _check_keys(
        path, {"waypoints", "closed", "laps", "start_heading_rad", "end_heading_rad"}, "path", src
    )
    if "waypoints" not in path:
        raise MapError(f"{src}: path.waypoints: missing")
    wp = _points(path["waypoints"], "path.waypoints", src, 2)
    closed = path.get("closed", False)
    if not isinstance(closed, bool):
        raise MapError(f"{src}: path.closed: expected true or false, got {closed!r}")
    laps = path.get("laps", 1)
    if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
        raise MapError(f"{src}: path.laps: expected an integer >= 1, got {laps!r}")
    headings = {}
    for k in ("start_heading_rad", "end_heading_rad"):
        h = path.get(k)
        if h is not None and (isinstance(h, bool) or not isinstance(h, int | float)):
            raise MapError(f"{src}: path.{k}: expected a number, got {h!r}")
        headings[k] = None if h is None else float(h)
    for k in ("name", "description"):
        if not isinstance(table.get(k, ""), str):
            raise MapError(f"{src}: {k}: expected a string")
    data = MapData(
        source=src,
        name=table.get("name", FsPath(src).stem),
        description=table.get("description", ""),
        walls=tuple(walls),
        regions=tuple(regions),
        points_of_interest=tuple(pois),
        waypoints_xy_m=wp,
        closed=closed,
        laps=laps,
        **headings,
    )
    data.build_path()  # path errors surface at load time, naming the file
    return data


def load_map(path: str | FsPath) -> MapData:
    """Load and validate a map TOML file."""
    p = FsPath(path)
    try:
        with p.open("rb") as fh:
            table = tomllib.load(fh)
    except FileNotFoundError:
        raise MapError(f"{p}: no such map file") from None
    except tomllib.TOMLDecodeError as exc:
        raise MapError(f"{p}: not valid TOML: {exc}") from None
    return parse_map(table, source=str(p))


# ----------------------------------------------------------------------------- geometry


def point_segment_distance(xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance [m] from points ``xy`` (N, 2) to segments ``a -> b`` (M, 2); shape (N, M)."""
    ab = b - a  # (M, 2)
    ap = xy[:, None, :] - a[None, :, :]  # (N, M, 2)
    den = np.maximum(np.sum(ab * ab, axis=-1), 1e-18)
    t = np.clip(np.sum(ap * ab, axis=-1) / den, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=-1)


def signed_polygon_distance(xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance [m] from points (N, 2) to a polygon's boundary, negative inside; shape (N,)."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    d = point_segment_distance(xy, a, b).min(axis=1)
    # Even-odd ray casting along +x.
    x, y = xy[:, None, 0], xy[:, None, 1]
    crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_int = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1]
        )
    inside = np.sum(crosses & (x < x_int), axis=1) % 2 == 1
    return np.where(inside, -d, d)


@dataclass(frozen=True)
class ClearanceViolation:
    """Where the swept robot disc touches an obstacle.

    ``kind`` "wall" or "region"; ``obstacle`` its name (with the file index / segment);
    ``s_from_m``..``s_to_m`` the offending arclength interval; ``s_worst_m`` and
    ``clearance_m`` (distance minus robot radius, negative = overlap) at the worst point.
    """

    kind: str
    obstacle: str
    s_from_m: float
    s_to_m: float
    s_worst_m: float
    clearance_m: float

    def __str__(self) -> str:
        return (
            f"{self.kind} '{self.obstacle}': s = {self.s_from_m:.3f}..{self.s_to_m:.3f} m, "
            f"worst at s = {self.s_worst_m:.3f} m, clearance {self.clearance_m * 1000:.0f} mm"
        )


@dataclass(frozen=True)
class ClearanceReport:
    robot_radius_m: float
    margin_m: float
    min_clearance_m: float  # min over obstacles of (distance - radius)
    min_obstacle: str
    min_s_m: float
    violations: tuple[ClearanceViolation, ...]

    @property
    def ok(self) -> bool:
        return not self.violations

    def __str__(self) -> str:
        head = (
            f"clearance: min {self.min_clearance_m * 1000:.0f} mm beyond the robot radius "
            f"{self.robot_radius_m:.3f} m (at s = {self.min_s_m:.3f} m, '{self.min_obstacle}')"
        )
        return "\n".join([head] + [f"  TOO CLOSE: {v}" for v in self.violations])


def _obstacle_distance(xy: np.ndarray, map_data: MapData) -> tuple[np.ndarray, list[tuple]]:
    """Distances (N, n_obstacles) and the (kind, name, index) of each column."""
    cols = []
    labels: list[tuple] = []
    if map_data.walls:
        a = np.array([w.p0 for w in map_data.walls])
        b = np.array([w.p1 for w in map_data.walls])
        cols.append(point_segment_distance(xy, a, b))
        labels += [("wall", w.name, i) for i, w in enumerate(map_data.walls)]
    for i, r in enumerate(map_data.regions):
        cols.append(signed_polygon_distance(xy, r.polygon_xy_m)[:, None])
        labels.append(("region", r.name, i))
    if not cols:
        return np.full((len(xy), 0), np.inf), labels
    return np.hstack(cols), labels


def _single_distance(xy: np.ndarray, map_data: MapData, kind: str, index: int) -> float:
    if kind == "wall":
        w = map_data.walls[index]
        return float(point_segment_distance(xy[None], np.array([w.p0]), np.array([w.p1]))[0, 0])
    return float(signed_polygon_distance(xy[None], map_data.regions[index].polygon_xy_m)[0])


def check_clearance(
    path: Path,
    map_data: MapData,
    robot_radius_m: float,
    margin_m: float = 0.0,
    step_m: float = 0.005,
) -> ClearanceReport:
    """Check that the robot disc swept along (one lap of) ``path`` clears every obstacle."""
    if not robot_radius_m > 0.0:
        raise ValueError(f"robot_radius_m: must be > 0, got {robot_radius_m}")
    n = max(2, int(math.ceil(path.length_m / step_m)) + 1)
    s = np.linspace(0.0, path.length_m, n)
    xy = path.position(s)
    dist, labels = _obstacle_distance(xy, map_data)
    need = robot_radius_m + margin_m
    violations = []
    best = (math.inf, "", math.nan)
    for j, (kind, name, index) in enumerate(labels):
        d = dist[:, j]
        k = int(np.argmin(d))
        lo, hi = s[max(k - 1, 0)], s[min(k + 1, n - 1)]
        res = minimize_scalar(
            lambda q, kind=kind, index=index: _single_distance(
                path.position(q), map_data, kind, index
            ),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-5},
        )
        s_w, d_w = (float(res.x), float(res.fun)) if res.fun < d[k] else (float(s[k]), float(d[k]))
        if d_w - robot_radius_m < best[0]:
            best = (d_w - robot_radius_m, name, s_w)
        bad = d < need
        if not bad.any() and d_w >= need:
            continue
        if not bad.any():
            bad = np.zeros(n, dtype=bool)
            bad[k] = True
        edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            seg = slice(start, stop)
            kk = start + int(np.argmin(d[seg]))
            in_run = start <= k < stop
            violations.append(
                ClearanceViolation(
                    kind=kind,
                    obstacle=name,
                    s_from_m=float(s[start]),
                    s_to_m=float(s[stop - 1]),
                    s_worst_m=s_w if in_run else float(s[kk]),
                    clearance_m=(d_w if in_run else float(d[kk])) - robot_radius_m,
                )
            )
    violations.sort(key=lambda v: v.s_from_m)
    return ClearanceReport(
        robot_radius_m=robot_radius_m,
        margin_m=margin_m,
        min_clearance_m=best[0],
        min_obstacle=best[1],
        min_s_m=best[2],
        violations=tuple(violations),
    )
