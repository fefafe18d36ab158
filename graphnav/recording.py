"""Rerun recording of a graphnav run: the only module that imports ``rerun``.

One :class:`Recorder` writes one ``.rrd`` file (and optionally streams to a viewer);
:class:`NullRecorder` has the same methods and does nothing, so that recording off
costs one no-op method call per hook. :func:`open_recorder` picks between them.

Conventions of what is logged:

* One timeline, ``sim_time`` (:data:`TIMELINE`): simulated seconds since the run
  start (``rr.set_time(..., duration=t_s)``). The SDK's wall-clock ``log_time`` and
  ``log_tick`` timelines are disabled. Map, path and series styles are static.
* World view (``/world``): world frame = initial robot pose, metres, x right, y up
  as seen from above (REP-103 x forward / y left at t = 0). Trails are logged as
  one point per sample (never the whole trail again); the blueprint shows ``/world``
  with a visible time range from -inf to the time cursor, so trails and 2-sigma
  ellipses accumulate, while ``/world/current`` (heading arrows of every source) is
  overridden to a short window, i.e. shows only the latest poses.
* Camera view (``/camera``): image pixels (u right, v down), latest-at.
* Factor graph (``/graph/window``): variables and factors are all nodes; each factor
  node is labelled with its type and joined by undirected edges to its variables.
  With ``graph_layout="time"`` nodes get fixed positions: one column per keyframe,
  newest at x = 0, rows pose / velocity / bias / depth, factors between the rows of
  their variables.
* Time series (``/series/<quantity>/<source>``), events (``/events``, text log).

Entity paths (``<b>`` a back-end name, ``<src>`` a truth name, default ``truth``):
``/world/walls``, ``/world/regions``, ``/world/path``, ``/world/<src>/trail``,
``/world/target/trail``, ``/world/estimate/<b>/trail``, ``/world/estimate/<b>/ellipse``,
``/world/current``, ``/camera/image``, ``/camera/features``, ``/camera/roi/inner``,
``/camera/roi/outer``, ``/camera/chain``, ``/graph/window``,
``/series/position_error_m/<b>``, ``/series/heading_error_rad/<b>``,
``/series/depth_m/{<b>,<src>}``, ``/series/gyro_bias_radps/{<b>,<src>}``,
``/series/features_tracked``, ``/series/<name>`` for :meth:`Recorder.log_scalar`
(e.g. ``latency_ms/<b>``), ``/events``.
"""

from __future__ import annotations

import os

os.environ["RERUN_TELEMETRY_ENABLED"] = "false"  # before rerun is imported: no telemetry

import importlib.util  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import zlib  # noqa: E402
from collections.abc import Mapping, Sequence  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from types import MappingProxyType  # noqa: E402
from typing import Literal  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402
import rerun.chunk as rrc  # noqa: E402

from graphnav.measurements import (  # noqa: E402
    EstimatorMode,
    GroundTruthSample,
    StateEstimate,
    wrap_angle,
)

log = logging.getLogger(__name__)

TIMELINE = "sim_time"
VARIABLE_KINDS = ("pose", "velocity", "bias", "depth")
FACTOR_TYPES = (
    "motion",
    "velocity_rw",
    "bias_rw",
    "encoder",
    "gyro",
    "continuous_homography",
    "discrete_homography",
    "prior",
    "marginal",
)
TEXT_LOG_LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")

Rgb = tuple[int, int, int]
_SOURCE_COLORS: Mapping[str, Rgb] = MappingProxyType(
    {"truth": (30, 30, 30), "target": (200, 0, 200), "ekf": (230, 120, 0), "smoother": (0, 110, 220)}
)
_PALETTE: tuple[Rgb, ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)  # fmt: skip
_KIND_COLORS: Mapping[str, Rgb] = MappingProxyType(
    {"pose": (31, 119, 180), "velocity": (44, 160, 44), "bias": (255, 127, 14), "depth": (148, 103, 189)}
)
_KIND_ROW = MappingProxyType({"pose": 0.0, "velocity": 1.0, "bias": 2.0, "depth": 3.0})
_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")

