"""The paper's EKF (Tick et al. 2013, Section IV), kept faithful: 6 or 7 states, reduced mode.

Leaf package: imports numpy/scipy and, for types only, ``graphnav.core.measurements``.
"""

from ekf_reference.ekf import Ekf, EkfNoise, EkfOptions

__all__ = ["Ekf", "EkfNoise", "EkfOptions"]
