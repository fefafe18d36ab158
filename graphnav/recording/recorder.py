"""Rerun recording of a graphnav run: the only module that imports ``rerun``.

One :class:`Recorder` writes one ``.rrd`` file (and optionally streams to a viewer);
:class:`NullRecorder` has the same methods and does nothing, so that recording off
costs one no-op method call per hook. :func:`open_recorder` picks between them. The
rerun-free parts (types, options, colours, covariance outlines, pose errors, the
factor-graph layout, the viewer look-up) live in :mod:`graphnav.recording.layout` and
are re-exported here.

One timeline, ``sim_time`` (:data:`TIMELINE`, simulated seconds since the run start).
The world view ``/world`` is in the world frame (= initial robot pose, metres, REP-103),
drawn y up; the camera view ``/camera`` in image pixels (u right, v down); the factor
graph ``/graph/window`` one column per keyframe, factors by short labels (``DH``, ``CH``,
``enc``, ...: the markdown legend ``/graph/legend``; a node's id keeps the full type);
time series under ``/series``, events
under ``/events``. The entity paths and the conventions in full: docs/design/runtime.md,
"Recording".
"""

from __future__ import annotations

import os

os.environ["RERUN_TELEMETRY_ENABLED"] = "false"  # before rerun is imported: no telemetry

import logging  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable, Mapping, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402
import rerun.chunk as rrc  # noqa: E402

from graphnav.core.measurements import (  # noqa: E402
    EstimatorMode,
    GroundTruthSample,
    StateEstimate,
)
from graphnav.recording.layout import (  # noqa: E402
    FACTOR_LABELS,
    FACTOR_TYPES,
    PALETTE,
    VARIABLE_KINDS,
    Edge,
    GraphDrawing,
    Node,
    RecordingOptions,
    Rgb,
    Roi,
    Segment,
    covariance_ellipse_xy,
    factor_color,
    factor_label,
    factor_legend,
    graph_drawing,
    metres_per_px,
    newest_keyframes,
    pose_errors,
    rerun_cli_path,
    source_color,
    spread_labels,
    viewer_status,
)
from graphnav.recording.null import NullRecorder  # noqa: E402

__all__ = [
    "FACTOR_LABELS",
    "FACTOR_TYPES",
    "TEXT_LOG_LEVELS",
    "TIMELINE",
    "VARIABLE_KINDS",
    "Edge",
    "GraphDrawing",
    "Node",
    "NullRecorder",
    "Recorder",
    "RecordingOptions",
    "Roi",
    "Segment",
    "covariance_ellipse_xy",
    "default_blueprint",
    "factor_color",
    "factor_label",
    "factor_legend",
    "graph_drawing",
    "list_entity_paths",
    "newest_keyframes",
    "open_recorder",
    "pose_errors",
    "read_component",
    "rerun_cli_path",
    "source_color",
    "verify_rrd",
    "viewer_status",
]

log = logging.getLogger(__name__)

TIMELINE = "sim_time"
TEXT_LOG_LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")

_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")


# --------------------------------------------------------------------------- rrd files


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


def default_blueprint(options: RecordingOptions | None = None) -> rrb.Blueprint:
    """World + events on the left; camera and factor graph over tabs of time series on
    the right. The world view (origin ``/``, contents ``/world/**``, so that the static
    y-flip logged at ``/world`` shows y up) accumulates history (trails, ellipses) up to
    the cursor; ``/world/current`` shows only the last 1.5 ``current_period_s``."""
    options = options or RecordingOptions()
    everything = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
    )
    latest = rrb.VisibleTimeRanges(
        [
            rrb.VisibleTimeRange(
                TIMELINE,
                start=rrb.TimeRangeBoundary.cursor_relative(
                    seconds=-1.5 * options.current_period_s
                ),
                end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
            )
        ]
    )
    world = rrb.Spatial2DView(
        origin="/",
        contents="/world/**",
        name="World (top view, m)",
        time_ranges=everything,
        overrides={"/world/current": latest},
    )

    def series(quantity: str, title: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=f"/series/{quantity}", name=title)

    known = ("position_error_m", "heading_error_rad", "depth_m", "gyro_bias_radps")
    known += ("features_tracked", "vision", "latency_ms", "latency_us")
    excluded = [f"- /series/{q}" for q in known] + [f"- /series/{q}/**" for q in known]
    other = rrb.TimeSeriesView(origin="/series", contents=["$origin/**", *excluded], name="Other")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                world, rrb.TextLogView(origin="/events", name="Events"), row_shares=[4, 1]
            ),
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial2DView(origin="/camera", name="Camera (px)"),
                    rrb.Tabs(
                        rrb.GraphView(origin="/graph", name="Factor graph (window)"),
                        rrb.TextDocumentView(origin="/graph/legend", name="Factor legend"),
                    ),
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
                        rrb.TimeSeriesView(
                            origin="/series",
                            contents=["$origin/features_tracked", "$origin/vision/**"],
                            name="Features tracked",
                        ),
                        rrb.TimeSeriesView(
                            origin="/series",
                            contents=["$origin/latency_ms/**", "$origin/latency_us/**"],
                            name="Update latency",
                        ),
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


