"""The closed loop (sim -> vision -> estimator -> controller -> sim) and log replay.

Timing model. The controller runs at ``controller.rate_hz`` (the camera rate by
default). At every control tick ``t_k`` the world is advanced from ``t_{k-1}`` to
``t_k`` under the previous command; the samples it produced in (t_{k-1}, t_k] are
delivered to the estimator in time order (camera frames pass through the vision
front-end first); then the controller acts on ``estimator.estimate(t_k)``, the
estimate extrapolated to the control time. Replay feeds a recorded run log's
samples in the same order and queries the estimate at the recorded command times,
so closed-loop and open-loop figures are computed the same way.

Vision processing time (graphnav.delivery): each vision sample is delivered to the
estimator at its stamp + ``vision.processing_latency_s`` (+ the front-end's measured
wall time with ``vision.processing_latency_measured``), i.e. just before the first
sensor sample stamped at or after that time, or at the end of the control tick that
reaches it; it keeps its stamp, so the estimator receives it late (by default the EKF
and the smoother apply it as if current, the paper's behaviour; the EKF's history mode
and the smoother's ``late_vision = "insert"`` place it at its own time; all count it:
metrics.json
``late_vision_samples``, ``vision_lateness_ms_mean/max``). The run log keeps every
vision sample with its stamp, in stamp order; ``vision_delivery.npz`` (written when a
latency is configured) holds each delivered sample's stamp and delivery time. Samples
still queued when the run ends are never delivered.

Nothing is dropped: a sample the estimator rejects (:class:`SampleError`) is
counted, logged as an event and kept in the run log.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graphnav import config as config_mod
from graphnav.backends import build_estimator
from graphnav.config import Config
from graphnav.errors import UserError
from graphnav.measurements import (
    CameraFrame,
    ControlCommand,
    Estimator,
    EstimatorMode,
    GroundTruthSample,
    SampleError,
    StateEstimate,
    VisionSample,
)
from graphnav.metrics import (
    accuracy_summary,
    after_first_circuit,
    latency_stats_us,
    nees,
    rms,
)
from graphnav.provenance import code_version
from graphnav.sim.calibration import calibrated_copy, calibration_report

# Per-sample outcome counters and latencies collected while feeding an estimator.


@dataclass
class FeedStats:
    latencies_s: list[float] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    rejected: int = 0
    chain_events: int = 0
    revisits: int = 0  # chain events that matched an older anchor (vision/revisit.py)
    vision_valid: int = 0
    vision_total: int = 0
    delivery: object = None  # graphnav.delivery.VisionDelivery of a closed-loop run
    rechain: object = None  # graphnav.rechain.Rechainer (its counts go to metrics.json)


@dataclass
class Trace:
    """Everything a run produces for evaluation (arrays built at the end)."""

    truth: list[tuple] = field(default_factory=list)  # (t, x, y, theta, v, omega, bias)
    estimates: list[StateEstimate] = field(default_factory=list)
    commands: list[ControlCommand] = field(default_factory=list)


def feed_sample(
    estimator: Estimator,
    sample,
    stats: FeedStats,
    recorder,
    *,
    log_chain_events: bool = True,
    t_max_s: float | None = None,
) -> bool:
    """Feed one sample, timing it; a rejected sample is counted and logged.

    ``t_max_s`` (closed loop: the control time the sample is delivered at): a sample
    stamped later than that, or with a non-finite stamp, is rejected here, before the
    estimator (a sensor clock that jumps ahead would otherwise move the estimator's
    time past the controller's, issue 17). Returns False when the sample was rejected.
    """
    if isinstance(sample, GroundTruthSample) and not getattr(estimator, "wants_truth", False):
        return True
    if t_max_s is not None and not (sample.t_s <= t_max_s + 1e-9):
        stats.rejected += 1
        recorder.log_event(
            t_max_s,
            f"rejected sample: {type(sample).__name__} stamped t={sample.t_s!r} s, "
            f"after its delivery at t={t_max_s:.6f} s",
            "WARN",
        )
        return False
    if isinstance(sample, VisionSample):
        stats.vision_total += 1
        stats.vision_valid += int(sample.pose_valid)
        if sample.chain_event:
            stats.chain_events += 1
            stats.revisits += int(sample.has_revisit)
            if log_chain_events:  # with real vision the camera view logs them
                recorder.log_event(sample.t_s, f"chain event: anchor {sample.anchor_id}", "INFO")
    t0 = time.perf_counter()
    try:
        estimator.feed(sample)
    except SampleError as exc:
        stats.rejected += 1
        recorder.log_event(sample.t_s, f"rejected sample: {exc}", "WARN")
        return False
    dt = time.perf_counter() - t0
    if not isinstance(sample, GroundTruthSample):
        stats.latencies_s.append(dt)
        stats.kinds.append(type(sample).__name__)
    return True


def make_gate(cfg: Config):
    """The vision-pose gate of ``[estimator.gate]`` (graphnav/vision_gate.py)."""
    from graphnav.vision_gate import VisionGate

    g = cfg.estimator.gate
    return VisionGate(
        g.vision_chi2, g.reaccept_after, cfg.vision.sigma_xy_d_over_d, cfg.vision.sigma_theta_d_rad
    )


def make_rechain(cfg: Config):
    """The revisit re-chaining of ``[estimator] rechain_at_revisits`` (graphnav/rechain.py);
    a configuration that cannot use it is refused, naming the key."""
    from graphnav.rechain import Rechainer

    on = cfg.estimator.rechain_at_revisits
    if on and not cfg.vision.revisit.enabled:
        raise UserError(
            "estimator.rechain_at_revisits = true needs vision.revisit.enabled = true "
            "(it acts on the front-end's revisits)"
        )
    if on and cfg.estimator.backend == "smoother":
        raise UserError(
            "estimator.rechain_at_revisits: the smoother takes revisits as factors between "
            "anchor keys and reads the chained pose as the chain's own; use it with ekf"
        )
    return Rechainer(on)


def gate_vision(gate, estimator: Estimator, sample):
    """``sample``, with its vision pose invalidated when it fails the gate (closed loop and
    replay alike; the run log keeps the sample as delivered)."""
    if (
        not gate.enabled
        or not isinstance(sample, VisionSample)
        or not sample.pose_valid
        or not math.isfinite(sample.t_s)
    ):
        return sample
    return gate.apply(sample, estimate_at(estimator, sample.t_s))


def estimate_at(estimator: Estimator, t_s: float) -> StateEstimate:
    """The estimate at ``t_s``; the latest one if the estimator's time is past ``t_s``
    (it cannot be with the pipeline's stamp check, but a back-end must never crash the
    loop by refusing a query)."""
    try:
        return estimator.estimate(t_s)
    except SampleError:
        return estimator.estimate(None)


def apply_blackouts(sample, windows: tuple[tuple[float, float], ...]):
    """Camera covered during ``windows``: a black frame, or an invalid ideal sample."""
    if not windows or not isinstance(sample, CameraFrame | VisionSample):
        return sample
    if not any(t0 <= sample.t_s <= t1 for t0, t1 in windows):
        return sample
    if isinstance(sample, CameraFrame):
        return CameraFrame(sample.t_s, sample.index, np.zeros_like(sample.image))
    return dataclasses.replace(
        sample, pose_valid=False, velocity_valid=False, reason="camera blackout", n_features=0
    )


def prepare_out_dir(out_dir: Path) -> Path:
    """Create the output folder; a clear error if it cannot be one."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"--out {out_dir}: exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out_dir}: cannot create the folder ({exc.strerror})") from None
    return out_dir


