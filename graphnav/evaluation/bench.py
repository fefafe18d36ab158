"""``graphnav bench``: every speed figure of the system beside a floor measured here.

One run measures on this machine and prints one table (tests check its structure only):

* **render** [frames/s] of the ceiling camera along an arc at the camera rate, on the
  config and on graphnav/configs/lab_realistic.toml's [world] and [sensors.camera]
  (every realistic error source on); floors: one ``cv2.warpPerspective``, one
  ``cv2.remap`` of the image size;
* **front-end** [frames/s] of ``vision.frontend.Frontend`` on those frames; floor: one
  warp, one level-0 KLT of ``max_features`` points, one RANSAC homography;
* **back-end update latency** [µs] (median / p95 / p99 / max per sample kind) of every
  back-end on one replayed closed-loop log; floors: the EKF's predict (15a) and one
  scalar update (15b), and the smoother's cheapest fixed-lag update
  (graphnav.estimators.smoother.floor) on the sample kind that makes keyframes;
* **closed-loop real-time factor** per back-end (simulated s per wall s of the loop
  without set-up, of the whole run, and per process CPU s); floor:
  1 / (camera_rate (render + front-end) + sample_rate ekf [+ keyframe_rate smoother]).

Everything runs with one OpenCV thread; when OpenCV's default is more, the closed loop
is measured again with it (as ``graphnav run`` runs). Micro-measurements are thread CPU
time, best of 3. The table's columns: docs/results/evaluation.md.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graphnav.config import Config
from graphnav.config.packaged import CONFIG_DIR

__all__ = [
    "Floors",
    "cpu_per_call_s",
    "ekf_update_floor_s",
    "floor_rtf",
    "frontend_cpu_per_frame_s",
    "measure_floors",
    "realistic_render_s",
    "render_frames",
    "run_bench",
    "smoother_update_floor_s",
]

_REPEATS = 3


def cpu_per_call_s(fn: Callable[[], object], n: int, repeats: int = _REPEATS) -> float:
    """Thread CPU seconds per call of ``fn``: best of ``repeats`` means over ``n`` calls."""
    fn()  # warm-up (allocations, caches)
    best = math.inf
    for _ in range(repeats):
        c0 = time.thread_time()
        for _ in range(n):
            fn()
        best = min(best, (time.thread_time() - c0) / n)
    return best


@dataclass(frozen=True)
class Floors:
    """Measured floors [s per call]."""

    warp_s: float
    klt_s: float
    ransac_s: float
    ekf_update_s: float
    smoother_update_s: float
    remap_s: float = math.nan

    @property
    def frontend_s(self) -> float:
        return self.warp_s + self.klt_s + self.ransac_s


_ARC_V_MPS, _ARC_OMEGA_RADPS = 0.15, 0.1


def _arc_pose_at(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, theta) arrays of a 0.15 m/s, 0.1 rad/s arc at times ``t_s`` (a pose history)."""
    t = np.asarray(t_s, dtype=float)
    v, om = _ARC_V_MPS, _ARC_OMEGA_RADPS
    return v / om * np.sin(om * t), v / om * (1 - np.cos(om * t)), om * t


def render_frames(cfg: Config, n: int) -> tuple[np.ndarray, list[np.ndarray], float]:
    """K, ``n`` rendered frames along an arc, and the render CPU seconds per frame.

    Frame i is stamped t_i = 1 s + i / rate and rendered with the arc as its pose
    history (rolling shutter and exposure are rendered when configured).
    """
    from graphnav.sim.streams import stream_rng
    from graphnav.sim.world import World

    cam = World(cfg, cfg.run.seed).camera
    rng = stream_rng(cfg.run.seed, "bench.render")
    rate = cfg.sensors.camera.rate_hz
    t = 1.0 + np.arange(n) / rate
    poses = np.column_stack(_arc_pose_at(t))
    pose_at = _arc_pose_at if cam.needs_pose_history else None
    frames = []
    c0 = time.thread_time()
    for t_s, (x, y, th) in zip(t.tolist(), poses, strict=True):
        frames.append(cam.render(float(x), float(y), float(th), rng, t_s=t_s, pose_at=pose_at))
    return np.asarray(cam.K), frames, (time.thread_time() - c0) / max(n, 1)


