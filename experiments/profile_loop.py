"""Profile of the closed loop: where the milliseconds of one camera frame go.

Runs ``graphnav.runtime.closed_loop.run_closed_loop`` for ``--duration`` simulated
seconds with the named back-end and wraps the stages with perf_counter / thread CPU
timers. The timers are exclusive: a stage's time excludes any timed stage called inside
it (the render inside ``World.advance``, tracking inside ``Frontend.process``, ...), so
the rows add up to the loop's total; "python overhead" is the loop's time outside every
timed stage. The render is broken down by source ("render: ..." rows: base plane,
relief patches, map set-up, pose-history look-ups, photometry, pixel noise, the rest).
Figures are per camera frame (30 Hz); the CPU column is thread CPU time, the figure to
quote on a shared machine:

    .venv/bin/python experiments/profile_loop.py graphnav/configs/default.toml \
        [--backend ekf|smoother] [--duration 30] [--set KEY=VALUE ...] [--cprofile N]

The frames that "fold" hands to "exact" (more image motion than ``fold_max_blur_px``)
are counted and printed after the table. ``--cprofile N`` also prints cProfile's N
hottest functions (tottime). ``--kernels`` adds the thread-CPU time per frame spent
inside OpenCV calls (every ``cv2`` function the loop calls, timed at the call) and their
sum per frame: the compiled image kernels, which no Python-side change removes; that sum
plus the estimator's row bounds from below what the same kernels can do per frame (the
wrappers cost about 1 us per call).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

__all__ = [
    "REPO",
    "StageTimer",
    "count_handovers",
    "install",
    "install_kernel_timers",
    "main",
]


class StageTimer:
    """Exclusive wall and thread-CPU time per stage name (nesting subtracts children)."""

    def __init__(self) -> None:
        self.wall_s: dict[str, float] = defaultdict(float)
        self.cpu_s: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.kernel_cpu_s: dict[str, float] = defaultdict(float)  # OpenCV, per stage
        self.events: dict[str, int] = defaultdict(int)  # counts (count_handovers)
        self._stack: list[list[float]] = []  # [child_wall, child_cpu] per open stage
        self._names: list[str] = []  # the open stages' names, innermost last

    def wrap(self, name: str, fn: Callable) -> Callable:
        stack = self._stack
        wall, cpu, calls = self.wall_s, self.cpu_s, self.calls
        pc, tt = time.perf_counter, time.thread_time

        names = self._names

        def timed(*args, **kwargs):
            stack.append([0.0, 0.0])
            names.append(name)
            w0, c0 = pc(), tt()
            try:
                return fn(*args, **kwargs)
            finally:
                dw, dc = pc() - w0, tt() - c0
                child = stack.pop()
                names.pop()
                wall[name] += dw - child[0]
                cpu[name] += dc - child[1]
                calls[name] += 1
                if stack:
                    stack[-1][0] += dw
                    stack[-1][1] += dc

        return timed

    def wrap_kernel(self, fn: Callable) -> Callable:
        """``fn`` (an OpenCV function) timed into the innermost open stage's kernel time."""
        names, kernel, tt = self._names, self.kernel_cpu_s, time.thread_time

        def timed(*args, **kwargs):
            c0 = tt()
            try:
                return fn(*args, **kwargs)
            finally:
                kernel[names[-1] if names else "python overhead"] += tt() - c0

        return timed


def install_kernel_timers(timer: StageTimer) -> None:
    """Time every OpenCV function (``cv2.<name>``, looked up at call time by the loop's
    modules) into :attr:`StageTimer.kernel_cpu_s`."""
    import cv2

    for attr in dir(cv2):
        fn = getattr(cv2, attr)
        builtin = type(fn).__name__ == "builtin_function_or_method"
        if builtin and attr[:1].islower() and attr not in ("setNumThreads", "getNumThreads"):
            setattr(cv2, attr, timer.wrap_kernel(fn))


def count_handovers(timer: StageTimer) -> None:
    """Count in ``timer.events`` the camera's single renders ("single") and those that
    "fold" hands to "exact" ("handed to exact": over ``fold_max_blur_px`` of motion), by
    wrapping ``CeilingCamera._render_single`` (untimed: its time stays its caller's)."""
    from graphnav.sim.render.camera import CeilingCamera

    orig = getattr(CeilingCamera, "_render_single", None)
    if orig is None:  # (older revisions)
        return

    def single(*args, **kwargs):
        out = orig(*args, **kwargs)
        timer.events["single"] += 1
        timer.events["handed to exact"] += out[0] is None
        return out

    CeilingCamera._render_single = single