def _null_recorder():
    from graphnav.recording_null import NullRecorder  # no rerun import

    return NullRecorder()


def _open_recorder(path: Path | None, spawn: bool, app_id: str):
    if path is None:
        return _null_recorder()
    from graphnav.recording import Recorder

    path.parent.mkdir(parents=True, exist_ok=True)
    return Recorder.create(path, spawn=spawn, app_id=app_id)


def run_closed_loop(
    cfg: Config,
    out_dir: Path,
    *,
    seed: int | None = None,
    rerun_path: Path | None = None,
    spawn: bool = False,
    progress: bool = True,
    max_duration_s: float | None = None,
    save_images_every: int = 0,
    image_encoding: str = "png",
) -> dict:
    """One closed-loop run; writes the run folder and returns metrics.json's content.

    ``save_images_every = N > 0`` stores every N-th camera frame (as the front-end saw
    it) and the camera stream in the run log (:mod:`graphnav.runlog_images`), so that
    :func:`replay` can run the front-end on them.
    """
    from control.factory import make_controller, make_path
    from graphnav.delivery import VisionDelivery
    from graphnav.frame_guard import FrozenFrameGuard
    from graphnav.runlog import RunLogWriter
    from graphnav.safety import SafeStop
    from graphnav.sim.faults import FaultInjector, estimator_config
    from graphnav.sim.world import World

    seed = cfg.run.seed if seed is None else seed
    out_dir = prepare_out_dir(out_dir)
    backend = cfg.estimator.backend
    wall0 = time.perf_counter()
    cpu0 = time.process_time()

    world = World(cfg, seed)
    path, scene = make_path(cfg.path, cfg.base_dir)
    controller = make_controller(path, cfg.controller, cfg.robot.omega_max_radps)
    # The front-end and the estimator are told the calibrated copy, never the truth.
    calib = world.calibration
    estimator = build_estimator(estimator_config(cfg), calibration=calib)
    faults = FaultInjector(cfg.faults, cfg, seed)
    safe = SafeStop(cfg.estimator.lost)
    guard = FrozenFrameGuard(cfg.estimator.lost.reject_repeated_frames)
    gate = make_gate(cfg)
    rechain = make_rechain(cfg)
    frontend = make_frontend(cfg, calib, estimator) if cfg.vision.mode == "real" else None
    recorder = _open_recorder(rerun_path, spawn, app_id=f"graphnav-{backend}-{seed}")
    recorder.log_map(*_scene_geometry(scene))
    recorder.log_path(_path_points(path))
    log = RunLogWriter()
    log.open(out_dir, cfg=cfg, seed=seed)  # incremental: a killed run leaves a partial log
    images = None
    if save_images_every > 0 and frontend is not None:
        from graphnav.runlog_images import ImageWriter

        images = ImageWriter(out_dir, image_encoding, every=save_images_every)
    stats = FeedStats(rechain=rechain)
    trace = Trace()
    delivery = stats.delivery = VisionDelivery(cfg.vision.processing_latency_s)
    measured_latency = cfg.vision.processing_latency_measured
    # one-time set-up (world and texture, estimator, front-end, run folder) before the
    # loop: metrics.json keeps it apart from the loop's own real-time factor
    setup_wall_s = time.perf_counter() - wall0

    def deliver(now_s: float) -> None:
        # Vision samples due by now_s: gated against the estimate they meet, counted for
        # the safe stop (a run of rejections means lost, graphnav/safety.py).
        for vs in delivery.due(now_s):
            ok = feed_sample(
                estimator,
                gate_vision(gate, estimator, rechain.apply(vs)),
                stats,
                recorder,
                log_chain_events=frontend is None,
                t_max_s=now_s,
            )
            safe.sample_outcome(ok)

    def push_vision(vs: VisionSample, processing_s: float, t_k: float) -> None:
        # A vision sample stamped after the control tick it arrives at (a clock running
        # ahead) or with a non-finite stamp is refused and counted now (feed_sample's
        # stamp check), not queued for a delivery time that never comes.
        if not (vs.t_s <= t_k + 1e-9):
            safe.sample_outcome(feed_sample(estimator, vs, stats, recorder, t_max_s=t_k))
            return
        delivery.push(vs, processing_s)

    dt_ctrl = 1.0 / cfg.controller.rate_hz
    if max_duration_s is None and cfg.run.closed_loop_max_s > 0:
        max_duration_s = cfg.run.closed_loop_max_s
    t_end = max_duration_s if max_duration_s is not None else _closed_loop_budget_s(cfg, path)
    n_ticks = int(math.ceil(t_end / dt_ctrl - 1e-9))
    command = ControlCommand(0.0, 0.0, 0.0)
    bar = _progress(n_ticks, f"run {backend} seed {seed}", progress)
    # Recording off (NullRecorder): skip the per-tick recorder work entirely, including
    # the target look-up on the path that only the recording needs.
    rec_on = bool(getattr(recorder, "enabled", False))
    graph_on = rec_on and hasattr(estimator, "graph_snapshot")
    blackouts = cfg.world.camera_blackouts_s
    try:
        for k in range(1, n_ticks + 1):
            t_k = k / cfg.controller.rate_hz  # the same form as the sensor clocks (k / rate)
            faults.before_advance(world, t_k)
            samples = faults.sensor_stage(world.advance(t_k, command))
            for sample in samples:
                if blackouts:
                    sample = apply_blackouts(sample, blackouts)
                # Vision samples processed by now (never past this control tick: a
                # sample stamped ahead of it is refused below, not a clock to follow).
                deliver(min(sample.t_s, t_k))
                if isinstance(sample, CameraFrame):
                    if images is not None and images.wants(sample.index):
                        images.add(sample.index, sample.image)
                        log.add(sample)
                    if guard.frame_repeated(sample):
                        vs, wall_frame = guard.frozen_sample(sample.t_s), 0.0
                    else:
                        wall0_frame = time.perf_counter()
                        vs = guard.remember(frontend.process(sample))
                        wall_frame = time.perf_counter() - wall0_frame
                        if rec_on:
                            _record_camera(recorder, frontend, sample, vs)
                    for v in faults.vision_stage(vs):
                        log.add(v)
                        push_vision(v, wall_frame if measured_latency else 0.0, t_k)
                    deliver(min(sample.t_s, t_k))
                    continue
                if isinstance(sample, GroundTruthSample):
                    log.add(sample)
                    if rec_on:
                        recorder.log_truth(sample.t_s, sample.x_m, sample.y_m, sample.theta_rad)
                    feed_sample(estimator, sample, stats, recorder)
                    continue
                if isinstance(sample, VisionSample):  # ideal vision
                    if guard.sample_repeated(sample):
                        sample = guard.frozen_sample(sample.t_s)
                    for v in faults.vision_stage(sample):
                        log.add(v)
                        push_vision(v, 0.0, t_k)
                    deliver(min(sample.t_s, t_k))
                    continue
                log.add(sample)
                safe.sample_outcome(feed_sample(estimator, sample, stats, recorder, t_max_s=t_k))
            deliver(t_k)
            for t_ev, text in faults.drain_events():
                recorder.log_event(t_ev, text, "WARN")
            est = estimate_at(estimator, t_k)
            truth = world.truth()
            command = _safe_command(safe, controller, t_k, est, command, recorder)
            log.add(command)
            trace.estimates.append(est)
            trace.commands.append(command)
            _trace_truth(trace, truth)
            if rec_on:
                recorder.log_depth_truth(t_k, cfg.world.d_star_m)
                recorder.log_estimate(backend, est, truth)
                tx, ty = _target_xy(path, command.s_m)
                recorder.log_target(t_k, tx, ty)
                if graph_on and recorder.wants_graph(t_k):
                    recorder.log_graph(t_k, *estimator.graph_snapshot())
                if stats.latencies_s:
                    recorder.log_scalar(f"latency_us/{backend}", t_k, stats.latencies_s[-1] * 1e6)
                history = getattr(estimator, "calibration_history", None)
                if history:  # the smoother's online calibration (issue 13)
                    for name, (value, _) in history[-1][1].items():
                        recorder.log_scalar(f"calibration/{name}", t_k, value)
            bar.update(1)
            if getattr(controller, "done", False):
                break
        wall_s = time.perf_counter() - wall0
        calibration = calibration_report(cfg, seed)
        log.extra["calibration"] = calibration
        log.extra["safe_stop"] = safe.record()
        if images is not None:
            log.extra["images"] = images.close()
        log.write(out_dir, cfg=cfg, seed=seed)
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
            extra={
                "calibration": calibration,
                # CPU time of the run's process (all its threads): a measure that a
                # machine shared with other jobs does not inflate as much as wall time.
                "cpu_time_s": time.process_time() - cpu0,
                "setup_wall_s": setup_wall_s,
                "realtime_factor_loop": (
                    float(trace.truth[-1][0]) / (wall_s - setup_wall_s)
                    if trace.truth and wall_s > setup_wall_s
                    else 0.0
                ),
                "safe_stop": safe.record(),
                "faults": [f.label for f in cfg.faults],
            },
        )
    finally:
        bar.close()
        recorder.close()
    return metrics


