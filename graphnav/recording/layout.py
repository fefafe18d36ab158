"""Rerun-free parts of a recording: options, colours, covariance outlines, pose errors,
the factor-graph drawing layout and the viewer look-up.

Everything here is pure Python / numpy (no ``rerun`` import), so it can be tested and
reused without the SDK; :mod:`graphnav.recording.recorder` (the only module importing ``rerun``)
imports these names and re-exports them. Conventions of what is logged where are in
the :mod:`graphnav.recording.recorder` docstring.
"""

from __future__ import annotations

import importlib.util
import math
import os
import shutil
import sys
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Literal

import numpy as np

from graphnav.core.measurements import GroundTruthSample, StateEstimate, wrap_angle

__all__ = [
    "Edge",
    "FACTOR_LABELS",
    "FACTOR_TYPES",
    "GraphDrawing",
    "LABEL_BOX",
    "LabelBox",
    "Node",
    "WORLD_LABEL_BOX",
    "WORLD_VIEW_PX",
    "PALETTE",
    "RecordingOptions",
    "Rgb",
    "Roi",
    "Segment",
    "VARIABLE_KINDS",
    "covariance_ellipse_xy",
    "factor_color",
    "factor_label",
    "factor_legend",
    "graph_drawing",
    "metres_per_px",
    "newest_keyframes",
    "pose_errors",
    "rerun_cli_path",
    "source_color",
    "spread_labels",
    "viewer_status",
]

VARIABLE_KINDS = ("pose", "velocity", "bias", "depth", "calibration")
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
    "revisit",
)

