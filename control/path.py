"""Waypoints -> C2 cubic spline, reparametrised by arclength (Section III; errata 2 and 3 of
docs/design/paper_errata.md).

The paper fits a NURBS through the user's waypoints with SISL (Section V-A). Our stand-in is a
C2 cubic spline from ``scipy.interpolate.CubicSpline`` over a chord-length parameter ``u``:

* closed paths: periodic boundary conditions (the curve and its first two derivatives close);
* open paths: clamped end tangents, the unit vector of the given start/end heading (default:
  the first/last chord's direction), so that a path from the robot's start pose leaves it
  along the robot's heading.

Arclength (erratum 3: (12) assumes ``|gamma'(s)| = 1``). ``s(u)`` is tabulated with 6-point
Gauss-Legendre quadrature on sub-intervals of at most ``table_step_m``; ``u(s)`` is the linear
inverse of that table refined by one Newton step on ``S(u) - s = 0``, with ``S(u)`` integrated
by quadrature from the nearest table node. The residual is far below 1 um (tests check 1 mm).
Curvature is the SIGNED planar curvature (erratum 2), parametrisation-invariant:
``kappa = (x'y'' - y'x'') / |gamma'|^3`` (CCW turning positive), and
``dkappa/ds = (dkappa/du) / |gamma'|`` with ``dkappa/du = c'/|g'|^3 - 3 c (g'.g'')/|g'|^5``,
``c = x'y'' - y'x''``, ``c' = x'y''' - y'x'''``.

Closed paths with ``laps = N``: ``s`` is an UNWRAPPED arclength (any real number); the geometry
repeats with period ``length_m``; ``lap(s) = floor(s / length_m)``; the intended distance is
``total_length_m = N * length_m`` ("three circuits" = 3L). Open paths: ``s`` in
``[0, length_m]`` (queries are clipped), ``total_length_m = length_m``.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["Path", "PathError", "PathSample"]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)  # arclength table
_GL3_X, _GL3_W = np.polynomial.legendre.leggauss(3)  # partial sub-interval (<= 1 cm) in Newton
_GL3_X_LIST, _GL3_W_LIST = _GL3_X.tolist(), _GL3_W.tolist()


# Table points whose Newton refinement the global projection compares (Path.project).
_GLOBAL_CANDIDATES = 8


class PathError(ValueError):
    """Bad waypoints (too few, repeated consecutive points, non-finite values)."""


@dataclass(frozen=True)
class PathSample:
    """Path geometry at arclength(s) ``s_m``; every field has the shape of ``s_m``.

    World frame, metres and radians: position ``(x_m, y_m)``, tangent heading ``theta_rad``
    (8) wrapped to (-pi, pi], signed curvature ``kappa_per_m`` (erratum 2) and its arclength
    derivative ``dkappa_ds_per_m2``.
    """

    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    kappa_per_m: np.ndarray
    dkappa_ds_per_m2: np.ndarray


def _validate_waypoints(waypoints_xy: np.ndarray, closed: bool) -> np.ndarray:
    pts = np.asarray(waypoints_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise PathError(f"waypoints: expected shape (N, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.argwhere(~np.isfinite(pts))[0, 0])
        raise PathError(f"waypoints[{bad}]: not finite: {pts[bad].tolist()}")
    need = 3 if closed else 2
    if len(pts) < need:
        kind = "closed" if closed else "open"
        raise PathError(f"waypoints: a {kind} path needs at least {need} points, got {len(pts)}")
    if closed and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]  # a closing duplicate is implied by closed = true
    ring = np.vstack([pts, pts[:1]]) if closed else pts
    chords = np.linalg.norm(np.diff(ring, axis=0), axis=1)
    if np.any(chords < 1e-9):
        i = int(np.argmax(chords < 1e-9))
        j = (i + 1) % len(pts)
        raise PathError(f"waypoints[{i}] and waypoints[{j}]: consecutive points coincide")
    return pts


class Path:
    """An arclength-parametrised planar C2 spline through waypoints (world frame, metres).

    Args:
        waypoints_xy: (N, 2) waypoints, world frame [m], visited in order.
        closed: periodic spline through the points and back to the first one.
        laps: number of circuits of a closed path (``total_length_m = laps * length_m``);
            must be 1 for an open path.
        start_heading_rad, end_heading_rad: open paths only: the clamped end tangents
            (default: directions of the first / last chord).
        table_step_m: maximum spacing of the arclength table (also the global-projection grid).
    """

    def __init__(
        self,
        waypoints_xy: np.ndarray,
        *,
        closed: bool,
        laps: int = 1,
        start_heading_rad: float | None = None,
        end_heading_rad: float | None = None,
        table_step_m: float = 0.01,
    ) -> None:
        pts = _validate_waypoints(waypoints_xy, closed)
        if laps < 1 or (not closed and laps != 1):
            raise PathError(f"laps: must be >= 1 (and 1 for an open path), got {laps}")
        self.closed = bool(closed)
        self.laps = int(laps)
        self.waypoints_xy = pts
        ring = np.vstack([pts, pts[:1]]) if closed else pts
        u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ring, axis=0), axis=1))])
        if closed:
            self._spline = CubicSpline(u, ring, bc_type="periodic", axis=0)
        else:
            h0 = start_heading_rad
            h1 = end_heading_rad
            d0 = ring[1] - ring[0]
            d1 = ring[-1] - ring[-2]
            t0 = d0 / np.linalg.norm(d0) if h0 is None else np.array([math.cos(h0), math.sin(h0)])
            t1 = d1 / np.linalg.norm(d1) if h1 is None else np.array([math.cos(h1), math.sin(h1)])
            self._spline = CubicSpline(u, ring, bc_type=((1, t0), (1, t1)), axis=0)
        self._d1 = self._spline.derivative(1)
        # Arclength table: sub-intervals of each knot interval no longer than table_step_m.
        nodes = [np.array([0.0])]
        for a, b in zip(u[:-1], u[1:], strict=True):
            n = max(2, math.ceil((b - a) / table_step_m * 1.5))
            nodes.append(np.linspace(a, b, n + 1)[1:])
        self._U = np.concatenate(nodes)
        self._knots = u
        # local power-basis coefficients, (n_intervals, 4, 2), highest power first
        self._coef = np.ascontiguousarray(np.moveaxis(self._spline.c, 0, 1))
        # knot interval of every table sub-interval [U_k, U_k+1]
        self._U_interval = np.clip(
            np.searchsorted(u, 0.5 * (self._U[:-1] + self._U[1:]), side="right") - 1, 0, len(u) - 2
        )
        seg = self._arclength(self._U[:-1], self._U[1:])
        self._S = np.concatenate([[0.0], np.cumsum(seg)])
        self.length_m = float(self._S[-1])
        self.total_length_m = self.length_m * self.laps
        self._u_max = float(u[-1])
        self._table_xy = self._spline(self._U)
        # the last scalar _locate: (s, u, interval). Per control tick the controller
        # evaluates the path at its target s and the recorder logs the target's position
        # at the same s: one table search + Newton step serves both
        self._last_locate: tuple[float, np.ndarray, np.ndarray] | None = None
        # plain-float copies for the scalar evaluate of the control tick (_evaluate_scalar)
        self._S_list: list[float] = self._S.tolist()
        self._U_list: list[float] = self._U.tolist()
        self._U_interval_list: list[int] = self._U_interval.tolist()
        self._knots_list: list[float] = u.tolist()
        self._coef_list: list = self._coef.tolist()

    # ------------------------------------------------------------------ arclength maths

    def _speed(self, u: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self._d1(u), axis=-1)

    def _poly(self, u: np.ndarray, interval: np.ndarray, order: int):
        """Position and derivatives 1..order of the spline at u (known knot interval).

        Direct Horner evaluation of the local cubic (one call instead of four PPoly calls).
        """
        c = self._coef[interval]  # (..., 4, 2)
        c0, c1, c2, c3 = c[..., 0, :], c[..., 1, :], c[..., 2, :], c[..., 3, :]
        t = (u - self._knots[interval])[..., None]
        out = [((c0 * t + c1) * t + c2) * t + c3]
        out.append((3.0 * c0 * t + 2.0 * c1) * t + c2)
        if order >= 2:
            out.append(6.0 * c0 * t + 2.0 * c1)
        if order >= 3:
            out.append(6.0 * c0 + 0.0 * t)
        return out

    def _arclength(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Arclength from parameter a to b (elementwise), 6-point Gauss-Legendre."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        half = 0.5 * (b - a)
        mid = 0.5 * (b + a)
        uq = mid[..., None] + half[..., None] * _GL_X
        return half * np.sum(self._speed(uq) * _GL_W, axis=-1)

    def _locate(self, s_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(u, knot interval) at arclength(s): table inverse + one Newton step (erratum 3).

        The table spacing h <= table_step_m makes the linear inverse accurate to
        O(h^2 |d|g'|/du|) ~ 1e-5 m; one Newton step on S(u) - s takes it to ~1e-10 m.
        """
        scalar = np.ndim(s_m) == 0
        if scalar:
            last = self._last_locate
            s_key = float(s_m)
            same = last is not None and last[0] == s_key
            if same and math.copysign(1.0, last[0]) == math.copysign(1.0, s_key):
                return last[1].copy(), last[2].copy()  # the same s (bits): the same result
        s, _ = self.wrap(s_m)
        k = np.clip(np.searchsorted(self._S, s, side="right") - 1, 0, len(self._S) - 2)
        S0, S1 = self._S[k], self._S[k + 1]
        U0, U1 = self._U[k], self._U[k + 1]
        iv = self._U_interval[k]
        u = U0 + (s - S0) / (S1 - S0) * (U1 - U0)
        half = 0.5 * (u - U0)
        uq = (0.5 * (u + U0))[..., None] + half[..., None] * _GL3_X
        ivq = np.broadcast_to(iv[..., None], uq.shape)
        speed_q = np.linalg.norm(self._poly(uq, ivq, 1)[1], axis=-1)
        err = S0 + half * np.sum(speed_q * _GL3_W, axis=-1) - s
        speed = np.linalg.norm(self._poly(u, iv, 1)[1], axis=-1)
        u = np.clip(u - err / speed, self._knots[iv], self._knots[iv + 1])
        if scalar:
            self._last_locate = (s_key, u.copy(), iv.copy())
        return u, iv

    def wrap(self, s_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Split an (unwrapped) arclength into (s within the lap [0, L), lap index).

        Open paths: ``s`` clipped to [0, L], lap 0.
        """
        s = np.asarray(s_m, dtype=float)
        if not self.closed:
            return np.clip(s, 0.0, self.length_m), np.zeros(s.shape, dtype=int)
        lap = np.floor(s / self.length_m)
        return s - lap * self.length_m, lap.astype(int)

    def lap(self, s_m: float) -> int:
        """Circuit index of an unwrapped arclength (0 for the first circuit)."""
        return int(self.wrap(s_m)[1])

    def u_of_s(self, s_m: np.ndarray | float) -> np.ndarray:
        """Spline parameter at arclength(s) (erratum 3); shape of ``s_m``."""
        return self._locate(s_m)[0]

    # ------------------------------------------------------------------ geometry

    def position(self, s_m: np.ndarray | float) -> np.ndarray:
        """Position gamma(s), world frame [m], shape ``s.shape + (2,)``."""
        return self._poly(*self._locate(np.asarray(s_m, dtype=float)), 1)[0]

    def _evaluate_scalar(self, s_m: float) -> PathSample:
        """:meth:`evaluate` at one arclength: :meth:`evaluate_floats` as 0-d arrays."""
        x, y, theta, kappa, dkappa = self.evaluate_floats(s_m)
        return PathSample(
            s_m=np.asarray(s_m, dtype=float),
            x_m=np.asarray(x),
            y_m=np.asarray(y),
            theta_rad=np.asarray(theta),
            kappa_per_m=np.asarray(kappa),
            dkappa_ds_per_m2=np.asarray(dkappa),
        )

    def evaluate_floats(
        self, s_m: float
    ) -> tuple[np.float64, np.float64, np.float64, np.float64, np.float64]:
        """(x_m, y_m, theta_rad, kappa_per_m, dkappa_ds_per_m2) of :meth:`evaluate` at one
        finite arclength, as numpy float64 scalars, in plain float arithmetic (the
        control tick's one path evaluation; its cost: docs/results/runtime.md).

        The same operations in the same order as :meth:`_locate`, :meth:`_poly` and
        :meth:`evaluate` (bisect for searchsorted, sqrt(x^2 + y^2) as np.linalg.norm
        over a length-2 axis, left-to-right sums as numpy's reduction of <= 8 terms);
        equal to the array code within 1e-12 (bit for bit on the test paths,
        tests/control/test_control_path.py).
        """
        s = float(s_m)
        L = self.length_m
        s_w = min(max(s, 0.0), L) if not self.closed else s - math.floor(s / L) * L
        S, U = self._S_list, self._U_list
        k = min(max(bisect.bisect_right(S, s_w) - 1, 0), len(S) - 2)
        S0, S1, U0, U1 = S[k], S[k + 1], U[k], U[k + 1]
        iv = self._U_interval_list[k]
        (a0, a1), (b0, b1), (c0, c1), (d0, d1) = self._coef_list[iv]
        kn = self._knots_list[iv]
        u = U0 + (s_w - S0) / (S1 - S0) * (U1 - U0)
        half = 0.5 * (u - U0)
        mid = 0.5 * (u + U0)
        acc = None
        for x, w in zip(_GL3_X_LIST, _GL3_W_LIST, strict=True):
            t = mid + half * x - kn
            vx = (3.0 * a0 * t + 2.0 * b0) * t + c0
            vy = (3.0 * a1 * t + 2.0 * b1) * t + c1
            term = math.sqrt(vx * vx + vy * vy) * w
            acc = term if acc is None else acc + term
        err = S0 + half * acc - s_w
        t = u - kn
        vx = (3.0 * a0 * t + 2.0 * b0) * t + c0
        vy = (3.0 * a1 * t + 2.0 * b1) * t + c1
        u = min(max(u - err / math.sqrt(vx * vx + vy * vy), kn), self._knots_list[iv + 1])
        t = u - kn
        px = ((a0 * t + b0) * t + c0) * t + d0
        py = ((a1 * t + b1) * t + c1) * t + d1
        vx = (3.0 * a0 * t + 2.0 * b0) * t + c0
        vy = (3.0 * a1 * t + 2.0 * b1) * t + c1
        ax, ay = 6.0 * a0 * t + 2.0 * b0, 6.0 * a1 * t + 2.0 * b1
        jx, jy = 6.0 * a0 + 0.0 * t, 6.0 * a1 + 0.0 * t
        speed = math.sqrt(vx * vx + vy * vy)
        c = vx * ay - vy * ax
        c_prime = vx * jy - vy * jx
        dot12 = vx * ax + vy * ay
        kappa = c / speed**3  # signed curvature (erratum 2)
        dkappa_du = c_prime / speed**3 - 3.0 * c * dot12 / speed**5
        f = np.float64
        theta = np.arctan2(f(vy), f(vx))  # (8), numpy's atan2 as before
        return f(px), f(py), theta, f(kappa), f(dkappa_du / speed)

    def evaluate(self, s_m: np.ndarray | float) -> PathSample:
        """Position, heading (8), signed curvature (erratum 2) and dkappa/ds at s."""
        if isinstance(s_m, float | int) and not isinstance(s_m, bool) and math.isfinite(s_m):
            return self._evaluate_scalar(s_m)
        s = np.asarray(s_m, dtype=float)
        p, d1, d2, d3 = self._poly(*self._locate(s), 3)
        speed = np.linalg.norm(d1, axis=-1)
        c = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        c_prime = d1[..., 0] * d3[..., 1] - d1[..., 1] * d3[..., 0]
        dot12 = np.sum(d1 * d2, axis=-1)
        kappa = c / speed**3  # signed curvature (erratum 2)
        dkappa_du = c_prime / speed**3 - 3.0 * c * dot12 / speed**5
        return PathSample(
            s_m=s,
            x_m=p[..., 0],
            y_m=p[..., 1],
            theta_rad=np.arctan2(d1[..., 1], d1[..., 0]),  # (8)
            kappa_per_m=kappa,
            dkappa_ds_per_m2=dkappa_du / speed,
        )

    # ------------------------------------------------------------------ projection

    def _newton_project(self, xy: np.ndarray, s: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        """Refine s to a stationary point of |gamma(s) - p|^2 inside [lo, hi]."""
        for _ in range(4):  # quadratic convergence: 1-3 iterations from the grid point
            g = self.evaluate(s)
            dx = g.x_m - xy[..., 0]
            dy = g.y_m - xy[..., 1]
            c, sn = np.cos(g.theta_rad), np.sin(g.theta_rad)
            f = dx * c + dy * sn  # (gamma - p) . t
            fp = 1.0 + g.kappa_per_m * (-dx * sn + dy * c)  # 1 + kappa (gamma - p) . n_left
            fp = np.where(fp > 0.1, fp, 1.0)
            s_new = np.clip(s - f / fp, lo, hi)
            if np.all(np.abs(s_new - s) < 1e-10):
                return s_new
            s = s_new
        return s

    def project(
        self, xy: np.ndarray, s_hint_m: np.ndarray | float | None = None, window_m: float = 0.5
    ) -> np.ndarray:
        """Arclength of the point of the path nearest to ``xy`` (shape (..., 2), world [m]).

        Without a hint: global search over the whole (first) lap, result in [0, L).
        With a hint: local search in ``[hint - window_m, hint + window_m]``; for closed paths
        the result is unwrapped, in the same lap frame as the hint (so a self-crossing path,
        like the figure eight, is not jumped across). Open paths: clipped to [0, L].
        """
        xy = np.asarray(xy, dtype=float)
        if s_hint_m is None:
            # Newton from each of the _GLOBAL_CANDIDATES nearest table points, the nearest
            # result kept: near a self-crossing (the Lissajous has several) the single
            # nearest table point can lie on the other branch, whose local minimum is not
            # the global one (hypothesis found one 1.1 mm off for a point ON the path).
            flat = xy.reshape(-1, 2)
            n_c = min(_GLOBAL_CANDIDATES, len(self._S))
            k = np.empty((len(flat), n_c), dtype=int)
            for i in range(0, len(flat), 256):  # chunks bound the (n, table) distance array
                d2 = np.sum((flat[i : i + 256, None, :] - self._table_xy) ** 2, axis=-1)
                k[i : i + 256] = np.argpartition(d2, n_c - 1, axis=-1)[:, :n_c]
            s0 = self._S[k]
            step = np.max(np.diff(self._S))
            lo, hi = s0 - step, s0 + step
            if not self.closed:
                lo, hi = np.maximum(lo, 0.0), np.minimum(hi, self.length_m)
            s_c = self._newton_project(flat[:, None, :], s0, lo, hi)
            d2_c = np.sum((self.position(s_c) - flat[:, None, :]) ** 2, axis=-1)
            best = np.argmin(d2_c, axis=-1)
            s = np.take_along_axis(s_c, best[:, None], axis=-1)[:, 0].reshape(xy.shape[:-1])
            return self.wrap(s)[0] if self.closed else s
        hint = np.asarray(s_hint_m, dtype=float)
        n = max(3, int(math.ceil(2.0 * window_m / 0.02)) + 1)  # 2 cm grid, then Newton
        grid = hint[..., None] + np.linspace(-window_m, window_m, n)
        if not self.closed:
            grid = np.clip(grid, 0.0, self.length_m)
        pos = self.position(grid)
        d2 = np.sum((pos - xy[..., None, :]) ** 2, axis=-1)
        k = np.argmin(d2, axis=-1)
        s0 = np.take_along_axis(grid, k[..., None], axis=-1)[..., 0]
        step = 2.0 * window_m / (n - 1)
        lo, hi = s0 - step, s0 + step
        if not self.closed:
            lo, hi = np.maximum(lo, 0.0), np.minimum(hi, self.length_m)
        return self._newton_project(xy, s0, lo, hi)
