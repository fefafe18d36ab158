"""The factor-graph view draws only the newest keyframes of the window."""

from __future__ import annotations

import math

from graphnav.recording.layout import graph_drawing, newest_keyframes


def _window(n: int):
    nodes = [("D0", "depth", math.nan)]
    edges = [("prior", ["D0"])]
    for k in range(n):
        nodes += [(f"x{k}", "pose", 0.1 * k), (f"v{k}", "velocity", 0.1 * k)]
        edges += [("encoder", [f"v{k}"])]
        if k:
            edges += [("motion", [f"x{k - 1}", f"v{k - 1}", f"x{k}"]),
                      ("discrete_homography", ["x0", f"x{k}", "D0"])]  # fmt: skip
    return nodes, edges


def test_newest_keyframes_keeps_the_last_n_and_the_anchor() -> None:
    nodes, edges = _window(60)
    kept_nodes, kept_edges = newest_keyframes(nodes, edges, 10)
    keys = {k for k, _, _ in kept_nodes}
    assert {f"x{k}" for k in range(50, 60)} <= keys and "D0" in keys
    assert "x0" in keys  # the anchor of the discrete homographies of the newest keyframes
    assert not ({f"x{k}" for k in range(1, 50)} | {f"v{k}" for k in range(50)}) & keys
    dh = [e for e in kept_edges if e[0] == "discrete_homography"]
    assert len(dh) == 10 and all(e[1][0] == "x0" for e in dh)
    assert all(all(k in keys for k in e[1]) for e in kept_edges)
    drawing = graph_drawing(kept_nodes, kept_edges)
    assert len(set(drawing.positions[: len(kept_nodes), 0])) == 11  # 10 newest + the anchor
    assert newest_keyframes(nodes, edges, 0) == (list(nodes), list(edges))
