"""The paper's EKF (Tick et al. 2013, Section IV), kept faithful: 6 or 7 states, reduced mode.

Leaf package: numpy and, for types only, ``graphnav.core``. graphnav's extensions
(late samples, stamp offsets, gates) wrap it from ``graphnav.estimators.ekf_extensions``.
"""

from ekf_reference.ekf import Ekf
from ekf_reference.params import EkfNoise, EkfOptions

__all__ = ["Ekf", "EkfNoise", "EkfOptions"]