def realistic_render_s(cfg: Config, n: int) -> float:
    """Render CPU seconds per frame with graphnav/configs/lab_realistic.toml's [world]
    and [sensors.camera] (every realistic error source), on this config's run seed."""
    import dataclasses

    from graphnav import config as config_mod

    path = CONFIG_DIR / "lab_realistic.toml"
    real = config_mod.load(path)
    sensors = dataclasses.replace(cfg.sensors, camera=real.sensors.camera)
    cfg_r = dataclasses.replace(cfg, world=real.world, sensors=sensors)
    return render_frames(cfg_r, n)[2]


def frontend_cpu_per_frame_s(cfg: Config, K: np.ndarray, frames: list[np.ndarray]) -> float:
    """Thread CPU seconds per ``Frontend.process`` call (best of repeats, fresh front-end)."""
    from graphnav.core.measurements import CameraFrame
    from vision.frontend import Frontend

    cam = cfg.sensors.camera
    best = math.inf
    for _ in range(_REPEATS):
        fe = Frontend(cfg.vision, K, (cam.width_px, cam.height_px))
        items = [CameraFrame(i / cam.rate_hz, i, f) for i, f in enumerate(frames)]
        c0 = time.thread_time()
        for f in items:
            fe.process(f)
        best = min(best, (time.thread_time() - c0) / max(len(items), 1))
    return best


def measure_floors(cfg: Config, frame: np.ndarray, K: np.ndarray) -> Floors:
    """The floors of the module docstring, on ``frame`` (a rendered image)."""
    import cv2

    h, w = frame.shape
    th = 0.01
    c, sn = math.cos(th), math.sin(th)
    G = K @ np.array([[c, -sn, 2.0 / K[0, 0]], [sn, c, 0.0], [0.0, 0.0, 1.0]]) @ np.linalg.inv(K)
    warp_s = cpu_per_call_s(lambda: cv2.warpPerspective(frame, G, (w, h)), 50)
    xy = cv2.perspectiveTransform(
        np.stack(np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)),
                 axis=-1).reshape(-1, 1, 2), np.linalg.inv(G),
    ).reshape(h, w, 2)  # fmt: skip
    remap_s = cpu_per_call_s(lambda: cv2.remap(frame, xy, None, cv2.INTER_LINEAR), 50)
    vp = cfg.vision
    m = vp.inner_roi_margin_px
    roi = frame[m : h - m, m : w - m]
    pts = cv2.goodFeaturesToTrack(np.ascontiguousarray(roi), vp.max_features, 0.01, 8.0)
    if pts is None:
        pts = np.zeros((0, 1, 2), np.float32)
    pts = (pts.reshape(-1, 1, 2) + np.float32(m)).astype(np.float32)
    warped = cv2.warpPerspective(frame, G, (w, h))
    win = (vp.refine_window_px, vp.refine_window_px)
    klt_s = cpu_per_call_s(
        lambda: cv2.calcOpticalFlowPyrLK(frame, warped, pts, None, winSize=win, maxLevel=0), 50
    )
    src = pts.reshape(-1, 2).astype(np.float64)
    dst = cv2.perspectiveTransform(src.reshape(-1, 1, 2), G).reshape(-1, 2)
    if src.shape[0] >= 4:
        ransac_s = cpu_per_call_s(
            lambda: cv2.findHomography(src, dst, cv2.RANSAC, vp.ransac_threshold_px), 50
        )
    else:
        ransac_s = float("nan")
    return Floors(
        warp_s, klt_s, ransac_s, ekf_update_floor_s(), smoother_update_floor_s(cfg), remap_s
    )


def ekf_update_floor_s() -> float:
    """The EKF's pure maths per sample: predict (15a) + one scalar update row (15b)."""
    from ekf_reference.filter import predict, update_rows_inplace
    from ekf_reference.model import Row

    x0 = np.array([0.1, 0.0, 0.1, 1.0, 0.5, 0.15, 2.22])
    P0 = np.diag([1e-3, 1e-4, 1e-3, 1e-3, 1e-3, 1e-3, 1e-6])
    row = (Row("omega", 0.1, 0.1, ((1, 1.0), (2, 1.0)), 1e-3),)

    def step() -> None:
        x, P = predict(x0, P0, 0.01, 1e-2, 1e-2, 1e-8)
        update_rows_inplace(x, P, list(row), x.copy())

    return cpu_per_call_s(step, 2000)


