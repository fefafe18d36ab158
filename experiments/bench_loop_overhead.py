"""Per-sample Python cost of the closed loop's bookkeeping, in isolation (thread CPU).

Measures, per sample, on a synthetic 2:1:2 mix of gyro, encoder and ground-truth
samples (the default rates 100 / 50 / 100 Hz): ``graphnav.runtime.feed.feed_sample`` with
a no-op estimator (isinstance dispatch, latency bookkeeping), ``RunLogWriter.add``
(the run log, in memory and with an opened folder, whose partial chunks are written as
they fill; graphnav/logs/runlog.py), and the EKF's and the smoother's ``feed`` on a
replay of the same encoder/gyro stream (buffered by the smoother between keyframes).
Best of ``--repeats``.

    .venv/bin/python experiments/bench_loop_overhead.py [--seconds 100] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from graphnav import config as config_mod  # noqa: E402
from graphnav.config.packaged import CONFIG_DIR  # noqa: E402
from graphnav.core.measurements import EncoderSample, GroundTruthSample, GyroSample  # noqa: E402
from graphnav.estimators.registry import build_estimator  # noqa: E402
from graphnav.logs.runlog import RunLogWriter  # noqa: E402
from graphnav.recording.null import NullRecorder  # noqa: E402
from graphnav.runtime.feed import FeedStats, feed_sample  # noqa: E402
from graphnav.sim.calibration import calibrated_copy  # noqa: E402


class _Noop:
    def feed(self, sample) -> None:
        return None


def _samples(seconds: float) -> list:
    out: list = []
    for i in range(int(seconds * 100)):
        t = i * 0.01
        out.append(GyroSample(t, 0.1))
        out.append(GroundTruthSample(t, 0.0015 * i, 0.0, 0.001 * i, 0.15, 0.1, 0.0))
        if i % 2 == 1:
            out.append(EncoderSample(t, 100, 110, 0.02, 0.15, 0.1))
    return out


def _best_us(fn, n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        c0 = time.thread_time()
        fn()
        best = min(best, (time.thread_time() - c0) / n)
    return 1e6 * best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=100.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    samples = _samples(args.seconds)
    sensor = [s for s in samples if not isinstance(s, GroundTruthSample)]
    rec = NullRecorder()

    def feed_noop() -> None:
        st, est = FeedStats(), _Noop()
        for s in samples:
            feed_sample(est, s, st, rec)

    def runlog_add() -> None:
        log = RunLogWriter()
        for s in samples:
            log.add(s)

    def runlog_add_open() -> None:
        with tempfile.TemporaryDirectory() as d:
            log = RunLogWriter()
            log.open(d)
            for s in samples:
                log.add(s)

    cfg = config_mod.load(CONFIG_DIR / "default.toml")

    def backend(name: str):
        def run() -> None:
            cfg_b = config_mod.override(cfg, "estimator.backend", name)
            est = build_estimator(cfg_b, calibration=calibrated_copy(cfg_b, 0))
            for s in sensor:
                est.feed(s)

        return run

    n, m = len(samples), len(sensor)
    print(f"{n} samples ({args.seconds:g} simulated s), thread CPU, best of {args.repeats}")
    print(f"{'what':<46}{'us/sample':>10}")
    us = _best_us(feed_noop, n, args.repeats)
    print(f"{'feed_sample, no-op estimator (runtime/feed.py)':<46}{us:>10.2f}")
    print(f"{'RunLogWriter.add (runlog.py)':<46}{_best_us(runlog_add, n, args.repeats):>10.2f}")
    us = _best_us(runlog_add_open, n, args.repeats)
    print(f"{'RunLogWriter.add, opened folder (chunks)':<46}{us:>10.2f}")
    for b in ("ekf", "smoother"):
        us = _best_us(backend(b), m, args.repeats)
        print(f"{b + '.feed, encoder + gyro only':<46}{us:>10.2f}")


if __name__ == "__main__":
    main()