def _safe_command(safe, controller, t_k: float, est: StateEstimate, last, recorder):
    """The controller's command, or (0, 0) once the estimator is lost (graphnav/safety.py);
    the controller never sees a non-finite estimate, and a non-finite command is never sent."""
    was_stopped = safe.stopped
    if not safe.check(t_k, est):
        command = controller.step(t_k, est.x_m, est.y_m, est.theta_rad)
        if math.isfinite(command.v_mps) and math.isfinite(command.omega_radps):
            return command
        safe.stopped_at_s, safe.reason = t_k, "non-finite command"
    if not was_stopped:
        recorder.log_event(t_k, f"safe stop: {safe.reason}", "ERROR")
    return safe.stop_command(t_k, last.s_m)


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
    from graphnav.delivery import VisionDelivery
    from graphnav.runlog import read_meta, samples_from_runlog, stored_streams
    from graphnav.runlog_images import open_images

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
                if recorded is None:
                    delivery.push(sample)
                elif (t_d := recorded.get(sample.t_s)) is not None:
                    delivery.push(sample, t_deliver_s=t_d)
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
                if recorded is None:
                    delivery.push(vs)
                elif (t_d := recorded.get(vs.t_s)) is not None:
                    delivery.push(vs, t_deliver_s=t_d)
                deliver(sample.t_s)
                continue
            feed_sample(estimator, sample, stats, recorder)
        wall_s = time.perf_counter() - wall0
        # The replay's own copy of the ground truth for the output folder.
        from graphnav.runlog import copy_streams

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


