"""How the heading error of runs would read under the paper's evaluation ("name the real
effect the lab still lacks"), from finished run folders, no new runs.

The paper's theta figures are Vicon-vs-estimate RMS (Section V: "the Vicon data was
downsampled to match the robot rate"). Two evaluation errors a Vicon comparison carries
and the lab's exact truth does not:

* a constant heading offset delta between the Vicon body frame (defined from the
  markers on the deck) and the robot frame: theta_vicon = theta + delta;
* a time misalignment dt between the Vicon stream and the robot's log (no common
  clock is described): the estimate at t compared with the truth at t + dt.

For each run folder (``estimate.tum`` against ``groundtruth.tum``, the 100 Hz truth,
interpolated at the control ticks) this prints the RMS theta [deg] as the lab measures
it, with offsets delta and with misalignments dt, the RMS yaw rate on the run, the RMS
theta per third of the run's rotation (does the error grow with rotation?), and, over
all runs given, the paper's own diagnostic: average-path RMS / mean RMS (1/sqrt(N) for
errors independent between runs, 1 for an error common to all runs; the paper's Table
I: 7.448 / 9.231 = 0.81, Table II: 9.629 / 16.869 = 0.57). Usage::

    python experiments/theta_gap.py RUN_DIR [RUN_DIR ...] [--offset-deg 2 5 7]
        [--dt-s 0.1 0.2 0.3]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

__all__ = [
    "estimate_lag_s",
    "main",
    "read_tum_yaw",
    "rms_deg",
    "rms_mm",
    "run_errors",
    "wrap",
]


def read_tum_yaw(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t [s], x [m], y [m], yaw [rad] (unwrapped) of a TUM file (planar quaternion)."""
    a = np.loadtxt(path)
    yaw = 2.0 * np.arctan2(a[:, 6], a[:, 7])
    return a[:, 0], a[:, 1], a[:, 2], np.unwrap(yaw)


def wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * a))


def run_errors(
    run: Path, dt_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, theta error [rad] wrapped, true yaw unwrapped, L2 error [m]) with the truth
    taken at t + dt_s."""
    t, x, y, th = read_tum_yaw(run / "estimate.tum")
    tg, xg, yg, thg = read_tum_yaw(run / "groundtruth.tum")
    k = (t + dt_s >= tg[0]) & (t + dt_s <= tg[-1])
    true_th = np.interp(t[k] + dt_s, tg, thg)
    l2 = np.hypot(x[k] - np.interp(t[k] + dt_s, tg, xg), y[k] - np.interp(t[k] + dt_s, tg, yg))
    return t[k], wrap(th[k] - true_th), true_th, l2


def rms_mm(e: np.ndarray) -> float:
    return 1000.0 * float(np.sqrt(np.mean(e**2)))


def rms_deg(e: np.ndarray) -> float:
    return math.degrees(float(np.sqrt(np.mean(e**2))))


def estimate_lag_s(run: Path, max_s: float = 0.3, step_s: float = 0.01) -> float:
    """The shift dt in [-max_s, max_s] minimising RMS theta of estimate(t) vs truth(t + dt):
    an estimate that lags the truth by L gives dt = -L."""
    grid = np.arange(-max_s, max_s + 0.5 * step_s, step_s)
    return float(grid[int(np.argmin([rms_deg(run_errors(run, d)[1]) for d in grid]))])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--offset-deg", type=float, nargs="*", default=[2.0, 5.0, 7.0])
    ap.add_argument("--dt-s", type=float, nargs="*", default=[-0.2, 0.1, 0.2, 0.3, 0.5])
    ap.add_argument(
        "--fit-theta-deg",
        type=float,
        default=9.231,
        help="find the misalignment dt > 0 that gives this RMS theta (paper Table I: 9.231)",
    )
    args = ap.parse_args()
    head = f"{'run':<28}{'rms th':>8}{'omega rms':>11}"
    head += "".join(f"{'d=' + format(o, 'g'):>8}" for o in args.offset_deg)
    head += "".join(f"{'dt=' + format(d, 'g'):>11}" for d in args.dt_s)
    head += f"{'thirds of rotation':>24}"
    print("RMS theta [deg]; omega rms [deg/s]; d = Vicon heading offset [deg]; dt = truth")
    print("time misalignment [s] (RMS theta [deg] / RMS L2 [mm]); thirds: RMS theta over")
    print("each third of the run's rotation")
    print(head)
    per_run: list[np.ndarray] = []
    for run in args.runs:
        t, e, true_th, _ = run_errors(run)
        per_run.append(e)
        omega = np.gradient(true_th, t)
        omega_rms_deg = math.degrees(float(np.sqrt(np.mean(omega**2))))
        row = f"{run.name[-28:]:<28}{rms_deg(e):>8.3f}{omega_rms_deg:>11.2f}"
        for o in args.offset_deg:
            row += f"{rms_deg(wrap(e - math.radians(o))):>8.3f}"
        for d in args.dt_s:
            _, e_d, _, l2_d = run_errors(run, d)
            row += f"{rms_deg(e_d):>6.2f}/{rms_mm(l2_d):<4.0f}"
        rot = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(true_th)))])
        thirds = [
            rms_deg(e[(rot >= rot[-1] * k / 3) & (rot <= rot[-1] * (k + 1) / 3)]) for k in range(3)
        ]
        row += f"{' / '.join(f'{x:.2f}' for x in thirds):>24}"
        row += f"   (rotation {math.degrees(rot[-1]):.0f} deg)"
        print(row)
    print(
        f"\nlag of the estimate (dt in [-0.3, 0.3] s minimising RMS theta) and the dt > 0 that"
        f" gives RMS theta = {args.fit_theta_deg} deg, with the RMS L2 [mm] at that dt"
    )
    for run in args.runs:
        best = estimate_lag_s(run)
        lo, hi = 0.0, 2.0
        for _ in range(30):  # bisection: RMS theta grows with dt > 0 on these paths
            mid = 0.5 * (lo + hi)
            lo, hi = (
                (mid, hi) if rms_deg(run_errors(run, mid)[1]) < args.fit_theta_deg else (lo, mid)
            )
        _, e_fit, _, l2_fit = run_errors(run, hi)
        best_deg = rms_deg(run_errors(run, best)[1])
        print(
            f"{str(run)[-40:]:<40} lag {best:+.2f} s (RMS theta {best_deg:.3f} deg)   dt = "
            f"{hi:.3f} s: RMS theta {rms_deg(e_fit):.3f} deg, RMS L2 {rms_mm(l2_fit):.0f} mm"
        )
    if len(per_run) > 1:
        n = min(x.size for x in per_run)
        stack = np.stack([x[:n] for x in per_run])
        mean_rms = float(np.mean([rms_deg(x) for x in stack]))
        avg_rms = rms_deg(np.mean(stack, axis=0))
        print(
            f"\n{len(per_run)} runs: mean RMS theta {mean_rms:.3f} deg, average-path RMS "
            f"{avg_rms:.3f} deg, ratio {avg_rms / mean_rms:.2f} (independent errors: "
            f"{1 / math.sqrt(len(per_run)):.2f}; common: 1.00; paper Table I 0.81)"
        )


if __name__ == "__main__":
    main()
