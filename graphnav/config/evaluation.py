"""``[evaluation]``: how a run's accuracy figures are computed (graphnav/runtime/output.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from graphnav.config.fieldmeta import meta

__all__ = ["AlignKind", "EvaluationParams", "PaperTable"]

AlignKind = Literal["none", "first_pose", "se2"]
PaperTable = Literal["none", "I", "II"]


@dataclass(frozen=True)
class EvaluationParams:
    """``align``: how the estimate is aligned to the truth before the metrics
    (graphnav/runtime/align.py). "none": both in the run's world frame (the simulated
    lab's tables); "first_pose": the estimate's first associated pose moved onto the
    truth's (needs the truth's heading); "se2": the rotation and translation that
    minimise the squared position errors over the whole run (Umeyama without scale in
    the plane, as ``evo_ape --align --project_to_plane xy``), for truth recorded in a
    frame whose heading is not the robot's start (GPS).

    ``paper_table``: the paper's table whose protocol the config follows ("I": d* known,
    "II": d* estimated; paper_known_depth.toml and paper_estimated_depth.toml), so that
    reports put the paper's figures beside it; "none" for any other config."""

    align: AlignKind = field(
        default="none",
        metadata=meta(
            "dimensionless",
            "alignment of estimate to truth before the metrics: none, first_pose or se2",
        ),
    )
    paper_table: PaperTable = field(
        default="none",
        metadata=meta(
            "dimensionless",
            "the paper's table this config's protocol follows (I, II), beside which reports "
            "print the paper's figures; none for any other config",
        ),
    )
