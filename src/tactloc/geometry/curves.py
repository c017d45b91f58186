"""Closed planar curve types and their derivatives with respect to their own parameter.

Every curve is a periodic map ``t -> alpha(t)`` on ``[0, period)``, counterclockwise,
starting (``t = 0``) at the point the shape format names as the start point.
:meth:`Curve.derivatives` gives the point and its first derivatives in one call,
which is all :mod:`tactloc.geometry.profile` needs to build the arc-length profile.

The curve types:

* :class:`PiecewiseRationalCurve` -- periodic cubic interpolating splines, periodic
  B-splines and NURBS, all held as piecewise polynomials of the homogeneous
  coordinates ``(w x, w y, w)`` (``w = 1`` when not rational);
* :class:`EllipseCurve`;
* :class:`PolarCurve` -- ``r(phi)`` about a centre: limacons and parsed expressions.
"""

from __future__ import annotations

import hashlib
import json
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from tactloc._types import FloatArray

__all__ = [
    "Curve",
    "EllipseCurve",
    "PiecewiseRationalCurve",
    "PolarCurve",
    "bspline_curve",
    "ellipse_curve",
    "limacon_curve",
    "polar_curve",
    "spline_curve",
]


class Curve(ABC):
    """A closed, simple, counterclockwise planar curve, parameterized on ``[0, period)``."""

    #: The type name used in shape files (``spline``, ``bspline``, ...).
    kind: str = ""

    @property
    @abstractmethod
    def period(self) -> float:
        """Length of the parameter interval of one turn."""

    @property
    def breakpoints(self) -> FloatArray:
        """Parameters in ``[0, period)`` where higher derivatives may jump (always holds 0).

        Sampling grids put a node on every breakpoint so that each grid interval
        is smooth.
        """
        return np.zeros(1)

    @abstractmethod
    def derivatives(self, t: ArrayLike, order: int = 3) -> FloatArray:
        """Point and derivatives at parameters ``t``.

        Parameters
        ----------
        t : array_like, shape (M,)
            Parameters; any real value (the curve is periodic).
        order : int
            Highest derivative wanted (0 to 3).

        Returns
        -------
        ndarray, shape (order + 1, M, 2)
            Row k holds d^k alpha / dt^k in metres per parameter unit^k.
        """

    @abstractmethod
    def canonical(self) -> dict[str, Any]:
        """The curve's definition after defaults and ``scale``: the basis of :meth:`sha256`."""

    def sha256(self) -> str:
        """SHA-256 of the canonical definition (two files for the same outline agree)."""
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _wrap_parameter(t: ArrayLike, period: float) -> FloatArray:
    return np.asarray(np.mod(np.atleast_1d(np.asarray(t, dtype=float)), period), dtype=float)


class PiecewiseRationalCurve(Curve):
    """A periodic piecewise-polynomial (optionally rational) curve.

    Parameters
    ----------
    breaks : ndarray, shape (m + 1,)
        Increasing breakpoints of one period, ``breaks[0] == 0``.
    coefficients : ndarray, shape (k + 1, m, 3)
        Local power-basis coefficients of the homogeneous coordinates
        ``(w x, w y, w)`` on each piece, highest power first (the layout of
        :class:`scipy.interpolate.PPoly`).
    kind : str
        ``spline`` or ``bspline``.
    definition : dict
        The canonical definition (for :meth:`canonical`).
    """

    def __init__(
        self,
        breaks: FloatArray,
        coefficients: FloatArray,
        kind: str,
        definition: dict[str, Any],
    ) -> None:
        self._breaks = np.asarray(breaks, dtype=float)
        self._c = np.asarray(coefficients, dtype=float)
        self.kind = kind
        self._definition = definition
        # polynomial (not rational) exactly when w is the constant 1 on every piece
        self._rational = not (
            np.all(self._c[:-1, :, 2] == 0.0) and np.all(self._c[-1, :, 2] == 1.0)
        )

    @property
    def period(self) -> float:
        return float(self._breaks[-1])

    @property
    def breakpoints(self) -> FloatArray:
        return np.array(self._breaks[:-1], dtype=float)

    def canonical(self) -> dict[str, Any]:
        return self._definition

    def _homogeneous(self, t: FloatArray, order: int) -> FloatArray:
        """Derivatives of (w x, w y, w), shape (order + 1, M, 3), one interval search."""
        idx = np.clip(np.searchsorted(self._breaks, t, side="right") - 1, 0, len(self._breaks) - 2)
        dx = (t - self._breaks[idx])[:, None]
        c = self._c[:, idx, :]  # (k+1, M, 3)
        deg = c.shape[0] - 1
        out = np.zeros((order + 1, t.shape[0], 3))
        for nu in range(order + 1):
            acc = np.zeros((t.shape[0], 3))
            for j in range(deg - nu + 1):  # power p = deg - j, derivative nu
                p = deg - j
                if p < nu:
                    break
                factor = math.perm(p, nu)
                acc = acc * dx + factor * c[j]
            out[nu] = acc
        return out

    def derivatives(self, t: ArrayLike, order: int = 3) -> FloatArray:
        tt = _wrap_parameter(t, self.period)
        h = self._homogeneous(tt, order)
        if not self._rational:
            return h[:, :, :2]
        # Quotient rule for alpha = P / w, applied order by order:
        # P^(n) = sum_k C(n, k) w^(k) alpha^(n-k)  =>  alpha^(n) = (P^(n) - sum_{k>=1} ...) / w
        w = h[:, :, 2:3]
        out = np.zeros((order + 1, tt.shape[0], 2))
        for n in range(order + 1):
            acc = h[n, :, :2].copy()
            for k in range(1, n + 1):
                acc -= math.comb(n, k) * w[k] * out[n - k]
            out[n] = acc / w[0]
        return out


