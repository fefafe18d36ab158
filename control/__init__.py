"""Path planning and path following (Section III, Section V-A).

Leaf package: numpy/scipy and, for types only, ``graphnav.core.measurements``.

* :mod:`control.path`: waypoints -> arclength-parametrised C2 spline, projection, laps.
* :mod:`control.lissajous`: the paper's Lissajous test path (our reconstruction).
* :mod:`control.maps`: map files (walls, forbidden regions, points of interest) and clearance.
* :mod:`control.frenet`: the Frenet-Serret controller (14) and the Lyapunov function (21).
* :mod:`control.pure_pursuit`: a pure-pursuit baseline behind the same interface.
* :mod:`control.progress`: the path progress (joining point, end, done) both controllers keep.
* :mod:`control.factory`: ``make_path`` and ``make_controller`` from the config sections.
"""

__all__: list[str] = []
