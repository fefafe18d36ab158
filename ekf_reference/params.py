"""[estimator.ekf] config section: the EKF's structural constants only.

Sensor noise figures are NOT here: they come from [sensors.*] and [vision], shared
with the simulator and the smoother (issue 4 item 7).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class EkfParams:
    paper_literal_F: bool = False
    # White-noise (random walk) intensities q per channel, Q discretisation (erratum 6).
    q_omega: float = field(default=0.5, metadata={"gt": 0.0, "doc": "[rad^2/s^3]"})
    q_v: float = field(default=0.05, metadata={"gt": 0.0, "doc": "[m^2/s^3]"})
    q_bias: float = field(default=1e-6, metadata={"gt": 0.0, "doc": "[rad^2/s^3]"})
    q_depth: float = field(default=1e-6, metadata={"ge": 0.0, "doc": "(19) [m^2/s]"})
    depth_converged_std_m: float = field(default=0.05, metadata={"gt": 0.0})
    depth_filter: bool = False  # the separate 1-D depth KF instead of the 7th state
    sigma_depth_meas_m: float = field(default=0.2, metadata={"gt": 0.0})
