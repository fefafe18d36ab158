"""The configuration's schema: the :class:`Config` aggregate of every section.

Each section is a frozen dataclass owned by its subsystem's config module (or by a leaf
package: vision, control); fields carry their defaults, units (in the
name) and, in ``field(metadata=...)``, bounds and a ``doc`` string.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from control.params import ControllerParams, PathParams
from graphnav.config.absolute import OrientationParams, ZuptParams
from graphnav.config.ekf import EkfParams
from graphnav.config.evaluation import EvaluationParams
from graphnav.config.faults import FaultSpec
from graphnav.config.fieldmeta import meta
from graphnav.config.noise import FuseParams, NoiseParams
from graphnav.config.runtime import GateParams, LostParams
from graphnav.config.sim import (
    CalibrationParams,
    CameraParams,
    EncoderParams,
    GroundTruthParams,
    GyroParams,
    RobotParams,
    RunParams,
    WorldParams,
)
from graphnav.config.smoother import SmootherParams
from vision.params import VisionParams

__all__ = ["BackendName", "Config", "DepthParams", "EstimatorParams", "SensorsParams"]


@dataclass(frozen=True)
class SensorsParams:
    encoder: EncoderParams = field(default_factory=EncoderParams)
    gyro: GyroParams = field(default_factory=GyroParams)
    camera: CameraParams = field(default_factory=CameraParams)
    groundtruth: GroundTruthParams = field(default_factory=GroundTruthParams)


BackendName = Literal["ekf", "smoother", "oracle", "deadreckoning"]


@dataclass(frozen=True)
class DepthParams:
    """Ceiling depth d* as the estimators see it.

    ``estimate = false``: d* known, taken from ``world.d_star_m`` (a tight prior in
    the smoother, a constant in the EKF). ``estimate = true``: start from
    ``initial_m`` and estimate (EKF 7th state (19)-(20); smoother depth variable).
    """

    estimate: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "estimate d*; false = known, from world.d_star_m (or the calibrated copy)",
        ),
    )
    initial_m: float = field(
        default=2.22, metadata=meta("m", "initial d* guess when estimated", gt=0.0)
    )
    initial_std_m: float = field(
        default=1.0, metadata=meta("m", "prior std of d* when estimated", gt=0.0)
    )


@dataclass(frozen=True)
class EstimatorParams:
    backend: BackendName = field(
        default="ekf",
        metadata=meta("dimensionless", "the back-end: ekf, smoother, oracle or deadreckoning"),
    )
    depth: DepthParams = field(default_factory=DepthParams)
    ekf: EkfParams = field(default_factory=EkfParams)
    smoother: SmootherParams = field(default_factory=SmootherParams)
    # What both back-ends are told of their sensors and which fields they fuse
    # (graphnav/config/noise.py, docs/design/sensor_model.md).
    noise: NoiseParams = field(default_factory=NoiseParams)
    fuse: FuseParams = field(default_factory=FuseParams)
    # safe stop (graphnav/runtime/safety.py) and vision gate (graphnav/runtime/vision_gate.py)
    lost: LostParams = field(default_factory=LostParams)
    gate: GateParams = field(default_factory=GateParams)
    # absolute yaw and zero-velocity updates (graphnav/config/absolute.py), off by default
    orientation: OrientationParams = field(default_factory=OrientationParams)
    zupt: ZuptParams = field(default_factory=ZuptParams)
    # Out-of-order samples: a back-end accepts a sample older than the newest one it has
    # seen by at most this much [s] (inserted at its own time, or, by the paper-faithful
    # EKF, applied as current); an older one is rejected with a SampleError naming the
    # reason, and counted. 0.5 s covers the realistic lab's camera delay (30 ms stamp
    # offset + 20 ms processing) ten times over and is robot_localization's order of
    # history_length (its examples use 0.5-1 s).
    out_of_order_horizon_s: float = field(
        default=0.5,
        metadata=meta(
            "s", "a sample older than the newest one by more than this is rejected", ge=0.0
        ),
    )
    # Loop closures for a filter (graphnav/estimators/rechain.py; not in the paper): at a revisit
    # ([vision.revisit] enabled) the vision world pose is re-derived from the old
    # anchor's and later poses of the chain are corrected by the same transform. For
    # back-ends that read the chained pose (ekf); the smoother takes revisits as factors.
    rechain_at_revisits: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "filters: re-derive the chained vision pose at a revisit (loop closure)",
        ),
    )
    # Where in the frame a vision sample's measurement lies, before the frame's capture
    # time (its stamp minus the camera's calibrated time offset, which refers to the END
    # of the readout of the last row): about readout / 2 + exposure / 2 for a rolling
    # shutter (docs/design/estimators.md "Stamp offsets"). 0 = the frame-end time. Used
    # where the stamps are corrected: the smoother's [estimator.smoother.calibration]
    # stamp_offsets or time_offset, the EKF's correct_time_offsets.
    vision_time_before_frame_end_s: float = field(
        default=0.0,
        metadata=meta(
            "s",
            "where a vision measurement lies before the frame-end time; 0 = frame end",
            ge=0.0,
            le=0.2,
        ),
    )

    def __post_init__(self) -> None:
        cal = self.smoother.calibration
        if (cal.wheel_radii or cal.axle_track) and set(self.fuse.encoder) != {"v", "omega"}:
            raise ValueError(
                "fuse.encoder: the smoother's wheel_radii / axle_track calibration "
                '([estimator.smoother.calibration]) needs ["v", "omega"] (wheel rates mix both)'
            )
        if cal.gyro_scale and "omega" not in self.fuse.gyro:
            raise ValueError(
                'fuse.gyro: the smoother\'s gyro_scale calibration needs ["omega"] fused'
            )


@dataclass(frozen=True)
class Config:
    run: RunParams = field(default_factory=RunParams)
    world: WorldParams = field(default_factory=WorldParams)
    robot: RobotParams = field(default_factory=RobotParams)
    sensors: SensorsParams = field(default_factory=SensorsParams)
    vision: VisionParams = field(default_factory=VisionParams)
    path: PathParams = field(default_factory=PathParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    # What the front-end and the estimators are told (sim/calibration.py).
    calibration: CalibrationParams = field(default_factory=CalibrationParams)
    # [[faults]]: injected faults (sim/faults.py); default none.
    faults: tuple[FaultSpec, ...] = field(
        default=(),
        metadata=meta("dimensionless", "injected faults ([[faults]] tables); default none"),
    )
    # How accuracy figures are computed (alignment of estimate and truth).
    evaluation: EvaluationParams = field(default_factory=EvaluationParams)
    # Directory of the config file, for resolving relative paths (texture images, maps).
    base_dir: str = "."
