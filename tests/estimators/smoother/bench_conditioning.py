"""What each conditioning option of the smoother costs: the synthetic drive without
vision of test_conditioning.py (encoder 10 Hz, gyro 30 Hz, 0.75 m/s, 600 s) and
test1.bag, per [estimator.smoother] option set. Prints a Markdown table
(docs/results/smoother_conditioning.md):

    PYTHONPATH=. python -m tests.estimators.smoother.bench_conditioning [DURATION_S]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from graphnav.estimators.smoother import Smoother
from graphnav.io.importer import import_log
from graphnav.runtime.replay import replay

from .scenario import make_cfg
from .test_conditioning import feed_no_vision

__all__ = ["OPTIONS", "main"]

OPTIONS = {
    "cholesky, keyframes 30 Hz (before)": {"factorization": "cholesky"},
    "cholesky, keyframes 10 Hz": {"factorization": "cholesky", "keyframe_rate_hz": 10.0},
    "qr, keyframes 30 Hz (default)": {"factorization": "qr"},
    "qr, keyframes 10 Hz": {"factorization": "qr", "keyframe_rate_hz": 10.0},
}
BAG = Path(__file__).resolve().parents[2] / "data" / "bags" / "robot_localization_test1.bag"


def _feed_row(options: dict, duration_s: float) -> list[str]:
    """resets, update CPU mean / p95 [ms], wall per drive [s], final y std [m]."""
    sm = Smoother(make_cfg({"estimator.smoother": options}))
    t0 = time.perf_counter()
    feed_no_vision(sm, duration_s, 0)
    sm.estimate()
    wall = time.perf_counter() - t0
    cpu = 1e3 * np.asarray(sm.update_cpu_s)
    y_std = float(np.sqrt(sm.estimate().P_pose[1, 1]))
    return [
        str(sm.resets),
        f"{cpu.mean():.2f} / {np.percentile(cpu, 95):.2f}",
        f"{wall:.1f}",
        f"{y_std:.3g}",
    ]


def _bag_row(options: dict, log: Path, out: Path) -> list[str]:
    """test1.bag: resets, replay wall time [s]."""
    sets = [f"estimator.smoother.{k}={v}" for k, v in options.items()]
    t0 = time.perf_counter()
    m = replay(log, "smoother", out, overrides=sets, progress=False)
    return [str(m["smoother_resets"]), f"{time.perf_counter() - t0:.1f}"]


def main(argv: list[str] | None = None) -> None:
    """Print the table (argv[0]: the synthetic drive's duration [s], default 600)."""
    args = sys.argv[1:] if argv is None else argv
    duration_s = float(args[0]) if args else 600.0
    print(
        f"| option | resets, {duration_s:g} s drive | update CPU mean / p95 [ms] | "
        "wall per drive [s] | final lateral std [m] | resets, test1.bag | "
        "test1.bag replay wall [s] |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        mapping = Path(tmp) / "map.toml"
        mapping.write_text('[options]\ngyro_axis = "y"\n')
        log = Path(tmp) / "husky"
        import_log(BAG, log, mapping)
        for i, (name, options) in enumerate(OPTIONS.items()):
            row = _feed_row(options, duration_s) + _bag_row(options, log, Path(tmp) / str(i))
            print(f"| {name} | " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