Node = tuple[str, str, float]  # (key name, kind in VARIABLE_KINDS, t_s; NaN if none)
Edge = tuple[str, Sequence[str]]  # (factor type, key names of its variables)
Roi = tuple[float, float, float, float]  # (u_min, v_min, u_max, v_max) [px]


@dataclass(frozen=True)
class RecordingOptions:
    """Rates and sizes of a recording. Periods are in simulated seconds (0 = every call).

    Defaults keep a 180 s default run (30 Hz 640x480 camera) near 120 MB: images are
    JPEG-encoded (``jpeg_quality``) every ``image_every``-th camera frame (chain frames
    always), optionally downscaled by ``image_scale``.
    """

    image_every: int = field(default=2, metadata={"ge": 1})
    jpeg_quality: int = field(default=70, metadata={"ge": 1, "le": 100})
    image_scale: float = field(default=1.0, metadata={"gt": 0.0, "le": 1.0})
    truth_period_s: float = field(default=0.05, metadata={"ge": 0.0})
    trail_period_s: float = field(default=0.0, metadata={"ge": 0.0})
    ellipse_period_s: float = field(default=0.5, metadata={"ge": 0.0})
    graph_period_s: float = field(default=0.25, metadata={"ge": 0.0})
    current_period_s: float = field(default=0.1, metadata={"gt": 0.0})
    chain_marker_s: float = field(default=0.5, metadata={"ge": 0.0})
    truth_match_tol_s: float = field(default=0.05, metadata={"gt": 0.0})
    graph_layout: Literal["time", "force"] = "time"

    def __post_init__(self) -> None:
        for name, spec in self.__dataclass_fields__.items():
            value = getattr(self, name)
            bounds = spec.metadata
            if ("ge" in bounds and not value >= bounds["ge"]) or (
                "gt" in bounds and not value > bounds["gt"]
            ):
                raise ValueError(f"{name}: {value!r} is below its bound {dict(bounds)}")
            if "le" in bounds and not value <= bounds["le"]:
                raise ValueError(f"{name}: {value!r} is above its bound {dict(bounds)}")
        if self.graph_layout not in ("time", "force"):
            raise ValueError(f"graph_layout: {self.graph_layout!r} is not 'time' or 'force'")


# --------------------------------------------------------------------------- pure helpers


def source_color(name: str) -> Rgb:
    """Stable RGB colour of a source (``truth``, ``target``, a back-end name)."""
    return _SOURCE_COLORS.get(name, _PALETTE[zlib.crc32(name.encode()) % len(_PALETTE)])


def covariance_ellipse_xy(
    mean_xy: np.ndarray, P_xy: np.ndarray, n_sigma: float = 2.0, n_points: int = 48
) -> np.ndarray:
    """Closed outline {p : (p - m)^T P^-1 (p - m) = n_sigma^2}, shape (n_points + 1, 2) [m].

    ``P_xy`` is the 2x2 world-frame position covariance [m^2] (symmetrised; negative
    eigenvalues from round-off are clipped to zero).
    """
    P = 0.5 * (np.asarray(P_xy, float) + np.asarray(P_xy, float).T)
    eigval, eigvec = np.linalg.eigh(P)
    a = np.linspace(0.0, 2.0 * np.pi, n_points + 1)
    unit = np.stack([np.cos(a), np.sin(a)])  # (2, n+1)
    offsets = eigvec @ (n_sigma * np.sqrt(np.clip(eigval, 0.0, None))[:, None] * unit)
    return np.asarray(mean_xy, float)[None, :] + offsets.T


def pose_errors(est: StateEstimate, truth: GroundTruthSample) -> tuple[float, float]:
    """(position error [m], heading error est - truth wrapped to (-pi, pi] [rad])."""
    return (
        math.hypot(est.x_m - truth.x_m, est.y_m - truth.y_m),
        wrap_angle(est.theta_rad - truth.theta_rad),
    )