def single_view_blueprint(view: str, options: RecordingOptions | None = None) -> rrb.Blueprint:
    """One view of :func:`default_blueprint` filling the viewer, without the viewer's
    chrome (top, blueprint, selection and time panels hidden; no title bar on the
    world, camera and graph views), for screenshots: ``world``, ``camera``, ``graph``
    or ``series`` (position and heading error, depth, titled)."""
    options = options or RecordingOptions()
    if view == "world":
        everything = rrb.VisibleTimeRange(
            TIMELINE,
            start=rrb.TimeRangeBoundary.infinite(),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
        )
        latest = rrb.VisibleTimeRange(
            TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-1.5 * options.current_period_s),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
        )
        body = rrb.Spatial2DView(
            origin="/",
            contents="/world/**",
            name="World (top view, m)",
            time_ranges=everything,
            overrides={"/world/current": rrb.VisibleTimeRanges([latest])},
            titlebar=False,
        )
    elif view == "camera":
        body = rrb.Spatial2DView(origin="/camera", name="Camera (px)", titlebar=False)
    elif view == "graph":
        body = rrb.GraphView(origin="/graph", name="Factor graph (window)", titlebar=False)
    elif view == "series":
        body = rrb.Vertical(
            rrb.TimeSeriesView(origin="/series/position_error_m", name="Position error [m]"),
            rrb.TimeSeriesView(origin="/series/heading_error_rad", name="Heading error [rad]"),
            rrb.TimeSeriesView(origin="/series/depth_m", name="Depth d* [m]"),
        )
    else:
        raise ValueError(f"view {view!r}: expected world, camera, graph or series")
    return rrb.Blueprint(
        body,
        rrb.TopPanel(state="hidden"),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
        rrb.TimePanel(state="hidden", timeline=TIMELINE, play_state="following"),
    )


def save_blueprint(blueprint: rrb.Blueprint, app_id: str, path: str | Path) -> Path:
    """Write a blueprint file (.rbl) for recordings of ``app_id``."""
    blueprint.save(app_id, str(path))
    return Path(path)


# --------------------------------------------------------------------------- recorders


def _check_name(what: str, name: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"{what} {name!r}: use letters, digits, '_', '-' (and '/' between parts)")
    return name


def _check_roi(what: str, roi: Roi | None) -> np.ndarray | None:
    if roi is None:
        return None
    arr = np.asarray(roi, float).reshape(-1)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)) or arr[2] < arr[0] or arr[3] < arr[1]:
        raise ValueError(f"{what}: expected finite (u_min, v_min, u_max, v_max) px, got {roi!r}")
    return None if arr[2] == arr[0] or arr[3] == arr[1] else arr  # empty ROI: not drawn