def spline_curve(
    points: ArrayLike, parameterization: str = "chord", definition: dict[str, Any] | None = None
) -> PiecewiseRationalCurve:
    """The periodic C2 cubic spline interpolating ``points`` in order and closing back.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Distinct consecutive points, n >= 4, in metres, counterclockwise.
    parameterization : {"chord", "centripetal", "uniform"}
        Knot spacing: the distance between consecutive points, its square root, or 1.
    definition : dict, optional
        Canonical definition to record; built from the arguments when omitted.
    """
    from scipy.interpolate import CubicSpline

    pts = np.asarray(points, dtype=float)
    closed = np.vstack([pts, pts[:1]])
    gaps = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    if parameterization == "chord":
        steps = gaps
    elif parameterization == "centripetal":
        steps = np.sqrt(gaps)
    else:
        steps = np.ones_like(gaps)
    knots = np.r_[0.0, np.cumsum(steps)]
    spline = CubicSpline(knots, closed, bc_type="periodic")
    c = np.concatenate([spline.c, np.zeros((4, len(knots) - 1, 1))], axis=2)
    c[-1, :, 2] = 1.0
    if definition is None:
        definition = {
            "type": "spline",
            "points": pts.tolist(),
            "parameterization": parameterization,
        }
    return PiecewiseRationalCurve(knots, c, "spline", definition)


def bspline_curve(
    control_points: ArrayLike,
    degree: int = 3,
    weights: ArrayLike | None = None,
    knots: ArrayLike | None = None,
    definition: dict[str, Any] | None = None,
) -> PiecewiseRationalCurve:
    """A closed (periodic) B-spline or NURBS curve.

    Parameters
    ----------
    control_points : array_like, shape (n, 2)
        Control points P_0 .. P_{n-1}, n >= degree + 1.
    degree : int
        Polynomial degree k (2 to 5).
    weights : array_like, shape (n,), optional
        Positive NURBS weights; all 1 when omitted.
    knots : array_like, shape (n + 1,), optional
        One period of strictly increasing knots ``u_0 < ... < u_n``; uniform
        (``u_i = i``) when omitted.

    Notes
    -----
    The knot vector is extended periodically, ``u_{i + n} = u_i + (u_n - u_0)``;
    control point ``P_i`` (indices modulo n) weights the basis function
    ``N_{i,k}`` supported on ``[u_i, u_{i+k+1}]``. The curve starts (s = 0) at
    parameter ``u_0``, where it is the blend of ``P_{n-k}, ..., P_{n-1}, P_0``
    (for a cubic with uniform knots: ``(P_{n-3} + 4 P_{n-2} + P_{n-1})/6``).
    """
    from scipy.interpolate import BSpline, PPoly

    pts = np.asarray(control_points, dtype=float)
    n = len(pts)
    k = int(degree)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    u = np.arange(n + 1, dtype=float) if knots is None else np.asarray(knots, dtype=float)
    period = u[-1] - u[0]
    u = u - u[0]
    base = u[:-1]
    ext_idx = np.arange(-k, n + k + 1)
    ext = base[np.mod(ext_idx, n)] + period * np.floor_divide(ext_idx, n)
    hom = np.column_stack([pts * w[:, None], w])
    coef = hom[np.mod(np.arange(-k, n), n)]
    pieces = [PPoly.from_spline(BSpline(ext, coef[:, i], k)) for i in range(3)]
    # keep the pieces of one period [0, period]
    x = pieces[0].x
    lo = int(np.searchsorted(x, 0.0 - 1e-12 * period))
    hi = int(np.searchsorted(x, period + 1e-12 * period))
    breaks = x[lo:hi].copy()
    c = np.stack([pp.c[:, lo : hi - 1] for pp in pieces], axis=2)
    keep = np.diff(breaks) > 0
    c = c[:, keep, :]
    breaks = np.r_[breaks[:-1][keep], breaks[-1]]
    breaks[0] = 0.0
    breaks[-1] = period
    if definition is None:
        definition = {
            "type": "bspline",
            "degree": k,
            "control_points": pts.tolist(),
            "weights": w.tolist(),
            "knots": u.tolist(),
        }
    return PiecewiseRationalCurve(breaks, c, "bspline", definition)


