"""Online calibration at the end of the first circuit (the tolerance check).

Reads run folders of a comparison whose smoother estimated calibration variables
(``calib_*`` columns of estimate.npz, e.g. the ``smoother_calib`` variant of
experiments/variants/revisits.toml) and prints, per variable, the estimate's error
against the simulator's truth (metrics.json ``calibration.truth``) at the end of the
first circuit and at the end of the run, next to the calibrated copy's error (what the
robot was told before the run). Errors are in % of the truth, the camera time offset's
(with ``estimator.smoother.calibration.time_offset``) in ms; "mean err" is the signed
mean over the runs (a bias), "mean |err|" the mean magnitude. The end of the first
circuit is the first control tick whose path arclength ``s_m`` (command.npz) is one lap
(the length of path.npz's closed polyline) past its first value
(graphnav.runtime.metrics.after_first_circuit): the definition of "after lap 1" of
metrics.json's ``path_rms_lateral_m``.

    .venv/bin/python experiments/calibration_at_lap.py out/revisits8/runs/smoother_calib
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from graphnav.logs.runlog import read_npz  # noqa: E402
from graphnav.runtime.metrics import after_first_circuit  # noqa: E402

__all__ = [
    "ABSOLUTE_MS",
    "REPO",
    "VARIABLES",
    "lap_end_index",
    "main",
    "run_errors",
]

# variable -> (estimate.npz column, key of metrics.json calibration.truth / .calibrated)
VARIABLES = {
    "gyro scale": ("calib_gyro_scale", "gyro_scale"),
    "wheel radius left": ("calib_wheel_radius_left_m", "wheel_radius_left_m"),
    "wheel radius right": ("calib_wheel_radius_right_m", "wheel_radius_right_m"),
    "axle track": ("calib_axle_track_m", "axle_track_m"),
    "d* (vision scale)": ("calib_d_star_m", "d_star_m"),
    "camera t_d [ms]": ("calib_camera_time_offset_s", "camera_time_offset_s"),
}
ABSOLUTE_MS = {"camera t_d [ms]"}  # errors in ms, not % of the truth


def lap_end_index(run_dir: Path, command: dict | None = None) -> int | None:
    """Index of the first control tick at or past one lap, None if never reached
    (``command``: command.npz's columns when the caller has read them)."""
    xy = read_npz(run_dir / "path.npz")["xy_m"]
    lap_m = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    command = read_npz(run_dir / "command.npz") if command is None else command
    hit = np.flatnonzero(after_first_circuit(command["s_m"], lap_m))
    return int(hit[0]) if hit.size else None


def run_errors(run_dir: Path) -> dict[str, tuple[float, float, float, float]]:
    """{variable: (error at lap 1, std at lap 1, final error, copy error)}, in % of the
    truth (ms for the variables of ABSOLUTE_MS)."""
    est = read_npz(run_dir / "estimate.npz")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    cal = metrics["calibration"]
    truth, told = cal["truth"], cal["calibrated"]
    command = read_npz(run_dir / "command.npz")
    i = lap_end_index(run_dir, command)
    if i is None:
        raise SystemExit(f"{run_dir}: the run never completed its first circuit (command.npz s_m)")
    t_lap = command["t_s"][i]
    j = int(np.searchsorted(est["t_s"], t_lap))
    j = min(j, est["t_s"].size - 1)
    out = {}
    for name, (col, key) in VARIABLES.items():
        if col not in est:
            continue
        tv = float(truth[key])
        pct = 1000.0 if name in ABSOLUTE_MS else 100.0 / tv
        out[name] = (
            (float(est[col][j]) - tv) * pct,
            float(est[f"{col}_std"][j]) * pct,
            (float(est[col][-1]) - tv) * pct,
            (float(told[key]) - tv) * pct,
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, help="folder of seed run folders (runs/<variant>)")
    args = ap.parse_args(argv)
    dirs = sorted(p for p in args.runs.iterdir() if (p / "metrics.json").exists())
    if not dirs:
        raise SystemExit(f"{args.runs}: no run folders (with metrics.json) found")
    per = [run_errors(d) for d in dirs]
    print(f"{len(dirs)} runs from {args.runs}; errors against the simulator's truth, % of it"
          " (ms where the name says)")  # fmt: skip
    print(f"{'variable':<20} {'mean |err| lap 1':>17} {'mean err lap 1':>15} "
          f"{'mean std lap 1':>15} {'mean |err| end':>15} {'mean |err| told':>16}")  # fmt: skip
    for name in VARIABLES:
        rows = [r[name] for r in per if name in r]
        if not rows:
            continue
        e = np.array(rows)
        a = np.abs(e)
        print(f"{name:<20} {a[:, 0].mean():>17.3f} {e[:, 0].mean():>15.3f} "
              f"{a[:, 1].mean():>15.3f} {a[:, 2].mean():>15.3f} "
              f"{a[:, 3].mean():>16.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
