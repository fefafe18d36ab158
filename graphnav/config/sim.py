"""Config sections of the simulated lab: [run], [world], [robot], [sensors.*].

Defaults model the paper's hardware (docs/design/paper_errata.md "Hardware the
defaults model"): a Pioneer 3-DX, a consumer MEMS yaw gyro (Wiimote MotionPlus class),
a 640x480 mvBlueFOX-class camera looking up at a ceiling d* = 2.22 m above it (the
paper's first depth experiment). The noise figures are the simulator's truth and, by
default, what the estimators are told: they read these same sections.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from graphnav.config.fieldmeta import meta

__all__ = [
    "CalibrationParams",
    "CalibrationValues",
    "CameraParams",
    "EncoderParams",
    "GroundTruthParams",
    "GyroParams",
    "Patch",
    "ReliefPatch",
    "RobotParams",
    "RunParams",
    "ScriptSegment",
    "StreamTiming",
    "WorldParams",
]


@dataclass(frozen=True)
class ScriptSegment:
    """One segment of the scripted drive of the ``simulate`` command."""

    duration_s: float = field(default=1.0, metadata=meta("s", "duration of the segment", gt=0.0))
    v_mps: float = field(default=0.0, metadata=meta("m/s", "commanded forward speed"))
    omega_radps: float = field(default=0.0, metadata=meta("rad/s", "commanded yaw rate"))


def _default_script() -> tuple[ScriptSegment, ...]:
    # 60 s at 0.15 m/s (the paper's speed class): straight, gentle arcs, straight.
    return (
        ScriptSegment(2.0, 0.0, 0.0),
        ScriptSegment(14.0, 0.15, 0.0),
        ScriptSegment(14.0, 0.15, 0.12),
        ScriptSegment(14.0, 0.15, -0.12),
        ScriptSegment(16.0, 0.15, 0.05),
    )


@dataclass(frozen=True)
class RunParams:
    duration_s: float = field(
        default=60.0,
        metadata=meta(
            "s", "simulated time of `graphnav simulate`'s drive; the closed loop ignores it", gt=0.0
        ),
    )
    seed: int = field(
        default=0,
        metadata=meta(
            "dimensionless",
            "master seed: every noise stream derives from (seed, stream name)",
            ge=0,
        ),
    )
    script: tuple[ScriptSegment, ...] = field(
        default_factory=_default_script,
        metadata=meta(
            "dimensionless",
            "scripted drive of `graphnav simulate` (duration_s, v_mps, omega_radps)",
        ),
    )
    # What the ``simulate`` command does once the script is exhausted before duration_s:
    # "stop" commands (0, 0); "hold" keeps the last segment's command.
    after_script: Literal["stop", "hold"] = field(
        default="stop",
        metadata=meta(
            "dimensionless",
            '`simulate` after the script: "stop" commands (0, 0), "hold" the last segment',
        ),
    )
    # Closed loop (`graphnav run`, `compare`): stop at the end of the path, or after
    # this many simulated seconds if > 0. 0 = until the path is done (with a safety
    # budget of 1.5x the nominal time + 30 s).
    closed_loop_max_s: float = field(
        default=0.0,
        metadata=meta(
            "s", "closed loop: stop after this simulated time; 0 = at the end of the path", ge=0.0
        ),
    )


@dataclass(frozen=True)
class Patch:
    """An axis-aligned texture-less rectangle of ceiling, world frame [m]."""

    x_min_m: float = field(
        default=0.0, metadata=meta("m", "smallest x of the rectangle, world frame")
    )
    y_min_m: float = field(
        default=0.0, metadata=meta("m", "smallest y of the rectangle, world frame")
    )
    x_max_m: float = field(
        default=1.0, metadata=meta("m", "largest x of the rectangle, world frame")
    )
    y_max_m: float = field(
        default=1.0, metadata=meta("m", "largest y of the rectangle, world frame")
    )

    def __post_init__(self) -> None:
        if not (self.x_max_m > self.x_min_m and self.y_max_m > self.y_min_m):
            raise ValueError("x_max_m/y_max_m: must exceed x_min_m/y_min_m")


@dataclass(frozen=True)
class ReliefPatch:
    """A ceiling patch on its own plane (sim/render/relief.py), world frame [m].

    ``dz_m``: height of the patch's plane above the ceiling plane Z_world = d*; > 0 a
    recessed patch (light troffer, vent), < 0 one hanging below (fixture, tegular tile
    face). ``kind``: "texture" (the ceiling texture itself, displaced to the patch's
    plane), "light" (a bright panel that saturates the sensor), "vent" (a slotted
    grille), "fixture" (a plain housing with a dark rim).
    """

    x_min_m: float = field(default=0.0, metadata=meta("m", "smallest x of the patch, world frame"))
    y_min_m: float = field(default=0.0, metadata=meta("m", "smallest y of the patch, world frame"))
    x_max_m: float = field(default=0.6, metadata=meta("m", "largest x of the patch, world frame"))
    y_max_m: float = field(default=0.6, metadata=meta("m", "largest y of the patch, world frame"))
    dz_m: float = field(
        default=0.0,
        metadata=meta(
            "m",
            "height of the patch's plane above the ceiling (> 0 recessed, < 0 hanging)",
            ge=-0.5,
            le=0.5,
        ),
    )
    kind: Literal["texture", "light", "vent", "fixture"] = field(
        default="texture",
        metadata=meta(
            "dimensionless",
            "what the patch is: ceiling texture, light panel, vent grille or fixture",
        ),
    )

    def __post_init__(self) -> None:
        if not (self.x_max_m > self.x_min_m and self.y_max_m > self.y_min_m):
            raise ValueError("x_max_m/y_max_m: must exceed x_min_m/y_min_m")


@dataclass(frozen=True)
class WorldParams:
    d_star_m: float = field(
        default=2.22, metadata=meta("m", "true ceiling distance d* above the camera", gt=0.0)
    )
    # "tiles": 600 mm acoustic tiles on a T-bar grid (sim/render/tiles.py).
    texture: Literal["procedural", "image", "tiles"] = field(
        default="procedural",
        metadata=meta(
            "dimensionless",
            "ceiling texture: procedural shapes, an image file or 600 mm acoustic tiles",
        ),
    )
    texture_seed: int = field(
        default=7,
        metadata=meta(
            "dimensionless",
            "seed of the procedural or tiled ceiling and of the random relief patches",
            ge=0,
        ),
    )
    texture_image: str = field(
        default="",
        metadata=meta(
            "dimensionless", 'image file for texture = "image" (path relative to the config file)'
        ),
    )  # path (relative to the config file) for texture = "image"
    texture_size_m: float = field(
        default=24.0, metadata=meta("m", "side of the (tiled) texture square", gt=0.0)
    )
    metres_per_texel: float = field(
        default=0.004, metadata=meta("m/texel", "texture resolution", gt=0.0)
    )
    textureless_patches: tuple[Patch, ...] = field(
        default=(),
        metadata=meta(
            "m", "texture-less rectangles of ceiling (x_min_m, y_min_m, x_max_m, y_max_m)"
        ),
    )
    # Camera covered (lens occluded) during these [t_start_s, t_end_s] windows: real
    # vision sees black frames, ideal vision reports invalid samples ("camera blackout").
    camera_blackouts_s: tuple[tuple[float, float], ...] = field(
        default=(),
        metadata=meta(
            "s", "[t_start_s, t_end_s] windows in which the lens is covered (black frames)"
        ),
    )
    # texture = "tiles": tile pitch [m] (sim/render/tiles.py; metric lay-in module).
    tile_size_m: float = field(
        default=0.6, metadata=meta("m", 'tile pitch for texture = "tiles"', gt=0.0)
    )
    # Relief (sim/render/relief.py): patches on their own planes, rendered with their
    # own maps and composited. Explicit list, plus relief_random_count patches placed
    # from the stream ("camera.relief", world.texture_seed) in a square of side
    # relief_area_m centred on the world origin. Defaults: none (one flat plane).
    relief_patches: tuple[ReliefPatch, ...] = field(
        default=(),
        metadata=meta("m", "explicit ceiling patches on their own planes (sim/render/relief.py)"),
    )
    relief_random_count: int = field(
        default=0,
        metadata=meta(
            "dimensionless",
            "number of relief patches placed at random (stream camera.relief, texture_seed)",
            ge=0,
            le=10000,
        ),
    )
    relief_area_m: float = field(
        default=12.0,
        metadata=meta(
            "m", "side of the square about the origin that holds the random relief patches", gt=0.0
        ),
    )


@dataclass(frozen=True)
class RobotParams:
    # Pioneer 3-DX: 195 mm wheels, 381 mm track (spec sheet figures).
    wheel_radius_m: float = field(
        default=0.0975, metadata=meta("m", "nominal wheel radius (spec sheet)", gt=0.0)
    )
    axle_track_m: float = field(
        default=0.381,
        metadata=meta("m", "nominal axle track (distance between the wheels)", gt=0.0),
    )
    radius_m: float = field(
        default=0.26, metadata=meta("m", "footprint radius (clearance to walls of a map)", gt=0.0)
    )
    v_max_mps: float = field(
        default=0.75, metadata=meta("m/s", "commanded forward speed is clipped to +- this", gt=0.0)
    )
    omega_max_radps: float = field(
        default=1.5, metadata=meta("rad/s", "commanded yaw rate is clipped to +- this", gt=0.0)
    )
    # Actuation noise: white noise on the executed (v, omega), std per control tick.
    actuation_v_std_mps: float = field(
        default=0.003,
        metadata=meta("m/s", "std of the white noise on the executed forward speed", ge=0.0),
    )
    actuation_omega_std_radps: float = field(
        default=0.005,
        metadata=meta("rad/s", "std of the white noise on the executed yaw rate", ge=0.0),
    )
    integration_rate_hz: float = field(
        default=400.0,
        metadata=meta("Hz", "rate of the simulator's exact constant-twist integration", ge=200.0),
    )
    # The actuation noise is held for 1 / actuation_noise_rate_hz (a fixed time grid,
    # so it does not depend on when the controller calls the simulator).
    actuation_noise_rate_hz: float = field(
        default=30.0,
        metadata=meta(
            "Hz", "the actuation noise is redrawn at this rate and held in between", gt=0.0
        ),
    )


@dataclass(frozen=True)
class StreamTiming:
    """Timing of a sensor stream, the same keys in [sensors.encoder], [sensors.gyro] and
    [sensors.camera].

    ``jitter_std_s``: white jitter of the sample times [s]; ``dropout_prob``: the
    probability that a sample is lost. Timestamp error (sim/stamps.py): the
    host stamps a sample late by ``time_offset_s`` + N(0, ``stamp_jitter_std_s``^2)
    after its true time (the delay clipped at 0 and to +-0.25 / rate_hz about the
    offset); only the stamp moves, not the measurement. 0 = stamped at the true time;
    realistic figures: lab_realistic.toml.
    """

    jitter_std_s: float = field(
        default=0.0, metadata=meta("s", "std of the white jitter of the true sample times", ge=0.0)
    )
    dropout_prob: float = field(
        default=0.0,
        metadata=meta("dimensionless", "probability that a sample is lost", ge=0.0, lt=1.0),
    )
    time_offset_s: float = field(
        default=0.0,
        metadata=meta(
            "s",
            "delay of the host stamp after the true sample time, before stamp jitter",
            ge=0.0,
            le=1.0,
        ),
    )
    stamp_jitter_std_s: float = field(
        default=0.0, metadata=meta("s", "std of the stamp delay about time_offset_s", ge=0.0)
    )


@dataclass(frozen=True)
class EncoderParams(StreamTiming):
    rate_hz: float = field(default=50.0, metadata=meta("Hz", "encoder sample rate", gt=0.0))
    # P3-DX: 500-tick encoders behind a 38.3:1 gearbox -> 19150 ticks per wheel rev.
    ticks_per_rev: int = field(
        default=19150, metadata=meta("dimensionless", "encoder ticks per wheel revolution", gt=0)
    )
    # Per-wheel slip: multiplicative white noise on each wheel's travel.
    slip_std: float = field(
        default=0.01,
        metadata=meta(
            "dimensionless", "std of the multiplicative white slip on each wheel's travel", ge=0.0
        ),
    )
    # Systematic calibration error: true wheel radius = nominal * (1 + error). Unequal
    # wheel diameters of a few tenths of a percent are typical (Borenstein's UMBmark);
    # they make odometry drift in heading, which vision must correct.
    wheel_radius_error_left: float = field(
        default=0.0025,
        metadata=meta(
            "dimensionless", "true left wheel radius = nominal x (1 + this)", gt=-0.5, lt=0.5
        ),
    )
    wheel_radius_error_right: float = field(
        default=-0.0025,
        metadata=meta(
            "dimensionless", "true right wheel radius = nominal x (1 + this)", gt=-0.5, lt=0.5
        ),
    )
    # True axle track = robot.axle_track_m * (1 + axle_track_error) (UMBmark's E_b - 1:
    # the effective track of a tyre with a finite contact patch is not the nominal one).
    # It sets the wheel speeds of the true motion; 0 = the nominal track is exact.
    axle_track_error: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless", "true axle track = robot.axle_track_m x (1 + this)", gt=-0.5, lt=0.5
        ),
    )
    # Slip bursts (floor joints, carpet edges, door sills): a burst starts with
    # probability slip_burst_rate_per_m * (travel of the wheel pair centre in the tick)
    # at each encoder tick, lasts slip_burst_duration_s and scales ONE wheel's measured
    # travel by (1 + slip_burst_std * n), n ~ N(0, 1) drawn once per burst; the wheel is
    # left/right with probability 1/2. Stream "encoder.slip_burst" (3 draws per tick),
    # so it leaves every other stream unchanged. 0 = off.
    slip_burst_rate_per_m: float = field(
        default=0.0,
        metadata=meta("1/m", "slip bursts started per metre travelled; 0 = off", ge=0.0),
    )
    slip_burst_duration_s: float = field(
        default=0.2, metadata=meta("s", "duration of a slip burst", gt=0.0)
    )
    slip_burst_std: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless",
            "std of the relative error a burst puts on one wheel's travel",
            ge=0.0,
            lt=0.5,
        ),
    )
    # (16): encoder std = delta * dt * (|omega_w| + |v_w|) + floor (erratum 7), read by
    # both back-ends; the paper gives no figures. v: the fit of
    # experiments/calibrate_noise.py, rounded up; omega deliberately weaker than its
    # fit (its error has a constant part no white-noise std represents), so that the
    # vision omega and the gyro set the heading rate. The fits and why:
    # docs/results/estimators.md "Encoder noise figures".
    delta_v: float = field(
        default=0.1,
        metadata=meta(
            "1/s", "(16) coefficient of the v std: delta dt (|omega_w| + |v_w|) + floor", ge=0.0
        ),
    )
    delta_omega: float = field(
        default=4.0,
        metadata=meta(
            "1/s", "(16) coefficient of the omega std: delta dt (|omega_w| + |v_w|) + floor", ge=0.0
        ),
    )
    v_std_floor_mps: float = field(
        default=0.001, metadata=meta("m/s", "floor of the encoder v std (erratum 7)", gt=0.0)
    )
    omega_std_floor_radps: float = field(
        default=0.004, metadata=meta("rad/s", "floor of the encoder omega std (erratum 7)", gt=0.0)
    )


@dataclass(frozen=True)
class GyroParams(StreamTiming):
    rate_hz: float = field(default=100.0, metadata=meta("Hz", "gyro sample rate", gt=0.0))
    # Consumer MEMS (Wiimote MotionPlus class): ~0.2 deg/s/sqrt(Hz) rate noise.
    noise_density_radps_sqrthz: float = field(
        default=0.0035, metadata=meta("rad/s/sqrt(Hz)", "white rate noise density", ge=0.0)
    )
    # Initial bias 0.5 deg/s = 0.008727 rad/s (a consumer MEMS part's turn-on bias).
    bias_initial_radps: float = field(
        default=0.008727, metadata=meta("rad/s", "true gyro bias at t = 0")
    )
    bias_rw_density_radps_sqrts: float = field(
        default=0.0002, metadata=meta("rad/s/sqrt(s)", "true bias random-walk density", ge=0.0)
    )
    # True scale-factor error: omega_g = (1 + scale_factor_error) omega + b + n. 0 = exact.
    scale_factor_error: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless", "true scale error: omega_g = (1 + this) omega + b + n", gt=-0.5, lt=0.5
        ),
    )
    # Output quantisation step (one LSB) [rad/s]: the reading is rounded to a multiple.
    # 0 = continuous output.
    quantisation_lsb_radps: float = field(
        default=0.0,
        metadata=meta("rad/s", "output quantisation step (one LSB); 0 = continuous", ge=0.0),
    )


@dataclass(frozen=True)
class CameraParams(StreamTiming):
    rate_hz: float = field(default=30.0, metadata=meta("Hz", "camera frame rate", gt=0.0))
    width_px: int = field(default=640, metadata=meta("px", "image width", gt=0))
    height_px: int = field(default=480, metadata=meta("px", "image height", gt=0))
    fx_px: float = field(default=500.0, metadata=meta("px", "true focal length along x", gt=0.0))
    fy_px: float = field(default=500.0, metadata=meta("px", "true focal length along y", gt=0.0))
    cx_px: float = field(default=319.5, metadata=meta("px", "true principal point x"))
    cy_px: float = field(default=239.5, metadata=meta("px", "true principal point y"))
    pixel_noise_std: float = field(
        default=1.5, metadata=meta("grey level", "std of the white pixel noise", ge=0.0)
    )
    blur_sigma_px: float = field(
        default=0.6, metadata=meta("px", "std of the Gaussian optics blur", ge=0.0)
    )
    supersample: int = field(
        default=2,
        metadata=meta("dimensionless", 'render factor for antialias = "supersample"', ge=1, le=4),
    )
    # Anti-aliasing (sim/render/camera.py): "prefilter" samples a pre-filtered texture
    # once per pixel (pixel-aperture Gaussian, the cheaper one); "supersample" renders at
    # `supersample` x the resolution and shrinks with INTER_AREA (the code path of the
    # golden regression test, tests/sim/test_golden_regression.py).
    antialias: Literal["prefilter", "supersample"] = field(
        default="prefilter",
        metadata=meta(
            "dimensionless",
            'anti-aliasing: a pre-filtered texture ("prefilter") or supersampled rendering',
        ),
    )
    # Spacing [px] of the coarse grid on which the pixel -> texel maps are computed
    # exactly before bilinear upsampling (distortion, rolling shutter, relief, blur);
    # 8 px: upsampling error < 0.06 px with the lab_realistic lens (16 px: 0.21 px).
    map_grid_px: int = field(
        default=8,
        metadata=meta(
            "px",
            "spacing of the coarse grid of exact pixel -> texel maps before upsampling",
            ge=2,
            le=64,
        ),
    )
    # TRUE lens distortion, OpenCV radial-tangential model (sim/render/lens.py); 0 = none.
    distortion_k1: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless", "true radial distortion k1 (OpenCV model); 0 = none", ge=-1.0, le=1.0
        ),
    )
    distortion_k2: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless", "true radial distortion k2 (OpenCV model); 0 = none", ge=-1.0, le=1.0
        ),
    )
    distortion_p1: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless",
            "true tangential distortion p1 (OpenCV model); 0 = none",
            ge=-0.1,
            le=0.1,
        ),
    )
    distortion_p2: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless",
            "true tangential distortion p2 (OpenCV model); 0 = none",
            ge=-0.1,
            le=0.1,
        ),
    )
    distortion_k3: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless", "true radial distortion k3 (OpenCV model); 0 = none", ge=-1.0, le=1.0
        ),
    )
    # TRUE mount yaw about the optical axis [rad] and lever arm: camera centre in the
    # robot frame relative to the rotation centre [m] (sim/render/camera.py). 0 = none.
    mount_yaw_rad: float = field(
        default=0.0, metadata=meta("rad", "true mount yaw about the optical axis", ge=-0.5, le=0.5)
    )
    lever_arm_x_m: float = field(
        default=0.0,
        metadata=meta(
            "m",
            "true camera centre x in the robot frame, from the rotation centre",
            ge=-1.0,
            le=1.0,
        ),
    )
    lever_arm_y_m: float = field(
        default=0.0,
        metadata=meta(
            "m",
            "true camera centre y in the robot frame, from the rotation centre",
            ge=-1.0,
            le=1.0,
        ),
    )
    # Rolling shutter readout [s] (0 = global shutter) and exposure [s] (motion blur,
    # 0 = instantaneous); timing convention in sim/render/camera.py.
    readout_time_s: float = field(
        default=0.0,
        metadata=meta("s", "rolling-shutter readout time; 0 = global shutter", ge=0.0, le=0.2),
    )
    exposure_time_s: float = field(
        default=0.0,
        metadata=meta("s", "exposure time (motion blur); 0 = instantaneous", ge=0.0, le=0.1),
    )
    # Motion blur (sim/render/camera.py): "fold" renders one image at the middle of the
    # exposure and folds the blur along the image motion into the optics filter, or
    # renders "exact" when the RMS image motion over the exposure exceeds
    # fold_max_blur_px; "exact" (the reference) renders every sub-exposure with its
    # own remap; "warp" renders the first and warps it by the fitted affine image motion
    # to each later one (map path only); "mid" renders one image at the middle of the
    # exposure (no motion blur). 1.3x the frames/s of "exact" at 0.15 m/s:
    # docs/results/simulator.md "Renderer speed" (experiments/render_ab.py).
    motion_blur: Literal["fold", "exact", "warp", "mid"] = field(
        default="fold",
        metadata=meta(
            "dimensionless",
            "how motion blur is rendered: fold, exact (the reference), warp, or mid (none)",
        ),
    )
    # "fold" against "exact" by RMS motion (noise-free frames): >= 47.4 dB on
    # lab_realistic and >= 47.9 dB on the exposure-only camera up to 1.0 px, 44.7 dB at
    # 1.125-1.25 px, below the 45 dB rule (docs/results/simulator.md "Fold threshold",
    # experiments/motion_blur_psnr.py --by-blur)
    fold_max_blur_px: float = field(
        default=1.0,
        metadata=meta(
            "px",
            'motion_blur = "fold": RMS image motion above which a frame is rendered exactly',
            ge=0.0,
        ),
    )
    # Photometry (sim/render/photometry.py), all off by default: vignetting as a
    # fraction of the cos^4 law; lamp flicker frequency [Hz] (2 x mains) and depth
    # (percent flicker / 100); auto-exposure target mean grey (0 = fixed gain), its
    # gain step [dB] and the largest gain either way [x].
    vignetting: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless", "vignetting as a fraction of the cos^4 law; 0 = off", ge=0.0, le=1.0
        ),
    )
    flicker_hz: float = field(
        default=0.0, metadata=meta("Hz", "lamp flicker frequency (2 x mains); 0 = off", ge=0.0)
    )
    flicker_depth: float = field(
        default=0.0,
        metadata=meta("dimensionless", "flicker depth (percent flicker / 100)", ge=0.0, le=1.0),
    )
    ae_target_grey: float = field(
        default=0.0,
        metadata=meta(
            "grey level", "auto-exposure target mean grey; 0 = fixed gain", ge=0.0, le=255.0
        ),
    )
    ae_step_db: float = field(
        default=0.5, metadata=meta("dB", "auto-exposure gain step", gt=0.0, le=12.0)
    )
    ae_gain_max: float = field(
        default=4.0,
        metadata=meta(
            "dimensionless", "largest auto-exposure gain factor either way", ge=1.0, le=64.0
        ),
    )
    # true: per-frame pixel noise is a random window of a (2H, 2W) bank of white
    # Gaussian noise drawn once from the camera's Generator; false: fresh noise every
    # frame (slower; docs/results/simulator.md).
    pixel_noise_bank: bool = field(
        default=True,
        metadata=meta(
            "dimensionless",
            "pixel noise as a window of a noise bank drawn once; false = fresh noise",
        ),
    )
    # Camera tilt (sim/render/tilt.py): the real camera is not exactly level (roll
    # about robot x, pitch about robot y, in the robot frame). Neither figure is in
    # the paper (it gives no mounting figures); both are engineering estimates.
    # Fixed mounting misalignment between chassis and camera: a bracket aligned by eye
    # is good to ~0.5 deg (0.0087 rad), the default on both axes. The front-end assumes
    # the ceiling normal along the camera axis, so a constant tilt biases heading per
    # metre driven; this is what brings the simulated vision drift to the order of the
    # paper's (Table I: 0.69 % of distance). Set both to 0 for a perfectly level camera.
    mount_roll_rad: float = field(
        default=0.0087,
        metadata=meta("rad", "true fixed camera roll about robot x", ge=-0.2, le=0.2),
    )
    mount_pitch_rad: float = field(
        default=0.0087,
        metadata=meta("rad", "true fixed camera pitch about robot y", ge=-0.2, le=0.2),
    )
    # Chassis rocking on an uneven floor: roll and pitch are independent first-order
    # Gauss-Markov processes (std tilt_std_rad, correlation time tilt_tau_s, exact
    # discretisation, stationary start), one sample per camera tick from the stream
    # "camera.tilt". Default 0.0035 rad = 0.2 deg RMS: a rigid Pioneer 3-DX (two
    # wheels + caster, no suspension) on a lab floor with ~1 mm unevenness over its
    # ~0.4 m track/wheelbase (1/400 rad = 0.14 deg) plus caster shimmy. tau 0.5 s:
    # floor features of ~0.1 m passed at the paper's 0.15 m/s. 0 = level chassis.
    tilt_std_rad: float = field(
        default=0.0035,
        metadata=meta(
            "rad",
            "std of the chassis rocking in roll and pitch (Gauss-Markov); 0 = level",
            ge=0.0,
            le=0.1,
        ),
    )
    tilt_tau_s: float = field(
        default=0.5, metadata=meta("s", "correlation time of the chassis rocking", gt=0.0)
    )


@dataclass(frozen=True)
class GroundTruthParams:
    rate_hz: float = field(default=100.0, metadata=meta("Hz", "ground-truth sample rate", gt=0.0))


@dataclass(frozen=True)
class CalibrationValues:
    """[calibration.value]: explicit calibrated values (what the estimators are told),
    overriding the drawn ones; unset (None) = drawn from the truth and the std."""

    fx_px: float | None = field(
        default=None,
        metadata=meta("px", "calibrated focal length x; unset = drawn (base + [calibration] std)"),
    )
    fy_px: float | None = field(
        default=None,
        metadata=meta("px", "calibrated focal length y; unset = drawn (base + [calibration] std)"),
    )
    cx_px: float | None = field(
        default=None,
        metadata=meta(
            "px", "calibrated principal point x; unset = drawn (base + [calibration] std)"
        ),
    )
    cy_px: float | None = field(
        default=None,
        metadata=meta(
            "px", "calibrated principal point y; unset = drawn (base + [calibration] std)"
        ),
    )
    distortion_k1: float | None = field(
        default=None,
        metadata=meta(
            "dimensionless", "calibrated distortion k1; unset = drawn (base + [calibration] std)"
        ),
    )
    distortion_k2: float | None = field(
        default=None,
        metadata=meta(
            "dimensionless", "calibrated distortion k2; unset = drawn (base + [calibration] std)"
        ),
    )
    distortion_p1: float | None = field(
        default=None,
        metadata=meta(
            "dimensionless", "calibrated distortion p1; unset = drawn (base + [calibration] std)"
        ),
    )
    distortion_p2: float | None = field(
        default=None,
        metadata=meta(
            "dimensionless", "calibrated distortion p2; unset = drawn (base + [calibration] std)"
        ),
    )
    distortion_k3: float | None = field(
        default=None,
        metadata=meta(
            "dimensionless", "calibrated distortion k3; unset = drawn (base + [calibration] std)"
        ),
    )
    mount_roll_rad: float | None = field(
        default=None,
        metadata=meta(
            "rad", "calibrated camera mount roll; unset = drawn (base + [calibration] std)"
        ),
    )
    mount_pitch_rad: float | None = field(
        default=None,
        metadata=meta(
            "rad", "calibrated camera mount pitch; unset = drawn (base + [calibration] std)"
        ),
    )
    mount_yaw_rad: float | None = field(
        default=None,
        metadata=meta(
            "rad", "calibrated camera mount yaw; unset = drawn (base + [calibration] std)"
        ),
    )
    lever_arm_x_m: float | None = field(
        default=None,
        metadata=meta(
            "m", "calibrated camera lever arm x; unset = drawn (base + [calibration] std)"
        ),
    )
    lever_arm_y_m: float | None = field(
        default=None,
        metadata=meta(
            "m", "calibrated camera lever arm y; unset = drawn (base + [calibration] std)"
        ),
    )
    wheel_radius_left_m: float | None = field(
        default=None,
        metadata=meta(
            "m", "calibrated left wheel radius; unset = drawn (base + [calibration] std)"
        ),
    )
    wheel_radius_right_m: float | None = field(
        default=None,
        metadata=meta(
            "m", "calibrated right wheel radius; unset = drawn (base + [calibration] std)"
        ),
    )
    axle_track_m: float | None = field(
        default=None,
        metadata=meta("m", "calibrated axle track; unset = drawn (base + [calibration] std)"),
    )
    gyro_scale: float | None = field(
        default=None,
        metadata=meta(
            "dimensionless",
            "calibrated gyro scale factor; unset = drawn (base + [calibration] std)",
        ),
    )
    d_star_m: float | None = field(
        default=None,
        metadata=meta("m", "calibrated ceiling depth d*; unset = drawn (base + [calibration] std)"),
    )
    camera_time_offset_s: float | None = field(
        default=None,
        metadata=meta(
            "s", "calibrated camera stamp offset; unset = drawn (base + [calibration] std)"
        ),
    )
    encoder_time_offset_s: float | None = field(
        default=None,
        metadata=meta(
            "s", "calibrated encoder stamp offset; unset = drawn (base + [calibration] std)"
        ),
    )
    gyro_time_offset_s: float | None = field(
        default=None,
        metadata=meta(
            "s", "calibrated gyro stamp offset; unset = drawn (base + [calibration] std)"
        ),
    )


@dataclass(frozen=True)
class CalibrationParams:
    """[calibration]: how far the estimators' calibrated copy is from the truth.

    Each parameter p is told to the front-end and the estimators as
    p_cal = p_base + std * n, n ~ N(0, 1) from stream_rng(run.seed, "calibration.<name>")
    (sim/calibration.py), or as [calibration.value] <name> when set. The base is
    the TRUE value, except for the odometry (wheel radii, axle track) and the gyro scale,
    whose base is chosen by ``odometry_from`` / ``gyro_scale_from``: "nominal" = the
    spec-sheet values the firmware ships with ([robot] wheel_radius_m, axle_track_m, a
    gyro scale of 1: the robot was never calibrated, the default), "truth" = a
    calibration (UMBmark, a turntable) measured them. Every std defaults to 0 (the copy
    equals its base). Relative stds (``*_rel_std``) are fractions.
    """

    fx_rel_std: float = field(
        default=0.0,
        metadata=meta("dimensionless", "relative std of the calibrated fx", ge=0.0, lt=0.5),
    )
    fy_rel_std: float = field(
        default=0.0,
        metadata=meta("dimensionless", "relative std of the calibrated fy", ge=0.0, lt=0.5),
    )
    cx_std_px: float = field(default=0.0, metadata=meta("px", "std of the calibrated cx", ge=0.0))
    cy_std_px: float = field(default=0.0, metadata=meta("px", "std of the calibrated cy", ge=0.0))
    distortion_k1_std: float = field(
        default=0.0, metadata=meta("dimensionless", "std of the calibrated k1", ge=0.0)
    )
    distortion_k2_std: float = field(
        default=0.0, metadata=meta("dimensionless", "std of the calibrated k2", ge=0.0)
    )
    distortion_p1_std: float = field(
        default=0.0, metadata=meta("dimensionless", "std of the calibrated p1", ge=0.0)
    )
    distortion_p2_std: float = field(
        default=0.0, metadata=meta("dimensionless", "std of the calibrated p2", ge=0.0)
    )
    distortion_k3_std: float = field(
        default=0.0, metadata=meta("dimensionless", "std of the calibrated k3", ge=0.0)
    )
    # Correlations (k1-k2, k1-k3, k2-k3) of the radial coefficients' errors: a
    # checkerboard calibration determines k1, k2, k3 jointly and their errors are
    # strongly correlated (experiments/checkerboard_residuals.py); independent draws with
    # the same stds displace undistorted points ~4x more than a real calibration does.
    distortion_radial_corr: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0),
        metadata=meta(
            "dimensionless", "correlations (k1-k2, k1-k3, k2-k3) of the radial coefficients' errors"
        ),
    )
    mount_tilt_std_rad: float = field(
        default=0.0,
        metadata=meta("rad", "std of the calibrated mount roll and of the pitch", ge=0.0),
    )
    mount_yaw_std_rad: float = field(
        default=0.0, metadata=meta("rad", "std of the calibrated mount yaw", ge=0.0)
    )
    lever_arm_std_m: float = field(
        default=0.0,
        metadata=meta("m", "std of each calibrated lever-arm coordinate (x, y)", ge=0.0),
    )
    odometry_from: Literal["nominal", "truth"] = field(
        default="nominal",
        metadata=meta(
            "dimensionless", "base of the calibrated wheel radii and track: spec sheet or truth"
        ),
    )
    # Wheel radii: a common scale error (both wheels, one draw "calibration.wheel_scale":
    # UMBmark's E_s, a tape-measured straight run) and a differential one (+-1/2 on
    # left/right, one draw "calibration.wheel_diff": the residual of UMBmark's E_d).
    wheel_radius_rel_std: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless",
            "relative std of the common scale error of both wheel radii",
            ge=0.0,
            lt=0.5,
        ),
    )
    wheel_radius_diff_rel_std: float = field(
        default=0.0,
        metadata=meta(
            "dimensionless",
            "relative std of the differential wheel-radius error (+-1/2 left/right)",
            ge=0.0,
            lt=0.5,
        ),
    )
    axle_track_rel_std: float = field(
        default=0.0,
        metadata=meta("dimensionless", "relative std of the calibrated axle track", ge=0.0, lt=0.5),
    )
    gyro_scale_from: Literal["nominal", "truth"] = field(
        default="nominal",
        metadata=meta(
            "dimensionless", 'base of the calibrated gyro scale: "nominal" (1) or "truth"'
        ),
    )
    gyro_scale_rel_std: float = field(
        default=0.0,
        metadata=meta("dimensionless", "relative std of the calibrated gyro scale", ge=0.0, lt=0.5),
    )
    d_star_std_m: float = field(default=0.0, metadata=meta("m", "std of the calibrated d*", ge=0.0))
    camera_time_offset_std_s: float = field(
        default=0.0, metadata=meta("s", "std of the calibrated camera stamp offset", ge=0.0)
    )
    encoder_time_offset_std_s: float = field(
        default=0.0, metadata=meta("s", "std of the calibrated encoder stamp offset", ge=0.0)
    )
    gyro_time_offset_std_s: float = field(
        default=0.0, metadata=meta("s", "std of the calibrated gyro stamp offset", ge=0.0)
    )
    value: CalibrationValues = field(default_factory=CalibrationValues)

    def __post_init__(self) -> None:
        c12, c13, c23 = self.distortion_radial_corr
        # Positive definite <=> all leading principal minors > 0 (Sylvester).
        det2 = 1.0 - c12 * c12
        det3 = 1.0 + 2.0 * c12 * c13 * c23 - c12 * c12 - c13 * c13 - c23 * c23
        if not (det2 > 0.0 and det3 > 0.0):
            raise ValueError(
                f"distortion_radial_corr: {self.distortion_radial_corr} is not a valid "
                "correlation (the 3x3 matrix must be positive definite)"
            )
