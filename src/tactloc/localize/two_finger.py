r"""All pairs of start contacts of two fingers on a free object.

The object's rotation cancels between the fingers. With finger 0 rolling
lengths :math:`L_k` from s and finger 1 lengths :math:`M_k` from sigma, and the
measured differences :math:`\delta_k` (``docs/results.md``), the unknowns
(s, sigma) satisfy, for k = 1, 2,

.. math::

    F_k(s, \sigma) = \phi_k(s) - \chi_k(\sigma) - \delta_k = 0,
    \quad \phi_k(s) = \Phi(s, s + L_k),\ \chi_k(\sigma) = \Phi(\sigma, \sigma + M_k).

Two complete methods, tested to give the same set:

* :func:`search_pairs` (the default): on every monotonic piece of
  :math:`\chi_1` the first equation gives sigma as a function of s
  (one vectorized inverse interpolation over the whole s grid); the second
  equation's sign changes along each branch bracket the solutions, which are
  polished by Newton's method on the exact curve.
* :func:`global_pairs` (``method="global"``, the later paper's section 3):
  the stationary points of phi_1, phi_2 and of chi_1, chi_2 partition both
  domains into intervals where all four are monotonic; every pair of intervals
  whose ranges of phi_1 and chi_1 + delta_1 overlap is followed along the
  one-to-one correspondence of the first equation, with bisection where phi_2
  and chi_2 move in opposite senses and the paper's alternating iteration
  (its Figure 6) where they move in the same sense.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from tactloc._types import FloatArray
from tactloc.geometry.newton import newton_2x2
from tactloc.geometry.profile import Profile
from tactloc.localize.one_finger import grid_window

__all__ = ["NEWTON_TOL", "PairProblem", "PairSet", "newton_pairs", "search_pairs"]


#: A pair solves the equations when both residuals are below this (rad).
NEWTON_TOL = 1e-10
#: Newton iterations for polishing (quadratic convergence from grid accuracy).
NEWTON_ITERATIONS = 30
#: Newton stops once no step exceeds this fraction of the perimeter (tens of pm):
#: quadratic convergence has then reached the residual's NEWTON_TOL.
NEWTON_STEP = 1e-13
#: Most near-solutions kept per branch (the closest to zero first).
MAX_NEAR = 200


@dataclass(frozen=True)
class PairProblem:
    """The two equations of the three-instant problem.

    Attributes
    ----------
    lengths0 : (L_1, L_2)
        Arc lengths rolled by finger 0 since the first instant, metres.
    lengths1 : (M_1, M_2)
        Arc lengths rolled by finger 1.
    deltas : (delta_1, delta_2)
        Measured differences of total curvature, radians.
    """

    lengths0: tuple[float, float]
    lengths1: tuple[float, float]
    deltas: tuple[float, float]

    def residuals(self, profile: Profile, s: FloatArray, sigma: FloatArray) -> FloatArray:
        """(F_1, F_2) at the pairs, shape (2, M)."""
        out = []
        for lk, mk, dk in zip(self.lengths0, self.lengths1, self.deltas, strict=True):
            out.append(profile.window(s, lk) - profile.window(sigma, mk) - dk)
        return np.array(out)


@dataclass(frozen=True)
class PairSet:
    """Every solution pair (s, sigma), sorted by s, both in [0, P)."""

    s: FloatArray
    sigma: FloatArray
    candidates: int = 0
    #: unpolished near-solutions, shape (K, 2): where the second equation comes within
    #: ``band`` of zero along a branch of the first without crossing it (noisy data)
    near: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    #: unpolished points every ``spacing`` along each branch of the first equation where
    #: the second is within ``band`` of zero, shape (K, 2) (a long, flat valley: noise
    #: moves the equations' solution far along it, past a basin of all the readings)
    along: FloatArray = field(default_factory=lambda: np.empty((0, 2)))


def newton_pairs(
    profile: Profile, problem: PairProblem, s: FloatArray, sigma: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Polish starting pairs by Newton on the exact curve; keep the converged, distinct ones."""
    (l1, l2), (m1, m2) = problem.lengths0, problem.lengths1
    d1, d2 = problem.deltas

    def system(x: FloatArray, y: FloatArray) -> tuple[FloatArray, ...]:
        # one evaluation at the six arc lengths the two windows of each finger touch
        m = x.size
        ev = profile.evaluate(np.concatenate([x, x + l1, x + l2, y, y + m1, y + m2]))
        psi, kap = ev.psi.reshape(6, m), ev.kappa.reshape(6, m)
        return (
            (psi[1] - psi[0]) - (psi[4] - psi[3]) - d1,
            (psi[2] - psi[0]) - (psi[5] - psi[3]) - d2,
            kap[1] - kap[0],
            -(kap[4] - kap[3]),
            kap[2] - kap[0],
            -(kap[5] - kap[3]),
        )

    s, sg = newton_2x2(
        system, s, sigma, 4 * profile.h, NEWTON_ITERATIONS, NEWTON_STEP * profile.perimeter
    )
    f = problem.residuals(profile, s, sg)
    good = np.all(np.abs(f) < NEWTON_TOL, axis=0)
    s, sg = profile.wrap(s[good]), profile.wrap(sg[good])
    return _distinct(profile, s, sg)


