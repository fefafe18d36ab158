"""What a closed-loop run and a replay open before they feed samples.

The output folder (:func:`prepare_out_dir`), the recorder (:func:`open_recorder`: a
:class:`graphnav.recording.null.NullRecorder` unless a recording is asked for, so rerun
is imported only then), the real vision front-end told the calibrated copy
(:func:`make_frontend`) and the progress bar (:func:`progress_bar`).
"""

from __future__ import annotations

from pathlib import Path

from graphnav.config import Config
from graphnav.core.errors import UserError
from graphnav.runtime.feed import estimate_at

__all__ = ["make_frontend", "open_recorder", "prepare_out_dir", "progress_bar"]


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


def open_recorder(path: Path | None, spawn: bool = False, app_id: str = "graphnav"):
    """A Rerun recorder writing ``path`` (and a viewer with ``spawn``), or, for None, a
    :class:`graphnav.recording.null.NullRecorder` (rerun is then not imported)."""
    if path is None:
        from graphnav.recording.null import NullRecorder

        return NullRecorder()
    from graphnav.recording.recorder import Recorder

    path.parent.mkdir(parents=True, exist_ok=True)
    return Recorder.create(path, spawn=spawn, app_id=app_id)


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


def progress_bar(total: int, desc: str, enabled: bool):
    """A bar on a terminal, a plain line per 10 % otherwise (graphnav/runtime/progress.py)."""
    from graphnav.runtime.progress import Progress

    return Progress(total, desc, enabled=enabled, unit="ticks", leave=False, step_pct=10.0)
