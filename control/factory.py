"""Config -> path and controller (``[path]`` and ``[controller]`` sections, control/params.py)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FsPath

from control.frenet import FrenetController
from control.lissajous import lissajous_path
from control.maps import MapData, load_map
from control.params import ControllerParams, PathParams
from control.path import Path, PathError
from control.pure_pursuit import PurePursuitController

__all__ = ["Controller", "PathContext", "make_controller", "make_path"]

Controller = FrenetController | PurePursuitController


@dataclass(frozen=True)
class PathContext:
    """What came with the path: the robot's start pose (world frame = start pose, so always
    (0, 0, 0) by convention), a one-line description and, for ``kind = "map"``, the map."""

    start_pose_xy_theta: tuple[float, float, float] = (0.0, 0.0, 0.0)
    description: str = ""
    map: MapData | None = None


def make_path(params: PathParams, base_dir: str | FsPath = ".") -> tuple[Path, PathContext]:
    """Build the path selected by ``params.kind``; map files resolve relative to ``base_dir``.

    Raises ``ValueError`` (``PathError`` / ``MapError``) naming the key or the file.
    """
    if params.kind == "lissajous":
        path = lissajous_path(params.ax_m, params.ay_m, params.circuits, params.start_offset_m)
        desc = (
            f"Lissajous 1:2, Ax = {params.ax_m} m, Ay = {params.ay_m} m, centre at "
            f"{params.start_offset_m} m, {params.circuits} circuits"
        )
        return path, PathContext(description=desc)
    if params.kind == "waypoints":
        try:
            laps = params.circuits if params.closed else 1
            path = Path(list(params.waypoints), closed=params.closed, laps=laps)
        except PathError as exc:
            raise PathError(f"path.{exc}") from None
        return path, PathContext(description=f"{len(params.waypoints)} waypoints")
    if params.kind == "map":
        if not params.map_file:
            raise ValueError("path.map_file: required when path.kind = 'map'")
        file = FsPath(params.map_file)
        if not file.is_absolute():
            file = FsPath(base_dir) / file
        data = load_map(file)
        return data.build_path(), PathContext(description=data.description, map=data)
    raise ValueError(f"path.kind: unknown path kind {params.kind!r}")


def make_controller(path: Path, params: ControllerParams, omega_max_radps: float) -> Controller:
    """The controller selected by ``params.kind``; both have
    ``step(t_s, x_m, y_m, theta_rad) -> ControlCommand``, ``done`` and ``s_m``."""
    if params.kind == "frenet":
        return FrenetController(path, params, omega_max_radps)
    if params.kind == "pure_pursuit":
        return PurePursuitController(path, params, omega_max_radps)
    raise ValueError(f"controller.kind: unknown controller {params.kind!r}")
