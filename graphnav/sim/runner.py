"""``graphnav simulate``: drive the robot open loop with the [run] script, log the run.

The script is a list of (duration_s, v_mps, omega_radps) segments executed in order
from t = 0; when it ends before ``run.duration_s`` the robot either stops
(``run.after_script = "stop"``, the default: command (0, 0)) or holds the last
segment's command (``"hold"``). The world is advanced in steps of one camera period
(and at segment boundaries), so commands are logged once per segment change.

Outputs in DIR: the run log (:mod:`graphnav.logs.runlog`: meta.json, groundtruth.npz,
encoder.npz, gyro.npz, camera.npz or vision.npz, command.npz),
DIR/groundtruth.tum, DIR/camera_tilt.npz (diagnostics, not a runlog stream: the true
camera tilt of every camera tick, columns t_s, index (int64), roll_rad, pitch_rad;
see graphnav.sim.render.tilt), and with ``save_images_every = N > 0`` every N-th camera frame
in DIR/camera_images.zip (run-log schema version 2, :mod:`graphnav.logs.images`;
frames are only rendered then).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from graphnav.config import Config
from graphnav.config.sim import ScriptSegment
from graphnav.core.measurements import CameraFrame, ControlCommand
from graphnav.logs.runlog import RunLogWriter, write_npz
from graphnav.sim.calibration import calibration_report
from graphnav.sim.world import World

__all__ = [
    "command_at",
    "write_tilt_log",
    "simulate",
]


def command_at(
    script: tuple[ScriptSegment, ...], t_s: float, after_script: str = "stop"
) -> tuple[float, float, float]:
    """(v_mps, omega_radps, segment end time [s]) of the script at time t_s.

    After the script: (0, 0) for "stop", the last command for "hold"; end = inf.
    """
    start = 0.0
    for seg in script:
        end = start + seg.duration_s
        if t_s < end:
            return seg.v_mps, seg.omega_radps, end
        start = end
    if after_script == "hold" and script:
        return script[-1].v_mps, script[-1].omega_radps, math.inf
    return 0.0, 0.0, math.inf


def write_tilt_log(path: str | Path, tilt_log: list[tuple[int, float, float, float]]) -> None:
    """DIR/camera_tilt.npz from World.tilt_log: t_s, index (int64), roll_rad, pitch_rad."""
    rows = np.array([r[1:] for r in tilt_log], dtype=float).reshape(-1, 3)
    write_npz(
        path,
        {
            "t_s": rows[:, 0],
            "index": np.array([r[0] for r in tilt_log], dtype=np.int64),
            "roll_rad": rows[:, 1],
            "pitch_rad": rows[:, 2],
        },
    )


def simulate(
    cfg: Config,
    out_dir: str | Path,
    *,
    seed: int | None = None,
    save_images_every: int = 0,
    image_encoding: str = "png",
    progress: bool = True,
) -> Path:
    """Run the scripted drive for cfg.run.duration_s; write the run log to ``out_dir``.

    ``seed`` overrides cfg.run.seed. Returns the output directory.
    """
    if save_images_every < 0:
        raise ValueError(f"save_images_every: must be >= 0, got {save_images_every}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seed = cfg.run.seed if seed is None else int(seed)
    render = save_images_every > 0 and cfg.vision.mode == "real"
    world = World(cfg, seed, render=render)
    writer = RunLogWriter(cfg, seed)
    writer.open(out)  # incremental: a killed simulation leaves a partial log
    writer.add(world.truth())
    images = None
    if render:
        from graphnav.logs.images import ImageWriter

        images = ImageWriter(out, image_encoding, every=save_images_every)
    step = 1.0 / cfg.sensors.camera.rate_hz
    duration = cfg.run.duration_s
    bar = None
    if progress and duration >= 10.0:
        from tqdm import tqdm

        bar = tqdm(total=round(duration, 3), unit="sim s", file=sys.stderr, desc="simulate")
    last_cmd: tuple[float, float] | None = None
    k = 0  # next step boundary: k * step
    t = 0.0
    while t < duration:
        v, w, seg_end = command_at(cfg.run.script, t, cfg.run.after_script)
        if last_cmd != (v, w):
            writer.add(ControlCommand(t_s=t, v_mps=v, omega_radps=w))
            last_cmd = (v, w)
        while k * step <= t:
            k += 1
        t_next = min(k * step, seg_end, duration)
        for sample in world.advance(t_next, ControlCommand(t_s=t, v_mps=v, omega_radps=w)):
            if (
                images is not None
                and isinstance(sample, CameraFrame)
                and images.wants(sample.index)
            ):
                images.add(sample.index, sample.image)
            writer.add(sample)
        if bar is not None:
            bar.update(round(t_next, 3) - bar.n)
        t = t_next
    if bar is not None:
        bar.close()
    writer.extra["calibration"] = calibration_report(cfg, seed)  # truth and copy
    if images is not None:
        writer.extra["images"] = images.close()
    writer.write(out)  # also DIR/groundtruth.tum
    write_tilt_log(out / "camera_tilt.npz", world.tilt_log)
    return out