class EllipseCurve(Curve):
    """``alpha(t) = c + R(rotation) (a cos t, b sin t)``, t in [0, 2 pi); starts at the a axis."""

    kind = "ellipse"

    def __init__(
        self, a: float, b: float, center: Sequence[float] = (0.0, 0.0), rotation: float = 0.0
    ) -> None:
        self.a = float(a)
        self.b = float(b)
        self.center = (float(center[0]), float(center[1]))
        self.rotation = float(rotation)

    @property
    def period(self) -> float:
        return 2.0 * math.pi

    def canonical(self) -> dict[str, Any]:
        return {
            "type": "ellipse",
            "a": self.a,
            "b": self.b,
            "center": list(self.center),
            "rotation": self.rotation,
        }

    def derivatives(self, t: ArrayLike, order: int = 3) -> FloatArray:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        cr, sr = math.cos(self.rotation), math.sin(self.rotation)
        out = np.empty((order + 1, tt.shape[0], 2))
        for n in range(order + 1):
            x = self.a * np.cos(tt + n * math.pi / 2)
            y = self.b * np.sin(tt + n * math.pi / 2)
            out[n, :, 0] = cr * x - sr * y
            out[n, :, 1] = sr * x + cr * y
        out[0, :, 0] += self.center[0]
        out[0, :, 1] += self.center[1]
        return out


class PolarCurve(Curve):
    """``alpha(phi) = c + r(phi) (cos phi, sin phi)``, phi in [0, 2 pi).

    Parameters
    ----------
    radius_jet : callable
        ``radius_jet(phi, order)`` returns an array of shape (order + 1, M) whose
        row k is d^k r / d phi^k.
    kind : str
        ``limacon`` or ``polar``.
    definition : dict
        Canonical definition.
    """

    def __init__(
        self,
        radius_jet: Callable[[FloatArray, int], FloatArray],
        kind: str,
        definition: dict[str, Any],
        center: Sequence[float] = (0.0, 0.0),
    ) -> None:
        self._jet = radius_jet
        self.kind = kind
        self._definition = definition
        self.center = (float(center[0]), float(center[1]))

    @property
    def period(self) -> float:
        return 2.0 * math.pi

    def canonical(self) -> dict[str, Any]:
        return self._definition

    def radius(self, phi: ArrayLike, order: int = 0) -> FloatArray:
        """r and its derivatives, shape (order + 1, M)."""
        return self._jet(np.atleast_1d(np.asarray(phi, dtype=float)), order)

    def derivatives(self, t: ArrayLike, order: int = 3) -> FloatArray:
        phi = np.atleast_1d(np.asarray(t, dtype=float))
        r = self._jet(phi, order)
        out = np.zeros((order + 1, phi.shape[0], 2))
        for n in range(order + 1):
            for k in range(n + 1):
                # d^k/dphi^k (cos, sin) = (cos, sin)(phi + k pi/2)
                coef = math.comb(n, k) * r[n - k]
                out[n, :, 0] += coef * np.cos(phi + k * math.pi / 2)
                out[n, :, 1] += coef * np.sin(phi + k * math.pi / 2)
        out[0, :, 0] += self.center[0]
        out[0, :, 1] += self.center[1]
        return out


