"""The smoother's window as plain (nodes, edges) lists for the Rerun factor-graph view."""

from __future__ import annotations

import gtsam

from graphnav.estimators.smoother.keys import key_index, key_kind, key_name

__all__ = ["Registry", "graph_snapshot"]

Registry = dict[tuple[tuple[int, ...], str], list[str]]


def graph_snapshot(
    graph: gtsam.NonlinearFactorGraph,
    stamps: dict[int, float],
    keyframe_times_s: list[float],
    registry: Registry,
) -> tuple[list[tuple[str, str, float]], list[tuple[str, list[str]]]]:
    """(nodes, edges) of the current window.

    nodes: (key_name e.g. "x12", kind in pose|velocity|bias|depth|calibration, t_s) for every live
    key of ``stamps`` (t_s = its keyframe's time; depth, calibration: the newest keyframe's).
    edges: (factor_type, [key_names]) for every factor of ``graph`` (the smoother's
    getFactors()), factor_type in motion|encoder|gyro|continuous_homography|
    discrete_homography|prior|marginal. Types come from ``registry`` ((keys, factor
    class name) -> types of the factors added with those keys, in order); a factor
    not in it is one GTSAM made when marginalising ("marginal"). "motion" covers the
    WNOA prior and the bias random walk; a stacked vision factor (registry type
    "vision", factors.vision_factor) is shown as its two edges.
    """
    t_new = keyframe_times_s[-1] if keyframe_times_s else 0.0
    nodes = []
    for key in sorted(stamps):
        kind = key_kind(key)
        t = t_new if kind in ("depth", "calibration") else keyframe_times_s[key_index(key)]
        nodes.append((key_name(key), kind, t))
    edges: list[tuple[str, list[str]]] = []
    seen: dict[tuple[tuple[int, ...], str], int] = {}
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None:
            continue
        keys = tuple(f.keys())
        ident = (keys, type(f).__name__)
        kinds = registry.get(ident, [])
        n = seen.get(ident, 0)
        seen[ident] = n + 1
        kind = kinds[n] if n < len(kinds) else "marginal"
        names = [key_name(x) for x in keys]
        if kind == "vision":
            edges.append(("continuous_homography", names[-2:]))
            edges.append(("discrete_homography", names[:-2] + names[-1:]))
        else:
            edges.append((kind, names))
    return nodes, edges