@dataclass(frozen=True)
class GraphDrawing:
    """A factor-graph snapshot ready for ``rr.GraphNodes`` / ``rr.GraphEdges``.

    ``node_ids``/``labels``/``colors``/``radii`` per node (variables first, then one
    node per factor); ``positions`` (N, 2) or None for a force layout; ``edges`` are
    (factor node id, variable key) pairs.
    """

    node_ids: list[str]
    labels: list[str]
    colors: list[Rgb]
    radii: list[float]
    positions: np.ndarray | None
    edges: list[tuple[str, str]]


def graph_drawing(
    nodes: Sequence[Node], edges: Sequence[Edge], layout: Literal["time", "force"] = "time"
) -> GraphDrawing:
    """Turn a smoother ``graph_snapshot()`` into a drawing (factors as labelled nodes).

    Factor node ids are ``"<type>[k1,k2,...]#n"`` (n counts repeats of the same type on
    the same keys), so a factor keeps its id while it stays in the window. In the
    ``"time"`` layout a keyframe column is assigned by sorting the pose nodes by t_s;
    velocity/bias nodes take the column of the pose with the nearest t_s; nodes with
    NaN t_s (the depth variable) go to the middle column. Raises ValueError naming the
    node or factor for an unknown kind, a duplicate key or a factor on an unknown key.
    """
    kind_of: dict[str, str] = {}
    t_of: dict[str, float] = {}
    for i, node in enumerate(nodes):
        key, kind, t_s = node
        if kind not in VARIABLE_KINDS:
            raise ValueError(f"graph node {i} ({key!r}): kind {kind!r} not in {VARIABLE_KINDS}")
        if key in kind_of:
            raise ValueError(f"graph node {i}: duplicate key {key!r}")
        kind_of[key], t_of[key] = kind, float(t_s)
    factor_ids: list[str] = []
    factor_types: list[str] = []
    factor_keys: list[list[str]] = []
    seen: dict[str, int] = {}
    for i, (ftype, keys) in enumerate(edges):
        keys = list(keys)
        if not isinstance(ftype, str) or not ftype:
            raise ValueError(f"graph factor {i}: factor type {ftype!r} is not a non-empty string")
        if not keys:
            raise ValueError(f"graph factor {i} ({ftype}): no keys")
        for key in keys:
            if key not in kind_of:
                raise ValueError(f"graph factor {i} ({ftype}): unknown key {key!r}")
        base = f"{ftype}[{','.join(keys)}]"
        seen[base] = seen.get(base, 0) + 1
        factor_ids.append(f"{base}#{seen[base] - 1}")
        factor_types.append(ftype)
        factor_keys.append(keys)

    var_keys = list(kind_of)
    positions = None
    if layout == "time":
        col_x, row_y = 100.0, 120.0
        pose_t = sorted(t_of[k] for k in var_keys if kind_of[k] == "pose" and math.isfinite(t_of[k]))
        pose_t_arr = np.asarray(pose_t) if pose_t else np.zeros(1)
        n_col = len(pose_t_arr)
        var_xy: dict[str, np.ndarray] = {}
        for key in var_keys:
            t_s = t_of[key]
            col = (
                int(np.argmin(np.abs(pose_t_arr - t_s))) if math.isfinite(t_s) else (n_col - 1) / 2
            )
            var_xy[key] = np.array([(col - (n_col - 1)) * col_x, _KIND_ROW[kind_of[key]] * row_y])
        fac_xy = []
        for fid, keys in zip(factor_ids, factor_keys, strict=True):
            xy = np.mean([var_xy[k] for k in keys], axis=0)
            rows = {kind_of[k] for k in keys}
            if len(keys) == 1 or rows == {"pose"}:  # unary or pose-pose: above its row
                xy = xy + np.array([0.0, -0.45 * row_y])
            else:
                xy = xy + np.array([0.0, 0.15 * row_y])
            repeat = int(fid.rsplit("#", 1)[1])
            fac_xy.append(xy + np.array([12.0 * repeat, 8.0 * (zlib.crc32(fid.encode()) % 5 - 2)]))
        positions = np.array([var_xy[k] for k in var_keys] + fac_xy, float).reshape(-1, 2)
    return GraphDrawing(
        node_ids=var_keys + factor_ids,
        labels=var_keys + factor_types,
        colors=[_KIND_COLORS[kind_of[k]] for k in var_keys]
        + [source_color(f) if f not in FACTOR_TYPES else _PALETTE[FACTOR_TYPES.index(f)]
           for f in factor_types],  # fmt: skip
        radii=[9.0] * len(var_keys) + [5.0] * len(factor_ids),
        positions=positions,
        edges=[(fid, k) for fid, keys in zip(factor_ids, factor_keys, strict=True) for k in keys],
    )