def _distinct(profile: Profile, s: FloatArray, sg: FloatArray) -> tuple[FloatArray, FloatArray]:
    if s.size == 0:
        return s, sg
    p = profile.perimeter
    eps = 1e-9 * p
    order = np.lexsort((sg, s))
    s, sg = s[order], sg[order]
    keep_s: list[float] = []
    keep_g: list[float] = []
    for a, b in zip(s, sg, strict=True):  # solutions, a few dozen at most
        if any(
            _cyc(a, x, p) <= eps and _cyc(b, y, p) <= eps
            for x, y in zip(keep_s, keep_g, strict=True)
        ):
            continue
        keep_s.append(float(a))
        keep_g.append(float(b))
    return np.array(keep_s), np.array(keep_g)


def _cyc(a: float, b: float, p: float) -> float:
    d = (a - b) % p
    return min(d, p - d)


def monotone_pieces(values: FloatArray) -> list[tuple[int, int]]:
    """Cyclic node ranges [a, b] (b may exceed N - 1) on which periodic ``values`` is monotone.

    Adjacent pieces share their end node (an extremum).
    """
    n = values.size
    sign = np.sign(np.diff(np.r_[values, values[0]]))
    nz = np.flatnonzero(sign)
    if nz.size == 0:
        return [(0, n)]
    shift = int(nz[0])
    rolled = np.roll(sign, -shift)  # rolled[0] != 0: carry signs over flat steps
    filled = rolled[np.maximum.accumulate(np.where(rolled != 0, np.arange(n), 0))]
    sign = np.roll(filled, shift)
    turns = np.flatnonzero(sign != np.roll(sign, 1))
    if turns.size == 0:
        return [(0, n)]
    ends = np.r_[turns[1:], turns[0] + n]
    return [(int(a), int(b)) for a, b in zip(turns, ends, strict=True)]


def _next(a: np.ndarray) -> np.ndarray:
    """``a`` shifted cyclically by one, ``out[i] = a[i + 1]`` (np.roll(a, -1), cheaper)."""
    return np.concatenate((a[1:], a[:1]))


def _prev(a: np.ndarray) -> np.ndarray:
    """``out[i] = a[i - 1]`` cyclically (np.roll(a, 1))."""
    return np.concatenate((a[-1:], a[:-1]))