def smoother_update_floor_s(cfg: Config) -> float:
    """Thread CPU seconds of the cheapest GTSAM fixed-lag update with the smoother's lag
    and keyframe rate (graphnav.estimators.smoother.floor)."""
    from graphnav.estimators.smoother.floor import cheapest_update

    sp = cfg.estimator.smoother
    return cpu_per_call_s(cheapest_update(sp.lag_s, sp.keyframe_rate_hz), 200)


def _closed_loop(cfg: Config, backend: str, out_dir: Path, duration_s: float) -> dict:
    from graphnav import config as config_mod
    from graphnav.runtime.closed_loop import run_closed_loop

    cfg_b = config_mod.override(cfg, "estimator.backend", backend)
    c0 = time.process_time()
    m = run_closed_loop(cfg_b, out_dir, max_duration_s=duration_s, progress=False)
    m["cpu_time_s"] = time.process_time() - c0
    return m


def _sample_rate_hz(cfg: Config) -> float:
    s = cfg.sensors
    return s.camera.rate_hz + s.encoder.rate_hz + s.gyro.rate_hz


def floor_rtf(cfg: Config, floors: Floors, backend: str) -> float:
    """Real-time factor if every stage cost its floor (module docstring)."""
    per_sim_s = cfg.sensors.camera.rate_hz * (floors.warp_s + floors.frontend_s)
    per_sim_s += _sample_rate_hz(cfg) * floors.ekf_update_s
    if backend == "smoother":
        per_sim_s += cfg.estimator.smoother.keyframe_rate_hz * floors.smoother_update_s
    return 1.0 / per_sim_s if per_sim_s > 0 else math.inf


def _closed_loop_rows(cfg: Config, floors: Floors, closed: dict[str, dict]) -> list[str]:
    """The closed-loop table: its header and one row per back-end of ``closed``."""
    rows = [
        f"{'back-end':<12}{'sim s':>7}{'wall s':>8}{'setup s':>9}{'cpu s':>8}{'RTF loop':>10}"
        f"{'RTF wall':>10}{'RTF cpu':>9}{'RTF floor':>11}{'rms_l2 mm':>11}"
    ]
    for b, m in closed.items():
        rtf_cpu = m["duration_s"] / m["cpu_time_s"] if m["cpu_time_s"] > 0 else math.inf
        rows.append(
            f"{b:<12}{m['duration_s']:>7.1f}{m['wall_time_s']:>8.2f}"
            f"{m.get('setup_wall_s', math.nan):>9.3f}{m['cpu_time_s']:>8.1f}"
            f"{m.get('realtime_factor_loop', math.nan):>10.1f}{m['realtime_factor']:>10.1f}"
            f"{rtf_cpu:>9.1f}{floor_rtf(cfg, floors, b):>11.1f}"
            f"{1000 * (m['rms_l2_m'] or math.nan):>11.1f}"
        )
    return rows


def _fmt(v: float, spec: str = ".1f") -> str:
    return format(v, spec) if math.isfinite(v) else "-"


def run_bench(cfg: Config, *, duration_s: float, backends: list[str]) -> str:
    """Measure everything of the module docstring; the table as text. OpenCV's thread
    count is restored afterwards."""
    import cv2

    threads = cv2.getNumThreads()
    try:
        return _run_bench(cfg, duration_s, backends, threads)
    finally:
        cv2.setNumThreads(threads)


