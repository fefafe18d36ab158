"""Benchmark: time per frame of the whole vision front-end, 640x480, one core.

Frames are pre-rendered (not timed) along a 10 s drive at 0.15 m/s with a gentle arc,
then ``Frontend.process`` is timed per frame for 100, 200 and 300 features and each
homography method pair (cv2.setNumThreads(1)), best of ``--repeats`` runs: median, p95,
max, the median on chain-event frames (they also detect corners), median thread CPU.

    .venv/bin/python experiments/bench_vision.py [--renderer sim|test] [--frames 300]

``--functions``: the per-frame pure functions (fit, decompositions, normalisation) on
150 fixed matched points, thread CPU per call, best of 7; ``--against TREE`` times
another checkout's (its vision/ modules) interleaved, with the largest difference:

    .venv/bin/python experiments/bench_vision.py --functions --against /work/ref

``--stored F.npz --count N``: the front-end (built as ``render_equivalence.py replay``
builds it) over the first N frames ``render_equivalence.py capture`` stored, untimed,
for an instruction count under ``valgrind --tool=callgrind`` (N frames minus 1 frame;
docs/results/vision.md). With ``--against TREE``: this tree's and TREE's front-ends
timed over them interleaved in one process (``--rounds``, alternating which goes first),
thread CPU per frame in and outside OpenCV calls, medians of the per-round ratios:

    .venv/bin/python experiments/bench_vision.py --stored F.npz --count 600 --against /work/main
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import sys
import time
from collections.abc import Callable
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


def _load_tree(tree: Path, tag: str) -> tuple:
    """(vision.homography, vision.continuous) of checkout ``tree`` under private names."""
    mods = []
    for name in ("homography", "continuous"):
        spec = importlib.util.spec_from_file_location(
            f"{tag}_{name}", tree / "vision" / f"{name}.py"
        )
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod  # (dataclasses look their module up)
        spec.loader.exec_module(mod)
        mods.append(mod)
    return tuple(mods)


def _function_cases(hm, ct) -> dict:
    """name -> zero-argument call of one front-end function on fixed inputs."""
    rng = np.random.default_rng(0)
    K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    px = rng.uniform([120, 120], [520, 360], (150, 2)).astype(np.float32)
    c, s = math.cos(0.02), math.sin(0.02)
    H = np.array([[c, -s, 0.01], [s, c, 0.003], [1e-4, 2e-4, 1.0]])
    G = K @ H @ np.linalg.inv(K)
    dst = np.hstack([px, np.ones((150, 1))]) @ G.T
    dst = (dst[:, :2] / dst[:, 2:] + rng.normal(0.0, 0.1, (150, 2))).astype(np.float32)
    x0, x1 = hm.pixels_to_normalised(px, K), hm.pixels_to_normalised(dst, K)
    xm, u, n = 0.5 * (x0 + x1), 30.0 * (x1 - x0), np.array([0.0, 0.0, 1.0])
    fit = hm.fit_homography(px, dst, K, 2.0, cv2.RANSAC)
    Hc = ct.estimate_continuous_homography(xm, u)
    return {
        "fit_homography (incl. RANSAC)": lambda: hm.fit_homography(px, dst, K, 2.0, cv2.RANSAC),
        "decompose_discrete": lambda: hm.decompose_discrete(fit.H, n, x0),
        "estimate_continuous_homography": lambda: ct.estimate_continuous_homography(xm, u),
        "decompose_continuous": lambda: ct.decompose_continuous(Hc, n),
        "pixels_to_normalised": lambda: hm.pixels_to_normalised(px, K),
        "collinearity_ratio": lambda: hm.collinearity_ratio(px),
    }


def _cpu_us(fn, n: int = 500) -> float:
    fn()
    best = math.inf
    for _ in range(7):
        c0 = time.thread_time()
        for _ in range(n):
            fn()
        best = min(best, (time.thread_time() - c0) / n)
    return 1e6 * best


def _max_diff(a: object, b: object) -> float:
    """Largest absolute difference of two results (arrays, floats, tuples, fits)."""
    if hasattr(a, "H"):
        a, b = (a.H, a.reproj_rms_px), (b.H, b.reproj_rms_px)
    if isinstance(a, tuple):
        return max(_max_diff(x, y) for x, y in zip(a, b, strict=True))
    return float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))))


def functions(against: Path | None) -> None:
    """The ``--functions`` table (module docstring)."""
    trees = [("this", REPO)] + ([("other", against)] if against else [])
    cases = {tag: _function_cases(*_load_tree(tree, tag)) for tag, tree in trees}
    print(f"front-end functions, 150 points, thread CPU us per call (best of 7), cv2 threads 1,"
          f" load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    head = f"{'function':<32}{'this':>9}"
    print(head + (f"{'other':>9}{'max |diff|':>12}" if against else ""))
    for name, fn in cases["this"].items():
        if not against:
            print(f"{name:<32}{_cpu_us(fn):>9.1f}")
            continue
        other = cases["other"][name]
        # interleaved, the smaller of two turns each (a shared machine's load drifts)
        t_this, t_other = zip(*((_cpu_us(fn), _cpu_us(other)) for _ in range(2)), strict=True)
        print(f"{name:<32}{min(t_this):>9.1f}{min(t_other):>9.1f}"
              f"{_max_diff(fn(), other()):>12.2g}")  # fmt: skip


def _stored_frames(frames_npz: Path, count: int) -> tuple[Callable[[type], object], list]:
    """(make: Frontend class -> front-end built as ``render_equivalence.py replay`` builds
    it, the first ``count`` stored frames as CameraFrames)."""
    import pickle

    d = np.load(frames_npz)
    params = pickle.loads(d["vision_params_pickle"].tobytes())
    images, d_star_m = d["images"][:count], float(d["d_star_m"])
    frames = [
        CameraFrame(float(t_s), i, img)
        for i, (t_s, img) in enumerate(zip(d["t_s"][:count], images, strict=True))
    ]
    K, dist, yaw, lever = d["K"], d["dist_coeffs"], float(d["mount_yaw_rad"]), d["lever_arm_m"]

    def make(frontend_cls: type) -> object:
        return frontend_cls(
            params, K, (images.shape[2], images.shape[1]), dist_coeffs=dist,
            mount_yaw_rad=yaw, lever_arm_m=tuple(lever), d_star_callback=lambda _t: d_star_m,
        )  # fmt: skip

    return make, frames


def stored(frames_npz: Path, count: int) -> None:
    """The ``--stored`` run (module docstring): no output but the number of frames."""
    make, frames = _stored_frames(frames_npz, count)
    fe = make(Frontend)
    for f in frames:
        fe.process(f)
    print(f"{len(frames)} stored frames processed")


def _frontend_of(tree: Path) -> type:
    """``vision.frontend.Frontend`` of checkout ``tree``, imported beside this tree's (the
    ``vision`` modules swapped in ``sys.modules`` for the import, then restored)."""
    mine = {m: sys.modules.pop(m) for m in list(sys.modules) if m.split(".")[0] == "vision"}
    sys.path.insert(0, str(tree))
    try:
        return importlib.import_module("vision.frontend").Frontend
    finally:
        sys.path.remove(str(tree))
        for m in [m for m in sys.modules if m.split(".")[0] == "vision"]:
            del sys.modules[m]
        sys.modules.update(mine)


def stored_against(frames_npz: Path, count: int, against: Path, rounds: int) -> None:
    """The ``--stored --against`` table (module docstring)."""
    make, frames = _stored_frames(frames_npz, count)
    classes = {"this": Frontend, "other": _frontend_of(against)}
    kernel = [0.0]
    for name in dir(cv2):  # thread CPU inside every OpenCV call
        fn = getattr(cv2, name)
        if type(fn).__name__ == "builtin_function_or_method" and name[:1].islower():
            setattr(cv2, name, _kernel_timed(fn, kernel))
    cpu: dict[str, list[tuple[float, float]]] = {"this": [], "other": []}
    for r in range(rounds):
        for tag in ("this", "other") if r % 2 == 0 else ("other", "this"):
            fe, kernel[0] = make(classes[tag]), 0.0
            c0 = time.thread_time()
            for f in frames:
                fe.process(f)
            total = time.thread_time() - c0
            cpu[tag].append((1e3 * total / len(frames), 1e3 * kernel[0] / len(frames)))
    print(f"front-end on {len(frames)} stored frames of {frames_npz}, thread CPU ms per frame,"
          f" {rounds} rounds interleaved, load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(f"{'':<26}{'this':>9}{'other':>9}{'this / other':>14}")
    a, b = np.array(cpu["this"]), np.array(cpu["other"])
    for label, fa, fb in (
        ("total", a[:, 0], b[:, 0]),
        ("in OpenCV calls", a[:, 1], b[:, 1]),
        ("outside OpenCV calls", a[:, 0] - a[:, 1], b[:, 0] - b[:, 1]),
    ):
        print(f"{label:<26}{np.median(fa):>9.3f}{np.median(fb):>9.3f}"
              f"{np.median(fa / fb):>14.3f}")  # fmt: skip


def _kernel_timed(fn: Callable, acc: list[float]) -> Callable:
    def timed(*args, **kwargs):
        c0 = time.thread_time()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[0] += time.thread_time() - c0

    return timed


def _median(r: dict) -> float:
    return r["median"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--renderer", choices=["sim", "test"], default="sim")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--functions", action="store_true", help="time the pure functions")
    ap.add_argument("--against", type=Path, help="with --functions / --stored: another checkout")
    ap.add_argument("--stored", type=Path, help="frames of render_equivalence.py capture")
    ap.add_argument("--count", type=int, default=200, help="with --stored: frames to run")
    ap.add_argument("--rounds", type=int, default=8, help="with --stored --against: rounds")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.functions:
        functions(args.against)
        return
    if args.stored and args.against:
        stored_against(args.stored, args.count, args.against, args.rounds)
        return
    if args.stored:
        stored(args.stored, args.count)
        return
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