class Recorder:
    """Writes a Rerun recording of one run; see the module docstring for the layout.

    Build with :meth:`create`. Hooks may be called at any rate: decimation to the
    rates of :class:`RecordingOptions` happens here, per source, on simulated time.
    Times must be finite; hooks validate their inputs and raise ValueError naming
    the argument. Not thread-safe (one caller, the run loop).
    """

    enabled = True

    def __init__(self, stream: rr.RecordingStream, path: Path, options: RecordingOptions):
        self._rec = stream
        self.path = path
        self.options = options
        self._next_due: dict[str, float] = {}
        self._buffers: dict[str, tuple[list[float], list]] = {}
        self._names: set[str] = set()
        self._bias_truth_t_s = -math.inf
        self._t_s = 0.0
        self._t_set_s: float | None = None
        self._rois: dict[str, tuple[float, ...] | None] = {}
        self._current: dict[str, tuple[float, float, float]] = {}
        self._modes: dict[str, EstimatorMode] = {}
        self._camera_calls = 0
        self._image_tokens_b = 0.0
        self._image_token_t_s: float | None = None
        self._chain_clear_at_s: float | None = None
        self._scene_lo_hi: tuple[np.ndarray, np.ndarray] | None = None  # map + path [m]
        self._closed = False
        self.spawned = False
        self.spawn_message = ""

    @classmethod
    def create(
        cls,
        path: str | Path,
        *,
        spawn: bool = False,
        app_id: str = "graphnav",
        recording_name: str | None = None,
        options: RecordingOptions | None = None,
    ) -> Recorder:
        """Open ``path`` (parent directories created) for writing, with the default
        blueprint. With ``spawn``, also open a viewer when one is installed and a
        display exists; otherwise log a warning saying why and only write the file
        (``spawned`` / ``spawn_message`` tell the caller)."""
        path = Path(path)
        if path.suffix != ".rrd":
            raise ValueError(f"recording path {path}: must end in .rrd")
        path.parent.mkdir(parents=True, exist_ok=True)
        stream = rr.RecordingStream(app_id, send_properties=True)
        stream.set_log_time_enabled(False)
        stream.set_log_tick_enabled(False)
        recorder = cls(stream, path, options or RecordingOptions())
        blueprint = default_blueprint(recorder.options)
        if spawn:
            ok, reason = viewer_status(os.environ, sys.platform, rerun_cli_path())
            if ok:
                try:
                    stream.spawn(connect=False)
                    stream.set_sinks(rr.GrpcSink(), rr.FileSink(path), default_blueprint=blueprint)
                    recorder.spawned = True
                except Exception as err:  # any viewer failure: fall back to the file
                    reason = f"spawning the viewer failed: {err}"
            recorder.spawn_message = (
                "Rerun viewer spawned" if recorder.spawned else f"not spawning a viewer: {reason}"
            )
            if not recorder.spawned:
                log.warning("%s; writing %s only", recorder.spawn_message, path)
        if not recorder.spawned:
            stream.save(path, default_blueprint=blueprint)
        if recording_name:
            stream.send_recording_name(recording_name)
        # Display only: 2D views draw y down; mirror the world so that y (left) points up.
        stream.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        legend = rr.TextDocument(factor_legend(), media_type=rr.MediaType.MARKDOWN)
        stream.log("graph/legend", legend, static=True)
        return recorder

    # ------------------------------------------------------------------ internals

    def _due(self, key: str, t_s: float, period_s: float) -> bool:
        """True (and re-arm) when ``t_s`` reached the next slot of ``key``."""
        if t_s < self._next_due.get(key, -math.inf):
            return False
        self._next_due[key] = t_s + period_s
        return True

    def _name(self, what: str, name: str) -> None:
        """Validate an entity-path part once per distinct name."""
        if name not in self._names:
            _check_name(what, name)
            self._names.add(name)

    def _time(self, what: str, t_s: float) -> None:
        """Validate ``t_s`` and make it the time of the following logs and buffer rows."""
        if not math.isfinite(t_s):
            raise ValueError(f"{what}: time t_s = {t_s!r} is not finite")
        self._t_s = float(t_s)

    def _log(self, entity: str, *archetypes: object) -> None:
        """Log at the current time (``set_time`` only when it changed)."""
        if self._t_s != self._t_set_s:
            self._rec.set_time(TIMELINE, duration=self._t_s)
            self._t_set_s = self._t_s
        self._rec.log(entity, *archetypes)

    def _buffer(
        self, entity: str, value: float | tuple[float, float], style: Callable[[], object]
    ) -> None:
        """Append one row (scalar or 2D point) at the current time to ``entity``'s column
        buffer, logging ``style()`` statically the first time; flushed with send_columns."""
        buf = self._buffers.get(entity)
        if buf is None:
            self._rec.log(entity, style(), static=True)
            buf = self._buffers[entity] = ([], [])
        times, values = buf
        times.append(self._t_s)
        values.append(value)
        if len(times) >= self.options.flush_rows or self._t_s - times[0] >= self.options.flush_s:
            self._flush(entity)

    def _flush(self, entity: str) -> None:
        times, values = self._buffers[entity]
        if not times:
            return
        index = [rr.TimeColumn(TIMELINE, duration=np.asarray(times))]
        if isinstance(values[0], tuple):
            columns = rr.Points2D.columns(positions=np.asarray(values, float))
        else:
            columns = rr.Scalars.columns(scalars=np.asarray(values, float))
        self._rec.send_columns(entity, indexes=index, columns=columns)
        times.clear()
        values.clear()

    def _series(self, entity: str, value: float, color: Rgb, label: str) -> None:
        self._buffer(entity, float(value), lambda: rr.SeriesLines(colors=[color], names=[label]))

    def _trail(self, entity: str, x_m: float, y_m: float, color: Rgb, radius_m: float) -> None:
        style = lambda: rr.Points2D.from_fields(colors=[color], radii=[radius_m])  # noqa: E731
        self._buffer(entity, (float(x_m), float(y_m)), style)

    def _extend_scene(self, points_xy_m: np.ndarray) -> None:
        """Grow the static scene's bounding box (what the world view's zoom fits)."""
        pts = np.asarray(points_xy_m, float).reshape(-1, 2)
        if len(pts) == 0:
            return
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        if self._scene_lo_hi is not None:
            lo, hi = np.minimum(lo, self._scene_lo_hi[0]), np.maximum(hi, self._scene_lo_hi[1])
        self._scene_lo_hi = (lo, hi)

    def _update_current(self, source: str, t_s: float, x: float, y: float, theta: float) -> None:
        """Heading arrows of every source and, beside them, their names, spread so that
        no two label boxes overlap at the default zoom (layout.spread_labels)."""
        self._current[source] = (x, y, theta)
        if not self._due("current", t_s, self.options.current_period_s):
            return
        names = list(self._current)
        pose = np.array([self._current[n] for n in names], float)
        length_m = 0.3
        vectors = length_m * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], axis=1)
        colors = [source_color(n.split("/")[-1]) for n in names]
        labels = [n.split("/")[-1] for n in names]
        lo_hi = self._scene_lo_hi
        scale = metres_per_px(*lo_hi) if lo_hi is not None else metres_per_px((0, 0), (1, 1))
        self._log(
            "world/current",
            rr.Arrows2D(origins=pose[:, :2], vectors=vectors, colors=colors, radii=0.015),
            rr.Points2D(
                spread_labels(pose[:, :2], labels, scale),
                colors=colors,
                labels=labels,
                radii=0.004,
                show_labels=True,
            ),
        )

    # ------------------------------------------------------------------ static scene

    def log_map(
        self, walls: Sequence[Segment] | np.ndarray, regions: Sequence[np.ndarray] = ()
    ) -> None:
        """Walls as segments ``((x0, y0), (x1, y1))`` [m] (any (N, 2, 2) array-like) and
        forbidden regions as polygons, each (K, 2) [m] (closed here). Static."""
        segs = np.asarray(walls, float).reshape(-1, 2, 2) if len(walls) else np.zeros((0, 2, 2))
        if not np.all(np.isfinite(segs)):
            raise ValueError("log_map: walls hold non-finite coordinates")
        self._rec.log(
            "world/walls", rr.LineStrips2D(segs, colors=[(0, 0, 0)], radii=0.03), static=True
        )
        self._extend_scene(segs.reshape(-1, 2))
        polys = []
        for i, region in enumerate(regions):
            poly = np.asarray(region, float)
            if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.isfinite(poly).all():
                raise ValueError(f"log_map: region {i} must be a finite (K>=3, 2) polygon")
            polys.append(np.vstack([poly, poly[:1]]))
            self._extend_scene(poly)
        # No text on the map and the path (red = forbidden, grey = path: docs/guide/rerun.md),
        # so that the robots' labels, spread among themselves, meet no other label.
        self._rec.log(
            "world/regions", rr.LineStrips2D(polys, colors=[(220, 40, 40)], radii=0.02), static=True
        )

    def log_path(self, points_xy: np.ndarray, t_s: float | None = None) -> None:
        """The intended path, (N, 2) world points [m]; static unless ``t_s`` (re-plan)."""
        pts = np.asarray(points_xy, float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.isfinite(pts).all():
            raise ValueError(f"log_path: expected finite (N>=2, 2) points, got shape {pts.shape}")
        strip = rr.LineStrips2D([pts], colors=[(120, 120, 120)], radii=0.01)
        self._extend_scene(pts)
        if t_s is None:
            self._rec.log("world/path", strip, static=True)
        else:
            self._time("log_path", t_s)
            self._log("world/path", strip)

    # ------------------------------------------------------------------ world + series

    def log_truth(
        self, t_s: float, x_m: float, y_m: float, theta_rad: float, *, name: str = "truth"
    ) -> None:
        """Ground-truth pose [m, rad]: trail point (every ``truth_period_s``) and heading
        arrow in ``/world/current``. ``name`` separates several truths (closed-loop
        compare: one robot per back-end, e.g. ``truth_ekf``). The gyro-bias truth series
        comes from the ``truth`` passed to :meth:`log_estimate`."""
        self._name("truth name", name)
        self._time("log_truth", t_s)
        if not self._due(f"truth/{name}", t_s, self.options.truth_period_s):
            return
        self._trail(f"world/{name}/trail", x_m, y_m, source_color(name), 0.02)
        self._update_current(name, t_s, x_m, y_m, theta_rad)

    def log_target(self, t_s: float, x_m: float, y_m: float, *, name: str = "target") -> None:
        """The controller's virtual target point on the path [m] (a trail at
        ``/world/<name>/trail``; ``name`` as for :meth:`log_truth`); NaN is skipped."""
        self._name("target name", name)
        self._time("log_target", t_s)
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            return  # no target yet (controller arclength NaN)
        self._trail(f"world/{name}/trail", x_m, y_m, source_color(name), 0.015)

    def log_estimate(
        self, backend: str, est: StateEstimate, truth: GroundTruthSample | None = None
    ) -> None:
        """One back-end estimate: trail point, 2-sigma ellipse of P_pose[:2, :2] every
        ``ellipse_period_s``, bias and depth series, and, with ``truth`` (at est.t_s within
        ``truth_match_tol_s``), position/heading error series and the gyro-bias truth.
        A change of ``est.mode`` is logged as a WARN event naming the back-end."""
        self._name("backend", backend)
        t_s = est.t_s
        if truth is not None and abs(truth.t_s - t_s) > self.options.truth_match_tol_s:
            raise ValueError(
                f"log_estimate({backend}): truth at t={truth.t_s:.4f} s does not match the "
                f"estimate at t={t_s:.4f} s (tolerance {self.options.truth_match_tol_s} s)"
            )
        self._time(f"log_estimate({backend})", t_s)
        color = source_color(backend)
        base = f"world/estimate/{backend}"
        if self._due(f"trail/{backend}", t_s, self.options.trail_period_s):
            self._trail(f"{base}/trail", est.x_m, est.y_m, color, 0.015)
        P_xy = np.asarray(est.P_pose, float)[:2, :2]
        if np.isfinite(P_xy).all() and self._due(
            f"ellipse/{backend}", t_s, self.options.ellipse_period_s
        ):
            outline = covariance_ellipse_xy(np.array([est.x_m, est.y_m]), P_xy)
            self._log(f"{base}/ellipse", rr.LineStrips2D([outline], colors=[color], radii=0.005))
        if truth is not None:
            if truth.t_s > self._bias_truth_t_s:  # once per truth time, whatever the back-ends
                self._bias_truth_t_s = truth.t_s
                self._series(
                    "series/gyro_bias_radps/truth",
                    truth.gyro_bias_radps,
                    source_color("truth"),
                    "truth",
                )
            pos_err_m, heading_err_rad = pose_errors(est, truth)
            self._series(f"series/position_error_m/{backend}", pos_err_m, color, backend)
            self._series(f"series/heading_error_rad/{backend}", heading_err_rad, color, backend)
        self._series(f"series/gyro_bias_radps/{backend}", est.gyro_bias_radps, color, backend)
        self._series(f"series/depth_m/{backend}", est.d_star_m, color, backend)
        previous = self._modes.get(backend)
        self._modes[backend] = est.mode
        if previous is not None and previous != est.mode:
            self.log_event(t_s, f"{backend}: mode {previous.value} -> {est.mode.value}", "WARN")
        self._update_current(f"estimate/{backend}", t_s, est.x_m, est.y_m, est.theta_rad)

    def log_depth_truth(self, t_s: float, d_star_m: float, *, name: str = "truth") -> None:
        """True ceiling depth d* [m] (plot beside the estimates in ``/series/depth_m``)."""
        self._name("truth name", name)
        self._time("log_depth_truth", t_s)
        self._series(f"series/depth_m/{name}", d_star_m, source_color("truth"), name)

    # ------------------------------------------------------------------ camera

    def log_camera(
        self,
        t_s: float,
        image: np.ndarray,
        points_by_set: Mapping[int, np.ndarray],
        inner_roi: Roi | None = None,
        outer_roi: Roi | None = None,
        chain_event: bool = False,
        anchor_id: int | None = None,
    ) -> None:
        """One camera frame. ``image`` (H, W) or (H, W, 3) uint8 [grey / RGB];
        ``points_by_set`` feature-set id -> (N, 2) tracked points (u, v) [px]; ROIs as
        (u_min, v_min, u_max, v_max) [px]. The image and overlays are logged every
        ``image_every``-th call and on every chain event (JPEG, ``jpeg_quality``);
        ``/series/features_tracked`` every call. A chain event shows a marker for
        ``chain_marker_s`` (labelled with ``anchor_id``, the new set, when given) and
        logs an INFO event ``"chain event: anchor <id>"`` in ``/events``."""
        img = np.asarray(image)
        if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
            raise ValueError(
                f"log_camera: image must be uint8 (H, W) or (H, W, 3), got {img.dtype} {img.shape}"
            )
        sets = {}
        for set_id, pts in points_by_set.items():
            arr = np.asarray(pts, float)
            if arr.size == 0:
                arr = np.zeros((0, 2))
            elif arr.ndim != 2 or arr.shape[1] != 2:
                raise ValueError(
                    f"log_camera: points of feature set {set_id} must be (N, 2) px, got {arr.shape}"
                )
            sets[int(set_id)] = arr
        inner, outer = _check_roi("inner_roi", inner_roi), _check_roi("outer_roi", outer_roi)
        self._time("log_camera", t_s)
        n_tracked = sum(len(p) for p in sets.values())
        self._series("series/features_tracked", n_tracked, (60, 60, 60), "features tracked")
        if chain_event:
            new = "" if anchor_id is None else f": anchor {anchor_id}"
            self.log_event(t_s, f"chain event{new}", "INFO")
        call, self._camera_calls = self._camera_calls, self._camera_calls + 1
        if self._chain_clear_at_s is not None and t_s >= self._chain_clear_at_s:
            self._log("camera/chain", rr.Clear(recursive=False))
            self._chain_clear_at_s = None
        budget_bps = 1000.0 * self.options.image_kbytes_per_s
        if budget_bps > 0.0:  # token bucket: starts with 1 s of budget, saves up at most 2 s
            if self._image_token_t_s is None:
                self._image_token_t_s, self._image_tokens_b = t_s, budget_bps
            dt_s = max(0.0, t_s - self._image_token_t_s)
            self._image_token_t_s = t_s
            self._image_tokens_b = min(self._image_tokens_b + budget_bps * dt_s, 2.0 * budget_bps)
        if not chain_event and (
            call % self.options.image_every != 0
            or (budget_bps > 0.0 and self._image_tokens_b < 0.0)
        ):
            return
        h, w = img.shape[:2]
        scale = self.options.image_scale
        if scale != 1.0:
            img = cv2.resize(
                img,
                (max(1, round(w * scale)), max(1, round(h * scale))),
                interpolation=cv2.INTER_AREA,
            )
        bgr = img if img.ndim == 2 else img[:, :, ::-1]
        ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.options.jpeg_quality])
        if not ok:
            raise RuntimeError(f"log_camera: JPEG encoding failed at t={t_s:.4f} s")
        self._image_tokens_b -= jpeg.nbytes
        self._log("camera/image", rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"))
        if scale != 1.0:  # the image is smaller; keep overlays in its pixel frame
            sets = {k: v * scale for k, v in sets.items()}
            inner = None if inner is None else inner * scale
            outer = None if outer is None else outer * scale
        ids = sorted(sets)
        pts = np.concatenate([sets[i] for i in ids]) if ids else np.zeros((0, 2))
        class_ids = np.repeat(np.asarray(ids, np.int64), [len(sets[i]) for i in ids])
        colors = np.asarray(PALETTE, np.uint8)[class_ids % len(PALETTE)]
        self._log(
            "camera/features", rr.Points2D(pts, colors=colors, class_ids=class_ids, radii=2.0)
        )
        for name, roi, color in (("inner", inner, (0, 200, 0)), ("outer", outer, (230, 200, 0))):
            key = None if roi is None else tuple(roi.tolist())
            if name in self._rois and self._rois[name] == key:
                continue  # unchanged ROI: latest-at keeps showing it
            self._rois[name] = key
            if roi is None:
                self._log(f"camera/roi/{name}", rr.Clear(recursive=False))
            else:
                self._log(
                    f"camera/roi/{name}",
                    rr.Boxes2D(
                        mins=[roi[:2]],
                        sizes=[roi[2:] - roi[:2]],
                        colors=[color],
                        labels=[f"{name} ROI"],
                    ),
                )
        if chain_event:
            hs, ws = img.shape[:2]
            label = "CHAIN" if anchor_id is None else f"CHAIN -> set {anchor_id}"
            self._log(
                "camera/chain",
                rr.Boxes2D(
                    mins=[[2, 2]],
                    sizes=[[ws - 4, hs - 4]],
                    colors=[(255, 0, 0)],
                    labels=[label],
                    radii=3.0,
                ),
            )
            self._chain_clear_at_s = t_s + self.options.chain_marker_s

    # ------------------------------------------------------------------ factor graph

    def wants_graph(self, t_s: float) -> bool:
        """Whether :meth:`log_graph` at ``t_s`` would log (check before building a
        snapshot); does not consume the slot."""
        return t_s >= self._next_due.get("graph", -math.inf)

    def log_graph(self, t_s: float, nodes: Sequence[Node], edges: Sequence[Edge]) -> bool:
        """The smoother's current window (``graph_snapshot()``): ``nodes`` = (key, kind,
        t_s), ``edges`` = (factor type, keys). Logged every ``graph_period_s``; returns
        whether it was logged. A snapshot that :func:`graph_drawing` rejects is skipped
        with an ERROR event in ``/events`` and a logging warning (no exception)."""
        if not math.isfinite(t_s):
            raise ValueError(f"log_graph: time t_s = {t_s!r} is not finite")
        if not self.wants_graph(t_s):
            return False
        self._due("graph", t_s, self.options.graph_period_s)
        try:
            nodes, edges = newest_keyframes(nodes, edges, self.options.graph_max_keyframes)
            drawing = graph_drawing(nodes, edges, self.options.graph_layout)
        except ValueError as err:  # a bad snapshot must not end a run: report it, skip it
            self.log_event(t_s, f"graph snapshot skipped: {err}", "ERROR")
            log.warning("t=%.3f s: graph snapshot skipped: %s", t_s, err)
            return False
        self._time("log_graph", t_s)
        self._log(
            "graph/window",
            rr.GraphNodes(
                drawing.node_ids,
                positions=drawing.positions,
                labels=drawing.labels,
                colors=drawing.colors,
                radii=drawing.radii,
                show_labels=True,
            ),
            rr.GraphEdges(drawing.edges, graph_type="undirected"),
        )
        return True

    # ------------------------------------------------------------------ misc

    def log_scalar(self, name: str, t_s: float, value: float) -> None:
        """A time series ``/series/<name>``, e.g. ``latency_ms/ekf`` (its last part
        picks the colour when it names a source)."""
        self._name("scalar name", name)
        self._time(f"log_scalar({name})", t_s)
        last = name.split("/")[-1]
        self._series(f"series/{name}", value, source_color(last), last)

    def log_event(self, t_s: float, text: str, level: str = "INFO") -> None:
        """A text-log line in ``/events``; ``level`` one of :data:`TEXT_LOG_LEVELS`."""
        if level not in TEXT_LOG_LEVELS:
            raise ValueError(f"log_event: level {level!r} not in {TEXT_LOG_LEVELS}")
        self._time("log_event", t_s)
        self._log("events", rr.TextLog(text, level=level))

    def flush(self) -> None:
        """Send all buffered rows (series, trails) now."""
        for entity in self._buffers:
            self._flush(entity)
        self._rec.flush()

    def close(self) -> None:
        """Flush everything to the file (and viewer) and detach. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.flush()
        self._rec.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


RunRecorder = Recorder | NullRecorder  # what a run holds


def open_recorder(
    path: str | Path | None,
    *,
    spawn: bool = False,
    app_id: str = "graphnav",
    recording_name: str | None = None,
    options: RecordingOptions | None = None,
) -> RunRecorder:
    """:meth:`Recorder.create` for a path, :class:`NullRecorder` for None (recording off)."""
    if path is None:
        return NullRecorder()
    return Recorder.create(
        path, spawn=spawn, app_id=app_id, recording_name=recording_name, options=options
    )
