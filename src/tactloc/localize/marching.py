r"""The marching algorithm of the later paper (section 2), in its general form.

Find every s in [0, P) whose length-L segment carries the integral C of a
function f:

.. math::

    G(s) = \Psi(s + L) - \Psi(s) = C, \qquad \Psi' = f.

With f = kappa this is "all segments with arc length L and total curvature
theta" (:func:`march_segments`); with f = kappa' and C = 0 it is "all
stationary points of phi_L" (:func:`march_stationary`), whose zeros of f are
the vertices instead of the inflections.

The domain of s is split at the zeros z_i of f and at z_i - L into pieces on
which the signs of f(s) and f(s + L) are constant -- the paper's four modes:

* ``+ +`` (convex-convex): Phi(s, t) = Psi(t) - Psi(s) falls in s and rises in
  t, and the two end points march forward alternately: Case 1 (G(s) < C):
  t = s + rho(s) with Phi(s, t) = C, then s = t - L; Case 2 (G(s) > C):
  t = s + L, then s such that Phi(s, t) = C. The iterates increase
  monotonically to the first root (Lemma 1), linearly at the rate
  kappa(a)/kappa(b) in Case 1 (kappa(b)/kappa(a) in Case 2); after each root
  the march restarts just past it;
* ``- -`` (concave-concave): the same on -Psi and -C;
* ``+ -`` and ``- +`` (mixed): G is monotonic (G' = f(s + L) - f(s) has one
  sign), so one bisection per piece.

Both pointers only move forward, so the work is linear in the number N of grid
cells. :attr:`MarchStats.increments` counts the cells the pointers crossed plus
the bisection evaluations: at most 2N + m on a convex outline (m = L/h cells to
place t first) and 5N otherwise, as the paper states.

Psi is represented on the profile's uniform grid by cubic Hermite
interpolation (values and f as slopes); the roots are then polished on the
exact curve.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.geometry.profile import Profile
from tactloc.localize.one_finger import PHI_TOL, S_XTOL, SegmentSet

__all__ = ["MarchStats", "march", "march_segments", "march_stationary"]


#: Alternations allowed without either pointer leaving its grid cell: beyond
#: that the march is crawling (rate kappa(a)/kappa(b) near 1, i.e. a touching
#: root or two roots in one cell) and the cell is examined directly.
SLOW_ITERATIONS = 32
#: Samples of G inside such a cell.
CELL_SAMPLES = 17
#: A stretch where G = C this many grid cells long (or longer) is a continuum (the
#: search's rule: three flat samples in a row); shorter, it is one root at its middle.
CONTINUUM_CELLS = 2
#: A local extremum of G this close to C is a touching root.
STALL_TOL = 1e-8


@dataclass
class MarchStats:
    """Work done by :func:`march`.

    Attributes
    ----------
    increments : int
        Grid cells crossed by the two pointers plus bisection evaluations.
    bisections : int
        Evaluations spent in the mixed modes.
    iterations : int
        Alternations of the two end points.
    trace : list of float
        Successive s iterates, when tracing was asked for.
    continua : list of (float, float)
        Stretches [a, b] where G = C throughout (within PHI_TOL), at least
        :data:`CONTINUUM_CELLS` cells long: found on the way, reported as such.
    """

    increments: int = 0
    bisections: int = 0
    iterations: int = 0
    trace: list[float] = field(default_factory=list)
    continua: list[tuple[float, float]] = field(default_factory=list)


class _Primitive:
    """Psi and f on the uniform grid, extended periodically (Psi(s + P) = Psi(s) + total)."""

    def __init__(self, h: float, psi: FloatArray, f: FloatArray, total: float) -> None:
        self.h = h
        self.n = psi.shape[0]
        self.psi = psi
        self.f = f
        self.total = total

    def node(self, k: int) -> float:
        turns, j = divmod(k, self.n)
        return float(self.psi[j] + turns * self.total)

    def nodes(self, k0: int, k1: int) -> FloatArray:
        """Psi at grid indices k0 .. k1 inclusive (any integers)."""
        k = np.arange(k0, k1 + 1)
        turns, j = np.divmod(k, self.n)
        return np.asarray(self.psi[j] + turns * self.total, dtype=float)

    def __call__(self, x: float) -> float:
        k = math.floor(x / self.h)
        u = x / self.h - k
        j0, j1 = k % self.n, (k + 1) % self.n
        y0, y1 = self.node(k), self.node(k + 1)
        d0, d1 = float(self.f[j0]) * self.h, float(self.f[j1]) * self.h
        u2, u3 = u * u, u * u * u
        return (
            (2 * u3 - 3 * u2 + 1) * y0
            + (u3 - 2 * u2 + u) * d0
            + (-2 * u3 + 3 * u2) * y1
            + (u3 - u2) * d1
        )

    def solve_increasing(
        self, target: float, x0: float, x1: float, stats: MarchStats
    ) -> float | None:
        """The first x in [x0, x1] with Psi(x) = target, Psi increasing there; None if beyond x1.

        The pointer advances cell by cell (counted in ``stats.increments``,
        located with one binary search over the monotone node values), then
        solves inside the cell.
        """
        if self(x1) < target:
            stats.increments += max(0, math.floor(x1 / self.h) - math.floor(x0 / self.h))
            return None
        if self(x0) >= target:
            return x0
        k0, k1 = math.floor(x0 / self.h), math.floor(x1 / self.h) + 1
        vals = self.nodes(k0, k1)
        # monotone in the range up to interpolation rounding: a running maximum is exact enough
        j = int(np.searchsorted(np.maximum.accumulate(vals), target, side="left"))
        j = min(max(j, 1), vals.size - 1)
        stats.increments += j - 1
        lo = max(x0, (k0 + j - 1) * self.h)
        hi = min(x1, (k0 + j) * self.h)
        return _bisect(lambda x: self(x) - target, lo, hi)


def _bisect(func, lo: float, hi: float, stats: MarchStats | None = None) -> float:  # type: ignore[no-untyped-def]
    """A root of func in [lo, hi] (func(lo) <= 0 <= func(hi) or the reverse), by brentq."""
    from scipy.optimize import brentq

    flo, fhi = func(lo), func(hi)
    if flo == 0:
        return lo
    if fhi == 0 or (flo > 0) == (fhi > 0):
        return hi
    root, info = brentq(func, lo, hi, xtol=1e-15 * max(1.0, abs(hi)), full_output=True)
    if stats is not None:
        stats.increments += info.function_calls
        stats.bisections += info.function_calls
    return float(root)


def _pieces(zeros: FloatArray, length: float, period: float) -> list[tuple[float, float]]:
    cuts = np.unique(np.mod(np.r_[zeros, zeros - length], period))
    if cuts.size == 0:
        return [(0.0, period)]
    bounds = np.r_[cuts, cuts[0] + period]
    return [(float(a), float(b)) for a, b in itertools.pairwise(bounds) if b > a]


def march(
    profile: Profile,
    f_grid: FloatArray,
    psi_grid: FloatArray,
    total: float,
    zeros: FloatArray,
    length: float,
    target: float,
    *,
    shortcut: bool = True,
    trace: bool = False,
) -> tuple[FloatArray, MarchStats]:
    """All s in [0, P) with Psi(s + L) - Psi(s) = C, by marching (see the module docstring).

    Parameters
    ----------
    profile : Profile
        Supplies the grid spacing and perimeter.
    f_grid, psi_grid : ndarray, shape (N,)
        f and its running integral Psi on the uniform grid.
    total : float
        Psi(s + P) - Psi(s) (2 pi for f = kappa, 0 for f = kappa').
    zeros : ndarray
        Sign changes of f in [0, P) (inflections, vertices).
    length, target : float
        L (any real) and C.
    shortcut : bool
        Solve directly once the root lies within the pointers' current cells
        (default). Off, the iteration runs to convergence (for measuring its rate).
    trace : bool
        Record the s iterates in the returned stats.

    Returns
    -------
    roots : ndarray
        Unpolished roots (O(h^4) accurate), wrapped into [0, P), sorted.
    stats : MarchStats
    """
    p = profile.perimeter
    prim = _Primitive(profile.h, psi_grid, f_grid, total)
    stats = MarchStats()
    # rolling back: [s + L, s] read forwards carries -C
    sign_back = length < 0
    ell = -length if sign_back else length
    c = -target if sign_back else target
    turns = math.floor(ell / p)
    ell -= turns * p
    c -= turns * total
    roots: list[float] = []
    if ell == 0.0:
        return np.empty(0), stats
    stats.increments += math.ceil(ell / profile.h)  # placing t at s + L the first time: m
    for a, b in _pieces(np.asarray(zeros, dtype=float), ell, p):
        mid = 0.5 * (a + b)
        fs = _sign_at(prim, mid)
        ft = _sign_at(prim, mid + ell)
        if fs == ft:
            roots += _march_piece(prim, a, b, ell, c, fs, stats, shortcut, trace)
        else:

            def gfun(x: float) -> float:
                return prim(x + ell) - prim(x) - c

            ga, gb = gfun(a), gfun(b)
            stats.increments += 2
            stats.bisections += 2
            if ga == 0:
                roots.append(a)
            elif (ga > 0) != (gb > 0):
                roots.append(_bisect(gfun, a, b, stats))
    out = np.mod(np.array(roots, dtype=float), p)
    stats.continua = _joined(stats.continua, p, profile.h)
    if stats.continua:  # a root at a continuum's end is that end, not a location of its own
        near = np.zeros(out.shape, dtype=bool)
        for lo, hi in stats.continua:
            near |= np.mod(out - lo + 2 * profile.h, p) <= hi - lo + 4 * profile.h
        out = out[~near]
    if sign_back:
        out = np.mod(out + ell + turns * p, p)
        stats.continua = [
            (
                float(np.mod(lo + ell + turns * p, p)),
                float(np.mod(lo + ell + turns * p, p) + hi - lo),
            )
            for lo, hi in stats.continua
        ]
    out = np.sort(out)
    if out.size:  # a root met from both sides of a piece boundary, or revisited
        keep = np.r_[True, np.diff(out) > 1e-6 * profile.h]
        out = out[keep]
    return out, stats


def _joined(continua: list[tuple[float, float]], p: float, h: float) -> list[tuple[float, float]]:
    """Continua wrapped into [0, P) starts, one that runs on past s = P joined to the one
    that starts at 0 (b may exceed P, as in :class:`SegmentSet`)."""
    out = sorted((float(np.mod(a, p)), float(np.mod(a, p) + b - a)) for a, b in continua)
    if len(out) > 1 and out[0][0] <= h and out[-1][1] >= p - h:
        first, last = out.pop(0), out.pop()
        out.append((last[0], max(last[1], first[1] + p)))
    return out


def _sign_at(prim: _Primitive, x: float) -> int:
    k = math.floor(x / prim.h)
    u = x / prim.h - k
    v = (1 - u) * prim.f[k % prim.n] + u * prim.f[(k + 1) % prim.n]
    return 1 if v >= 0 else -1


def _march_piece(
    prim: _Primitive,
    a: float,
    b: float,
    ell: float,
    c: float,
    sign: int,
    stats: MarchStats,
    shortcut: bool,
    trace: bool,
) -> list[float]:
    """Roots in [a, b) of one same-sign piece, by the two-pointer march."""

    def psi(x: float) -> float:
        return sign * prim(x)

    cc = sign * c
    h = prim.h
    roots: list[float] = []
    s = a
    eps = 1e-9 * h
    slow = 0
    last_cell = (-1, -1)
    while s < b:
        stats.iterations += 1
        if trace:
            stats.trace.append(s)
        d = psi(s + ell) - psi(s) - cc
        if abs(d) <= PHI_TOL:
            # G = C here: a root met exactly, or a continuum (G = C over a stretch: a
            # straight edge, or an arc longer than the segment), crossed cell by cell
            # and its end found by bisection (never crept over by eps)
            start, end = s, _band_end(lambda x: psi(x + ell) - psi(x) - cc, s, b, h, eps, stats)
            if end - start >= CONTINUUM_CELLS * h:
                stats.continua.append((start, end))
            else:
                roots.append(0.5 * (start + end))
            s = end + eps
            continue
        if shortcut:
            # both pointers stay in their cells up to `edge`: look for the root right there
            edge = min(b, (math.floor(s / h) + 1) * h, (math.floor((s + ell) / h) + 1) * h - ell)
            if edge > s:
                de = psi(edge + ell) - psi(edge) - cc
                if (de > 0) != (d > 0) or de == 0:
                    r = _bisect(lambda x: psi(x + ell) - psi(x) - cc, s, edge, stats)
                    roots.append(r)
                    s = r + eps
                    continue
        if d < 0:  # Case 1: the segment must grow to reach C
            tgt = psi(s) + cc
            t_end = _solve(prim, sign, tgt, s + ell, b + ell, stats)
            if t_end is None:
                break
            s_new = t_end - ell
        else:  # Case 2
            tgt = psi(s + ell) - cc
            s_next = _solve(prim, sign, tgt, s, b, stats)
            if s_next is None:
                break
            s_new = s_next
        cell = (math.floor(s_new / h), math.floor((s_new + ell) / h))
        slow = slow + 1 if cell == last_cell else 0
        last_cell = cell
        if slow > SLOW_ITERATIONS or s_new <= s:
            # crawling inside one cell pair (the rate kappa(a)/kappa(b) is near 1): the
            # root ahead is a touching one, or two roots share the cell; look directly
            edge = min(b, (cell[0] + 1) * h, (cell[1] + 1) * h - ell)
            edge = max(edge, min(b, s_new + eps))
            found = _scan_cell(lambda x: psi(x + ell) - psi(x) - cc, s_new, edge, stats)
            roots += found
            s = edge + eps
            slow = 0
            continue
        s = s_new
    return [r for r in roots if a <= r < b]


def _band_end(func, s: float, b: float, h: float, eps: float, stats: MarchStats) -> float:  # type: ignore[no-untyped-def]
    """The last x in [s, b] up to which |func| <= PHI_TOL holds from s (func(s) does)."""
    last, ahead = s, s + h
    while ahead < b and abs(func(ahead)) <= PHI_TOL:  # one evaluation per cell crossed
        stats.increments += 1
        last, ahead = ahead, ahead + h
    hi = min(ahead, b)
    if abs(func(hi)) <= PHI_TOL:
        return hi
    lo = last
    while hi - lo > eps:  # ~30 halvings from a cell to eps
        mid = 0.5 * (lo + hi)
        stats.increments += 1
        if abs(func(mid)) <= PHI_TOL:
            lo = mid
        else:
            hi = mid
    return lo


def _scan_cell(func, lo: float, hi: float, stats: MarchStats) -> list[float]:  # type: ignore[no-untyped-def]
    """Roots of func in [lo, hi]: sign changes among a few samples, and near-zero extrema."""
    xs = np.linspace(lo, hi, CELL_SAMPLES)
    gs = np.array([func(x) for x in xs])  # a handful of samples in one cell
    stats.increments += CELL_SAMPLES
    stats.bisections += CELL_SAMPLES
    out = []
    for i in np.flatnonzero(np.signbit(gs[:-1]) != np.signbit(gs[1:])):
        out.append(_bisect(func, float(xs[i]), float(xs[i + 1]), stats))
    k = int(np.argmin(np.abs(gs)))
    if not out and abs(gs[k]) <= STALL_TOL:
        out.append(float(xs[k]))
    return out


def _solve(
    prim: _Primitive, sign: int, target: float, x0: float, x1: float, stats: MarchStats
) -> float | None:
    if sign > 0:
        return prim.solve_increasing(target, x0, x1, stats)
    neg = _Primitive(prim.h, -prim.psi, -prim.f, -prim.total)
    return neg.solve_increasing(target, x0, x1, stats)


def _polish(profile: Profile, roots: FloatArray, func) -> tuple[FloatArray, NDArray[np.bool_]]:  # type: ignore[no-untyped-def]
    """Polish marching roots on the exact curve; flag those that only touch zero."""
    from scipy.optimize import elementwise

    if roots.size == 0:
        return roots, np.zeros(0, dtype=bool)
    h = profile.h
    lo, hi = roots - 2 * h, roots + 2 * h
    glo, ghi = func(lo), func(hi)
    crossing = np.signbit(glo) != np.signbit(ghi)
    out = roots.copy()
    if np.any(crossing):
        tol = {"xatol": S_XTOL * profile.perimeter, "xrtol": 0.0, "fatol": 0.0, "frtol": 0.0}
        res = elementwise.find_root(func, (lo[crossing], hi[crossing]), tolerances=tol)
        out[crossing] = np.asarray(res.x)
    return profile.wrap(out), ~crossing


def march_segments(profile: Profile, length: float, theta: float) -> SegmentSet:
    """All s with Phi(s, s + L) = theta by marching (f = kappa; its zeros are the inflections)."""
    from tactloc.geometry.features import inflections

    roots, stats = march(
        profile,
        np.asarray(profile.kappa),
        np.asarray(profile.psi),
        2 * math.pi,
        inflections(profile),
        length,
        theta,
    )
    starts, tangent = _polish(profile, roots, lambda s: profile.window(s, length) - theta)
    starts, tangent = _unique(profile, starts, tangent)
    intervals = np.array(stats.continua, dtype=float).reshape(-1, 2)
    return SegmentSet(length, theta, starts, intervals, tangent, steps=stats.increments)


def march_stationary(profile: Profile, length: float) -> tuple[FloatArray, MarchStats]:
    """All stationary points of phi_L: kappa(s + L) = kappa(s) (f = kappa', zeros = vertices).

    Returns the polished points (sorted, in [0, P)) and the work done.
    """
    from tactloc.geometry.features import vertices

    roots, stats = march(
        profile,
        np.asarray(profile.dkappa),
        np.asarray(profile.kappa),
        0.0,
        vertices(profile),
        length,
        0.0,
    )
    pts, tangent = _polish(profile, roots, lambda s: profile.window_derivative(s, length))
    pts, _ = _unique(profile, pts, tangent)
    return pts, stats


def _unique(
    profile: Profile, s: FloatArray, flag: NDArray[np.bool_]
) -> tuple[FloatArray, NDArray[np.bool_]]:
    if s.size == 0:
        return s, flag
    order = np.argsort(s)
    s, flag = s[order], flag[order]
    eps = 1e-9 * profile.perimeter
    keep = np.r_[True, np.diff(s) > eps]
    s, flag = s[keep], flag[keep]
    if s.size > 1 and s[0] + profile.perimeter - s[-1] <= eps:
        s, flag = s[:-1], flag[:-1]
    return s, flag