def make_frontend(cfg: Config, calib, estimator):
    """The real front-end, told the calibrated copy ``calib``
    (:class:`graphnav.sim.calibration.Calibration`), never the truth; used by the closed
    loop and by the replay of stored frames (for an imported log, the copy holds the
    recorded CameraInfo's K)."""
    from vision.frontend import Frontend

    cam = cfg.sensors.camera

    def anchor_after_gap(t_s: float) -> tuple[float, float, float]:
        # A feature set found after a gap is chained to the estimator's current
        # state (Section IV-A: "chains it to the system's current state").
        est = estimate_at(estimator, t_s)
        return est.x_m / est.d_star_m, est.y_m / est.d_star_m, est.theta_rad

    def d_star_now(t_s: float) -> float:
        # d* for the lever-arm correction: the calibrated d* when known, else the
        # estimator's current estimate (vision/frontend.py, "Calibration").
        if not cfg.estimator.depth.estimate:
            return calib.d_star_m
        return estimator.estimate().d_star_m

    return Frontend(
        cfg.vision,
        calib.K,
        (cam.width_px, cam.height_px),
        anchor_pose_callback=anchor_after_gap,
        dist_coeffs=calib.dist_coeffs,
        mount_yaw_rad=calib.mount_yaw_rad,
        lever_arm_m=calib.lever_arm_m,
        d_star_callback=d_star_now,
    )


