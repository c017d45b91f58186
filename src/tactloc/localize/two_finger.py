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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc.geometry.profile import Profile
from tactloc.localize.one_finger import grid_window

__all__ = ["NEWTON_TOL", "PairProblem", "PairSet", "newton_pairs", "search_pairs"]

FloatArray = NDArray[np.float64]

#: A pair solves the equations when both residuals are below this (rad).
NEWTON_TOL = 1e-10
#: Newton iterations for polishing (quadratic convergence from grid accuracy).
NEWTON_ITERATIONS = 30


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


def newton_pairs(
    profile: Profile, problem: PairProblem, s: FloatArray, sigma: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Polish starting pairs by Newton on the exact curve; keep the converged, distinct ones."""
    s = np.asarray(s, dtype=float).copy()
    sg = np.asarray(sigma, dtype=float).copy()
    (l1, l2), (m1, m2) = problem.lengths0, problem.lengths1
    h = profile.h
    for _ in range(NEWTON_ITERATIONS):
        f = problem.residuals(profile, s, sg)
        a = profile.window_derivative(s, l1)
        b = -profile.window_derivative(sg, m1)
        c = profile.window_derivative(s, l2)
        d = -profile.window_derivative(sg, m2)
        det = a * d - b * c
        with np.errstate(divide="ignore", invalid="ignore"):
            ds = (d * f[0] - b * f[1]) / det
            dsg = (-c * f[0] + a * f[1]) / det
        # a step larger than a few cells means the start was not in the basin
        step = np.hypot(ds, dsg)
        ok = np.isfinite(step)
        scale = np.where(ok & (step > 4 * h), 4 * h / np.where(step > 0, step, 1.0), 1.0)
        s = s - np.where(ok, ds * scale, 0.0)
        sg = sg - np.where(ok, dsg * scale, 0.0)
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


def search_pairs(profile: Profile, problem: PairProblem) -> PairSet:
    """Every solution (s, sigma) of the two equations (vectorized branches + Newton)."""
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
    for a, b in monotone_pieces(chi1):  # a few dozen pieces; each pass is vectorized over s
        k = np.arange(a, b + 1)
        sp = k * h  # sigma along the piece, increasing
        xp = chi1[k % n]
        yp = chi2[k % n]
        rising = xp[-1] >= xp[0]
        xs, ss = (xp, sp) if rising else (xp[::-1], sp[::-1])
        sig = np.interp(v, xs, ss)  # sigma on this branch; clamped outside its range
        f = phi2 - np.interp(sig, sp, yp) - d2
        inside = (v >= xs[0]) & (v <= xs[-1])
        fn = np.roll(f, -1)
        cross = (np.signbit(f) != np.signbit(fn)) & (inside | np.roll(inside, -1))
        j = np.flatnonzero(cross)
        if j.size:
            w = f[j] / (f[j] - fn[j])  # the crossing inside the cell, linearly
            starts_s.append(s_grid[j] + w * h)
            sig_next = np.roll(sig, -1)[j]
            starts_g.append(sig[j] + w * (sig_next - sig[j]))
    if not starts_s:
        return PairSet(np.empty(0), np.empty(0), 0)
    s0 = np.concatenate(starts_s)
    g0 = np.concatenate(starts_g)
    s, sg = newton_pairs(profile, problem, s0, g0)
    order = np.argsort(s)
    return PairSet(s[order], sg[order], int(s0.size))


def pair_problem(
    lengths0: FloatArray, lengths1: FloatArray, deltas: FloatArray, k1: int, k2: int
) -> PairProblem:
    """The equations of instants k1 and k2 (both after the first)."""
    return PairProblem(
        (float(lengths0[k1]), float(lengths0[k2])),
        (float(lengths1[k1]), float(lengths1[k2])),
        (float(deltas[k1]), float(deltas[k2])),
    )
