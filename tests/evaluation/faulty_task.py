"""A test-only executor task: the closed-loop run, except that chosen (back-end, seed)
pairs raise or kill their worker. Importable by the executor's worker processes and by
Dask workers (``tests`` is on the path the test session hands them), so pass an
instance as ``task=`` to run_tasks, run_compare or run_sweep."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from graphnav.config import Config
from graphnav.evaluation.executor import closed_loop_task

__all__ = ["FaultyTask", "failing", "killing"]


@dataclasses.dataclass(frozen=True)
class FaultyTask:
    """``fail``: the (back-end, seed) pairs whose run raises RuntimeError("injected
    failure ..."); ``kill``: those whose worker dies with exit code 9 mid-task."""

    fail: frozenset[tuple[str, int]] = frozenset()
    kill: frozenset[tuple[str, int]] = frozenset()

    def __call__(self, cfg: Config, backend: str, seed: int, run_dir: Path, rerun: bool) -> None:
        if (backend, seed) in self.fail:
            raise RuntimeError(f"injected failure for {backend} seed {seed}")
        if (backend, seed) in self.kill:
            os._exit(9)
        closed_loop_task(cfg, backend, seed, run_dir, rerun)


def failing(*pairs: tuple[str, int]) -> FaultyTask:
    """A task whose runs of ``pairs`` raise."""
    return FaultyTask(fail=frozenset(pairs))


def killing(*pairs: tuple[str, int]) -> FaultyTask:
    """A task whose runs of ``pairs`` kill their worker."""
    return FaultyTask(kill=frozenset(pairs))