# --------------------------------------------------------------------------- helpers


def _recorded_delivery(run_dir: Path) -> dict[float, float] | None:
    """stamp -> delivery time of a run's delivered vision samples (None: no file)."""
    from graphnav.runlog import read_npz

    p = run_dir / "vision_delivery.npz"
    if not p.exists():
        return None
    d = read_npz(p)
    return {float(t): float(td) for t, td in zip(d["t_s"], d["delivered_t_s"])}


def _truth_at_control(run_dir: Path) -> dict[float, GroundTruthSample]:
    """Exact truth at the control ticks of a closed-loop run (``truth_at_control.npz``);
    empty for a ``simulate`` log, where the latest 100 Hz truth sample is used."""
    from graphnav.runlog import read_npz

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


def _closed_loop_budget_s(cfg: Config, path) -> float:
    """Run until the controller is done, or 1.5x the nominal time plus 30 s."""
    length = getattr(path, "total_length_m", None) or getattr(path, "length_m", 0.0)
    return 1.5 * length / cfg.controller.u10_mps + 30.0


def _progress(total: int, desc: str, enabled: bool):
    """A bar on a terminal, a plain line per 10 % otherwise (graphnav/progress.py)."""
    from graphnav.progress import Progress

    return Progress(total, desc, enabled=enabled, unit="ticks", leave=False, step_pct=10.0)


def _scene_geometry(scene) -> tuple[list, list]:
    """Walls as ((x0, y0), (x1, y1)) and forbidden regions as (K, 2) arrays, world [m]."""
    map_data = getattr(scene, "map", None)
    if map_data is None:
        return [], []
    walls = [(tuple(w.p0), tuple(w.p1)) for w in map_data.walls]
    regions = [np.asarray(r.polygon_xy_m, dtype=float) for r in map_data.regions]
    return walls, regions


def driven_clearance_m(scene, xy_m: np.ndarray, robot_radius_m: float) -> float | None:
    """Smallest distance between the robot's disc along the TRUE trajectory and any
    wall or forbidden region (negative = collision); None without a map."""
    from control.maps import point_segment_distance, signed_polygon_distance

    map_data = getattr(scene, "map", None)
    if map_data is None or xy_m.size == 0:
        return None
    d = [np.inf]
    if map_data.walls:
        a = np.array([w.p0 for w in map_data.walls])
        b = np.array([w.p1 for w in map_data.walls])
        d.append(float(np.min(point_segment_distance(xy_m, a, b))))
    for r in map_data.regions:
        d.append(float(np.min(signed_polygon_distance(xy_m, r.polygon_xy_m))))
    return float(min(d)) - robot_radius_m


def _path_points(path) -> np.ndarray:
    """(600, 2) path points for path.npz: one vectorised position call (issue 16: equal
    bit for bit to the 600 scalar calls it replaces, ~130 ms -> ~1.5 ms of CPU per run)."""
    return np.asarray(path.position(np.linspace(0.0, path.length_m, 600)), dtype=float)


def _target_xy(path, s_m: float) -> tuple[float, float]:
    if not math.isfinite(s_m):
        return float("nan"), float("nan")
    p = path.position(s_m)
    return float(p[0]), float(p[1])


def _trace_truth(trace: Trace, truth: GroundTruthSample) -> None:
    trace.truth.append(
        (
            truth.t_s,
            truth.x_m,
            truth.y_m,
            truth.theta_rad,
            truth.v_mps,
            truth.omega_radps,
            truth.gyro_bias_radps,
        )
    )


