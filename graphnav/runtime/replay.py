"""Open-loop replay of a recorded run log (``graphnav replay``).

The log's samples are fed to a back-end through the step the closed loop uses
(graphnav/runtime/session.py), in the same order, and the estimate is taken at the
recorded command times, so closed-loop and open-loop figures are computed the same
way; the outputs are a run's (graphnav/runtime/output.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path

from graphnav import config as config_mod
from graphnav.config import Config
from graphnav.core.errors import UserError
from graphnav.core.measurements import (
    CameraFrame,
    ControlCommand,
    GroundTruthSample,
    VisionSample,
)
from graphnav.estimators.registry import build_estimator
from graphnav.runtime.feed import estimate_at, feed_sample
from graphnav.runtime.overlays import build_replay_config, noise_sources
from graphnav.runtime.session import RunSession, run_frontend
from graphnav.runtime.setup import make_frontend, prepare_out_dir
from graphnav.sim.calibration import calibrated_copy, calibration_report

__all__ = ["replay"]


def replay(
    run_dir: Path,
    backend: str,
    out_dir: Path,
    *,
    cfg: Config | None = None,
    overrides: Sequence[str] = (),
    overlays: Sequence[Path] = (),
    rerun_path: Path | None = None,
    spawn: bool = False,
    progress: bool = True,
) -> dict:
    """Feed a recorded run log to ``backend`` open loop; same outputs as a run.

    ``cfg`` defaults to the config stored in the log, with the import's overlay on top;
    then each of ``overlays`` and ``overrides`` (``KEY=VALUE``, as ``--set``)
    (graphnav/runtime/overlays.py; metrics.json ``config_layers``, ``noise_figures_from``,
    ``replay_notes``). Inputs, in order of preference: the stored camera frames with
    ``vision.mode = "real"`` (the real front-end runs on them, with K from
    ``[sensors.camera]``); else the stored vision samples; else neither (reduced mode,
    listed in metrics.json ``missing_streams``). An ``orientation`` stream is fed too;
    a ``gps`` stream (truth) is not, and is copied to the output folder.

    The estimate is taken at the recorded command times of a closed-loop log, else at
    every ground-truth time (or at ``controller.rate_hz`` ticks without ground truth,
    when metrics.json says ``ground_truth: false`` and has no accuracy figures). Vision
    samples are delivered at the times of the log's ``vision_delivery.npz`` when it has
    one (samples the run never delivered are skipped), else at stamp +
    ``vision.processing_latency_s``.
    """
    from control.factory import make_path
    from graphnav.logs.images import open_images
    from graphnav.logs.runlog import copy_streams, read_meta, samples_from_runlog, stored_streams
    from graphnav.sim.faults import estimator_config

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: no such run folder")
    meta = read_meta(run_dir)
    cfg, layers = build_replay_config(run_dir, meta, cfg, overlays, overrides)
    cfg = config_mod.override(cfg, "estimator.backend", backend)
    seed = int(meta.get("seed", cfg.run.seed))
    images = open_images(run_dir) if cfg.vision.mode == "real" else None
    if images is not None and len(images) == 0:
        images = None
    stored = [
        name
        for name in stored_streams(run_dir)
        if name in ("groundtruth", "encoder", "gyro", "orientation", "vision", "command")
    ]
    noise_from = noise_sources(run_dir, meta, layers, cfg, stored)
    if images is not None:
        stored = [s for s in stored if s != "vision"] + ["camera"]
    samples = samples_from_runlog(run_dir, stored)
    missing = _missing_streams(stored, images is not None)
    if "encoder" in missing:
        raise UserError(
            f"{run_dir}: run log has no encoder stream; both back-ends need wheel odometry"
        )
    commands = [s for s in samples if isinstance(s, ControlCommand)]
    span_s = (samples[-1].t_s - samples[0].t_s) if samples else 0.0
    if len(commands) < 0.5 * cfg.controller.rate_hz * span_s:
        # No commands (an imported log) or only the script's segment changes (a
        # `simulate` log): evaluate at the ground-truth times instead.
        samples = [s for s in samples if not isinstance(s, ControlCommand)]
        samples = _with_evaluation_ticks(samples, cfg.controller.rate_hz)
        commands = [s for s in samples if isinstance(s, ControlCommand)]
    has_truth = "groundtruth" in stored
    out_dir = prepare_out_dir(out_dir)
    path, scene = make_path(cfg.path, cfg.base_dir)
    calib = calibrated_copy(cfg, seed)
    estimator = build_estimator(estimator_config(cfg), calibration=calib)
    frontend = make_frontend(cfg, calib, estimator) if images is not None else None

    def vision_input(sample: CameraFrame | VisionSample):
        if isinstance(sample, VisionSample):
            return [(sample, 0.0)]
        if sample.index not in images:
            return []  # a frame whose image was not stored (save every N-th)
        frame = CameraFrame(sample.t_s, sample.index, images.get(sample.index))
        return [(run_frontend(frontend, session.recorder, frame)[0], 0.0)]

    try:
        recorded = _recorded_delivery(run_dir)
        session = RunSession(
            cfg,
            estimator,
            vision_input,
            path=path,
            scene=scene,
            latency_s=cfg.vision.processing_latency_s if recorded is None else 0.0,
            recorded_delivery=recorded,
            real_vision=frontend is not None,
            rerun_path=rerun_path,
            spawn=spawn,
            app_id=f"graphnav-replay-{backend}",
            ticks=len(commands),
            desc=f"replay {backend}",
            progress=progress,
        )
        trace = session.trace
        truth_at = _truth_at_control(run_dir)
        truth_last: GroundTruthSample | None = None
        with session:
            wall0 = time.perf_counter()
            for sample in samples:
                if not math.isfinite(sample.t_s):  # refused with its reason, never queued
                    feed_sample(estimator, sample, session.stats, session.recorder)
                    continue
                if not isinstance(sample, ControlCommand):
                    if isinstance(sample, GroundTruthSample):
                        truth_last = sample
                    session.step(sample)
                    continue
                session.deliver(sample.t_s)
                session.bar.update(1)
                if not has_truth:
                    trace.add(estimate_at(estimator, sample.t_s), sample, None)
                    continue
                truth = truth_at.get(round(sample.t_s, 6), truth_last)
                if truth is None:
                    continue  # nothing to evaluate against yet
                est = estimate_at(estimator, sample.t_s)
                trace.add(est, sample, truth)
                if abs(truth.t_s - sample.t_s) < 1e-6:
                    session.recorder.log_estimate(backend, est, truth)
            wall_s = time.perf_counter() - wall0
            if has_truth:  # the replay's own copy of the ground truth for the output folder
                copy_streams(run_dir, out_dir)
            if "gps" in stored_streams(run_dir):  # GPS truth, for the evaluation
                copy_streams(run_dir, out_dir, ("gps",))
            extra = {
                "replayed_from": str(run_dir),
                "vision_source": "frames"
                if images is not None
                else ("vision samples" if "vision" in stored else "none"),
                "missing_streams": missing,
                "ground_truth": has_truth,
                "calibration": calibration_report(cfg, seed),
                "config_layers": layers.as_dict(),
                "noise_figures_from": noise_from,
                "replay_notes": layers.notes,
            }
            return session.finish(
                out_dir, backend, seed, wall_s=wall_s, extra=extra, has_truth=has_truth
            )
    finally:
        if images is not None:
            images.close()


def _missing_streams(stored: Sequence[str], has_frames: bool) -> list[str]:
    """Which inputs a replay lacks: "camera" (neither frames nor vision samples),
    "gyro", "encoder", "groundtruth"."""
    missing = []
    if not has_frames and "vision" not in stored:
        missing.append("camera")
    missing += [s for s in ("encoder", "gyro", "groundtruth") if s not in stored]
    return missing


def _with_evaluation_ticks(samples: list, rate_hz: float) -> list:
    """Insert evaluation ticks (ControlCommand with NaN fields) into a log without
    commands: at every ground-truth time when there is ground truth (so the estimate
    is compared with a truth sample of the same time), else at k / rate_hz, k >= 1, up
    to the last sample's time. Each tick sorts after the samples of its own time."""
    if not samples:
        return samples
    times = [s.t_s for s in samples if isinstance(s, GroundTruthSample)]
    if not times:
        t_end = max(s.t_s for s in samples)
        times = [k / rate_hz for k in range(1, int(math.floor(t_end * rate_hz + 1e-9)) + 1)]
    nan = float("nan")
    merged = [(s.t_s, 0, i, s) for i, s in enumerate(samples)]
    merged += [(t, 1, i, ControlCommand(t, nan, nan, nan)) for i, t in enumerate(times)]
    merged.sort(key=lambda m: (m[0], m[1], m[2]))
    return [m[3] for m in merged]


def _recorded_delivery(run_dir: Path) -> dict[float, float] | None:
    """stamp -> delivery time of a run's delivered vision samples (None: no file)."""
    from graphnav.logs.runlog import read_npz

    p = run_dir / "vision_delivery.npz"
    if not p.exists():
        return None
    d = read_npz(p)
    return {float(t): float(td) for t, td in zip(d["t_s"], d["delivered_t_s"])}


def _truth_at_control(run_dir: Path) -> dict[float, GroundTruthSample]:
    """Exact truth at the control ticks of a closed-loop run (``truth_at_control.npz``);
    empty for a ``simulate`` log, where the latest 100 Hz truth sample is used."""
    from graphnav.logs.runlog import read_npz

    p = run_dir / "truth_at_control.npz"
    if not p.exists():
        return {}
    c = read_npz(p)
    return {
        round(float(t), 6): GroundTruthSample(
            float(t), float(x), float(y), float(th), float(v), float(w), float(b)
        )
        for t, x, y, th, v, w, b in zip(
            c["t_s"],
            c["x_m"],
            c["y_m"],
            c["theta_rad"],
            c["v_mps"],
            c["omega_radps"],
            c["gyro_bias_radps"],
        )
    }