def viewer_status(env: Mapping[str, str], platform: str, cli: Path | None) -> tuple[bool, str]:
    """Whether a viewer can be spawned: (ok, reason). Linux/BSD needs DISPLAY or
    WAYLAND_DISPLAY; every platform needs the ``rerun`` executable."""
    if cli is None:
        return False, "no Rerun viewer executable found (pip install rerun-sdk)"
    if not (platform.startswith(("win", "darwin"))) and not (
        env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")
    ):
        return False, "no display (DISPLAY / WAYLAND_DISPLAY unset)"
    return True, "viewer available"


def rerun_cli_path() -> Path | None:
    """The ``rerun`` executable: $RERUN_CLI_PATH, the ``rerun_cli`` package's binary,
    the script next to ``sys.executable``, or ``rerun`` on PATH; None if none exists."""
    candidates: list[Path] = []
    if os.environ.get("RERUN_CLI_PATH"):
        candidates.append(Path(os.environ["RERUN_CLI_PATH"]))
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        exe = "rerun.exe" if sys.platform.startswith("win") else "rerun"
        candidates.append(Path(spec.origin).parent / exe)
    candidates.append(Path(sys.executable).parent / "rerun")
    which = shutil.which("rerun")
    if which:
        candidates.append(Path(which))
    return next((c for c in candidates if c.is_file() and os.access(c, os.X_OK)), None)


def _cli_env() -> dict[str, str]:
    return {**os.environ, "RERUN_TELEMETRY_ENABLED": "false", "TELEMETRY_ENABLED": "false"}


