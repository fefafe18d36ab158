"""No two label boxes overlap at the default zoom: the factor-graph and the world view.

The windows are the smoother's own (tests/recording/data/window_*.json, written by
capture_window.py from closed-loop runs of packaged configs) and the made-up session's;
each goes through ``Recorder.log_graph`` into a .rrd, and the positions and labels are
read back from the file, as the viewer gets them.

Assumption (graphnav.recording.layout.LabelBox): the graph view draws a node with a
label as a box centred on its position, ``8 x len(label) + 16`` graph units wide and
24 high; it scales text with its zoom, so a box has that size in graph units at every
zoom, the default one included (a screenshot of the web viewer at zoom 1: about 6.8 px a
character plus 13 px, 22 px high).

World view: the labels of the current poses (truth and every back-end, a few cm apart)
are read back per logged row. Assumption (layout.WORLD_LABEL_BOX, WORLD_VIEW_PX): the
2D view draws text at a fixed screen size, a box ``8 x len(label) + 12`` px wide and
22 px high, placed the same way for every label of an entity; its default zoom fits the
scene's bounding box (walls, regions, path) into a view of at least 560 x 420 px.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from recording_session import BACKENDS, graph_window, run_session

from graphnav.recording.layout import LABEL_BOX
from graphnav.recording.recorder import Recorder, read_component

DATA = Path(__file__).resolve().parent / "data"
WINDOWS = sorted(DATA.glob("window_*.json"))
CHAR_W_PX, PAD_W_PX, LINE_H_PX = 8.0, 16.0, 24.0  # the assumption above, stated here again
WORLD_CHAR_W_PX, WORLD_PAD_W_PX, WORLD_LINE_H_PX = 8.0, 12.0, 22.0
WORLD_VIEW = (560.0, 420.0)  # [px]
SESSION_LO_HI_M = ((-1.0, -1.0), (5.0, 5.0))  # the session's walls hold its path and region


def _load(path: Path) -> tuple[float, list, list]:
    d = json.loads(path.read_text())
    nodes = [(k, kind, math.nan if t is None else t) for k, kind, t in d["nodes"]]
    return d["t_s"], nodes, [(f, keys) for f, keys in d["edges"]]


def overlapping_boxes(
    positions: np.ndarray, labels: list[str], char_w: float, pad_w: float, line_h: float
) -> list[tuple[str, str]]:
    """Pairs of labels whose boxes (centre +- half of (char_w len + pad_w, line_h)) overlap."""
    xy = np.asarray(positions, float)
    half_w = (char_w * np.array([len(s) for s in labels]) + pad_w) / 2
    dx = np.abs(xy[:, None, 0] - xy[None, :, 0]) < half_w[:, None] + half_w[None, :]
    dy = np.abs(xy[:, None, 1] - xy[None, :, 1]) < line_h
    i, j = np.nonzero(np.triu(dx & dy, k=1))
    return [(labels[a], labels[b]) for a, b in zip(i, j, strict=True)]


def _logged(tmp_path: Path, t_s: float, nodes: list, edges: list) -> tuple[np.ndarray, list]:
    path = tmp_path / "graph.rrd"
    with Recorder.create(path) as rec:
        assert rec.log_graph(t_s, nodes, edges)
    (positions,) = read_component(path, "/graph/window", "GraphNodes:positions")
    (labels,) = read_component(path, "/graph/window", "GraphNodes:labels")
    return np.asarray(positions, float), labels


def test_the_assumed_box_is_the_layouts() -> None:
    assert (LABEL_BOX.char_w, LABEL_BOX.pad_w, LABEL_BOX.line_h) == (
        CHAR_W_PX, PAD_W_PX, LINE_H_PX
    )  # fmt: skip


@pytest.mark.parametrize("window", WINDOWS, ids=[w.stem for w in WINDOWS])
def test_smoother_windows_have_no_overlapping_labels(window: Path, tmp_path: Path) -> None:
    t_s, nodes, edges = _load(window)
    positions, labels = _logged(tmp_path, t_s, nodes, edges)
    assert len(labels) > 80  # the newest 10 keyframes, their factors and the anchor
    assert overlapping_boxes(positions, labels, CHAR_W_PX, PAD_W_PX, LINE_H_PX) == []
    assert max(len(s) for s in labels) <= 5  # short factor labels: "DH", "CH", "enc", ...


def test_made_up_window_has_no_overlapping_labels(tmp_path: Path) -> None:
    nodes, edges = graph_window(3.0)  # repeated encoders on one key, a marginal, D0
    positions, labels = _logged(tmp_path, 3.0, nodes, edges)
    assert overlapping_boxes(positions, labels, CHAR_W_PX, PAD_W_PX, LINE_H_PX) == []


def test_the_check_finds_an_overlap() -> None:
    pos = np.array([[0.0, 0.0], [50.0, 10.0], [200.0, 0.0]])
    labels = ["discrete_homography", "x1", "x2"]
    assert overlapping_boxes(pos, labels, CHAR_W_PX, PAD_W_PX, LINE_H_PX) == [
        ("discrete_homography", "x1")
    ]


def _world_label_rows(path: Path) -> list[tuple[np.ndarray, list[str]]]:
    """(positions [m], labels) of every logged row of ``/world/current``: the label
    points, or, for a recording that labels the arrows, the arrows' origins."""
    labels = read_component(path, "/world/current", "Points2D:labels")
    if labels:
        positions = read_component(path, "/world/current", "Points2D:positions")
    else:
        labels = read_component(path, "/world/current", "Arrows2D:labels")
        positions = read_component(path, "/world/current", "Arrows2D:origins")
    return [(np.asarray(p, float), list(t)) for p, t in zip(positions, labels, strict=True)]


def test_world_labels_of_close_poses_do_not_overlap(tmp_path: Path) -> None:
    path = tmp_path / "world.rrd"
    with Recorder.create(path) as rec:
        run_session(rec, 2.0)
    rows = _world_label_rows(path)
    assert len(rows) > 10
    (lo, hi) = np.array(SESSION_LO_HI_M)
    m_per_px = max((hi - lo) / np.array(WORLD_VIEW))
    assert {s.split("/")[-1] for s in rows[-1][1]} == {"truth", *BACKENDS}  # a few cm apart
    for positions, labels in rows:
        boxes = overlapping_boxes(
            positions / m_per_px, labels, WORLD_CHAR_W_PX, WORLD_PAD_W_PX, WORLD_LINE_H_PX
        )
        assert boxes == []
    # The view shows the rows of the last 1.5 current_period_s, two at most: a label of
    # one row meets no other label of the row before it either.
    for (p0, l0), (p1, l1) in zip(rows[:-1], rows[1:], strict=True):
        positions, labels = np.vstack([p0, p1]) / m_per_px, [*l0, *l1]
        pairs = overlapping_boxes(
            positions, labels, WORLD_CHAR_W_PX, WORLD_PAD_W_PX, WORLD_LINE_H_PX
        )
        assert [(a, b) for a, b in pairs if a != b] == []
    assert not read_component(path, "/world/path", "LineStrips2D:labels")  # no text on the map
