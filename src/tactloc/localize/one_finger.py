r"""All boundary segments of a given arc length and total curvature (one finger).

Given the arc length L rolled and the total curvature :math:`\theta` turned,
find every start s with :math:`\phi_L(s) = \Phi(s, s + L) = \theta`.

Two complete methods, tested to give the same set:

* :func:`search_segments` (the default): the window function is sampled on the
  profile's uniform grid in one vectorized pass (the end point s + L sits at a
  constant fraction of a grid cell, so the cubic Hermite weights are scalars),
  sign changes bracket the crossings, and every local extremum of
  :math:`\phi_L - \theta` that comes near zero is examined on the exact curve,
  so that two roots inside one cell and touching roots are not lost. Each root
  is polished with :func:`scipy.optimize.elementwise.find_root` on the exact
  evaluator.
* :func:`march_segments` (``method="marching"``, the later paper's section 2):
  two end points marching forward alternately (Case 1 / Case 2), with the
  domain split at inflections of the integrand into the four modes; bisection in
  the mixed modes. See :mod:`tactloc.localize.marching`.

Both handle L < 0 (rolling back: the segment is [s + L, s] and theta is its
negated turning), L longer than the perimeter, theta beyond 2 pi and wrapping
past s = 0. Where the window function is constant and equal to theta over an
interval (a circular arc longer than the segment), the solutions form a
continuum, reported as an interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.geometry.periodic import runs
from tactloc.geometry.profile import Profile

__all__ = [
    "PHI_TOL",
    "SegmentSet",
    "grid_window",
    "runs",
    "search_segments",
]


#: Two totals of curvature closer than this (rad) are equal: roots are polished
#: until |phi_L - theta| is below it, and a window this flat is a continuum.
PHI_TOL = 1e-10
#: Roots are located to this fraction of the perimeter.
S_XTOL = 1e-12


@dataclass(frozen=True)
class SegmentSet:
    """Every start of a segment with arc length L and total curvature theta.

    Attributes
    ----------
    length, theta : float
        The query (metres, radians).
    starts : ndarray, shape (K,)
        Isolated solutions s in [0, P), sorted, metres.
    intervals : ndarray, shape (J, 2)
        Continua [a, b] (b may exceed P when the interval wraps past s = 0).
    tangent : ndarray of bool, shape (K,)
        True where phi_L only touches theta (a double root).
    steps : int
        Work done, in grid increments (for :func:`march_segments`) or grid
        samples scanned (for :func:`search_segments`).
    """

    length: float
    theta: float
    starts: FloatArray
    intervals: FloatArray
    tangent: NDArray[np.bool_]
    steps: int = 0


def grid_window(profile: Profile, length: float) -> FloatArray:
    r"""phi_L at every grid sample, shape (N,), by cubic Hermite interpolation of psi.

    The end point :math:`s_k + L` lies at the same fraction f of a grid cell for
    every k, so the interpolation weights are four scalars and the whole pass
    is a handful of array operations. Accurate to O(h^4 psi'''') away from
    spline knots, which is all a bracketing scan needs (roots are polished on
    the exact curve).
    """
    n = profile.resolution
    q = length / profile.h
    m = math.floor(q)
    f = q - m
    turns, j0 = divmod(m, n)
    psi2, kap2 = profile.two_turns
    y0, y1 = psi2[j0 : j0 + n], psi2[j0 + 1 : j0 + n + 1]
    d0, d1 = kap2[j0 : j0 + n], kap2[j0 + 1 : j0 + n + 1]
    f2, f3 = f * f, f * f * f
    h = profile.h
    end = (2 * f3 - 3 * f2 + 1) * y0
    end += (-2 * f3 + 3 * f2) * y1
    end += ((f3 - 2 * f2 + f) * h) * d0
    end += ((f3 - f2) * h) * d1
    end -= profile.psi
    end += 2.0 * math.pi * turns
    return end


def _exact_window(profile: Profile, length: float, theta: float):  # type: ignore[no-untyped-def]
    def g(s: FloatArray) -> FloatArray:
        return profile.window(s, length) - theta

    return g


def search_segments(
    profile: Profile,
    length: float,
    theta: float,
    *,
    phi_tol: float = PHI_TOL,
) -> SegmentSet:
    """All s in [0, P) with Phi(s, s + L) = theta (vectorized grid scan + polishing).

    Parameters
    ----------
    profile : Profile
    length : float
        L, metres; negative when the finger rolled back.
    theta : float
        Total curvature turned, radians.
    phi_tol : float
        Equality tolerance on total curvature (radians), see :data:`PHI_TOL`.

    Returns
    -------
    SegmentSet
    """
    from scipy.optimize import elementwise

    p = profile.perimeter
    h = profile.h
    n = profile.resolution
    g = grid_window(profile, length) - theta
    exact = _exact_window(profile, length, theta)
    xtol = S_XTOL * p
    tol = {"xatol": xtol, "xrtol": 0.0, "fatol": 0.0, "frtol": 0.0}

    # continua: runs of samples where the window is flat at theta
    flat = np.abs(g) <= phi_tol
    intervals = runs(flat, 3)
    in_run = np.zeros(n, dtype=bool)
    for a, b in intervals:  # a handful of runs
        idx = np.arange(a, b + 1) % n
        in_run[idx] = True
    # crossings: sign changes between consecutive samples (cyclic)
    gn = np.roll(g, -1)
    cross = (np.signbit(g) != np.signbit(gn)) & ~in_run & ~np.roll(in_run, -1)
    lo_k = np.flatnonzero(cross)
    roots: list[FloatArray] = []
    tangent: list[NDArray[np.bool_]] = []
    if lo_k.size:
        lo = lo_k * h
        hi = lo + h
        glo, ghi = exact(lo), exact(hi)
        ok = np.signbit(glo) != np.signbit(ghi)
        # the cheap grid value may disagree with the exact one at a bracket end:
        # widen those by one cell each side and look again
        if not np.all(ok):
            lo2, hi2 = lo[~ok] - h, hi[~ok] + h
            ok2 = np.signbit(exact(lo2)) != np.signbit(exact(hi2))
            lo = np.r_[lo[ok], lo2[ok2]]
            hi = np.r_[hi[ok], hi2[ok2]]
        else:
            lo, hi = lo[ok], hi[ok]
        if lo.size:
            res = elementwise.find_root(exact, (lo, hi), tolerances=tol)
            roots.append(np.asarray(res.x))
            tangent.append(np.zeros(lo.size, dtype=bool))
    # extrema of g near zero: a touching root, or two roots inside one cell
    gp = np.roll(g, 1)
    ext = ((g - gp) * (gn - g) <= 0) & ~in_run
    band = _band(profile, length)
    near = ext & (np.abs(g) <= band)
    ek = np.flatnonzero(near)
    if ek.size:
        extra, touch = _examine_extrema(
            profile, length, theta, np.asarray(ek * h, dtype=float), h, phi_tol, tol
        )
        if extra.size:
            roots.append(extra)
            tangent.append(touch)
    starts = np.concatenate(roots) if roots else np.empty(0)
    tang = np.concatenate(tangent) if tangent else np.empty(0, dtype=bool)
    starts, tang = _dedupe(profile, starts, tang, max(10 * xtol, 1e-9 * p))
    ivals = np.array([[a * h, b * h] for a, b in intervals]).reshape(-1, 2)
    return SegmentSet(length, theta, starts, ivals, tang, steps=n)


def _band(profile: Profile, length: float) -> float:
    """How far the grid window may be from the exact one (interpolation error bound).

    A generous multiple of the O(h^2 |Delta kappa'|) error of Hermite
    interpolation across a spline knot, scaled by the largest |kappa'|.
    """
    dk = float(np.max(np.abs(profile.dkappa)))
    return 0.5 * profile.h**2 * dk + 1e-9


def _examine_extrema(
    profile: Profile,
    length: float,
    theta: float,
    s: FloatArray,
    h: float,
    phi_tol: float,
    tol: dict[str, float],
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Exact extremum of phi_L near each grid extremum; roots on either side if it crosses."""
    from scipy.optimize import elementwise

    def dg(x: FloatArray) -> FloatArray:
        return profile.window_derivative(x, length)

    lo, hi = s - h, s + h
    dlo, dhi = dg(lo), dg(hi)
    bracketed = np.signbit(dlo) != np.signbit(dhi)
    ext = s.copy()
    if np.any(bracketed):
        res = elementwise.find_root(dg, (lo[bracketed], hi[bracketed]), tolerances=tol)
        ext[bracketed] = np.asarray(res.x)
    gv = profile.window(ext, length) - theta
    out: list[float] = []
    touch: list[bool] = []

    def exact(x: FloatArray) -> FloatArray:
        return profile.window(x, length) - theta

    for e, val, l0, h0 in zip(ext, gv, lo, hi, strict=True):  # a few extrema, not grid samples
        if abs(val) <= phi_tol:
            out.append(float(e))
            touch.append(True)
            continue
        for a, b in ((l0, e), (e, h0)):
            ga, gb = exact(np.array([a, b]))
            if np.signbit(ga) != np.signbit(gb):
                r = elementwise.find_root(exact, (np.array([a]), np.array([b])), tolerances=tol)
                out.append(float(np.asarray(r.x)[0]))
                touch.append(False)
    return np.array(out), np.array(touch, dtype=bool)


def _dedupe(
    profile: Profile, s: FloatArray, tangent: NDArray[np.bool_], eps: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    if s.size == 0:
        return s, tangent
    w = profile.wrap(s)
    order = np.argsort(w)
    w, tangent = w[order], tangent[order]
    keep = np.r_[True, np.diff(w) > eps]
    w, tangent = w[keep], tangent[keep]
    if w.size > 1 and (w[0] + profile.perimeter - w[-1]) <= eps:
        w, tangent = w[:-1], tangent[:-1]
    return w, tangent