def search_pairs(
    profile: Profile,
    problem: PairProblem,
    band: float = 0.0,
    spacing: float = 0.0,
    along_band: float | None = None,
) -> PairSet:
    """Every solution (s, sigma) of the two equations (vectorized branches + Newton).

    With ``band`` > 0 also return, in ``near``, every local minimum of |F_2| below
    ``band`` along each branch (seeds for noisy data, where close intersections
    of the two curves may vanish), and with ``spacing`` > 0 (m), in ``along``, the
    points about ``spacing`` apart in s along each branch where |F_2| is below
    ``along_band`` (default ``band``).
    """
    n = profile.resolution
    h = profile.h
    (l1, l2), (m1, m2) = problem.lengths0, problem.lengths1
    d1, d2 = problem.deltas
    phi1 = grid_window(profile, l1)
    phi2 = grid_window(profile, l2)
    chi1 = grid_window(profile, m1)
    chi2 = grid_window(profile, m2)
    v = phi1 - d1
    s_grid = np.arange(n) * h
    starts_s: list[FloatArray] = []
    starts_g: list[FloatArray] = []
    near: list[FloatArray] = []
    along: list[FloatArray] = []
    every = max(1, round(spacing / h)) if spacing > 0 else 0
    wide = band if along_band is None else along_band
    nan = np.full(n, np.nan)
    for a, b in monotone_pieces(chi1):  # a few dozen pieces; each pass is vectorized over s
        k = np.arange(a, b + 1)
        sp = k * h  # sigma along the piece, increasing
        xp = chi1[k % n]
        yp = chi2[k % n]
        rising = xp[-1] >= xp[0]
        xs, ss = (xp, sp) if rising else (xp[::-1], sp[::-1])
        inside = (v >= xs[0]) & (v <= xs[-1])
        if not inside.any():
            continue
        # sigma on this branch (clamped outside its range) and F_2 there, only where they
        # are read: inside the branch's range and one grid step either side (NaN elsewhere)
        inside_next = _next(inside)
        ext = np.flatnonzero(inside | inside_next | _prev(inside))
        sig = nan.copy()
        sig[ext] = np.interp(v[ext], xs, ss)
        f = nan.copy()
        f[ext] = phi2[ext] - np.interp(sig[ext], sp, yp) - d2
        fn = _next(f)
        cross = (np.signbit(f) != np.signbit(fn)) & (inside | inside_next)
        j = np.flatnonzero(cross)
        if j.size:
            w = f[j] / (f[j] - fn[j])  # the crossing inside the cell, linearly
            starts_s.append(s_grid[j] + w * h)
            sig_next = sig[(j + 1) % n]
            starts_g.append(sig[j] + w * (sig_next - sig[j]))
        af = np.abs(f)
        if band > 0:
            with np.errstate(invalid="ignore"):
                lm = inside & (af <= band) & (af <= _prev(af)) & (af <= _next(af))
            q = np.flatnonzero(lm)
            if q.size > MAX_NEAR:
                q = q[np.argsort(af[q])[:MAX_NEAR]]
            near.append(np.column_stack([s_grid[q], sig[q]]))
        if every and wide > 0:
            q = np.flatnonzero(inside & (af <= wide) & (np.arange(n) % every == 0))
            along.append(np.column_stack([s_grid[q], sig[q]]))
    near_all = np.concatenate(near) if near else np.empty((0, 2))
    along_all = np.concatenate(along) if along else np.empty((0, 2))
    if not starts_s:
        return PairSet(np.empty(0), np.empty(0), 0, near_all, along_all)
    s0 = np.concatenate(starts_s)
    g0 = np.concatenate(starts_g)
    s, sg = newton_pairs(profile, problem, s0, g0)
    order = np.argsort(s)
    return PairSet(s[order], sg[order], int(s0.size), near_all, along_all)


# --- the later paper's global algorithm ------------------------------------------

#: Alternations of the Figure 6 iteration allowed before a bracket is sought directly.
ALTERNATIONS = 200
#: Relative progress (of the value range) below which the iteration is crawling.
CRAWL = 1e-9


@dataclass(frozen=True)
class _Branch:
    """Grid samples of two window functions over one interval of monotonicity (s increasing)."""

    x: FloatArray  # positions (s or sigma), increasing
    w1: FloatArray  # phi_1 (or chi_1) there
    w2: FloatArray  # phi_2 (or chi_2) there