def lateral_errors(path, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arclength of the nearest path point and the distance to it, for (N, 2) true
    positions: one vectorised global projection at the end of a run (the same
    ``path.project`` as it was per tick, ~0.4 ms of CPU per tick saved)."""
    xy_m = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    if xy_m.shape[0] == 0:
        return np.zeros(0), np.zeros(0)
    s_m = np.asarray(path.project(xy_m), dtype=float).reshape(-1)
    p = np.asarray(path.position(s_m), dtype=float).reshape(-1, 2)
    return s_m, np.hypot(xy_m[:, 0] - p[:, 0], xy_m[:, 1] - p[:, 1])


def _record_camera(recorder, frontend, frame: CameraFrame, vs: VisionSample) -> None:
    if not getattr(recorder, "enabled", False):
        return
    dbg = frontend.debug
    recorder.log_camera(
        frame.t_s,
        frame.image,
        dbg.points_px,
        dbg.inner_roi_px,
        dbg.outer_roi_px,
        vs.chain_event,
        vs.anchor_id,
    )
    recorder.log_scalar("vision/features_tracked", frame.t_s, vs.n_features)


def _write_smoothed(out_dir: Path, estimator: Estimator) -> None:
    """smoothed.tum: the back-end's final value of each keyframe."""
    from graphnav.runlog import write_tum

    smoothed = estimates_array(estimator.smoothed())
    write_tum(
        out_dir / "smoothed.tum",
        smoothed["t_s"], smoothed["x_m"], smoothed["y_m"], smoothed["theta_rad"],
    )  # fmt: skip


def estimates_array(estimates: Iterable[StateEstimate]) -> dict[str, np.ndarray]:
    ests = list(estimates)
    cols = {
        "t_s": [e.t_s for e in ests],
        "x_m": [e.x_m for e in ests],
        "y_m": [e.y_m for e in ests],
        "theta_rad": [e.theta_rad for e in ests],
        "v_mps": [e.v_mps for e in ests],
        "omega_radps": [e.omega_radps for e in ests],
        "gyro_bias_radps": [e.gyro_bias_radps for e in ests],
        "d_star_m": [e.d_star_m for e in ests],
        "d_star_var_m2": [e.d_star_var_m2 for e in ests],
        "reduced": [e.mode is EstimatorMode.REDUCED for e in ests],
    }
    out = {k: np.asarray(v) for k, v in cols.items()}
    out["P_pose"] = (
        np.stack([np.asarray(e.P_pose, dtype=float) for e in ests]) if ests else np.zeros((0, 3, 3))
    )
    return out


def _finish(
    cfg: Config,
    out_dir: Path,
    backend: str,
    seed: int,
    estimator: Estimator,
    trace: Trace,
    stats: FeedStats,
    *,
    scene_path,
    wall_s: float,
    scene=None,
    extra: dict | None = None,
    has_truth: bool = True,
) -> dict:
    from graphnav.runlog import write_npz, write_tum

    est = estimates_array(trace.estimates)
    if not has_truth:
        return _finish_without_truth(
            cfg, out_dir, backend, seed, estimator, est, stats, scene_path, wall_s, extra
        )
    truth_ctrl = np.asarray(trace.truth, dtype=float).reshape(-1, 7)
    est.update(_calibration_columns(estimator, est["t_s"]))
    write_npz(out_dir / "estimate.npz", est)
    write_npz(
        out_dir / "truth_at_control.npz",
        {
            "t_s": truth_ctrl[:, 0],
            "x_m": truth_ctrl[:, 1],
            "y_m": truth_ctrl[:, 2],
            "theta_rad": truth_ctrl[:, 3],
            "v_mps": truth_ctrl[:, 4],
            "omega_radps": truth_ctrl[:, 5],
            "gyro_bias_radps": truth_ctrl[:, 6],
        },
    )
    write_tum(out_dir / "estimate.tum", est["t_s"], est["x_m"], est["y_m"], est["theta_rad"])
    write_tum(
        out_dir / "truth_at_control.tum",
        truth_ctrl[:, 0],
        truth_ctrl[:, 1],
        truth_ctrl[:, 2],
        truth_ctrl[:, 3],
    )
    _write_smoothed(out_dir, estimator)
    s_lat, d_lat = lateral_errors(scene_path, truth_ctrl[:, 1:3])
    lat = np.column_stack([truth_ctrl[:, 0], s_lat, d_lat])
    write_npz(
        out_dir / "path_error.npz", {"t_s": lat[:, 0], "s_m": lat[:, 1], "lateral_m": lat[:, 2]}
    )
    write_npz(out_dir / "path.npz", {"xy_m": _path_points(scene_path)})
    clearance = driven_clearance_m(scene, truth_ctrl[:, 1:3], cfg.robot.radius_m)
    late = getattr(estimator, "late_vision", None)
    timing = late.summary() if late is not None else {}
    delays_s = np.asarray(stats.delivery.delays_s() if stats.delivery else [], dtype=float)
    if delays_s.size and np.any(delays_s > 0):
        pairs = np.asarray(stats.delivery.delivered, dtype=float).reshape(-1, 2)
        write_npz(
            out_dir / "vision_delivery.npz", {"t_s": pairs[:, 0], "delivered_t_s": pairs[:, 1]}
        )
    timing["vision_delivery_delay_ms_mean"] = (
        1e3 * float(np.mean(delays_s)) if delays_s.size else float("nan")
    )
    latencies_s = np.asarray(stats.latencies_s, dtype=float)
    kinds = np.asarray(stats.kinds, dtype=str)
    write_npz(
        out_dir / "latency.npz",
        {"latency_s": latencies_s, "kind": kinds},
    )

    metrics = evaluate_run_dir(out_dir, cfg)
    # "After the first circuit" on a closed path: the controller's virtual-target
    # arclength one lap past its start (graphnav.metrics.after_first_circuit).
    # Open paths: the whole run.
    after = np.ones(lat.shape[0], dtype=bool)
    s_cmd = np.array([c.s_m for c in trace.commands], dtype=float)
    if getattr(scene_path, "closed", False) and s_cmd.size == lat.shape[0]:
        after = after_first_circuit(s_cmd, scene_path.length_m)
    metrics.update(
        {
            "backend": backend,
            "seed": seed,
            "vision_mode": cfg.vision.mode,
            "depth_estimated": cfg.estimator.depth.estimate,
            "path_rms_lateral_m": rms(lat[after, 2]) if np.any(after) else float("nan"),
            "path_rms_lateral_all_m": rms(lat[:, 2]),
            "latency_us": latency_stats_us(latencies_s),
            "latency_us_by_kind": {
                kind: latency_stats_us(latencies_s[kinds == kind])
                for kind in sorted(set(stats.kinds))
            },
            "min_obstacle_clearance_m": clearance,
            "rejected_samples": stats.rejected,
            **timing,
            **_estimator_counters(estimator),
            "chain_events": stats.chain_events,
            "revisit_samples": stats.revisits,
            "rechain": stats.rechain.counts
            if stats.rechain is not None and stats.rechain.enabled
            else None,
            "vision_valid_fraction": stats.vision_valid / stats.vision_total
            if stats.vision_total
            else float("nan"),
            "wall_time_s": wall_s,
            "code_version": code_version(),
            "realtime_factor": (float(truth_ctrl[-1, 0]) / wall_s) if truth_ctrl.size else 0.0,
            **(extra or {}),
        }
    )
    metrics = json_safe(metrics)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    if any(k.startswith("calib_") for k in est):  # the smoother's online calibration
        from graphnav.evaluation.calibration_figure import write_calibration_figure

        write_calibration_figure(out_dir)
    return metrics


def _estimator_counters(estimator: Estimator) -> dict:
    """``smoother_resets``: window re-initialisations after a GTSAM failure (smoother only);
    plus the back-end's ``extra_metrics()`` (issue 13: the EKF's ``out_of_order``,
    ``gating``, ``ekf_history``, ekf_reference/ekf.py; the smoother's online calibration
    and late / out-of-order / rejected counters, graphnav/smoother/smoother.py)."""
    resets = getattr(estimator, "resets", None)
    out: dict = {} if resets is None else {"smoother_resets": int(resets)}
    extra = getattr(estimator, "extra_metrics", None)
    if callable(extra):
        out.update(extra())
    return out


def _calibration_columns(estimator: Estimator, t_s: np.ndarray) -> dict[str, np.ndarray]:
    """Online-calibration columns for estimate.npz (smoother with calibration on)."""
    columns = getattr(estimator, "calibration_columns", None)
    return columns(t_s) if callable(columns) else {}


def _finish_without_truth(
    cfg: Config,
    out_dir: Path,
    backend: str,
    seed: int,
    estimator: Estimator,
    est: dict,
    stats: FeedStats,
    scene_path,
    wall_s: float,
    extra: dict | None,
) -> dict:
    """Outputs of a replay of a log without ground truth: the estimate, the smoothed
    trajectory, latencies and metrics.json without accuracy figures (it says so)."""
    from graphnav.runlog import write_npz, write_tum

    est.update(_calibration_columns(estimator, est["t_s"]))
    write_npz(out_dir / "estimate.npz", est)
    write_tum(out_dir / "estimate.tum", est["t_s"], est["x_m"], est["y_m"], est["theta_rad"])
    _write_smoothed(out_dir, estimator)
    write_npz(out_dir / "path.npz", {"xy_m": _path_points(scene_path)})
    latencies_s = np.asarray(stats.latencies_s, dtype=float)
    kinds = np.asarray(stats.kinds, dtype=str)
    write_npz(out_dir / "latency.npz", {"latency_s": latencies_s, "kind": kinds})
    t = est["t_s"]
    xy = np.column_stack([est["x_m"], est["y_m"]]) if t.size else np.zeros((0, 2))
    metrics = {
        "backend": backend,
        "seed": seed,
        "ground_truth": False,
        "accuracy": "not computed: the log has no ground truth",
        "duration_s": float(t[-1]) if t.size else 0.0,
        "estimated_distance_m": float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))),
        "final_x_m": float(est["x_m"][-1]) if t.size else float("nan"),
        "final_y_m": float(est["y_m"][-1]) if t.size else float("nan"),
        "final_theta_rad": float(est["theta_rad"][-1]) if t.size else float("nan"),
        "depth_final_m": float(est["d_star_m"][-1]) if t.size else float("nan"),
        "reduced_fraction": float(np.mean(est["reduced"])) if t.size else 0.0,
        "vision_mode": cfg.vision.mode,
        "latency_us": latency_stats_us(latencies_s),
        "rejected_samples": stats.rejected,
        **_estimator_counters(estimator),
        "chain_events": stats.chain_events,
        "revisit_samples": stats.revisits,
        "vision_valid_fraction": stats.vision_valid / stats.vision_total
        if stats.vision_total
        else float("nan"),
        "wall_time_s": wall_s,
        **(extra or {}),
    }
    metrics = json_safe(metrics)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    return metrics


