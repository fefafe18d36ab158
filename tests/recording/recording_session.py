"""A made-up run fed to a recorder: truth, two back-ends, camera, graph windows.

The robot drives a circle of radius 2 m at 0.15 m/s; "ekf" and "smoother" estimates
are truth plus small offsets; the camera image is a moving random texture; a chain
event happens every ``chain_every_s``; the graph window holds the last 5 keyframes
(0.5 s apart) with the factor types the smoother uses. Rates are the defaults of the
sim (truth 100 Hz, camera 30 Hz); estimates are produced at the camera rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graphnav.core.measurements import EstimatorMode, GroundTruthSample, StateEstimate
from graphnav.recording.recorder import NullRecorder, Recorder

BACKENDS = ("ekf", "smoother")
RADIUS_M = 2.0
SPEED_MPS = 0.15
D_STAR_M = 2.22


@dataclass
class SessionCounts:
    truth: int = 0
    estimates: int = 0
    camera_frames: int = 0
    chain_events: int = 0
    graph_calls: int = 0
    graph_logged: int = 0
    graph_last_t_s: float = float("nan")


def truth_at(t_s: float) -> GroundTruthSample:
    omega = SPEED_MPS / RADIUS_M
    a = omega * t_s
    return GroundTruthSample(
        t_s=t_s,
        x_m=RADIUS_M * math.sin(a),
        y_m=RADIUS_M * (1.0 - math.cos(a)),
        theta_rad=math.remainder(a, 2 * math.pi),
        v_mps=SPEED_MPS,
        omega_radps=omega,
        gyro_bias_radps=0.0087 + 1e-4 * t_s,
    )


def estimate_at(backend: str, t_s: float, mode: EstimatorMode) -> StateEstimate:
    tr = truth_at(t_s)
    k = 1.0 if backend == "ekf" else 0.5
    sigma_m = 0.01 + 0.01 * t_s * k
    return StateEstimate(
        t_s=t_s,
        x_m=tr.x_m + 0.02 * k * math.sin(3 * t_s),
        y_m=tr.y_m - 0.01 * k,
        theta_rad=tr.theta_rad + 0.01 * k,
        v_mps=tr.v_mps,
        omega_radps=tr.omega_radps,
        gyro_bias_radps=tr.gyro_bias_radps * (1 + 0.1 * k),
        d_star_m=D_STAR_M + 0.1 * k * math.exp(-t_s),
        P_pose=np.diag([sigma_m**2, (2 * sigma_m) ** 2, 1e-4]),
        d_star_var_m2=0.01,
        mode=mode,
    )


def graph_window(t_s: float) -> tuple[list[tuple[str, str, float]], list[tuple[str, list[str]]]]:
    """The last 5 keyframes before t_s (0.5 s apart), like ``graph_snapshot()``."""
    last = int(t_s / 0.5)
    ks = list(range(max(0, last - 4), last + 1))
    nodes = [("D0", "depth", math.nan)]
    edges: list[tuple[str, list[str]]] = [("prior", ["D0"])]
    anchor = f"x{ks[0]}"
    for k in ks:
        tk = 0.5 * k
        nodes += [(f"x{k}", "pose", tk), (f"v{k}", "velocity", tk), (f"b{k}", "bias", tk)]
        edges += [
            ("encoder", [f"v{k}"]),
            ("encoder", [f"v{k}"]),
            ("gyro", [f"v{k}", f"b{k}"]),
            ("continuous_homography", [f"v{k}", "D0"]),
        ]
        if k != ks[0]:
            edges += [
                ("motion", [f"x{k - 1}", f"v{k - 1}", f"x{k}"]),
                ("velocity_rw", [f"v{k - 1}", f"v{k}"]),
                ("bias_rw", [f"b{k - 1}", f"b{k}"]),
                ("discrete_homography", [anchor, f"x{k}", "D0"]),
            ]
    edges.append(("marginal", [f"x{ks[0]}", f"v{ks[0]}", f"b{ks[0]}"]))
    return nodes, edges


def camera_image(rng: np.random.Generator, t_s: float, base: np.ndarray) -> np.ndarray:
    shift = int(40 * t_s)
    img = np.roll(base, shift, axis=1)
    noise = rng.normal(0.0, 1.5, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def textured_base(rng: np.random.Generator, shape=(480, 640)) -> np.ndarray:
    """A smooth-ish random texture (grey levels, float) of ``shape``."""
    import cv2

    img = np.zeros(shape, np.float32)
    for s, a in ((32.0, 1.0), (8.0, 0.7), (2.0, 0.5), (1.0, 0.3)):
        img += (
            a
            * np.sqrt(s)
            * cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), s)
        )
    return (img - img.min()) / (img.max() - img.min()) * 255.0


def run_session(
    rec: Recorder | NullRecorder,
    duration_s: float = 3.0,
    *,
    seed: int = 0,
    chain_every_s: float = 1.5,
    image_shape: tuple[int, int] = (480, 640),
) -> SessionCounts:
    """Feed ``duration_s`` of made-up data to ``rec`` in time order (does not close)."""
    rng = np.random.default_rng(seed)
    base = textured_base(rng, image_shape)
    h, w = image_shape
    counts = SessionCounts()
    rec.log_map(
        walls=[((-1, -1), (5, -1)), ((5, -1), (5, 5)), ((5, 5), (-1, 5)), ((-1, 5), (-1, -1))],
        regions=[np.array([[1.5, 1.5], [2.5, 1.5], [2.5, 2.5], [1.5, 2.5]])],
    )
    a = np.linspace(0, 2 * np.pi, 100)
    rec.log_path(np.stack([RADIUS_M * np.sin(a), RADIUS_M * (1 - np.cos(a))], axis=1))
    rec.log_depth_truth(0.0, D_STAR_M)
    n_truth = int(round(duration_s * 100))
    cam_dt = 1.0 / 30.0
    next_cam = 0.0
    frame = 0
    next_chain = chain_every_s
    anchor = 0
    for i in range(n_truth + 1):
        t_s = i / 100.0
        tr = truth_at(t_s)
        rec.log_truth(t_s, tr.x_m, tr.y_m, tr.theta_rad)
        counts.truth += 1
        if t_s + 1e-9 < next_cam:
            continue
        next_cam += cam_dt
        chain = t_s + 1e-9 >= next_chain
        if chain:
            next_chain += chain_every_s
            anchor += 1
            counts.chain_events += 1
        pts = {
            anchor: rng.uniform([150, 150], [w - 150, h - 150], size=(40, 2)),
            anchor + 7: rng.uniform([40, 40], [w - 40, h - 40], size=(10, 2)),
        }
        rec.log_camera(
            t_s,
            camera_image(rng, t_s, base),
            pts,
            inner_roi=(120, 120, w - 120, h - 120),
            outer_roi=(30, 30, w - 30, h - 30),
            chain_event=chain,
            anchor_id=anchor if chain else None,
        )
        counts.camera_frames += 1
        frame += 1
        for backend in BACKENDS:
            mode = (
                EstimatorMode.REDUCED
                if backend == "ekf" and 1.0 <= t_s < 2.0
                else EstimatorMode.FULL
            )
            rec.log_estimate(backend, estimate_at(backend, t_s, mode), truth_at(t_s))
            rec.log_scalar(f"latency_ms/{backend}", t_s, 0.5 + rng.random())
            counts.estimates += 1
        target = truth_at(t_s + 0.5)
        rec.log_target(t_s, target.x_m, target.y_m)
        counts.graph_calls += 1
        if rec.wants_graph(t_s):
            nodes, edges = graph_window(t_s)
            if rec.log_graph(t_s, nodes, edges):
                counts.graph_logged += 1
                counts.graph_last_t_s = t_s
    rec.log_event(duration_s, "session finished", "INFO")
    return counts
