"""Open-loop replay of a recorded run log (``graphnav replay``).

The log's samples are fed to a back-end in the order the closed loop feeds them
(graphnav/runtime/closed_loop.py, timing model), and the estimate is queried at the recorded
command times, so closed-loop and open-loop figures are computed the same way; the
outputs are a run's (graphnav/runtime/output.py).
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
from graphnav.runtime.feed import (
    FeedStats,
    estimate_at,
    feed_sample,
    gate_vision,
    make_gate,
    make_rechain,
)
from graphnav.runtime.output import Trace, _finish, _record_camera, _trace_truth
from graphnav.runtime.path_metrics import _path_points, _scene_geometry
from graphnav.runtime.setup import _open_recorder, _progress, make_frontend, prepare_out_dir
from graphnav.sim.calibration import calibrated_copy, calibration_report


def replay(
    run_dir: Path,
    backend: str,
    out_dir: Path,
    *,
    cfg: Config | None = None,
    overrides: Sequence[str] = (),
    rerun_path: Path | None = None,
    spawn: bool = False,
    progress: bool = True,
) -> dict:
    """Feed a recorded run log to ``backend`` open loop; same outputs as a run.

    ``cfg`` defaults to the config stored in the log; ``overrides`` (``KEY=VALUE``, as
    ``--set``) are applied on top of either.

    Inputs, in order of preference (a simulated and a recorded log are replayed the
    same way):

    * stored camera frames (run-log schema 2, ``camera_images.zip``) with
      ``vision.mode = "real"``: the real front-end (:class:`vision.frontend.Frontend`)
      runs on them, with K from ``[sensors.camera]`` of the config (for an imported
      log, the recorded CameraInfo);
    * else the stored vision samples;
    * else neither: reduced mode (encoder + gyro), said in metrics.json
      (``missing_streams``). Without a gyro the back-ends run on encoder + vision.

    The estimate is taken at the recorded command times of a closed-loop log, or, for
    a log without commands at the control rate (imported, or `simulate`'s segment
    changes only), at every ground-truth time (or, without ground
    truth, at ``controller.rate_hz`` ticks from t = 0). Without
    ground truth every output except the accuracy figures is written and
    metrics.json says so (``ground_truth: false``).

    Vision samples are delivered as in the run: at the delivery times of the log's
    ``vision_delivery.npz`` when it has one (samples the run never delivered are
    skipped), else at stamp + ``vision.processing_latency_s``.
    """
    from control.factory import make_path
    from graphnav.logs.images import open_images
    from graphnav.logs.runlog import read_meta, samples_from_runlog, stored_streams
    from graphnav.runtime.delivery import VisionDelivery

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: no such run folder")
    meta = read_meta(run_dir)
    if cfg is None:
        cfg = config_mod.from_dict(meta["config"], source=str(run_dir / "meta.json"))
    cfg = config_mod.apply_overrides(cfg, list(overrides))
    cfg = config_mod.override(cfg, "estimator.backend", backend)
    seed = int(meta.get("seed", cfg.run.seed))
    images = open_images(run_dir) if cfg.vision.mode == "real" else None
    if images is not None and len(images) == 0:
        images = None
    stored = [
        name
        for name in stored_streams(run_dir)
        if name in ("groundtruth", "encoder", "gyro", "vision", "command")
    ]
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
    from graphnav.sim.faults import estimator_config

    calib = calibrated_copy(cfg, seed)
    estimator = build_estimator(estimator_config(cfg), calibration=calib)
    frontend = make_frontend(cfg, calib, estimator) if images is not None else None
    gate = make_gate(cfg)
    rechain = make_rechain(cfg)
    recorder = _open_recorder(rerun_path, spawn, app_id=f"graphnav-replay-{backend}")
    recorder.log_map(*_scene_geometry(scene))
    recorder.log_path(_path_points(path))
    stats = FeedStats(rechain=rechain)
    trace = Trace()
    recorded = _recorded_delivery(run_dir)
    delivery = stats.delivery = VisionDelivery(
        cfg.vision.processing_latency_s if recorded is None else 0.0
    )

    def deliver(now_s: float) -> None:
        for vs in delivery.due(now_s):
            feed_sample(estimator, gate_vision(gate, estimator, rechain.apply(vs)), stats, recorder)

    def push(vs: VisionSample) -> None:
        """Queue a vision sample: at its recorded delivery time when the log has them
        (a sample the log never delivered is not queued), else by the processing time."""
        if recorded is None:
            delivery.push(vs)
        elif (t_d := recorded.get(vs.t_s)) is not None:
            delivery.push(vs, t_deliver_s=t_d)

    wall0 = time.perf_counter()
    bar = _progress(len(commands), f"replay {backend}", progress)
    truth_at = _truth_at_control(run_dir)
    truth_last: GroundTruthSample | None = None
    try:
        for sample in samples:
            if not math.isfinite(sample.t_s):  # refused with its reason, never queued
                feed_sample(estimator, sample, stats, recorder)
                continue
            deliver(sample.t_s)
            if isinstance(sample, VisionSample):
                push(sample)
                deliver(sample.t_s)
                continue
            if isinstance(sample, ControlCommand):
                bar.update(1)
                if not has_truth:
                    trace.estimates.append(estimate_at(estimator, sample.t_s))
                    trace.commands.append(sample)
                    continue
                truth = truth_at.get(round(sample.t_s, 6), truth_last)
                if truth is None:
                    continue  # nothing to evaluate against yet
                est = estimate_at(estimator, sample.t_s)
                trace.estimates.append(est)
                trace.commands.append(sample)
                _trace_truth(trace, truth)
                if abs(truth.t_s - sample.t_s) < 1e-6:
                    recorder.log_estimate(backend, est, truth)
                continue
            if isinstance(sample, GroundTruthSample):
                truth_last = sample
                recorder.log_truth(sample.t_s, sample.x_m, sample.y_m, sample.theta_rad)
            if isinstance(sample, CameraFrame):
                if sample.index not in images:
                    continue  # a frame whose image was not stored (save every N-th)
                frame = CameraFrame(sample.t_s, sample.index, images.get(sample.index))
                vs = frontend.process(frame)
                _record_camera(recorder, frontend, frame, vs)
                push(vs)
                deliver(sample.t_s)
                continue
            feed_sample(estimator, sample, stats, recorder)
        wall_s = time.perf_counter() - wall0
        # The replay's own copy of the ground truth for the output folder.
        from graphnav.logs.runlog import copy_streams

        if has_truth:
            copy_streams(run_dir, out_dir)
        extra = {
            "replayed_from": str(run_dir),
            "vision_source": "frames"
            if images is not None
            else ("vision samples" if "vision" in stored else "none"),
            "missing_streams": missing,
            "ground_truth": has_truth,
        }
        metrics = _finish(
            cfg,
            out_dir,
            backend,
            seed,
            estimator,
            trace,
            stats,
            scene_path=path,
            wall_s=wall_s,
            scene=scene,
            extra={**extra, "calibration": calibration_report(cfg, seed)},
            has_truth=has_truth,
        )
    finally:
        bar.close()
        recorder.close()
        if images is not None:
            images.close()
    return metrics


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
