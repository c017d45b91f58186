r"""The arc-length profile of a closed curve.

A :class:`Profile` holds, for a curve and a resolution N:

* a *parameter grid* (nodes on every breakpoint of the curve, spaced evenly in
  parameter within each piece) with the accurately integrated arc length
  :math:`s(t_j)`; it inverts :math:`s \mapsto t` to O(h^4)
  (:meth:`Profile.evaluate_curve` evaluates the curve there), and carries a
  piecewise quintic in s of the point and psi (and a cubic of kappa) from the
  exact values and derivatives at its nodes, one-sided at breakpoints, which
  :meth:`Profile.evaluate` uses: psi to :data:`PSI_TOLERANCE` (checked at
  construction, against the curve), at tens of ns per point;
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
#: Largest error (rad) of psi allowed from the fast piecewise-quintic evaluation
#: (checked at construction): below it the interpolant *is* the exact value
#: for every use here (noise is 1e-5 rad and up); above it (coarse resolutions)
#: :meth:`Profile.evaluate` takes the curve's own derivatives instead.
PSI_TOLERANCE = 1e-10
#: Every this many parameter-grid intervals one midpoint checks the interpolant
#: against the curve (the check costs 1 / PSI_CHECK_STRIDE of an exact grid).
PSI_CHECK_STRIDE = 4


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


def quintic_hermite_coefficients(
    x: FloatArray,
    left: tuple[FloatArray, FloatArray, FloatArray],
    right: tuple[FloatArray, FloatArray, FloatArray],
) -> FloatArray:
    """Power-basis coefficients of the piecewise quintic through values and two derivatives.

    Parameters
    ----------
    x : ndarray, shape (n + 1,)
        Strictly increasing breakpoints.
    left, right : (y, y', y''), each ndarray of shape (n, ...)
        The value and first and second derivatives at each interval's left and
        right end (separate, so that derivatives may jump at a breakpoint).

    Returns
    -------
    ndarray, shape (6, n, ...)
        ``c[k, j]`` multiplies ``(x - x_j)^(5 - k)`` on interval j, the layout
        of :class:`scipy.interpolate.PPoly`. With u = (x - x_j) / w the
        polynomial is ``sum a_k u^k`` with ``a_0, a_1, a_2 = y, w y', w^2 y'' / 2``
        at the left end and ``a_3, a_4, a_5`` fitting the right end.
    """
    y0, dy0, ddy0 = left
    y1, dy1, ddy1 = right
    w = np.diff(x).reshape((-1,) + (1,) * (y0.ndim - 1))
    d0, d1 = w * dy0, w * dy1
    e0, e1 = w * w * ddy0, w * w * ddy1
    a2 = e0 / 2.0
    gap = y1 - (y0 + d0 + a2)
    gap1 = d1 - (d0 + e0)
    gap2 = e1 - e0
    a = [
        y0,
        d0,
        a2,
        10.0 * gap - 4.0 * gap1 + gap2 / 2.0,
        -15.0 * gap + 7.0 * gap1 - gap2,
        6.0 * gap - 3.0 * gap1 + gap2 / 2.0,
    ]
    return np.stack([a[k] / w**k for k in range(5, -1, -1)])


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


#: Interval lookup: the arc-length table has this many bins per interval of the
#: parameter grid (at least), so a bin holds at most LOOKUP_STEPS interval starts.
LOOKUP_BINS = 2
LOOKUP_STEPS = 3


class _Piecewise:
    """Piecewise polynomials of degree 5 with several channels, evaluated in one pass.

    :class:`scipy.interpolate.PPoly` holds the same coefficients, but finds each
    point's interval by binary search and reads its coefficients with the
    degree as the slowest axis (six scattered reads a point): 120-160 ns a
    point on random arc lengths here. This finds the interval through a
    uniform bin table (O(1): the bin's first interval, then at most
    :data:`LOOKUP_STEPS` steps) and stores each interval's coefficients
    contiguously: 60-90 ns a point.

    Parameters
    ----------
    x : ndarray, shape (n + 1,)
        Breakpoints, increasing from 0.
    coef : ndarray, shape (6, n, C)
        The layout of :class:`~scipy.interpolate.PPoly` (``coef[k, j]``
        multiplies ``(x - x_j)^(5 - k)``).
    """

    def __init__(self, x: FloatArray, coef: FloatArray) -> None:
        n = coef.shape[1]
        self.x = x
        self.table = np.ascontiguousarray(np.transpose(coef, (1, 2, 0)))  # (n, C, 6)
        bins = LOOKUP_BINS * n
        while True:
            self.scale = bins / float(x[-1])
            edges = np.arange(bins + 1) / self.scale
            first = np.clip(np.searchsorted(x, edges, side="right") - 1, 0, n - 1)
            self.steps = int(np.max(first[1:] - first[:-1]))
            if self.steps <= LOOKUP_STEPS or bins >= 64 * n:
                break
            bins *= 2
        self.first = first[:-1]
        self.bins = bins
        self._subsets: dict[tuple[int, ...], FloatArray] = {}

    def __call__(self, s: FloatArray, channels: tuple[int, ...] | None = None) -> FloatArray:
        """The channels at ``s`` (within [0, x[-1]], NaN allowed), shape (M, C): every
        one, or ``channels`` (in that order; their own contiguous table, so that only
        their coefficients are gathered)."""
        table = self.table
        if channels is not None:
            sub = self._subsets.get(channels)
            if sub is None:
                sub = self._subsets[channels] = np.ascontiguousarray(self.table[:, channels, :])
            table = sub
        bad = None if math.isfinite(float(np.sum(s))) else ~np.isfinite(s)
        if bad is not None:
            s = np.where(bad, 0.0, s)
        n = self.table.shape[0]
        # s >= 0 here (a value a rounding below 0 truncates to bin 0)
        # (np.take rather than fancy indexing: the same gather, a third faster on (M, C, 6))
        j = np.take(self.first, np.minimum((s * self.scale).astype(np.intp), self.bins - 1))
        for _ in range(self.steps):
            j += s >= np.take(self.x, np.minimum(j + 1, n))
        np.minimum(j, n - 1, out=j)
        u = s - np.take(self.x, j)
        powers = np.empty((s.size, 6))
        powers[:, 5] = 1.0
        powers[:, 4] = u
        for k in range(3, -1, -1):
            np.multiply(powers[:, k + 1], u, out=powers[:, k])
        out: FloatArray = np.einsum("mk,mck->mc", powers, np.take(table, j, axis=0))
        if bad is not None:
            out[bad] = np.nan
        return out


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
    psi_error : float
        The largest difference (rad) found between the fast evaluation's psi
        and the curve's own (:meth:`evaluate`); above :data:`PSI_TOLERANCE`
        evaluation goes through the curve instead.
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
        self._fast: _Piecewise | None = None
        self.psi_error = self._build_interpolant()
        grid = self.evaluate(np.arange(n) * self.h)
        self.s = grid.s
        self.psi = grid.psi
        self.kappa = grid.kappa
        self.dkappa = grid.dkappa
        self.points = grid.point
        for arr in (self.s, self.psi, self.kappa, self.dkappa, self.points):
            arr.flags.writeable = False

    # -- state (a profile kept between processes, :mod:`tactloc.io.profile_cache`) --

    #: The arrays that make up a profile besides its curve (:meth:`state`).
    _STATE_ARRAYS = (
        "_node_t", "_node_s", "_node_speed", "_end_speed", "_node_psi", "_node_kappa",
        "_node_d", "s", "psi", "kappa", "dkappa", "points",
    )  # fmt: skip

    def state(self) -> dict[str, np.ndarray]:
        """Everything computed at construction, as named arrays (no curve, no objects):
        :meth:`from_state` rebuilds the profile from them without evaluating the curve."""
        out = {name: np.asarray(getattr(self, name)) for name in self._STATE_ARRAYS}
        out["scalars"] = np.array(
            [self.resolution, self.perimeter, self.h, self.psi_error, self.total_turning],
            dtype=float,
        )
        if self._fast is not None:
            f = self._fast
            out["fast_x"], out["fast_table"], out["fast_first"] = f.x, f.table, f.first
            out["fast_scalars"] = np.array([f.scale, f.steps, f.bins], dtype=float)
        return out

    @classmethod
    def from_state(cls, curve: Curve, state: dict[str, np.ndarray]) -> Profile:
        """The profile of ``curve`` whose :meth:`state` this is (the caller vouches that it
        came from this curve and this code: :mod:`tactloc.io.profile_cache` keys it so).

        Raises
        ------
        ValueError
            When an array is missing or inconsistent.
        """
        prof = cls.__new__(cls)
        prof.curve = curve
        try:
            res, perimeter, h, psi_error, turning = (float(v) for v in state["scalars"])
            for name in cls._STATE_ARRAYS:
                setattr(prof, name, np.asarray(state[name]))
            prof._fast = None
            if "fast_table" in state:
                fast = _Piecewise.__new__(_Piecewise)
                fast.x = np.asarray(state["fast_x"])
                fast.table = np.ascontiguousarray(state["fast_table"])
                fast.first = np.asarray(state["fast_first"]).astype(np.intp)
                scale, steps, bins = (float(v) for v in state["fast_scalars"])
                fast.scale, fast.steps, fast.bins = scale, int(steps), int(bins)
                fast._subsets = {}
                if fast.table.shape[0] != fast.x.size - 1 or fast.first.size != fast.bins:
                    raise ValueError("the fast evaluator's arrays do not agree")
                prof._fast = fast
        except KeyError as exc:
            raise ValueError(f"the profile state lacks {exc}") from None
        prof.resolution = int(res)
        prof.perimeter, prof.h = perimeter, h
        prof.psi_error, prof.total_turning = psi_error, turning
        if prof.s.shape != (prof.resolution,) or prof.points.shape != (prof.resolution, 2):
            raise ValueError("the profile state's grid does not match its resolution")
        for arr in (prof.s, prof.psi, prof.kappa, prof.dkappa, prof.points):
            arr.flags.writeable = False
        return prof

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
        # each interval's right end from inside it: at a breakpoint the speed (and
        # its derivative) may jump (lines and arcs; NURBS with repeated knots)
        end_speed, end_dspeed = speed[1:].copy(), dspeed[1:].copy()
        on = np.flatnonzero(np.isin(t[1:], bps))
        if on.size:
            left = curve.derivatives(np.nextafter(t[1:][on], -np.inf), 3)
            ls, lds, _, _ = _differential(left)
            end_speed[on], end_dspeed[on] = ls, lds
        dt = np.diff(t)
        # Hermite-corrected trapezoid rule: exact for cubic speed, O(h^5) per interval
        ds = dt / 2.0 * (speed[:-1] + end_speed) + dt**2 / 12.0 * (dspeed[:-1] - end_dspeed)
        self._node_t = t
        self._node_s = np.r_[0.0, np.cumsum(ds)]
        self._node_speed = speed
        self._end_speed = end_speed
        self._node_psi = np.unwrap(np.arctan2(d[1, :, 1], d[1, :, 0]))
        self._node_kappa = kappa
        self._node_d = d
        # the turning of one period; 2 pi for a simple counterclockwise curve
        self.total_turning = float(self._node_psi[-1] - self._node_psi[0])

    def _build_interpolant(self) -> float:
        """The piecewise-quintic evaluator over the parameter grid; returns its psi error.

        On every parameter-grid interval (their ends lie on the curve's
        breakpoints, so each is inside one smooth piece) x, y and psi are
        quintic Hermite in s from their exact values and two derivatives at
        the nodes (x' = cos psi, x'' = -kappa sin psi, psi' = kappa, psi'' =
        kappa'); kappa is cubic Hermite from kappa and kappa'. Evaluated in
        one pass for all of them (tens of ns per point; :class:`_Piecewise`).
        Its psi error is measured against the curve at interval midpoints
        (every :data:`PSI_CHECK_STRIDE`-th); above
        :data:`PSI_TOLERANCE` the interpolant is not used.
        """
        s, t = self._node_s, self._node_t
        breaks = np.r_[np.asarray(self.curve.breakpoints, dtype=float), self.curve.period]
        ends = []
        for side, nodes in ((np.inf, slice(0, -1)), (-np.inf, slice(1, None))):
            # one-sided at the breakpoints (where derivatives may jump), from inside each interval
            d = self._node_d[:, nodes].copy()
            tn = t[nodes]
            on = np.isin(tn, breaks)
            if np.any(on):
                d[:, on] = self.curve.derivatives(np.nextafter(tn[on], side), 3)
            _, _, k, dk = _differential(d)
            raw = np.arctan2(d[1, :, 1], d[1, :, 0])
            ref = self._node_psi[nodes]
            psi = ref + (raw - ref + math.pi) % (2.0 * math.pi) - math.pi
            c, si = np.cos(psi), np.sin(psi)
            ends.append(
                (
                    np.column_stack([d[0, :, 0], d[0, :, 1], psi]),
                    np.column_stack([c, si, k]),
                    np.column_stack([-k * si, k * c, dk]),
                    k,
                    dk,
                )
            )
        (y0, dy0, ddy0, k0, dk0), (y1, dy1, ddy1, k1, dk1) = ends
        quint = quintic_hermite_coefficients(s, (y0, dy0, ddy0), (y1, dy1, ddy1))
        # kappa: cubic Hermite from kappa and kappa', padded to degree 5; then kappa'
        w = np.diff(s)
        d0, d1 = w * dk0, w * dk1
        gap = k1 - k0
        a = [k0, d0, 3.0 * gap - 2.0 * d0 - d1, -2.0 * gap + d0 + d1]
        kap = np.zeros((6, w.size))
        dkap = np.zeros((6, w.size))
        for j in range(4):
            kap[5 - j] = a[j] / w**j
        for j in range(1, 4):
            dkap[6 - j] = j * a[j] / w**j
        coef = np.concatenate([quint, kap[:, :, None], dkap[:, :, None]], axis=2)
        fast = _Piecewise(s, coef)
        mid = (s[:-1:PSI_CHECK_STRIDE] + s[1::PSI_CHECK_STRIDE]) / 2.0
        want = self._evaluate_curve(mid).psi
        got = fast(mid)[:, 2]
        err = float(np.max(np.abs(got - want))) if mid.size else 0.0
        if err <= PSI_TOLERANCE:
            self._fast = fast
        return err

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
        return hermite_cubic(u, t0, t1, w / self._node_speed[j], w / self._end_speed[j])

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
        if self._fast is None:
            return self._evaluate_curve(sa)
        turns = np.floor(sa / self.perimeter)
        sw = sa - turns * self.perimeter
        v = self._fast(sw)
        psi = v[:, 2] + (2.0 * math.pi) * turns
        return CurveSample(sa, v[:, :2], psi, v[:, 3], v[:, 4])

    def evaluate_curve(self, s: ArrayLike) -> CurveSample:
        """:meth:`evaluate` from the curve's own derivatives at t(s) (the reference of
        the fast evaluation; slower: the curve is evaluated at every point)."""
        return self._evaluate_curve(np.atleast_1d(np.asarray(s, dtype=float)))

    def _evaluate_curve(self, sa: FloatArray) -> CurveSample:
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

    def psi_kappa(self, s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Unwrapped tangent angle psi (rad) and curvature kappa (1/m) at arc lengths ``s``,
        each shape (M,): :meth:`evaluate`'s two channels that a fit needs, at about
        half its cost."""
        sa = np.atleast_1d(np.asarray(s, dtype=float))
        if self._fast is None or sa.ndim != 1 or sa.size > EVAL_BLOCK:
            ev = self.evaluate(sa)
            return ev.psi, ev.kappa
        turns = np.floor(sa / self.perimeter)
        v = self._fast(sa - turns * self.perimeter, (2, 3))
        return v[:, 0] + (2.0 * math.pi) * turns, v[:, 1]

    def curvature(self, s: ArrayLike) -> FloatArray:
        """Curvature kappa(s), 1/m, shape (M,) (second derivatives only: cheaper than evaluate)."""
        sa = np.atleast_1d(np.asarray(s, dtype=float))
        if sa.ndim == 1 and sa.size > EVAL_BLOCK:
            return np.concatenate(
                [self.curvature(sa[i : i + EVAL_BLOCK]) for i in range(0, sa.size, EVAL_BLOCK)]
            )
        if self._fast is not None:
            return np.asarray(self._fast(np.mod(sa, self.perimeter), (3,))[:, 0], dtype=float)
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