def _partition(profile: Profile, lengths: tuple[float, float]) -> FloatArray:
    """Stationary points of both window functions, sorted, in [0, P)."""
    from tactloc.localize.marching import march_stationary

    pts = [march_stationary(profile, length)[0] for length in lengths]
    cuts = np.unique(np.concatenate(pts))
    return np.asarray(cuts, dtype=float)


def _branches(profile: Profile, cuts: FloatArray, lengths: tuple[float, float]) -> list[_Branch]:
    p, h = profile.perimeter, profile.h
    w1g = grid_window(profile, lengths[0])
    w2g = grid_window(profile, lengths[1])
    n = profile.resolution
    if cuts.size == 0:
        cuts = np.array([0.0])
    ends = np.r_[cuts, cuts[0] + p]
    out = []
    for a, b in itertools.pairwise(ends):  # the intervals (a few dozen)
        k = np.arange(math.ceil(a / h), math.floor(b / h) + 1)
        x = np.r_[a, k * h, b]
        ev = (
            profile.window(np.array([a, b]), lengths[0]),
            profile.window(np.array([a, b]), lengths[1]),
        )
        w1 = np.r_[ev[0][0], w1g[k % n], ev[0][1]]
        w2 = np.r_[ev[1][0], w2g[k % n], ev[1][1]]
        keep = np.r_[True, np.diff(x) > 0]
        out.append(_Branch(x[keep], w1[keep], w2[keep]))
    return out


def _inverse(values: FloatArray, pos: FloatArray, y: float) -> float:
    """Position where monotone ``values`` (sampled at increasing ``pos``) equal y (clamped)."""
    if values[-1] >= values[0]:
        return float(np.interp(y, np.maximum.accumulate(values), pos))
    return float(np.interp(-y, np.maximum.accumulate(-values), pos))


def global_pairs(profile: Profile, problem: PairProblem) -> PairSet:
    """Every solution pair by the later paper's global algorithm (section 3).

    Stationary points of phi_1, phi_2 (finger 0) and chi_1, chi_2 (finger 1),
    found by the marching variant :func:`tactloc.localize.marching.march_stationary`,
    partition the domains into intervals where all are monotonic. For each pair
    of intervals the ranges of phi_1 and chi_1 + delta_1 are compared (most
    pairs are rejected here); otherwise the first equation is a one-to-one
    correspondence s <-> sigma over the shared range of values v, along which
    A(v) = phi_2(s(v)) and B(v) = chi_2(sigma(v)) + delta_2 are monotonic: in
    opposite senses the single solution is found by bisection, in the same
    sense by the alternating iteration of the paper's Figure 6
    (v <- B^{-1}(A(v)) or A^{-1}(B(v))), restarted just past each solution.
    Solutions are polished by Newton's method on the exact curve.
    """
    from scipy.optimize import brentq

    l_s, l_g = problem.lengths0, problem.lengths1
    d1, d2 = problem.deltas
    bs = _branches(profile, _partition(profile, l_s), l_s)
    bg = _branches(profile, _partition(profile, l_g), l_g)
    found_s: list[float] = []
    found_g: list[float] = []
    pairs_examined = 0
    for a in bs:  # interval pairs: O(m n), most rejected by their ranges
        alo, ahi = float(a.w1.min()), float(a.w1.max())
        for b in bg:
            blo, bhi = float(b.w1.min()) + d1, float(b.w1.max()) + d1
            lo, hi = max(alo, blo), min(ahi, bhi)
            if lo > hi:
                continue
            pairs_examined += 1

            def s_of(v: float, a: _Branch = a) -> float:
                return _inverse(a.w1, a.x, v)

            def g_of(v: float, b: _Branch = b) -> float:
                return _inverse(b.w1, b.x, v - d1)

            def big_a(v: float, a: _Branch = a) -> float:
                return float(np.interp(s_of(v), a.x, a.w2))

            def big_b(v: float, b: _Branch = b) -> float:
                return float(np.interp(g_of(v), b.x, b.w2)) + d2

            if hi - lo <= 1e-15:
                vs = [lo] if abs(big_a(lo) - big_b(lo)) < 1e-9 else []
            else:
                rise_a = big_a(hi) >= big_a(lo)
                rise_b = big_b(hi) >= big_b(lo)
                if rise_a != rise_b:
                    fa, fb = big_a(lo) - big_b(lo), big_a(hi) - big_b(hi)
                    vs = []
                    if fa == 0:
                        vs = [lo]
                    elif (fa > 0) != (fb > 0):
                        vs = [brentq(lambda v: big_a(v) - big_b(v), lo, hi, xtol=1e-15)]
                else:
                    cells = max(a.x.size, b.x.size, 2)
                    vs = _alternate(big_a, big_b, lo, hi, rise_a, a, b, d1, d2, cells)
            for v in vs:
                found_s.append(s_of(v))
                found_g.append(g_of(v))
    if not found_s:
        return PairSet(np.empty(0), np.empty(0), pairs_examined)
    s, sg = newton_pairs(profile, problem, np.array(found_s), np.array(found_g))
    order = np.argsort(s)
    return PairSet(s[order], sg[order], pairs_examined)


