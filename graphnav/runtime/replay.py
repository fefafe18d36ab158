"""Open-loop replay of a recorded run log (``graphnav replay``).

The log's samples are fed to a back-end through the step the closed loop uses
(graphnav/runtime/session.py), in the same order, and the estimate is taken at the
recorded command times, so closed-loop and open-loop figures are computed the same
way; the outputs are a run's (graphnav/runtime/output.py).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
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

__all__ = ["replay", "replay_many"]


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
    (result,) = _replay(
        run_dir, [backend], [out_dir], cfg, overrides, overlays, rerun_path, spawn, progress
    )
    return result


def replay_many(
    run_dir: Path,
    backends: Sequence[str],
    out_dir: Path,
    *,
    cfg: Config | None = None,
    overrides: Sequence[str] = (),
    overlays: Sequence[Path] = (),
    rerun_path: Path | None = None,
    spawn: bool = False,
    progress: bool = True,
) -> dict[str, dict]:
    """:func:`replay` of one log through several back-ends in one pass: each back-end is
    fed the same samples in the same order and writes ``out_dir/<backend>/`` (a run
    folder, as :func:`replay`'s); all of them go into ONE recording (``rerun_path``)
    on its one timeline, per back-end under ``/world/estimate/<backend>`` and
    ``/series/<quantity>/<backend>`` (the camera view: the first back-end's front-end).
    Returns {backend: its result}. A back-end listed twice is refused."""
    backends = list(backends)
    if not backends or len(set(backends)) != len(backends):
        raise UserError(f"--backend {','.join(backends)}: give each back-end once")
    outs = [Path(out_dir) / b for b in backends]
    args = (cfg, overrides, overlays, rerun_path, spawn, progress)
    return dict(zip(backends, _replay(run_dir, backends, outs, *args), strict=True))


@dataclass
class _Lane:
    """One back-end of a replay: its config, estimator, front-end, session and folder."""

    backend: str
    cfg: Config
    estimator: object
    frontend: object
    session: RunSession
    out_dir: Path
    wall_s: float = 0.0


def _replay(
    run_dir: Path,
    backends: Sequence[str],
    out_dirs: Sequence[Path],
    cfg: Config | None,
    overrides: Sequence[str],
    overlays: Sequence[Path],
    rerun_path: Path | None,
    spawn: bool,
    progress: bool,
) -> list[dict]:
    """The replay of :func:`replay` for each of ``backends`` at once, into ``out_dirs``."""
    from control.factory import make_path
    from graphnav.logs.images import open_images
    from graphnav.logs.runlog import read_meta, samples_from_runlog, stored_streams
    from graphnav.sim.faults import estimator_config

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: no such run folder")
    meta = read_meta(run_dir)
    cfg, layers = build_replay_config(run_dir, meta, cfg, overlays, overrides)
    seed = int(meta.get("seed", cfg.run.seed))
    images = open_images(run_dir) if cfg.vision.mode == "real" else None
    if images is not None and len(images) == 0:
        images = None
    in_log = stored_streams(run_dir)
    stored = [
        name
        for name in in_log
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
    path, scene = make_path(cfg.path, cfg.base_dir)
    recorded = _recorded_delivery(run_dir)
    lanes: list[_Lane] = []
    for i, (backend, out_dir) in enumerate(zip(backends, out_dirs, strict=True)):
        lane_cfg = config_mod.override(cfg, "estimator.backend", backend)
        calib = calibrated_copy(lane_cfg, seed)
        estimator = build_estimator(estimator_config(lane_cfg), calibration=calib)
        frontend = make_frontend(lane_cfg, calib, estimator) if images is not None else None
        session = RunSession(
            lane_cfg,
            estimator,
            _vision_input(images, frontend, lambda: lanes[0].session.recorder, camera=i == 0),
            path=path,
            scene=scene,
            latency_s=cfg.vision.processing_latency_s if recorded is None else 0.0,
            recorded_delivery=recorded,
            real_vision=frontend is not None,
            rerun_path=rerun_path if i == 0 else None,
            spawn=spawn and i == 0,
            app_id=f"graphnav-replay-{'-'.join(backends)}",
            ticks=len(commands),
            desc=f"replay {','.join(backends)}",
            progress=progress and i == 0,
        )
        lanes.append(
            _Lane(backend, lane_cfg, estimator, frontend, session, prepare_out_dir(out_dir))
        )

    try:
        truth_at = _truth_at_control(run_dir)
        truth_last: GroundTruthSample | None = None
        with contextlib.ExitStack() as stack:
            for lane in lanes:
                stack.enter_context(lane.session)
            _share_recorder([lane.session for lane in lanes])
            recorder, bar = lanes[0].session.recorder, lanes[0].session.bar
            wall0 = time.perf_counter()
            for sample in samples:
                if not isinstance(sample, ControlCommand) or not math.isfinite(sample.t_s):
                    finite = math.isfinite(sample.t_s)
                    if finite and isinstance(sample, GroundTruthSample):
                        truth_last = sample
                    for lane in lanes:
                        t0 = time.perf_counter()
                        if finite:
                            lane.session.step(sample)
                        else:  # refused with its reason, never queued
                            feed_sample(lane.estimator, sample, lane.session.stats, recorder)
                        lane.wall_s += time.perf_counter() - t0
                    continue
                bar.update(1)
                truth = truth_at.get(round(sample.t_s, 6), truth_last) if has_truth else None
                for lane in lanes:
                    t0 = time.perf_counter()
                    lane.session.deliver(sample.t_s)
                    if not has_truth or truth is not None:  # else nothing to evaluate against yet
                        est = estimate_at(lane.estimator, sample.t_s)
                        lane.session.trace.add(est, sample, truth)
                        if truth is not None and abs(truth.t_s - sample.t_s) < 1e-6:
                            recorder.log_estimate(lane.backend, est, truth)
                    lane.wall_s += time.perf_counter() - t0
            if len(lanes) == 1:  # one back-end: the whole loop, as a run's wall time
                lanes[0].wall_s = time.perf_counter() - wall0
            extra = {
                "replayed_from": str(run_dir),
                "vision_source": "frames"
                if images is not None
                else ("vision samples" if "vision" in in_log else "none"),
                "missing_streams": missing,
                "ground_truth": has_truth,
                "config_layers": layers.as_dict(),
                "noise_figures_from": noise_from,
                "replay_notes": layers.notes,
            }
            return [
                _finish(lane, run_dir, seed, extra, has_truth, "gps" in in_log) for lane in lanes
            ]
    finally:
        if images is not None:
            images.close()


def _vision_input(images, frontend, recorder: Callable[[], object], *, camera: bool):
    """A lane's camera frame / vision sample -> vision samples (graphnav.runtime.session.
    VisionInput); only the ``camera`` lane's front-end draws the camera view."""
    from graphnav.recording.null import NullRecorder

    quiet = NullRecorder()

    def vision_input(sample: CameraFrame | VisionSample):
        if isinstance(sample, VisionSample):
            return [(sample, 0.0)]
        if sample.index not in images:
            return []  # a frame whose image was not stored (save every N-th)
        frame = CameraFrame(sample.t_s, sample.index, images.get(sample.index))
        return [(run_frontend(frontend, recorder() if camera else quiet, frame)[0], 0.0)]

    return vision_input


def _share_recorder(sessions: Sequence[RunSession]) -> None:
    """Every session logs to the first one's recorder (one recording, one timeline);
    the others were opened without one. Truth and the current poses are logged once per
    time there (the recorder decimates by source), each back-end's estimate under its
    name."""
    for session in sessions[1:]:
        session.recorder, session.rec_on = sessions[0].recorder, sessions[0].rec_on


def _finish(
    lane: _Lane, run_dir: Path, seed: int, extra: dict, has_truth: bool, has_gps: bool
) -> dict:
    """Write one lane's run folder and metrics.json (its own loop wall time); ``extra``:
    the metrics.json entries every lane shares, its own calibration report added."""
    from graphnav.logs.runlog import copy_streams

    if has_truth:  # the replay's own copy of the ground truth for the output folder
        copy_streams(run_dir, lane.out_dir)
    if has_gps:  # GPS truth, for the evaluation
        copy_streams(run_dir, lane.out_dir, ("gps",))
    extra = {**extra, "calibration": calibration_report(lane.cfg, seed)}
    return lane.session.finish(
        lane.out_dir, lane.backend, seed, wall_s=lane.wall_s, extra=extra, has_truth=has_truth
    )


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
