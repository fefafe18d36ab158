"""experiments/job_floor.py and profile_loop.py's OpenCV timing: variants and attribution."""

from __future__ import annotations

import time

from experiments.job_floor import variants
from experiments.profile_loop import StageTimer
from graphnav.evaluation.budget_registry import DEFAULT_REGISTRY, load_registry
from tests.conftest import CONFIGS

REGISTRY = DEFAULT_REGISTRY
CONFIG = CONFIGS / "paper_known_depth.toml"


def test_the_budget_variants_are_the_budgets():
    sources = load_registry(REGISTRY)
    v = variants(CONFIG, "budget", REGISTRY)
    kinds = {(n, b) for n, _, _, b, _ in v}
    assert len(v) == 2 * (2 + 2 * len(sources)) == len(kinds)
    assert {b for _, b in kinds} == {"ekf", "smoother"}
    assert all(runs == 4 and c == CONFIG for _, c, _, _, runs in v)
    by_name = {n: o for n, _, o, _, _ in v}
    every_off = [o for s in sources for o in s.off]
    assert by_name["all"] == [] and by_name["none"] == every_off
    first = sources[0]
    assert by_name[f"allbut:{first.name}"] == list(first.off)
    assert not set(first.off) & set(by_name[f"alone:{first.name}"])
    assert variants(CONFIG, "main", REGISTRY) == [
        ("main job", CONFIG, [], "ekf", 8),
        ("main job", CONFIG, [], "smoother", 8),
    ]


def test_the_main_job_variants_are_the_readmes():
    v = variants(CONFIG, "main", REGISTRY, "main_job")
    assert [(n, b, runs) for n, _, _, b, runs in v] == [
        ("ekf", "ekf", 8),
        ("smoother", "smoother", 8),
        ("smoother_graph", "smoother", 8),
        ("ekf_same_info", "ekf", 8),
    ]
    graph = CONFIGS / "paper_known_depth_graph.toml"
    assert [c for _, c, _, _, _ in v] == [CONFIG, CONFIG, graph, graph]
    same_info = dict(o.split("=", 1) for o in v[3][2])
    assert same_info["estimator.rechain_at_revisits"] == "true"
    assert float(same_info["estimator.ekf.history_length_s"]) == 0.5


def _burn(s: float) -> None:
    t0 = time.thread_time()
    while time.thread_time() - t0 < s:
        pass


def test_kernel_time_goes_to_the_innermost_stage():
    timer = StageTimer()
    kernel = timer.wrap_kernel(_burn)
    inner = timer.wrap("inner", lambda: (kernel(0.02), _burn(0.01)))
    outer = timer.wrap("outer", lambda: (inner(), kernel(0.01)))
    outer()
    k = timer.kernel_cpu_s
    assert 0.02 <= k["inner"] < 0.025 and 0.01 <= k["outer"] < 0.015
    # a stage's kernel time is part of its own (exclusive) time
    assert k["inner"] < timer.cpu_s["inner"] and k["outer"] < timer.cpu_s["outer"]
    kernel(0.005)  # outside every stage: the loop's own
    assert k["python overhead"] >= 0.005
