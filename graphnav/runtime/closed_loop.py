"""The closed loop (sim -> vision -> estimator -> controller -> sim).

Timing model. The controller runs at ``controller.rate_hz`` (the camera rate by
default). At every control tick ``t_k`` the world is advanced from ``t_{k-1}`` to
``t_k`` under the previous command; the samples it produced in (t_{k-1}, t_k] are
delivered to the estimator in time order (camera frames pass through the vision
front-end first); then the controller acts on ``estimator.estimate(t_k)``, the
estimate extrapolated to the control time. Replay (graphnav/runtime/replay.py) feeds a
recorded run log's samples in the same order and queries the estimate at the recorded
command times, so closed-loop and open-loop figures are computed the same way.

Vision processing time (graphnav.runtime.delivery): each vision sample is delivered to the
estimator at its stamp + ``vision.processing_latency_s`` (+ the front-end's measured
wall time with ``vision.processing_latency_measured``), i.e. just before the first
sensor sample stamped at or after that time, or at the end of the control tick that
reaches it; it keeps its stamp, so the estimator receives it late (by default the EKF
and the smoother apply it as if current, the paper's behaviour; the EKF's history mode
and the smoother's ``late_vision = "insert"`` place it at its own time; all count it:
metrics.json
``late_vision_samples``, ``vision_lateness_ms_mean/max``). The run log keeps every
vision sample with its stamp, in stamp order; ``vision_delivery.npz`` (written when a
latency is configured, graphnav/runtime/output.py) holds each delivered sample's stamp and
delivery time. Samples still queued when the run ends are never delivered.

Sample feeding and gating: graphnav/runtime/feed.py; the run folder's outputs and metrics:
graphnav/runtime/output.py.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from graphnav.config import Config
from graphnav.core.measurements import (
    CameraFrame,
    ControlCommand,
    GroundTruthSample,
    StateEstimate,
    VisionSample,
)
from graphnav.estimators.registry import build_estimator
from graphnav.runtime.feed import (
    FeedStats,
    apply_blackouts,
    estimate_at,
    feed_sample,
    gate_vision,
    make_gate,
    make_rechain,
)
from graphnav.runtime.output import Trace, _finish, _record_camera, _trace_truth
from graphnav.runtime.path_metrics import _path_points, _scene_geometry, _target_xy
from graphnav.runtime.setup import _open_recorder, _progress, make_frontend, prepare_out_dir
from graphnav.sim.calibration import calibration_report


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
    it) and the camera stream in the run log (:mod:`graphnav.logs.images`), so that
    :func:`replay` can run the front-end on them.
    """
    from control.factory import make_controller, make_path
    from graphnav.logs.runlog import RunLogWriter
    from graphnav.runtime.delivery import VisionDelivery
    from graphnav.runtime.frame_guard import FrozenFrameGuard
    from graphnav.runtime.safety import SafeStop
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
        from graphnav.logs.images import ImageWriter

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
        # the safe stop (a run of rejections means lost, graphnav/runtime/safety.py).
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
    """The controller's command, or (0, 0) once the estimator is lost (graphnav/runtime/safety.py);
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


def _closed_loop_budget_s(cfg: Config, path) -> float:
    """Run until the controller is done, or 1.5x the nominal time plus 30 s."""
    length = getattr(path, "total_length_m", None) or getattr(path, "length_m", 0.0)
    return 1.5 * length / cfg.controller.u10_mps + 30.0
