"""The closed loop: sim -> vision -> estimator -> controller -> sim.

At every control tick ``t_k = k / controller.rate_hz`` the world is advanced under the
previous command, the samples it produced in (t_{k-1}, t_k] go to the estimator in time
order (graphnav/runtime/session.py: the step shared with the replay), and the
controller acts on the estimate at ``t_k``. Timing model, vision delivery and safe
stop: docs/design/runtime.md.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Iterator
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
from graphnav.runtime.feed import apply_blackouts, estimate_at
from graphnav.runtime.path_metrics import target_xy
from graphnav.runtime.session import RunSession, run_frontend
from graphnav.runtime.setup import make_frontend, prepare_out_dir
from graphnav.sim.calibration import calibration_report

__all__ = ["run_closed_loop"]

_VISION_INPUTS = (CameraFrame, VisionSample)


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
    config_layers: dict | None = None,
) -> dict:
    """One closed-loop run; writes the run folder and returns metrics.json's content.

    ``seed`` overrides ``run.seed``; ``max_duration_s`` (else ``run.closed_loop_max_s``
    when > 0, else until the controller is done or 1.5x the nominal time + 30 s) bounds
    the simulated time [s]. ``save_images_every = N > 0`` stores every N-th camera frame
    (as the front-end saw it) in the run log (:mod:`graphnav.logs.images`), so that a
    replay can run the front-end on them. ``config_layers`` (what each ``--overlay`` and
    ``--set`` set: graphnav/runtime/overlays.py) is recorded in metrics.json as given.
    """
    from control.factory import make_controller, make_path
    from graphnav.logs.runlog import RunLogWriter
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
    frontend = make_frontend(cfg, calib, estimator) if cfg.vision.mode == "real" else None
    measured_latency = cfg.vision.processing_latency_measured
    log = RunLogWriter()
    images = None

    def vision_input(sample: CameraFrame | VisionSample):
        # Frozen-camera guard, then the front-end (real vision), then the vision faults;
        # the run log keeps every vision sample as it left the faults.
        wall_s = 0.0
        if isinstance(sample, CameraFrame):
            if images is not None and images.wants(sample.index):
                images.add(sample.index, sample.image)
                log.add(sample)
            if guard.frame_repeated(sample):
                vs = guard.frozen_sample(sample.t_s)
            else:
                vs, wall_s = run_frontend(frontend, session.recorder, sample)
                guard.remember(vs)
        else:  # ideal vision
            vs = guard.frozen_sample(sample.t_s) if guard.sample_repeated(sample) else sample
        for v in faults.vision_stage(vs):
            log.add(v)
            yield v, (wall_s if measured_latency else 0.0)

    dt_ctrl = 1.0 / cfg.controller.rate_hz
    if max_duration_s is None and cfg.run.closed_loop_max_s > 0:
        max_duration_s = cfg.run.closed_loop_max_s
    t_end = max_duration_s if max_duration_s is not None else _closed_loop_budget_s(cfg, path)
    n_ticks = int(math.ceil(t_end / dt_ctrl - 1e-9))
    session = RunSession(
        cfg,
        estimator,
        vision_input,
        path=path,
        scene=scene,
        latency_s=cfg.vision.processing_latency_s,
        clamp=True,
        on_outcome=safe.sample_outcome,
        real_vision=frontend is not None,
        rerun_path=rerun_path,
        spawn=spawn,
        app_id=f"graphnav-{backend}-{seed}",
        ticks=n_ticks,
        desc=f"run {backend} seed {seed}",
        progress=progress,
    )
    # the recorder and the progress bar, closed whatever happens; the set-up's objects
    # frozen out of the collector's scans while the loop runs
    with session, _setup_frozen():
        recorder, trace = session.recorder, session.trace
        log.open(out_dir, cfg=cfg, seed=seed)  # incremental: a killed run leaves a partial log
        if save_images_every > 0 and frontend is not None:
            from graphnav.logs.images import ImageWriter

            images = ImageWriter(out_dir, image_encoding, every=save_images_every)
        # one-time set-up (world and texture, estimator, front-end, run folder) before the
        # loop: metrics.json keeps it apart from the loop's own real-time factor
        setup_wall_s = time.perf_counter() - wall0
        command = ControlCommand(0.0, 0.0, 0.0)
        graph_on = session.rec_on and hasattr(estimator, "graph_snapshot")
        blackouts = cfg.world.camera_blackouts_s
        rate_hz = cfg.controller.rate_hz
        for k in range(1, n_ticks + 1):
            t_k = k / rate_hz  # the same form as the sensor clocks (k / rate)
            faults.before_advance(world, t_k)
            for sample in faults.sensor_stage(world.advance(t_k, command)):
                if blackouts:
                    sample = apply_blackouts(sample, blackouts)
                if not isinstance(sample, _VISION_INPUTS):
                    log.add(sample)
                session.step(sample, t_k)
            session.deliver(t_k)
            for t_ev, text in faults.drain_events():
                recorder.log_event(t_ev, text, "WARN")
            est = estimate_at(estimator, t_k)
            truth = world.truth()
            command = _safe_command(safe, controller, t_k, est, command, recorder)
            log.add(command)
            trace.add(est, command, truth)
            if session.rec_on:
                _record_tick(session, backend, t_k, est, truth, command, graph_on)
            session.bar.update(1)
            if getattr(controller, "done", False):
                break
        wall_s = time.perf_counter() - wall0
        calibration = calibration_report(cfg, seed)
        log.extra["calibration"] = calibration
        log.extra["safe_stop"] = safe.record()
        if images is not None:
            log.extra["images"] = images.close()
        log.write(out_dir, cfg=cfg, seed=seed)
        metrics = session.finish(
            out_dir,
            backend,
            seed,
            wall_s=wall_s,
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
                **({} if config_layers is None else {"config_layers": config_layers}),
            },
        )
    return metrics


@contextlib.contextmanager
def _setup_frozen() -> Iterator[None]:
    """``gc.freeze()`` for the block, ``gc.unfreeze()`` after it: the objects made so
    far (modules, config, world, estimator) stay out of the cyclic collector's scans
    while the loop allocates, and are collectable again afterwards. Numbers unchanged."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _record_tick(
    session: RunSession,
    backend: str,
    t_k: float,
    est: StateEstimate,
    truth: GroundTruthSample,
    command: ControlCommand,
    graph_on: bool,
) -> None:
    """The recording of one control tick: estimate, target, factor graph, latency and
    the smoother's online calibration."""
    recorder, estimator = session.recorder, session.estimator
    recorder.log_depth_truth(t_k, session.cfg.world.d_star_m)
    recorder.log_estimate(backend, est, truth)
    tx, ty = target_xy(session.path, command.s_m)
    recorder.log_target(t_k, tx, ty)
    if graph_on and recorder.wants_graph(t_k):
        recorder.log_graph(t_k, *estimator.graph_snapshot())
    if session.stats.latencies_s:
        recorder.log_scalar(f"latency_us/{backend}", t_k, session.stats.latencies_s[-1] * 1e6)
    history = getattr(estimator, "calibration_history", None)
    if history:
        for name, (value, _) in history[-1][1].items():
            recorder.log_scalar(f"calibration/{name}", t_k, value)


def _safe_command(safe, controller, t_k: float, est: StateEstimate, last, recorder):
    """The controller's command, or (0, 0) once the estimator is lost
    (graphnav/runtime/safety.py): the controller never sees a non-finite estimate, and a
    non-finite command is never sent."""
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
