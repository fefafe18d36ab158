"""GPS fixes (sensor_msgs/NavSatFix) -> positions in a local east-north frame.

The frame is the ENU tangent plane at the first valid fix (pymap3d's ``geodetic2enu``,
WGS-84): ``x_m`` east, ``y_m`` north of that fix, in metres. Its heading is not the
robot's start heading, so a comparison with an estimate aligns the two first
(graphnav.evaluation's SE(2) alignment). NavSatFix's ``position_covariance`` is already
ENU at the fix (sensor_msgs/NavSatFix), so its diagonal gives the east and north
variances; ``position_covariance_type`` 0 (unknown) gives NaN.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["COVARIANCE_TYPES", "NO_FIX", "enu_of_fixes"]

#: sensor_msgs/NavSatStatus STATUS_NO_FIX; 0 fix, 1 SBAS, 2 GBAS augmentation.
NO_FIX = -1
#: position_covariance_type names (sensor_msgs/NavSatFix).
COVARIANCE_TYPES = {0: "unknown", 1: "approximated", 2: "diagonal known", 3: "known"}


def enu_of_fixes(
    lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """(east [m], north [m], origin) of fixes whose latitude and longitude are finite,
    relative to the first one (``origin``: its lat_deg, lon_deg, alt_m). A non-finite
    altitude is taken as the origin's (0 m if the origin has none): east and north
    change by less than a millimetre per kilometre of range for 1 m of altitude."""
    import pymap3d

    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    alt = np.asarray(alt_m, dtype=float)
    if lat.size == 0:
        return np.zeros(0), np.zeros(0), {}
    h0 = float(alt[0]) if math.isfinite(alt[0]) else 0.0
    alt = np.where(np.isfinite(alt), alt, h0)
    e, n, _ = pymap3d.geodetic2enu(lat, lon, alt, float(lat[0]), float(lon[0]), h0)
    origin = {"lat_deg": float(lat[0]), "lon_deg": float(lon[0]), "alt_m": h0}
    return np.asarray(e, dtype=float), np.asarray(n, dtype=float), origin
