r"""The arc-length profile of a closed curve.

A :class:`Profile` holds, for a curve and a resolution N:

* a *parameter grid* (nodes on every breakpoint of the curve, spaced evenly in
  parameter within each piece) with the accurately integrated arc length
  :math:`s(t_j)`; it inverts :math:`s \mapsto t` to O(h^4) and so gives every
  quantity at any arc length exactly from the curve's own derivatives
  (:meth:`Profile.evaluate`);
* a *uniform arc-length grid* :math:`s_k = k P / N` with tangent angle
  :math:`\psi_k`, curvature :math:`\kappa_k`, its derivative and the points:
  what the vectorized searches scan.

Conventions: arc length s runs counterclockwise from the start point, in metres;
:math:`\psi` is the unwrapped tangent angle (radians, counterclockwise), extended
to every real s by :math:`\psi(s + P) = \psi(s) + 2\pi`; curvature
:math:`\kappa = d\psi/ds` is positive where the outline is convex.

The total curvature of a segment is
:math:`\Phi(a, b) = \psi(b) - \psi(a) = \int_a^b \kappa\,ds`, any real value
(each full turn adds :math:`2\pi`; :math:`\Phi(a, b) = -\Phi(b, a)`), and the
window function of length L is :math:`\phi_L(s) = \Phi(s, s + L)` with
:math:`\phi_L'(s) = \kappa(s + L) - \kappa(s)`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from tactloc import defaults
from tactloc._types import FloatArray
from tactloc.errors import ShapeError
from tactloc.geometry.curves import Curve

__all__ = [
    "DEFAULT_RESOLUTION",
    "CurveSample",
    "Profile",
    "hermite_cubic",
]


#: Default number of samples over the perimeter. With cubic Hermite inversion
#: of s(t) and Hermite-corrected quadrature this gives perimeters to ~1e-12
#: relative and Phi to ~1e-11 rad on centimetre-sized parts.
DEFAULT_RESOLUTION = defaults.RESOLUTION
#: Fewest samples accepted: below this the grid cannot resolve a part's features.
MIN_RESOLUTION = 64
#: Exact evaluations of more points than this go in blocks: the curve's
#: temporaries (derivatives, homogeneous coordinates) then stay under ~50 MB
#: however long the log.
EVAL_BLOCK = 1 << 16
#: Fewest parameter-grid nodes per smooth piece of the curve.
MIN_NODES_PER_PIECE = 4


@dataclass(frozen=True)
class CurveSample:
    """Exact quantities at arc lengths ``s``.

    Attributes
    ----------
    s : ndarray, shape (M,)
        The arc lengths asked for (not wrapped), metres.
    point : ndarray, shape (M, 2)
        alpha(s) in the object frame, metres.
    psi : ndarray, shape (M,)
        Unwrapped tangent angle, radians (continuous in s over all reals).
    kappa : ndarray, shape (M,)
        Curvature, 1/m.
    dkappa : ndarray, shape (M,)
        d kappa / d s, 1/m^2.
    """

    s: FloatArray
    point: FloatArray
    psi: FloatArray
    kappa: FloatArray
    dkappa: FloatArray

    @property
    def tangent(self) -> FloatArray:
        """Unit tangent, shape (M, 2)."""
        return np.column_stack([np.cos(self.psi), np.sin(self.psi)])

    @property
    def normal_out(self) -> FloatArray:
        """Unit outward normal (the tangent turned clockwise), shape (M, 2)."""
        return np.column_stack([np.sin(self.psi), -np.cos(self.psi)])


def hermite_cubic(
    u: FloatArray, y0: FloatArray, y1: FloatArray, d0: FloatArray, d1: FloatArray
) -> FloatArray:
    """Cubic Hermite interpolation at fractions ``u`` in [0, 1].

    ``d0``, ``d1`` are the end derivatives already multiplied by the interval width.
    """
    u2 = u * u
    u3 = u2 * u
    return (
        (2 * u3 - 3 * u2 + 1) * y0
        + (u3 - 2 * u2 + u) * d0
        + (-2 * u3 + 3 * u2) * y1
        + (u3 - u2) * d1
    )


def _differential(d: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """speed |alpha'|, d speed/dt, curvature and d kappa/ds from derivatives (4, M, 2)."""
    d1, d2, d3 = d[1], d[2], d[3]
    speed = np.hypot(d1[:, 0], d1[:, 1])
    dot12 = d1[:, 0] * d2[:, 0] + d1[:, 1] * d2[:, 1]
    cross12 = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    cross13 = d1[:, 0] * d3[:, 1] - d1[:, 1] * d3[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        dspeed = dot12 / speed
        kappa = cross12 / speed**3
        dkappa_dt = cross13 / speed**3 - 3.0 * cross12 * dot12 / speed**5
        dkappa = dkappa_dt / speed
    return speed, dspeed, kappa, dkappa


class Profile:
    """Arc-length profile of a closed curve (see the module docstring).

    Parameters
    ----------
    curve : Curve
        The outline.
    resolution : int
        N, the number of uniform arc-length samples (and about as many
        parameter-grid nodes). Default :data:`DEFAULT_RESOLUTION`.

    Attributes
    ----------
    curve : Curve
    resolution : int
    perimeter : float
        P, metres.
    h : float
        Uniform grid spacing P / N, metres.
    s, psi, kappa, dkappa : ndarray, shape (N,)
        The uniform grid s_k = k h and the exact values there.
    points : ndarray, shape (N, 2)
    """

    def __init__(self, curve: Curve, resolution: int = DEFAULT_RESOLUTION) -> None:
        n = int(resolution)
        if n < MIN_RESOLUTION:
            raise ValueError(f"`resolution` must be at least {MIN_RESOLUTION}, not {resolution}")
        self.curve = curve
        self.resolution = n
        self._build_parameter_grid(n)
        self.perimeter = float(self._node_s[-1])
        self.h = self.perimeter / n
        grid = self.evaluate(np.arange(n) * self.h)
        self.s = grid.s
        self.psi = grid.psi
        self.kappa = grid.kappa
        self.dkappa = grid.dkappa
        self.points = grid.point
        for arr in (self.s, self.psi, self.kappa, self.dkappa, self.points):
            arr.flags.writeable = False

    # -- construction -------------------------------------------------------

    def _build_parameter_grid(self, n: int) -> None:
        curve = self.curve
        period = curve.period
        bps = np.r_[np.sort(np.asarray(curve.breakpoints, dtype=float)), period]
        widths = np.diff(bps)
        # rough piece lengths from an 8-point Gauss rule, to share nodes by length
        gx, gw = np.polynomial.legendre.leggauss(8)
        tq = bps[:-1, None] + (gx[None, :] + 1.0) / 2.0 * widths[:, None]
        sp = np.hypot(*curve.derivatives(tq.ravel(), 1)[1].T).reshape(tq.shape)
        lengths = (sp * gw[None, :]).sum(axis=1) * widths / 2.0
        counts = np.maximum(MIN_NODES_PER_PIECE, np.ceil(n * lengths / lengths.sum()).astype(int))
        starts = np.repeat(bps[:-1], counts)
        steps = np.repeat(widths / counts, counts)
        within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        t = np.r_[starts + within * steps, period]
        d = curve.derivatives(t, 3)
        speed, dspeed, kappa, _ = _differential(d)
        if not np.all(np.isfinite(speed)) or not np.all(np.isfinite(d)):
            bad = float(t[~np.isfinite(speed) | ~np.all(np.isfinite(d[0]), axis=1)][0])
            raise ShapeError(f"the curve is not finite at parameter {bad:.6g}")
        if np.min(speed) <= 1e-12 * np.max(speed):
            bad = float(t[np.argmin(speed)])
            raise ShapeError(
                f"the curve is not regular (its tangent vanishes) at parameter {bad:.6g}"
            )
        dt = np.diff(t)
        # Hermite-corrected trapezoid rule: exact for cubic speed, O(h^5) per interval
        ds = dt / 2.0 * (speed[:-1] + speed[1:]) + dt**2 / 12.0 * (dspeed[:-1] - dspeed[1:])
        self._node_t = t
        self._node_s = np.r_[0.0, np.cumsum(ds)]
        self._node_speed = speed
        self._node_psi = np.unwrap(np.arctan2(d[1, :, 1], d[1, :, 0]))
        self._node_kappa = kappa
        # the turning of one period; 2 pi for a simple counterclockwise curve
        self.total_turning = float(self._node_psi[-1] - self._node_psi[0])

    # -- exact evaluation ---------------------------------------------------

    def parameter(self, s: ArrayLike) -> FloatArray:
        """Curve parameter t at arc lengths ``s`` (wrapped into one period), shape (M,)."""
        sw = np.mod(np.atleast_1d(np.asarray(s, dtype=float)), self.perimeter)
        ns = self._node_s
        j = np.clip(np.searchsorted(ns, sw, side="right") - 1, 0, len(ns) - 2)
        w = ns[j + 1] - ns[j]
        u = (sw - ns[j]) / w
        t0 = self._node_t[j]
        t1 = self._node_t[j + 1]
        return hermite_cubic(u, t0, t1, w / self._node_speed[j], w / self._node_speed[j + 1])

    def _psi_reference(self, s: FloatArray) -> FloatArray:
        """psi at wrapped s from the node values (for unwrapping; accurate to O(h^4))."""
        ns = self._node_s
        j = np.clip(np.searchsorted(ns, s, side="right") - 1, 0, len(ns) - 2)
        w = ns[j + 1] - ns[j]
        u = (s - ns[j]) / w
        return hermite_cubic(
            u,
            self._node_psi[j],
            self._node_psi[j + 1],
            w * self._node_kappa[j],
            w * self._node_kappa[j + 1],
        )

    def evaluate(self, s: ArrayLike) -> CurveSample:
        """Point, unwrapped tangent angle, curvature and its derivative at any arc lengths.

        Parameters
        ----------
        s : array_like, shape (M,)
            Arc lengths, any real values (metres); the curve is periodic and
            ``psi`` grows by 2 pi per turn. Long inputs are evaluated in blocks
            of :data:`EVAL_BLOCK`, so the temporaries stay small.
        """
        sa = np.atleast_1d(np.asarray(s, dtype=float))
        if sa.ndim == 1 and sa.size > EVAL_BLOCK:
            parts = [self._evaluate(sa[i : i + EVAL_BLOCK]) for i in range(0, sa.size, EVAL_BLOCK)]
            return CurveSample(
                sa,
                np.concatenate([p.point for p in parts]),
                np.concatenate([p.psi for p in parts]),
                np.concatenate([p.kappa for p in parts]),
                np.concatenate([p.dkappa for p in parts]),
            )
        return self._evaluate(sa)

    def _evaluate(self, sa: FloatArray) -> CurveSample:
        turns = np.floor(sa / self.perimeter)
        sw = sa - turns * self.perimeter
        sw = np.where(sw >= self.perimeter, 0.0, sw)
        t = self.parameter(sw)
        d = self.curve.derivatives(t, 3)
        _, _, kappa, dkappa = _differential(d)
        raw = np.arctan2(d[1, :, 1], d[1, :, 0])
        ref = self._psi_reference(sw)
        psi = raw + 2.0 * math.pi * np.round((ref - raw) / (2.0 * math.pi))
        psi = psi + 2.0 * math.pi * turns
        return CurveSample(sa, d[0], psi, kappa, dkappa)

    def point(self, s: ArrayLike) -> FloatArray:
        """alpha(s), shape (M, 2)."""
        return self.evaluate(s).point

    def tangent_angle(self, s: ArrayLike) -> FloatArray:
        """Unwrapped tangent angle psi(s), radians, shape (M,)."""
        return self.evaluate(s).psi

    def curvature(self, s: ArrayLike) -> FloatArray:
        """Curvature kappa(s), 1/m, shape (M,) (second derivatives only: cheaper than evaluate)."""
        sa = np.atleast_1d(np.asarray(s, dtype=float))
        if sa.ndim == 1 and sa.size > EVAL_BLOCK:
            return np.concatenate(
                [self.curvature(sa[i : i + EVAL_BLOCK]) for i in range(0, sa.size, EVAL_BLOCK)]
            )
        d = self.curve.derivatives(self.parameter(sa), 2)
        d1, d2 = d[1], d[2]
        speed = np.hypot(d1[:, 0], d1[:, 1])
        return np.asarray((d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3, dtype=float)

    def total_curvature(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """Phi(a, b) = psi(b) - psi(a), radians, broadcast over ``a`` and ``b``.

        ``b < a`` gives the negative of Phi(b, a) (a finger rolling back); a
        segment longer than the perimeter counts each full turn as 2 pi.
        """
        aa, bb = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        shape = aa.shape
        psi = self.tangent_angle(np.concatenate([aa.ravel(), bb.ravel()]))
        m = aa.size
        return (psi[m:] - psi[:m]).reshape(shape)

    def window(self, s: ArrayLike, length: float) -> FloatArray:
        """The window function phi_L(s) = Phi(s, s + L), radians."""
        sa = np.asarray(s, dtype=float)
        return self.total_curvature(sa, sa + length)

    def window_derivative(self, s: ArrayLike, length: float) -> FloatArray:
        """d phi_L / d s = kappa(s + L) - kappa(s), 1/m."""
        sa = np.atleast_1d(np.asarray(s, dtype=float))
        k = self.curvature(np.concatenate([sa, sa + length]))
        return k[sa.size :] - k[: sa.size]

    # -- grid helpers ---------------------------------------------------------

    def wrap(self, s: ArrayLike) -> FloatArray:
        """Arc lengths wrapped into [0, P)."""
        sw = np.mod(np.asarray(s, dtype=float), self.perimeter)
        return np.where(sw >= self.perimeter, 0.0, sw)

    @cached_property
    def two_turns(self) -> tuple[FloatArray, FloatArray]:
        """psi and kappa on the grid over two periods, shape (2N + 1,) each (read-only).

        ``psi2[j] = psi(j h)`` for j = 0 .. 2N, unwrapped; lets window scans take
        slices (views) instead of wrapping indices.
        """
        two_pi = 2.0 * math.pi
        psi2 = np.concatenate([self.psi, self.psi + two_pi, self.psi[:1] + 2 * two_pi])
        kap2 = np.concatenate([self.kappa, self.kappa, self.kappa[:1]])
        psi2.flags.writeable = False
        kap2.flags.writeable = False
        return psi2, kap2

    @cached_property
    def point_tree(self) -> Any:
        """A :class:`scipy.spatial.cKDTree` of the grid points (nearest-point queries)."""
        from scipy.spatial import cKDTree

        return cKDTree(np.asarray(self.points))