def _patch(obj, attr: str, timer: StageTimer, name: str) -> None:
    if hasattr(obj, attr):  # (older revisions lack some stages)
        setattr(obj, attr, timer.wrap(name, getattr(obj, attr)))


def install(timer: StageTimer) -> None:
    """Wrap the stages of the loop (module attributes, looked up at call time)."""
    import control.factory
    import graphnav.runtime.closed_loop as pl  # the loop's module: it looks these names up
    import vision.frontend as fe
    from graphnav.logs.runlog import RunLogWriter
    from graphnav.runtime.output import Trace
    from graphnav.runtime.session import RunSession
    from graphnav.sim.render.camera import CeilingCamera
    from graphnav.sim.render.relief_paint import ReliefPainter
    from graphnav.sim.render.sensor_output import SensorOutput
    from graphnav.sim.world import World

    _patch(CeilingCamera, "render", timer, "render: optics blur, AE, emitters, other")
    # render by source (exclusive: "render: ..." rows add up to the render)
    _patch(CeilingCamera, "_render_frame", timer, "render: maps, blur length, compositing")
    _patch(CeilingCamera, "_remap_base", timer, "render: base plane (x sub-exposures)")
    _patch(CeilingCamera, "_warp_base", timer, "render: base plane (x sub-exposures)")
    _patch(CeilingCamera, "_render_homography", timer, "render: base plane (x sub-exposures)")
    _patch(CeilingCamera, "_motion_blur", timer, "render: motion blur (sub-exposures)")
    _patch(CeilingCamera, "_paint_relief", timer, "render: relief patches")
    _patch(ReliefPainter, "paint", timer, "render: relief patches")
    _patch(CeilingCamera, "_photometry", timer, "render: photometry (vignetting, flicker)")
    _patch(SensorOutput, "photometry", timer, "render: photometry (vignetting, flicker)")
    _patch(CeilingCamera, "_add_noise", timer, "render: pixel noise")
    _patch(SensorOutput, "add_noise", timer, "render: pixel noise")
    _patch(CeilingCamera, "_row_poses", timer, "render: pose history look-ups")
    _patch(World, "__init__", timer, "setup (world, camera + texture)")
    _patch(CeilingCamera, "__init__", timer, "setup (world, camera + texture)")
    _patch(World, "advance", timer, "sim (world, sensors)")
    _patch(fe.Frontend, "process", timer, "vision: other")
    for f in (
        "track_forward_backward",
        "track_against_anchor",
        "refine_against_anchor",
        "detect_corners",
    ):
        _patch(fe, f, timer, "vision: tracking (KLT, corners)")
    _patch(fe, "fit_homography", timer, "vision: homography fit")
    for f in (
        "decompose_discrete",
        "decompose_known_normal",
        "estimate_continuous_homography",
        "decompose_continuous",
        "estimate_velocity_known_normal",
        "estimate_velocity_planar",
        "collinearity_ratio",
        "pixels_to_normalised",
    ):
        _patch(fe, f, timer, "vision: decompositions")
    _patch(RunLogWriter, "add", timer, "logging (run log, recorder)")
    _patch(RunLogWriter, "write", timer, "finish (write run folder, metrics)")
    _patch(RunSession, "finish", timer, "finish (write run folder, metrics)")
    _patch(pl, "run_frontend", timer, "logging (run log, recorder)")  # exclusive: the recording
    _patch(Trace, "add", timer, "logging (run log, recorder)")

    orig_build = pl.build_estimator

    def build(*a, **k):
        est = orig_build(*a, **k)
        for m in ("feed", "feed_many", "estimate"):
            if hasattr(est, m):
                setattr(est, m, timer.wrap("estimator", getattr(est, m)))
        return est

    pl.build_estimator = build
    orig_ctrl = control.factory.make_controller

    def make_controller(*a, **k):
        c = orig_ctrl(*a, **k)
        c.step = timer.wrap("controller", c.step)
        return c

    control.factory.make_controller = make_controller


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("--backend", default="ekf")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cprofile", type=int, default=0, metavar="N")
    ap.add_argument("--kernels", action="store_true", help="time the OpenCV calls too")
    ap.add_argument("--json", type=Path, help="also write the figures per frame to this file")
    args = ap.parse_args()

    import cv2

    from graphnav import config as config_mod
    from graphnav.runtime.closed_loop import run_closed_loop

    cv2.setNumThreads(1)
    cfg = config_mod.load(args.config)
    cfg = config_mod.apply_overrides(cfg, [f"estimator.backend={args.backend!r}", *args.set])
    timer = StageTimer()
    install(timer)
    count_handovers(timer)
    if args.kernels:
        install_kernel_timers(timer)
    loop = timer.wrap("python overhead", run_closed_loop)
    prof = cProfile.Profile() if args.cprofile else None
    with tempfile.TemporaryDirectory(prefix="graphnav-profile-") as tmp:
        c0 = time.process_time()
        if prof:
            prof.enable()
        m = loop(cfg, Path(tmp) / "run", max_duration_s=args.duration, progress=False)
        if prof:
            prof.disable()
        cpu_total = time.process_time() - c0
    n_frames = max(1, round(m["duration_s"] * cfg.sensors.camera.rate_hz))
    total_w, total_c = sum(timer.wall_s.values()), sum(timer.cpu_s.values())
    load = os.getloadavg()[0]
    print(
        f"closed loop, backend {args.backend}, {m['duration_s']:.1f} s simulated, "
        f"{n_frames} camera frames, cv2 threads 1, load avg {load:.2f} on {os.cpu_count()} cores"
    )
    kern = timer.kernel_cpu_s
    head = f"{'stage':<38}{'wall ms/frame':>14}{'cpu ms/frame':>14}{'share':>8}{'calls/frame':>13}"
    print(head + (f"{'OpenCV ms/frame':>17}" if args.kernels else ""))
    order = sorted(timer.wall_s, key=lambda k: -timer.wall_s[k])
    for k in order:
        w, c = 1e3 * timer.wall_s[k] / n_frames, 1e3 * timer.cpu_s[k] / n_frames
        share = timer.wall_s[k] / total_w
        row = f"{k:<38}{w:>14.3f}{c:>14.3f}{share:>8.1%}{timer.calls[k] / n_frames:>13.2f}"
        print(row + (f"{1e3 * kern[k] / n_frames:>17.3f}" if args.kernels else ""))
    total = f"{'total':<38}{1e3 * total_w / n_frames:>14.3f}{1e3 * total_c / n_frames:>14.3f}"
    k_frame = 1e3 * sum(kern.values()) / n_frames
    print(total + (f"{'':>8}{'':>13}{k_frame:>17.3f}" if args.kernels else ""))
    if args.kernels:
        setup_finish = ("setup (world, camera + texture)", "finish (write run folder, metrics)")
        k_loop = 1e3 * (sum(kern.values()) - sum(kern[k] for k in setup_finish)) / n_frames
        est = 1e3 * timer.cpu_s["estimator"] / n_frames
        print(
            f"OpenCV kernels of the loop (set-up and finish aside): {k_loop:.3f} ms/frame; "
            f"with the estimator's {est:.3f}: {k_loop + est:.3f} ms/frame"
        )
    ev = timer.events
    if ev["single"]:
        print(
            f'"fold" frames handed to "exact": {ev["handed to exact"]} of {ev["single"]} '
            f"single renders ({ev['handed to exact'] / ev['single']:.1%})"
        )
    if args.json:
        setup_finish = ("setup (world, camera + texture)", "finish (write run folder, metrics)")
        per_frame = {k: 1e3 * timer.cpu_s[k] / n_frames for k in order}
        args.json.write_text(json.dumps({
            "config": str(args.config), "backend": args.backend, "set": args.set,
            "frames": n_frames, "cpu_ms_per_frame": per_frame,
            "loop_cpu_ms_per_frame": sum(v for k, v in per_frame.items() if k not in setup_finish),
            "opencv_ms_per_frame": {k: 1e3 * v / n_frames for k, v in kern.items()},
            "loop_opencv_ms_per_frame": (
                1e3 * (sum(kern.values()) - sum(kern[k] for k in setup_finish)) / n_frames
                if args.kernels else None
            ),
            "estimator_ms_per_frame": per_frame.get("estimator", 0.0),
            "rms_l2_m": m["rms_l2_m"],
            "fold_handed_to_exact": ev["handed to exact"], "single_renders": ev["single"],
        }, indent=1))  # fmt: skip
    rtf_cpu = m["duration_s"] / cpu_total
    print(
        f"real-time factor: {m['realtime_factor']:.1f}x wall (loop only), "
        f"{rtf_cpu:.1f}x process CPU (incl. finish); rms_l2 {1e3 * m['rms_l2_m']:.2f} mm"
    )
    if prof:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(args.cprofile)
        print(s.getvalue())


if __name__ == "__main__":
    main()