Rgb = tuple[int, int, int]
_SOURCE_COLORS: Mapping[str, Rgb] = MappingProxyType(
    {
        "truth": (30, 30, 30),
        "target": (200, 0, 200),
        "ekf": (230, 120, 0),
        "smoother": (0, 110, 220),
    }
)
PALETTE: tuple[Rgb, ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
_KIND_COLORS: Mapping[str, Rgb] = MappingProxyType(
    {
        "pose": (31, 119, 180),
        "velocity": (44, 160, 44),
        "bias": (255, 127, 14),
        "depth": (148, 103, 189),
        "calibration": (140, 86, 75),  # the smoother's online calibration
    }
)
_KIND_ROW = MappingProxyType(
    {"pose": 0.0, "velocity": 1.0, "bias": 2.0, "depth": 3.0, "calibration": 4.0}
)

# Variables shared by the whole window (no keyframe of their own): drawn centred.
_WINDOW_KINDS = ("depth", "calibration")
Node = tuple[str, str, float]  # (key name, kind in VARIABLE_KINDS, t_s; NaN if none)
Edge = tuple[str, Sequence[str]]  # (factor type, key names of its variables)
Roi = tuple[float, float, float, float]  # (u_min, v_min, u_max, v_max) [px]
Segment = tuple[tuple[float, float], tuple[float, float]]  # ((x0, y0), (x1, y1)) [m]


@dataclass(frozen=True)
class RecordingOptions:
    """Rates and sizes of a recording. Periods are in simulated seconds (0 = every call).

    Time series and trails are buffered per entity and sent as columns every
    ``flush_rows`` rows or ``flush_s`` simulated seconds (a live viewer lags by that).
    Images are JPEG-encoded (``jpeg_quality``) every ``image_every``-th camera frame
    (chain frames always), optionally downscaled by ``image_scale``; a token bucket
    caps the JPEG bytes at ``image_kbytes_per_s`` per simulated second on average (0 =
    no cap; frames over budget are skipped), so that a recording's size does not depend
    on the ceiling texture.
    """

    image_every: int = field(default=2, metadata={"ge": 1})
    jpeg_quality: int = field(default=70, metadata={"ge": 1, "le": 100})
    image_scale: float = field(default=1.0, metadata={"gt": 0.0, "le": 1.0})
    image_kbytes_per_s: float = field(default=600.0, metadata={"ge": 0.0})
    truth_period_s: float = field(default=0.05, metadata={"ge": 0.0})
    trail_period_s: float = field(default=0.0, metadata={"ge": 0.0})
    ellipse_period_s: float = field(default=0.5, metadata={"ge": 0.0})
    graph_period_s: float = field(default=0.5, metadata={"ge": 0.0})
    current_period_s: float = field(default=0.1, metadata={"gt": 0.0})
    chain_marker_s: float = field(default=0.5, metadata={"ge": 0.0})
    truth_match_tol_s: float = field(default=0.05, metadata={"gt": 0.0})
    flush_rows: int = field(default=256, metadata={"ge": 1})
    flush_s: float = field(default=1.0, metadata={"ge": 0.0})
    graph_layout: Literal["time", "force"] = "time"
    # Draw only the newest N keyframes of the window (0 = all; docs/design/runtime.md).
    graph_max_keyframes: int = field(default=10, metadata={"ge": 0})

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
    return _SOURCE_COLORS.get(name, PALETTE[zlib.crc32(name.encode()) % len(PALETTE)])


def factor_color(factor_type: str) -> Rgb:
    """Colour of a factor node: fixed for :data:`FACTOR_TYPES`, hashed otherwise."""
    if factor_type in FACTOR_TYPES:
        return PALETTE[FACTOR_TYPES.index(factor_type) % len(PALETTE)]
    return source_color(factor_type)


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

    ``node_ids``/``labels`` per node (variables first, then one node per factor);
    ``colors`` (N, 3) uint8, ``radii`` (N,); ``positions`` (N, 2) or None for a force
    layout; ``edges`` (E, 2) str array of (factor node id, variable key) pairs.
    """

    node_ids: list[str]
    labels: list[str]
    colors: np.ndarray
    radii: np.ndarray
    positions: np.ndarray | None
    edges: np.ndarray


def newest_keyframes(
    nodes: Sequence[Node], edges: Sequence[Edge], max_keyframes: int
) -> tuple[list[Node], list[Edge]]:
    """The part of a snapshot on its newest ``max_keyframes`` pose keyframes (0 = all).

    Kept: variables at or after the N-th newest pose's time, depth variables and
    variables without a time; factors whose variables are all kept, plus each factor
    joining a kept pose to older poses (the discrete homography's anchor), with those
    older poses, so the anchor a factor ties to stays visible.
    """
    pose_t = sorted(t for _, kind, t in nodes if kind == "pose" and math.isfinite(t))
    if max_keyframes <= 0 or len(pose_t) <= max_keyframes:
        return list(nodes), list(edges)
    t_cut = pose_t[-max_keyframes]
    kind_of = {k: kind for k, kind, _ in nodes}
    keep = {
        k for k, kind, t in nodes if not math.isfinite(t) or kind in _WINDOW_KINDS or t >= t_cut
    }
    for _, keys in edges:
        if any(k in keep and kind_of.get(k) == "pose" for k in keys) and all(
            kind_of.get(k) in ("pose", *_WINDOW_KINDS) for k in keys
        ):
            keep.update(keys)
    kept_nodes = [n for n in nodes if n[0] in keep]
    kept_edges = [(f, list(keys)) for f, keys in edges if all(k in keep for k in keys)]
    return kept_nodes, kept_edges


#: The factor labels drawn in the graph view (the node id keeps the full type name;
#: :func:`factor_legend` spells them out). A type not listed is drawn by its name.
FACTOR_LABELS: Mapping[str, str] = MappingProxyType(
    {
        "motion": "mot",
        "velocity_rw": "vrw",
        "bias_rw": "brw",
        "encoder": "enc",
        "gyro": "gyro",
        "continuous_homography": "CH",
        "discrete_homography": "DH",
        "prior": "prior",
        "marginal": "marg",
        "revisit": "rev",
    }
)


@dataclass(frozen=True)
class LabelBox:
    """How large the graph view draws a node's label box, in graph units.

    The graph view scales text with its zoom, so a box is the same size in graph units
    (= screen px at zoom 1) at every zoom, the default one included. The figures bound
    what Rerun 0.2x draws (measured on a screenshot of the web viewer at zoom 1: about 6.8 px a
    character plus 13 px of padding, 22 px high) with a margin.
    """

    char_w: float = 8.0  # [graph units] per character (proportional font: an upper bound)
    pad_w: float = 16.0  # [graph units] left + right padding of the box
    line_h: float = 24.0  # [graph units] box height (one line of text)

    def size(self, label: str) -> tuple[float, float]:
        """(width, height) of ``label``'s box [graph units]."""
        return self.char_w * len(label) + self.pad_w, self.line_h


LABEL_BOX = LabelBox()
_GAP_X, _GAP_Y, _GROUP_GAP_Y = 14.0, 8.0, 22.0  # [graph units] between boxes / bands


def factor_label(factor_type: str) -> str:
    """The short label of a factor node (:data:`FACTOR_LABELS`, else the type itself)."""
    return FACTOR_LABELS.get(factor_type, factor_type)


def factor_legend(factor_types: Sequence[str] = FACTOR_TYPES) -> str:
    """A markdown legend: each short factor label and the factor type it stands for."""
    lines = ["| label | factor |", "| --- | --- |"]
    names = [f.replace("_rw", "_random_walk").replace("_", " ") for f in factor_types]
    lines += [f"| {factor_label(f)} | {n} |" for f, n in zip(factor_types, names, strict=True)]
    return "\n".join(lines)


def _band(kinds: set[str]) -> int:
    """The horizontal band of a factor by the kinds of its keyframe variables: 0 above
    the pose row, 1 pose-velocity, 2 velocity only, 3 velocity-bias, 4 bias only, 5 the
    rest (pose-bias), 6 window-only (beside the depth row)."""
    rows = {_KIND_ROW[k] for k in kinds if k not in _WINDOW_KINDS}
    if not rows:
        return 6
    if rows == {0.0}:
        return 0
    if 0.0 in rows:
        return 1 if 1.0 in rows else 5
    if rows == {1.0}:
        return 2
    return 3 if 1.0 in rows else 4


# The vertical order of variable rows ("v:<kind>") and factor bands ("f:<n>").
_STACK = ("f:0", "v:pose", "f:1", "f:5", "v:velocity", "f:2", "f:3", "v:bias", "f:4",
          "f:6", "v:depth", "v:calibration")  # fmt: skip


def _time_layout(
    var_keys: Sequence[str],
    kind_of: Mapping[str, str],
    t_of: Mapping[str, float],
    factor_keys: Sequence[Sequence[str]],
    labels: Sequence[str],
    box: LabelBox,
) -> np.ndarray:
    """Positions (N, 2) [graph units] of the ``"time"`` layout; see :func:`graph_drawing`."""
    pose_t = np.sort([t_of[k] for k in var_keys if kind_of[k] == "pose"])
    pose_t = pose_t[np.isfinite(pose_t)]
    n_col = max(len(pose_t), 1)
    centre = (n_col - 1) / 2

    def column(key: str) -> float:
        t_s = t_of[key]
        if kind_of[key] in _WINDOW_KINDS:
            return centre  # window slots hold nothing else: a half column is fine there
        if not math.isfinite(t_s) or not len(pose_t):
            return float(math.floor(centre))
        i = int(np.searchsorted(pose_t, t_s))  # the pose column nearest in time
        nearer_next = i < n_col and pose_t[i] - t_s < t_s - pose_t[i - 1]
        return float(i if i == 0 or nearer_next else i - 1)

    # cell (slot in _STACK, column) -> node indices, in order
    cells: dict[tuple[str, float], list[int]] = {}
    var_col = {k: column(k) for k in var_keys}
    for i, key in enumerate(var_keys):
        cells.setdefault((f"v:{kind_of[key]}", var_col[key]), []).append(i)
    for j, keys in enumerate(factor_keys, start=len(var_keys)):
        kinds = {kind_of[k] for k in keys}
        timed = [var_col[k] for k in keys if kind_of[k] not in _WINDOW_KINDS]
        col = max(timed) if timed else centre  # the keyframe the factor came with
        cells.setdefault((f"f:{_band(kinds)}", col), []).append(j)
    widths = [box.size(label)[0] for label in labels]
    # Column widths from the widest label in the column; newest column at x = 0.
    col_w = np.zeros(n_col)
    for (_, col), members in cells.items():
        if col == int(col):
            col_w[int(col)] = max(col_w[int(col)], *(widths[i] for i in members))
    col_x = np.zeros(n_col)
    for c in range(n_col - 2, -1, -1):
        col_x[c] = col_x[c + 1] - (col_w[c] + col_w[c + 1]) / 2 - _GAP_X

    def x_of(col: float) -> float:
        lo, hi = math.floor(col), math.ceil(col)
        return float((col_x[lo] + col_x[hi]) / 2)

    # Each slot is as tall as its fullest cell (one line per node); y grows downwards.
    pitch = box.line_h + _GAP_Y
    depth = {slot: 0 for slot in _STACK}
    for (slot, _), members in cells.items():
        depth[slot] = max(depth[slot], len(members))
    slot_y, y = {}, 0.0
    for slot in _STACK:
        if depth[slot]:
            slot_y[slot] = y
            y += depth[slot] * pitch + _GROUP_GAP_Y
    xy = np.empty((len(labels), 2))
    for (slot, col), members in cells.items():
        for line, i in enumerate(members):
            xy[i] = (x_of(col), slot_y[slot] + line * pitch)
    return xy


def graph_drawing(
    nodes: Sequence[Node],
    edges: Sequence[Edge],
    layout: Literal["time", "force"] = "time",
    box: LabelBox = LABEL_BOX,
) -> GraphDrawing:
    """Turn a smoother ``graph_snapshot()`` into a drawing (factors as labelled nodes).

    Factor node ids are ``"<type>[k1,k2,...]#n"`` (n counts repeats of the same type on
    the same keys), so a factor keeps its id while it stays in the window; its label is
    the short :func:`factor_label`. The ``"time"`` layout: one column per pose keyframe
    (by t_s, newest at x = 0), velocity/bias in the column of the pose nearest in t_s,
    depth/calibration (and NaN t_s) in the middle column; rows from the top: factors on
    poses only, poses, pose-velocity factors, velocities, velocity factors, bias
    factors, biases, window factors, depth, calibration. A factor sits in the column of
    its newest keyframe. Nodes sharing a row and column are stacked one line apart and
    columns are as wide as their widest ``box`` label, so no two label boxes overlap.
    Raises ValueError naming the node or factor for an unknown kind, a duplicate key
    or a factor on an unknown key.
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
        n = seen.get(base, 0)
        seen[base] = n + 1
        factor_ids.append(f"{base}#{n}")
        factor_types.append(ftype)
        factor_keys.append(keys)

    var_keys = list(kind_of)
    labels = var_keys + [factor_label(f) for f in factor_types]
    positions = None
    if layout == "time":
        positions = _time_layout(var_keys, kind_of, t_of, factor_keys, labels, box)
    colors = [_KIND_COLORS[kind_of[k]] for k in var_keys] + [factor_color(f) for f in factor_types]
    pairs = [(fid, k) for fid, keys in zip(factor_ids, factor_keys, strict=True) for k in keys]
    return GraphDrawing(
        node_ids=var_keys + factor_ids,
        labels=labels,
        colors=np.asarray(colors, np.uint8).reshape(-1, 3),
        radii=np.array([9.0] * len(var_keys) + [5.0] * len(factor_ids), np.float32),
        positions=positions,
        edges=np.array(pairs, dtype=str).reshape(-1, 2),
    )


#: The world view's label boxes [screen px] (Rerun 0.2x draws about 7 px a character
#: and 18 px high in a 2D view; these bound it) and the smallest view the spacing is
#: made for [px]: the world view of the default blueprint in a 1280 x 720 window.
WORLD_LABEL_BOX = LabelBox(char_w=8.0, pad_w=12.0, line_h=22.0)
WORLD_VIEW_PX = (560.0, 420.0)


def metres_per_px(
    lo_xy_m: Sequence[float], hi_xy_m: Sequence[float], view_px: Sequence[float] = WORLD_VIEW_PX
) -> float:
    """Scale [m/px] of a 2D view at its default zoom, which fits the scene's bounding
    box ``lo_xy_m``..``hi_xy_m`` [m] into ``view_px`` (W, H) [px]; spans under 1 m count
    as 1 m."""
    span = np.maximum(np.asarray(hi_xy_m, float) - np.asarray(lo_xy_m, float), 1.0)
    return float(max(span[0] / view_px[0], span[1] / view_px[1]))


def spread_labels(
    anchors_xy_m: np.ndarray,
    labels: Sequence[str],
    m_per_px: float,
    box: LabelBox = WORLD_LABEL_BOX,
    offset_px: float = 18.0,
) -> np.ndarray:
    """Label positions (N, 2) [m] near their anchors (e.g. the robots' poses) with no
    two ``box`` label boxes overlapping at ``m_per_px``: each label starts with its box
    ``offset_px`` right of its anchor; in the given order, a label whose box meets one
    already placed moves a line along +y until it meets none. The order, not the
    anchors' small differences, decides the stack, so that the rows a view shows
    together (a slowly moving robot, 0.1 s apart) stack alike."""
    xy = np.asarray(anchors_xy_m, float).reshape(-1, 2) / m_per_px  # [px]
    widths = np.array([box.size(s)[0] for s in labels])
    xy[:, 0] += offset_px + widths / 2
    pitch = box.line_h + 2.0
    placed: list[int] = []
    for i in range(len(xy)):
        while True:
            hits = [
                j
                for j in placed
                if abs(xy[i, 0] - xy[j, 0]) < (widths[i] + widths[j]) / 2
                and abs(xy[i, 1] - xy[j, 1]) < pitch - 1e-6  # round-off: one pitch is apart
            ]
            if not hits:
                break
            xy[i, 1] = max(xy[j, 1] for j in hits) + pitch
        placed.append(i)
    return xy * m_per_px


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