def _alternate(big_a, big_b, lo, hi, rising, a, b, d1, d2, cells) -> list[float]:  # type: ignore[no-untyped-def]
    """Solutions of A(v) = B(v) on [lo, hi] with A, B monotone in the same sense (Figure 6)."""
    from scipy.optimize import brentq

    span = hi - lo

    def inv_a(y: float) -> float:  # v with A(v) = y: s from phi_2, then v = phi_1(s)
        s = _inverse(a.w2, a.x, y)
        return float(np.interp(s, a.x, a.w1))

    def inv_b(y: float) -> float:
        g = _inverse(b.w2, b.x, y - d2)
        return float(np.interp(g, b.x, b.w1) + d1)

    # march v in the direction in which both rise
    sgn = 1.0 if rising else -1.0
    v = lo if rising else hi
    end = hi if rising else lo
    out: list[float] = []
    eps = 1e-12 * max(span, 1e-300)
    iters = 0
    while (end - v) * sgn > 0 and iters < 100_000:
        iters += 1
        f = big_a(v) - big_b(v)
        if f == 0:
            out.append(v)
            v += sgn * eps
            continue
        # A ahead of B: move to where B catches up with A, else where A catches up with B
        nxt = inv_b(big_a(v)) if (f > 0) == rising else inv_a(big_b(v))
        crawl = (nxt - v) * sgn <= CRAWL * span or iters % ALTERNATIONS == 0
        if (nxt - end) * sgn >= 0:
            nxt = end
            fe = big_a(end) - big_b(end)
            if (fe > 0) != (f > 0):
                out.append(
                    brentq(lambda x: big_a(x) - big_b(x), min(v, end), max(v, end), xtol=1e-15)
                )
            break
        if crawl:
            # the iteration converges linearly (a near-tangent crossing, or two crossings
            # close together): finish by scanning at the grid's resolution for a bracket
            step = span / cells
            probe, fprev = v, f
            found = False
            while (end - probe) * sgn > 0:
                nxt_probe = probe + sgn * step
                if (nxt_probe - end) * sgn > 0:
                    nxt_probe = end
                fp = big_a(nxt_probe) - big_b(nxt_probe)
                if (fp > 0) != (fprev > 0) or fp == 0:
                    r = brentq(
                        lambda x: big_a(x) - big_b(x),
                        min(probe, nxt_probe),
                        max(probe, nxt_probe),
                        xtol=1e-15,
                    )
                    out.append(r)
                    nxt = r + sgn * eps
                    found = True
                    break
                probe, fprev = nxt_probe, fp
            if not found:
                break
        v = nxt
    return out
