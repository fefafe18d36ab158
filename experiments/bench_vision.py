"""Benchmark: time per frame of the whole vision front-end, 640x480, one core.

Frames are pre-rendered (not timed) along a 10 s drive at 0.15 m/s with a gentle arc,
then ``Frontend.process`` is timed per frame for 100, 200 and 300 features and each
homography method pair (cv2.setNumThreads(1)), best of ``--repeats`` runs. Prints
median, p95 and max per frame, the median on chain-event frames (they also run the
corner detector) and the median thread CPU time (less sensitive to a loaded machine than wall time).

    .venv/bin/python experiments/bench_vision.py [--renderer sim|test] [--frames 300]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # this checkout's packages, not the venv's install
sys.path.insert(0, str(REPO / "tests" / "vision"))

from ceiling_render import CeilingRenderer  # noqa: E402

from graphnav.core.measurements import CameraFrame  # noqa: E402
from vision.frontend import Frontend  # noqa: E402
from vision.params import VisionParams  # noqa: E402


def render_frames(renderer: str, n_frames: int, rate_hz: float = 30.0):
    rng = np.random.default_rng(0)
    if renderer == "sim":
        from graphnav.config.sim import CameraParams, WorldParams
        from graphnav.sim.render.camera import CeilingCamera

        cam = CeilingCamera(WorldParams(), CameraParams(), str(REPO))
    else:
        cam = CeilingRenderer.make(rng)
    t = np.arange(n_frames) / rate_hz
    v, om = 0.15, 0.1
    x, y, th = v / om * np.sin(om * t), v / om * (1 - np.cos(om * t)), om * t
    frames = [
        CameraFrame(float(ti), i, cam.render(float(xi), float(yi), float(ti_), rng))
        for i, (ti, xi, yi, ti_) in enumerate(zip(t, x, y, th, strict=True))
    ]
    return cam.K, frames


def bench(K: np.ndarray, frames: list[CameraFrame], params: VisionParams) -> dict:
    fe = Frontend(params, K, (640, 480))
    times, cpu, chain = [], [], []
    for f in frames:
        t0, c0 = time.perf_counter(), time.thread_time()
        s = fe.process(f)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        chain.append(s.chain_event)
    ms = 1e3 * np.array(times[1:])  # the first frame only detects
    ch = np.array(chain[1:])
    return {
        "cpu_median": float(np.median(1e3 * np.array(cpu[1:]))),
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
        "chain_median": float(np.median(ms[ch])) if ch.any() else float("nan"),
        "n_chain": int(ch.sum()),
    }


def _median(r: dict) -> float:
    return r["median"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--renderer", choices=["sim", "test"], default="sim")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    K, frames = render_frames(args.renderer, args.frames)
    print(f"vision front-end, 640x480, {len(frames)} frames, cv2 threads = 1, "
          f"renderer = {args.renderer}")  # fmt: skip
    load = os.getloadavg()[0]
    print(f"load average at start: {load:.2f} on {os.cpu_count()} cores (wall times include")
    print("waiting for the CPU; 'cpu ms' is this thread's CPU time)")
    header = f"{'features':>8} {'refine':>6} {'homography':>22} {'median ms':>10} {'p95 ms':>8} "
    print(header + f"{'max ms':>8} {'chain ms':>9} {'chains':>6} {'cpu ms':>7}")
    # (discrete, continuous) methods: the paper's known normal, the default config's
    # estimated normal (graphnav/configs/default.toml), and the planar variant.
    methods = (("known_normal", "known_normal"), ("general", "general"), ("known_normal", "planar"))
    for n in (100, 200, 300):
        for refine in (True, False):
            for discrete, continuous in methods:
                if not refine and (discrete, continuous) != methods[0]:
                    continue
                p = VisionParams(
                    max_features=n,
                    anchor_refine=refine,
                    discrete_method=discrete,
                    continuous_method=continuous,
                )
                # Best of `repeats` runs: the machine is shared; the minimum is the least
                # disturbed measurement.
                r = min((bench(K, frames, p) for _ in range(args.repeats)), key=_median)
                label = f"{discrete}/{continuous}"
                print(
                    f"{n:>8} {refine!s:>6} {label:>22} {r['median']:>10.2f} {r['p95']:>8.2f} "
                    f"{r['max']:>8.2f} {r['chain_median']:>9.2f} {r['n_chain']:>6} "
                    f"{r['cpu_median']:>7.2f}"
                )


if __name__ == "__main__":
    main()