def json_safe(obj):
    """Non-finite floats -> None (JSON null), numpy scalars -> Python, recursively."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def evaluate_run_dir(out_dir: Path, cfg: Config) -> dict:
    """Accuracy figures from the TUM files a run wrote.

    The estimate the controller used (``estimate.tum``, at the control ticks) is
    compared with the exact truth at the same ticks (``truth_at_control.tum``), so
    timestamps match exactly (association tolerance 1 us). The smoother's final
    trajectory (``smoothed.tum``, at keyframe times) is compared with the 100 Hz
    ``groundtruth.tum`` by nearest timestamp within half its period (evo's rule).
    """
    from graphnav.runlog import read_npz, read_tum

    truth_tum = read_tum(out_dir / "truth_at_control.tum")
    es = read_tum(out_dir / "estimate.tum")
    acc = accuracy_summary(truth_tum, es, 1e-6)
    est = read_npz(out_dir / "estimate.npz")
    sm = read_tum(out_dir / "smoothed.tum")
    gt = read_tum(out_dir / "groundtruth.tum")
    max_diff = 0.5 / cfg.sensors.groundtruth.rate_hz + 1e-9
    acc["smoothed_rms_l2_m"] = (
        accuracy_summary(gt, sm, max_diff)["rms_l2_m"] if sm.shape[0] else float("nan")
    )
    # NEES of (x, y, theta) at the estimate times against truth at the same times.
    truth = read_npz(out_dir / "truth_at_control.npz")
    e = np.stack(
        [
            est["x_m"] - truth["x_m"],
            est["y_m"] - truth["y_m"],
            np.angle(np.exp(1j * (est["theta_rad"] - truth["theta_rad"]))),
        ],
        axis=1,
    )
    n = nees(e, est["P_pose"])
    acc["nees_pose_mean"] = float(np.nanmean(n)) if np.any(np.isfinite(n)) else float("nan")
    # per axis (1 dof each): which part of the pose the (in)consistency is in
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.diagonal(np.asarray(est["P_pose"], dtype=float), axis1=1, axis2=2)
        per_axis = np.square(e) / var  # (N, 3)
    for col, name in zip(per_axis.T, ("x", "y", "theta"), strict=True):
        ok = np.isfinite(col)
        acc[f"nees_{name}_mean"] = float(np.mean(col[ok])) if np.any(ok) else float("nan")
    acc["duration_s"] = float(truth["t_s"][-1]) if truth["t_s"].size else 0.0
    acc["depth_final_m"] = float(est["d_star_m"][-1]) if est["d_star_m"].size else float("nan")
    acc["depth_true_m"] = cfg.world.d_star_m
    acc["reduced_fraction"] = float(np.mean(est["reduced"])) if est["reduced"].size else 0.0
    return acc
