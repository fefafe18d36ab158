"""[path] and [controller] config sections. Owned by the ``control`` package."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class PathParams:
    kind: Literal["lissajous", "waypoints", "map"] = "lissajous"
    # Lissajous (Section V, Fig. 6; our reconstruction, NOTES "Experiment protocol").
    ax_m: float = field(default=1.0, metadata={"gt": 0.0})
    ay_m: float = field(default=0.5, metadata={"gt": 0.0})
    circuits: int = field(default=3, metadata={"ge": 1})
    start_offset_m: tuple[float, float] = (1.5, 1.5)
    # kind = "waypoints": explicit points [[x, y], ...] in the world frame.
    waypoints: tuple[tuple[float, float], ...] = ()
    closed: bool = False
    # kind = "map": a map TOML file with walls, forbidden regions and a waypoint path.
    map_file: str = ""


@dataclass(frozen=True)
class ControllerParams:
    kind: Literal["frenet", "pure_pursuit"] = "frenet"
    u10_mps: float = field(default=0.15, metadata={"gt": 0.0, "doc": "constant speed (14a)"})
    lambda2: float = field(default=1.0, metadata={"gt": 0.0})
    lambda3: float = field(default=0.1, metadata={"gt": 0.0})
    saturate: bool = True
    lookahead_m: float = field(default=0.4, metadata={"gt": 0.0, "doc": "pure pursuit"})
    rate_hz: float = field(default=30.0, metadata={"gt": 0.0})
    stop_radius_m: float = field(
        default=0.05, metadata={"gt": 0.0, "doc": "stop when this close to the path's end [m]"}
    )

    def __post_init__(self) -> None:
        # Theorem 1 with erratum 4: lambda3 / lambda2 <= u10.
        if self.lambda3 / self.lambda2 > self.u10_mps:
            raise ValueError(
                f"lambda3: lambda3/lambda2 = {self.lambda3 / self.lambda2:.4g} must be "
                f"<= u10_mps = {self.u10_mps:.4g} (Theorem 1, NOTES erratum 4)"
            )
