"""The core that the closed loop and the replay share: one step and one finish.

A :class:`RunSession` holds what a run feeds and collects while it drives one
estimator: the vision gate and revisit re-chaining, the vision delivery queue, the
recorder, the feed counters and the trace. :meth:`RunSession.step` takes the next
sample in time order, :meth:`RunSession.finish` writes the run folder and
metrics.json; entering its ``with`` block opens the recorder and the progress bar, and
leaving it closes them.
The timing model (when a vision sample reaches the estimator): docs/design/runtime.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from graphnav.config import Config
from graphnav.core.measurements import CameraFrame, Estimator, GroundTruthSample, VisionSample
from graphnav.runtime.delivery import VisionDelivery
from graphnav.runtime.feed import FeedStats, feed_sample, gate_vision, make_gate, make_rechain
from graphnav.runtime.output import Trace, write_outputs
from graphnav.runtime.path_metrics import path_points, scene_geometry
from graphnav.runtime.setup import open_recorder, progress_bar

__all__ = ["RunSession", "VisionInput", "run_frontend"]

_VISION_INPUTS = (CameraFrame, VisionSample)

#: What becomes of a camera frame or an ideal vision sample before delivery: the
#: vision samples to queue, each with its processing time [s] (added to its delay).
VisionInput = Callable[[CameraFrame | VisionSample], Iterable[tuple[VisionSample, float]]]


def run_frontend(frontend, recorder, frame: CameraFrame) -> tuple[VisionSample, float]:
    """The front-end's vision sample of ``frame`` and its wall time [s]; the camera
    view (image, tracked points, ROIs, chain event) goes to the recorder."""
    t0 = time.perf_counter()
    vs = frontend.process(frame)
    wall_s = time.perf_counter() - t0
    if getattr(recorder, "enabled", False):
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
    return vs, wall_s


class RunSession:
    """One run's estimator input and outputs.

    Args:
        cfg: the run's config (``[estimator.gate]``, ``rechain_at_revisits``, outputs).
        estimator: the back-end fed.
        vision_input: camera frame or ideal vision sample -> vision samples to queue.
        path, scene: the path followed and its context (control/factory.py).
        latency_s: vision processing latency [s] of the delivery queue.
        recorded_delivery: stamp -> delivery time [s] of a replayed log; a sample
            absent from it is never delivered (None: every sample, after ``latency_s``).
        clamp: closed loop: a sample stamped after the time it is delivered at is
            refused before the estimator (graphnav.runtime.feed.feed_sample).
        on_outcome: told whether each fed sensor or vision sample was accepted
            (the safe stop's rejection count); ground truth is not counted.
        real_vision: the camera view logs chain events (else the event log does).
        rerun_path, spawn, app_id: the recording (graphnav.runtime.setup.open_recorder).
        ticks, desc, progress: the progress bar (control ticks).
    """

    def __init__(
        self,
        cfg: Config,
        estimator: Estimator,
        vision_input: VisionInput,
        *,
        path,
        scene,
        latency_s: float = 0.0,
        recorded_delivery: dict[float, float] | None = None,
        clamp: bool = False,
        on_outcome: Callable[[bool], None] | None = None,
        real_vision: bool = False,
        rerun_path: Path | None = None,
        spawn: bool = False,
        app_id: str = "graphnav",
        ticks: int = 0,
        desc: str = "",
        progress: bool = False,
    ) -> None:
        self.cfg = cfg
        self.estimator = estimator
        self.vision_input = vision_input
        self.path = path
        self.scene = scene
        self.gate = make_gate(cfg)
        self.rechain = make_rechain(cfg)
        self.recorded_delivery = recorded_delivery
        self.clamp = clamp
        self.on_outcome = on_outcome
        self.real_vision = real_vision
        self.stats = FeedStats(rechain=self.rechain)
        self.delivery = self.stats.delivery = VisionDelivery(latency_s)
        self.trace = Trace()
        self._recording = (rerun_path, spawn, app_id)
        self._bar_args = (ticks, desc, progress)
        # ground truth is fed only to a back-end that reads it (the oracle)
        self._wants_truth = bool(getattr(estimator, "wants_truth", False))
        self.recorder = None
        self.rec_on = False  # recording on: the per-tick recorder work is done at all
        self.bar = None

    def __enter__(self) -> RunSession:
        """Open the recorder (with the map and the path) and the progress bar."""
        rerun_path, spawn, app_id = self._recording
        self.recorder = open_recorder(rerun_path, spawn, app_id=app_id)
        try:
            self.recorder.log_map(*scene_geometry(self.scene))
            self.recorder.log_path(path_points(self.path))
            self.bar = progress_bar(*self._bar_args)
        except BaseException:
            self.recorder.close()
            raise
        self.rec_on = bool(getattr(self.recorder, "enabled", False))
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.close()
        self.recorder.close()

    def _outcome(self, accepted: bool) -> None:
        if self.on_outcome is not None:
            self.on_outcome(accepted)

    def deliver(self, now_s: float) -> None:
        """Feed the vision samples due by ``now_s`` [s], each gated against the estimate
        it meets (graphnav/runtime/vision_gate.py) and re-chained at revisits."""
        if not self.delivery.pending(now_s):
            return
        for vs in self.delivery.due(now_s):
            ok = feed_sample(
                self.estimator,
                gate_vision(self.gate, self.estimator, self.rechain.apply(vs)),
                self.stats,
                self.recorder,
                log_chain_events=not self.real_vision,
                t_max_s=now_s if self.clamp else None,
            )
            self._outcome(ok)

    def push(self, vs: VisionSample, processing_s: float = 0.0, t_now_s: float = math.inf) -> None:
        """Queue a vision sample for delivery. Closed loop: a sample stamped after the
        control tick ``t_now_s`` it arrives at (a clock running ahead), or with a
        non-finite stamp, is refused and counted now, not queued for a time that never
        comes. Replay: at its recorded delivery time when the log has them."""
        if self.clamp and not (vs.t_s <= t_now_s + 1e-9):
            self._outcome(
                feed_sample(self.estimator, vs, self.stats, self.recorder, t_max_s=t_now_s)
            )
            return
        if self.recorded_delivery is None:
            self.delivery.push(vs, processing_s)
        elif (t_d := self.recorded_delivery.get(vs.t_s)) is not None:
            self.delivery.push(vs, t_deliver_s=t_d)

    def step(self, sample, t_now_s: float = math.inf) -> None:
        """Take the next sample (time order). The vision samples due by its stamp (never
        past ``t_now_s``, the control tick) are fed first; a camera frame or an ideal
        vision sample goes through ``vision_input`` into the delivery queue; ground truth
        is recorded (and fed: the oracle reads it); any other sample is fed."""
        t_s = min(sample.t_s, t_now_s)
        self.deliver(t_s)
        if isinstance(sample, _VISION_INPUTS):
            for vs, processing_s in self.vision_input(sample):
                self.push(vs, processing_s, t_now_s)
            self.deliver(t_s)
        elif isinstance(sample, GroundTruthSample):
            if self.rec_on:
                self.recorder.log_truth(sample.t_s, sample.x_m, sample.y_m, sample.theta_rad)
            if self._wants_truth:
                feed_sample(self.estimator, sample, self.stats, self.recorder)
        else:
            self._outcome(
                feed_sample(
                    self.estimator,
                    sample,
                    self.stats,
                    self.recorder,
                    t_max_s=t_now_s if self.clamp else None,
                )
            )

    def finish(
        self,
        out_dir: Path,
        backend: str,
        seed: int,
        *,
        wall_s: float,
        extra: dict | None = None,
        has_truth: bool = True,
    ) -> dict:
        """Write the run folder's outputs and metrics.json (graphnav/runtime/output.py)."""
        return write_outputs(
            self.cfg,
            out_dir,
            backend,
            seed,
            self.estimator,
            self.trace,
            self.stats,
            scene_path=self.path,
            wall_s=wall_s,
            scene=self.scene,
            extra=extra,
            has_truth=has_truth,
        )
