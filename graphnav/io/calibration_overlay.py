"""``graphnav calibrate RUNDIR --out calibrated.toml``: a run's online calibration as a
config overlay.

The smoother with ``[estimator.smoother.calibration]`` switches on writes its final
calibration estimates to metrics.json under ``online_calibration`` ({name: {"estimate",
"std"}}, names of :data:`graphnav.sim.calibration.SCALAR_NAMES`). This module turns them
into ``[calibration.value]`` keys, the explicitly set calibrated values that
:func:`graphnav.sim.calibration.calibrated_copy` returns as they are, so any back-end
built from a config that loads the overlay uses them: a user calibrates on one drive and
runs on the next (``graphnav run calibrated.toml --backend ekf --set run.seed=1``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from graphnav.core.calibration import SCALAR_NAMES
from graphnav.core.errors import UserError

__all__ = ["overlay_text", "read_estimates", "write_overlay"]


def read_estimates(run_dir: Path) -> dict[str, tuple[float, float]]:
    """{name: (estimate, std)} of RUNDIR/metrics.json's ``online_calibration``."""
    path = Path(run_dir) / "metrics.json"
    try:
        metrics = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{path}: no such file (is {run_dir} a run folder?)") from None
    online = metrics.get("online_calibration")
    if not online:
        raise UserError(
            f"{path}: no online_calibration (run the smoother with "
            "[estimator.smoother.calibration] switches on)"
        )
    out = {}
    for name, entry in online.items():
        if name not in SCALAR_NAMES:
            raise UserError(f"{path}: online_calibration: unknown parameter {name!r}")
        std = entry.get("std")
        out[name] = (float(entry["estimate"]), float("nan") if std is None else float(std))
    return out


def overlay_text(
    estimates: dict[str, tuple[float, float]], run_dir: Path, extends: str | None
) -> str:
    """The TOML overlay: an optional ``extends`` and the ``[calibration.value]`` table."""
    lines = [
        f"# Online calibration of the smoother run {run_dir} (graphnav calibrate).",
        "# Each value: the smoother's final estimate, its marginal std in the comment.",
    ]
    if extends is not None:
        lines.append(f'extends = "{extends}"')
    lines += ["", "[calibration.value]"]
    for name in sorted(estimates):
        value, std = estimates[name]
        note = f"std {std:.3g}" if math.isfinite(std) else "std not computed"
        lines.append(f"{name} = {value!r}  # {note}")
    return "\n".join(lines) + "\n"


def write_overlay(
    run_dir: Path, out: Path, extends: Path | None = None, *, with_depth: bool = False
) -> Path:
    """Write the overlay of RUNDIR to ``out``; ``extends``: a config it extends (written
    relative to ``out``'s folder, as config ``extends`` paths are resolved).

    ``d_star_m`` (the smoother's vision scale, [estimator.smoother.calibration]
    vision_scale) is left out unless ``with_depth``: it is d* times the vision's scale
    error (focal length), and given to the EKF as its d* it made the EKF worse
    (lab_realistic seed 1, 40 s: RMS L2 29.8 mm with it, 19.1 mm without, 23.4 mm with
    the nominal calibration)."""
    out = Path(out)
    rel = None
    if extends is not None:
        if not Path(extends).is_file():
            raise UserError(f"{extends}: no such config file")
        rel = os.path.relpath(Path(extends).resolve(), out.resolve().parent)
    estimates = read_estimates(run_dir)
    if not with_depth:
        estimates.pop("d_star_m", None)
    out.write_text(overlay_text(estimates, Path(run_dir), rel))
    return out