def ellipse_curve(
    a: float, b: float, center: Sequence[float] = (0.0, 0.0), rotation: float = 0.0
) -> EllipseCurve:
    """An ellipse with semi-axes ``a`` (along x before rotation) and ``b``."""
    return EllipseCurve(a, b, center, rotation)


def limacon_curve(a: float, b: float) -> PolarCurve:
    """The limacon r(phi) = b + a cos(phi) about the origin (``b > a > 0``)."""

    def jet(phi: FloatArray, order: int) -> FloatArray:
        out = np.empty((order + 1, phi.shape[0]))
        out[0] = b + a * np.cos(phi)
        for n in range(1, order + 1):
            out[n] = a * np.cos(phi + n * math.pi / 2)
        return out

    return PolarCurve(jet, "limacon", {"type": "limacon", "a": float(a), "b": float(b)})


def polar_curve(expression: str, scale: float = 1.0) -> PolarCurve:
    """The polar curve r(phi) = scale * expression(phi) about the origin.

    ``expression`` is parsed by :func:`tactloc.geometry.expr.parse_expression`.
    """
    from tactloc.geometry.expr import parse_expression

    expr = parse_expression(expression)

    def jet(phi: FloatArray, order: int) -> FloatArray:
        return scale * expr.jet(phi, order)

    return PolarCurve(jet, "polar", {"type": "polar", "r": expression, "scale": float(scale)})


class MirroredCurve(Curve):
    """A curve's mirror image across the y axis, traversed the other way so that it stays
    counterclockwise: ``alpha_m(t) = M alpha(T - t)`` with M = diag(-1, 1), T the period.

    A part placed upside down (``localize --allow-flipped``). Its start point is
    the mirror of the original's; arc length runs counterclockwise on it as on
    every outline.
    """

    kind = "mirrored"

    def __init__(self, base: Curve) -> None:
        self.base = base

    @property
    def period(self) -> float:
        return self.base.period

    @property
    def breakpoints(self) -> FloatArray:
        period = self.base.period
        return np.asarray(
            np.unique(np.mod(period - np.asarray(self.base.breakpoints, dtype=float), period)),
            dtype=float,
        )

    def canonical(self) -> dict[str, Any]:
        return {"type": "mirrored", "of": self.base.canonical()}

    def _base_parameter(self, t: ArrayLike) -> FloatArray:
        """The base's parameter T - t for ``t``, on the side of a breakpoint the mirror's
        convention asks for.

        A curve evaluated exactly on a breakpoint gives the piece that starts there (the
        right-hand limit; the left one is asked for at ``nextafter(t, -inf)``). Mirrored,
        the piece to the right of t is the base's piece to the *left* of T - t: on a
        mirrored breakpoint (or where T - t rounds onto one of the base's), and to its
        right, the base is evaluated one step below its breakpoint. Otherwise the pieces
        of a line-and-arc outline (a DXF part) swap sides at every joint: the speed jumps
        there, and the mirror's perimeter came out 1e-5 short of the base's.
        """
        period = self.base.period
        w = _wrap_parameter(t, period)
        tt = period - w  # in (0, period]
        base_bps = np.sort(np.asarray(self.base.breakpoints, dtype=float))
        mirror_bps = np.mod(period - base_bps, period)  # base_bps[j] <-> mirror_bps[j]
        order = np.argsort(mirror_bps)
        i = np.minimum(np.searchsorted(mirror_bps[order], w), base_bps.size - 1)
        on_mirror = mirror_bps[order][i] == w
        k = np.minimum(np.searchsorted(base_bps, np.mod(tt, period)), base_bps.size - 1)
        on_base = base_bps[k] == np.mod(tt, period)
        hit = on_mirror | on_base
        if np.any(hit):
            j = np.where(on_mirror, order[i], k)[hit]
            left = w[hit] >= mirror_bps[j]  # at or right of the mirror's breakpoint
            b = np.where(base_bps[j] == 0.0, period, base_bps[j])  # 0 is T from the left
            tt[hit] = np.where(left, np.nextafter(b, -np.inf), np.mod(b, period))
        return tt

    def derivatives(self, t: ArrayLike, order: int = 3) -> FloatArray:
        tt = self._base_parameter(t)
        d = np.array(self.base.derivatives(tt, order), dtype=float)
        for k in range(order + 1):
            if k % 2:
                d[k] = -d[k]  # d/dt of alpha(T - t)
        d[..., 0] = -d[..., 0]  # the mirror
        return d
