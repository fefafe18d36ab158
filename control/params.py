"""[path] and [controller] config sections. Owned by the ``control`` package."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

__all__ = ["ControllerParams", "PathParams"]


@dataclass(frozen=True)
class PathParams:
    kind: Literal["lissajous", "waypoints", "map"] = field(
        default="lissajous",
        metadata={
            "unit": "dimensionless",
            "doc": "the path: the paper's Lissajous, explicit waypoints, or a map file",
        },
    )
    # Lissajous (Section V, Fig. 6; the reconstruction of control/lissajous.py).
    ax_m: float = field(
        default=1.0, metadata={"gt": 0.0, "unit": "m", "doc": "Lissajous amplitude along x"}
    )
    ay_m: float = field(
        default=0.5, metadata={"gt": 0.0, "unit": "m", "doc": "Lissajous amplitude along y"}
    )
    circuits: int = field(
        default=3,
        metadata={
            "ge": 1,
            "unit": "dimensionless",
            "doc": "circuits of the Lissajous (laps of a closed waypoint path)",
        },
    )
    start_offset_m: tuple[float, float] = field(
        default=(1.5, 1.5),
        metadata={
            "unit": "m",
            "doc": "position (x, y) of the Lissajous centre relative to the robot's start pose",
        },
    )
    # kind = "waypoints": explicit points [[x, y], ...] in the world frame.
    waypoints: tuple[tuple[float, float], ...] = field(
        default=(),
        metadata={
            "unit": "m",
            "doc": 'kind = "waypoints": points [[x, y], ...] in the world frame',
        },
    )
    closed: bool = field(
        default=False,
        metadata={
            "unit": "dimensionless",
            "doc": 'kind = "waypoints": the path returns to its first point',
        },
    )
    # kind = "map": a map TOML file with walls, forbidden regions and a waypoint path
    # (relative to the config file's folder); the map's [path] table sets closed/laps.
    map_file: str = field(
        default="",
        metadata={
            "unit": "dimensionless",
            "doc": 'kind = "map": map TOML file (walls, forbidden regions, path)',
        },
    )
    # Note: for kind = "waypoints" with closed = true, ``circuits`` is the number of laps.

    def __post_init__(self) -> None:
        if self.kind == "waypoints" and len(self.waypoints) < (3 if self.closed else 2):
            raise ValueError(
                f"waypoints: kind = 'waypoints' needs at least {3 if self.closed else 2} "
                f"points, got {len(self.waypoints)}"
            )
        if self.kind == "map" and not self.map_file:
            raise ValueError("map_file: required when kind = 'map'")


@dataclass(frozen=True)
class ControllerParams:
    kind: Literal["frenet", "pure_pursuit"] = field(
        default="frenet",
        metadata={
            "unit": "dimensionless",
            "doc": "path tracker: the paper's Frenet controller (14) or pure pursuit",
        },
    )
    u10_mps: float = field(
        default=0.15, metadata={"gt": 0.0, "unit": "m/s", "doc": "constant forward speed (14a)"}
    )
    # Gains (14b), (14c). The paper gives none. lambda2 = 8, lambda3 = 0.5 converge from 3 m off
    # the Lissajous path in < 70 s at u10 = 0.15 m/s (tests/control); with lambda2 = 1 the robot
    # spins in place whenever |x2| > lambda2 * u10 = 0.15 m and needs minutes to converge.
    lambda2: float = field(
        default=8.0, metadata={"gt": 0.0, "unit": "1/m", "doc": "Frenet gain lambda2 of (14b)"}
    )
    lambda3: float = field(
        default=0.5,
        metadata={"gt": 0.0, "unit": "1/s", "doc": "Frenet gain lambda3 of (14b), (14c)"},
    )
    saturate: bool = field(
        default=True,
        metadata={
            "unit": "dimensionless",
            "doc": "clip omega_cmd to robot.omega_max_radps (outside Theorem 1)",
        },
    )
    lookahead_m: float = field(
        default=0.4, metadata={"gt": 0.0, "unit": "m", "doc": "pure pursuit look-ahead distance"}
    )
    rate_hz: float = field(default=30.0, metadata={"gt": 0.0, "unit": "Hz", "doc": "control rate"})
    stop_radius_m: float = field(
        default=0.05,
        metadata={"gt": 0.0, "unit": "m", "doc": "stop when this close to the path's end"},
    )

    def __post_init__(self) -> None:
        # Theorem 1 with erratum 4: lambda2, lambda3 > 0 and lambda3 / lambda2 <= u10
        # (the condition that makes (0, 0, pi) unstable, Appendix A, Table III). Note: the
        # constant term of p(s), -u10 (lambda3 + kappa^2 lambda2 u10^2), is always < 0, so
        # (0, 0, pi) is a saddle for ANY positive gains; the check is sufficient, kept as the
        # paper states it (tests/control: test_linearisation_at_x_pi_...).
        for name in ("u10_mps", "lambda2", "lambda3"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: must be > 0 (Theorem 1), got {getattr(self, name)!r}")
        if self.lambda3 / self.lambda2 > self.u10_mps:
            raise ValueError(
                f"lambda3: lambda3/lambda2 = {self.lambda3 / self.lambda2:.4g} must be "
                f"<= u10_mps = {self.u10_mps:.4g} (Theorem 1, erratum 4)"
            )
