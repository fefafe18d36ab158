"""Paired comparison on identical measurements: replay each EKF run of a compare
folder through the smoother (open loop, the EKF's own recorded samples) and print both
RMS L2 figures per seed.

Closed-loop runs of two back-ends on one seed diverge after the first command that
differs (different trajectory, different images, different noise), so the per-seed
pairs of ``graphnav compare`` are not the same data. Replaying one log through both
back-ends is: the difference is the estimator alone.

    .venv/bin/python experiments/replay_pairs.py out/paper_known_depth [--backend smoother]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages

from graphnav.evaluation.report import paired_stats  # noqa: E402
from graphnav.runtime.replay import replay  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("compare_dir", help="output folder of `graphnav compare` with ekf runs")
    ap.add_argument("--backend", default="smoother", help="back-end to replay the logs through")
    args = ap.parse_args()
    runs = Path(args.compare_dir) / "runs" / "ekf"
    seeds = sorted(int(p.name) for p in runs.iterdir() if (p / "metrics.json").exists())
    if not seeds:
        raise SystemExit(f"{runs}: no completed ekf runs")
    print(f"replay of {runs} through {args.backend}: RMS L2 [mm] on the same samples")
    print(f"{'seed':>4} {'ekf':>8} {args.backend:>9} {'ratio':>7}")
    ekf_by_seed: dict[int, float] = {}
    other_by_seed: dict[int, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            ekf = json.loads((runs / str(seed) / "metrics.json").read_text())["rms_l2_m"]
            m = replay(runs / str(seed), args.backend, Path(tmp) / str(seed), progress=False)
            other = m["rms_l2_m"]
            ekf_by_seed[seed], other_by_seed[seed] = ekf, other
            print(f"{seed:>4} {1e3 * ekf:>8.2f} {1e3 * other:>9.2f} {other / ekf:>7.3f}")
    p = paired_stats(other_by_seed, ekf_by_seed)
    e_mean = float(np.mean(list(ekf_by_seed.values())))
    o_mean = float(np.mean(list(other_by_seed.values())))
    print(
        f"mean {1e3 * e_mean:.2f} vs {1e3 * o_mean:.2f} mm, ratio {o_mean / e_mean:.3f}; "
        f"{args.backend} - ekf = {1e3 * p['mean']:.2f} +- {1e3 * p['sem']:.2f} mm (mean +- s.e.); "
        f"{args.backend} lower on {p['a_lower']} of {p['n']} seeds"
    )


if __name__ == "__main__":
    main()