def _run_bench(cfg: Config, duration_s: float, backends: list[str], default_threads: int) -> str:
    """:func:`run_bench` with OpenCV's own thread count ``default_threads``."""
    import cv2

    from graphnav.runtime.replay import replay

    backends = [b.strip() for b in backends if b.strip()]
    if not backends:
        from graphnav.core.errors import UserError

        raise UserError("--backend: name at least one back-end")
    cv2.setNumThreads(1)
    cam = cfg.sensors.camera
    n_frames = int(min(300, max(10, round(duration_s * cam.rate_hz))))
    K, frames, render_s = render_frames(cfg, n_frames)
    render_real_s = realistic_render_s(cfg, n_frames)
    frontend_s = frontend_cpu_per_frame_s(cfg, K, frames) if cfg.vision.mode == "real" else math.nan
    floors = measure_floors(cfg, frames[len(frames) // 2], K)

    with tempfile.TemporaryDirectory(prefix="graphnav-bench-") as tmp:
        tmp_path = Path(tmp)
        closed = {b: _closed_loop(cfg, b, tmp_path / f"closed-{b}", duration_s) for b in backends}
        log_dir = tmp_path / f"closed-{backends[0]}"
        replayed = {
            b: replay(log_dir, b, tmp_path / f"replay-{b}", cfg=cfg, progress=False)
            for b in backends
        }
        closed_default = {}
        if default_threads > 1:
            cv2.setNumThreads(default_threads)
            closed_default = {
                b: _closed_loop(cfg, b, tmp_path / f"closed-{b}-default", duration_s)
                for b in backends
            }

    load = os.getloadavg()[0]
    lines = [
        f"graphnav bench: {duration_s:g} s simulated per back-end, {cam.width_px}x{cam.height_px}"
        f" at {cam.rate_hz:g} Hz, cv2 threads 1 (the last table: {default_threads}),"
        f" load average {load:.2f} on "
        f"{os.cpu_count()} cores (CPU figures are thread/process CPU time)",
        "",
        f"{'stage':<34}{'measured':>14}{'floor':>14}  floor is",
    ]
    lines.append(
        f"{'render [frames/s]':<34}{_fmt(1.0 / render_s):>14}{_fmt(1.0 / floors.warp_s):>14}"
        f"  one warpPerspective {cam.width_px}x{cam.height_px}"
    )
    lines.append(
        f"{'render, realistic lab [frames/s]':<34}{_fmt(1.0 / render_real_s):>14}"
        f"{_fmt(1.0 / floors.remap_s):>14}  one remap {cam.width_px}x{cam.height_px}"
        f" (lab_realistic.toml: every source)"
    )
    lines.append(
        f"{'front-end [frames/s]':<34}{_fmt(1.0 / frontend_s):>14}"
        f"{_fmt(1.0 / floors.frontend_s):>14}"
        f"  warp + KLT of {cfg.vision.max_features} pts + RANSAC"
    )
    lines += [
        "",
        f"Per-update latency [µs] on one replayed log (from the {backends[0]} closed loop)",
        f"{'back-end':<12}{'sample kind':<16}{'median':>9}{'p95':>9}{'p99':>9}{'max':>10}"
        f"{'n':>7}{'floor':>9}",
    ]
    for b, m in replayed.items():
        rows = [("all", m["latency_us"])] + sorted(m["latency_us_by_kind"].items())
        for kind, lat in rows:
            floor = math.nan
            if b == "ekf" or (b != "smoother" and kind == "all"):
                floor = 1e6 * floors.ekf_update_s
            elif b == "smoother" and kind == "VisionSample":
                floor = 1e6 * floors.smoother_update_s
            lines.append(
                f"{b:<12}{kind:<16}{_fmt(lat['median']):>9}{_fmt(lat['p95']):>9}"
                f"{_fmt(lat['p99']):>9}{_fmt(lat['max']):>10}{lat['n']:>7d}{_fmt(floor):>9}"
            )
    lines += [
        "",
        "Closed loop (render + vision + estimator + controller + logging), one OpenCV",
        "thread. RTF loop: the loop's wall time, without the one-time set-up (world and",
        "texture, estimator, front-end: 'setup s'), as the floor; RTF wall: with it; RTF",
        "cpu: process CPU time including set-up and writing the run folder.",
        *_closed_loop_rows(cfg, floors, closed),
    ]
    if closed_default:
        lines += [
            "",
            f"Closed loop as `graphnav run` runs it: OpenCV's default {default_threads}"
            " threads (RTF cpu counts every",
            "thread's CPU; the floor is the one-thread floor above)",
            *_closed_loop_rows(cfg, floors, closed_default),
        ]
    lines += [
        "",
        f"floors [µs]: warpPerspective {1e6 * floors.warp_s:.0f}, remap "
        f"{1e6 * floors.remap_s:.0f}, KLT {1e6 * floors.klt_s:.0f}, "
        f"RANSAC {1e6 * floors.ransac_s:.0f}, EKF predict+update "
        f"{1e6 * floors.ekf_update_s:.1f}, GTSAM fixed-lag update "
        f"{1e6 * floors.smoother_update_s:.0f}",
    ]
    return "\n".join(lines)