def verify_rrd(path: str | Path) -> None:
    """Run ``rerun rrd verify PATH``; raise RuntimeError with its output if it fails."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recording {path} does not exist")
    cli = rerun_cli_path()
    if cli is None:
        raise RuntimeError("cannot verify a recording: no `rerun` executable found")
    res = subprocess.run(
        [str(cli), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        env=_cli_env(),
        check=False,
        timeout=300,
    )
    if res.returncode != 0:
        raise RuntimeError(f"`rerun rrd verify {path}` failed ({res.returncode}): {res.stderr}")


def _recording_chunks(path: str | Path) -> list[rrc.Chunk]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recording {path} does not exist")
    return list(rrc.RrdReader(path).stream())


def list_entity_paths(path: str | Path) -> set[str]:
    """Entity paths (e.g. ``"/world/walls"``) holding data in the file's first recording
    store; internal ``/__...`` entities and the blueprint store are left out."""
    return {c.entity_path for c in _recording_chunks(path) if not c.entity_path.startswith("/__")}


def read_component(path: str | Path, entity_path: str, column: str) -> list:
    """All rows of one component column (e.g. ``"GraphNodes:labels"``) of an entity, in
    file order, as Python lists (one element per logged row)."""
    rows: list = []
    for chunk in _recording_chunks(path):
        if chunk.entity_path == entity_path:
            batch = chunk.to_record_batch()
            if column in batch.schema.names:
                rows.extend(batch.column(column).to_pylist())
    return rows


# --------------------------------------------------------------------------- blueprint


def default_blueprint() -> rrb.Blueprint:
    """World + events on the left; camera and factor graph over tabs of time series on
    the right. The world view accumulates history (trails, ellipses) up to the cursor."""
    everything = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
    )
    latest = rrb.VisibleTimeRanges(
        [
            rrb.VisibleTimeRange(
                TIMELINE,
                start=rrb.TimeRangeBoundary.cursor_relative(seconds=-0.15),
                end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
            )
        ]
    )
    world = rrb.Spatial2DView(
        origin="/world", name="World (top view, m)", time_ranges=everything,
        overrides={"/world/current": latest},
    )  # fmt: skip

    def series(quantity: str, title: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=f"/series/{quantity}", name=title)

    known = ("position_error_m", "heading_error_rad", "depth_m", "gyro_bias_radps")
    known += ("features_tracked", "latency_ms")
    other = rrb.TimeSeriesView(
        origin="/series",
        contents=["$origin/**"] + [f"- /series/{q}/**" for q in known] + ["- /series/" + known[4]],
        name="Other",
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                world, rrb.TextLogView(origin="/events", name="Events"), row_shares=[4, 1]
            ),
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial2DView(origin="/camera", name="Camera (px)"),
                    rrb.GraphView(origin="/graph", name="Factor graph (window)"),
                ),
                rrb.Tabs(
                    rrb.Vertical(
                        series("position_error_m", "Position error [m]"),
                        series("heading_error_rad", "Heading error [rad]"),
                        name="Errors",
                    ),
                    series("depth_m", "Depth d* [m]"),
                    series("gyro_bias_radps", "Gyro bias [rad/s]"),
                    rrb.Vertical(
                        series("features_tracked", "Features tracked"),
                        series("latency_ms", "Update latency [ms]"),
                        name="Vision / latency",
                    ),
                    other,
                ),
                row_shares=[3, 2],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=False,
    )


# --------------------------------------------------------------------------- recorders


def _check_name(what: str, name: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"{what} {name!r}: use letters, digits, '_', '-' (and '/' between parts)")
    return name


def _check_roi(what: str, roi: Roi | None) -> np.ndarray | None:
    if roi is None:
        return None
    arr = np.asarray(roi, float).reshape(-1)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)) or arr[2] <= arr[0] or arr[3] <= arr[1]:
        raise ValueError(f"{what}: expected finite (u_min, v_min, u_max, v_max) px, got {roi!r}")
    return arr


class NullRecorder:
    """Recording off: every hook is a no-op (same signatures as :class:`Recorder`)."""

    enabled = False

    def log_map(self, walls, regions=()) -> None: ...
    def log_path(self, points_xy, t_s: float | None = None) -> None: ...
    def log_truth(self, truth: GroundTruthSample, *, name: str = "truth") -> None: ...
    def log_target(self, t_s: float, x_m: float, y_m: float) -> None: ...
    def log_estimate(
        self, backend: str, est: StateEstimate, truth: GroundTruthSample | None = None
    ) -> None: ...
    def log_depth_truth(self, t_s: float, d_star_m: float, *, name: str = "truth") -> None: ...
    def log_camera(
        self, t_s: float, image: np.ndarray, points_by_set: Mapping[int, np.ndarray],
        inner_roi: Roi | None = None, outer_roi: Roi | None = None,
        chain_event: bool = False, anchor_id: int | None = None,
    ) -> None: ...  # fmt: skip
    def wants_graph(self, t_s: float) -> bool:
        return False

    def log_graph(self, t_s: float, nodes: Sequence[Node], edges: Sequence[Edge]) -> bool:
        return False

    def log_scalar(self, name: str, t_s: float, value: float) -> None: ...
    def log_event(self, t_s: float, text: str, level: str = "INFO") -> None: ...
    def close(self) -> None: ...

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
