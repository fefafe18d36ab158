"""Recording off: :class:`NullRecorder`, every hook a no-op (no ``rerun`` import).

Kept apart from :mod:`graphnav.recording.recorder` so that a run without a recording does
not import the Rerun SDK (its import cost: docs/results/runtime.md);
``graphnav.recording.recorder`` re-exports it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from graphnav.core.measurements import GroundTruthSample, StateEstimate
    from graphnav.recording.layout import Edge, Node, Roi, Segment

__all__ = ["NullRecorder"]


class NullRecorder:
    """Recording off: every hook is a no-op (same signatures as :class:`Recorder`)."""

    enabled = False
    path: Path | None = None
    spawned = False
    spawn_message = ""

    def log_map(
        self, walls: Sequence[Segment] | np.ndarray, regions: Sequence[np.ndarray] = ()
    ) -> None: ...
    def log_path(self, points_xy: np.ndarray, t_s: float | None = None) -> None: ...
    def log_truth(
        self, t_s: float, x_m: float, y_m: float, theta_rad: float, *, name: str = "truth"
    ) -> None: ...
    def log_target(self, t_s: float, x_m: float, y_m: float, *, name: str = "target") -> None: ...
    def log_estimate(
        self, backend: str, est: StateEstimate, truth: GroundTruthSample | None = None
    ) -> None: ...
    def log_depth_truth(self, t_s: float, d_star_m: float, *, name: str = "truth") -> None: ...
    def log_camera(
        self,
        t_s: float,
        image: np.ndarray,
        points_by_set: Mapping[int, np.ndarray],
        inner_roi: Roi | None = None,
        outer_roi: Roi | None = None,
        chain_event: bool = False,
        anchor_id: int | None = None,
    ) -> None: ...
    def wants_graph(self, t_s: float) -> bool:
        return False

    def log_graph(self, t_s: float, nodes: Sequence[Node], edges: Sequence[Edge]) -> bool:
        return False

    def log_scalar(self, name: str, t_s: float, value: float) -> None: ...
    def log_event(self, t_s: float, text: str, level: str = "INFO") -> None: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...

    def __enter__(self) -> NullRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
