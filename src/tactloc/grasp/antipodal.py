r"""Antipodal pairs of an outline and the quality of two-finger grasps.

A pair (a, b), a != b, is antipodal when the inward normals are opposite and
each points at the other point: :math:`n_{in}(a) = (\alpha(b) - \alpha(a)) /
|\alpha(b) - \alpha(a)| = -n_{in}(b)`. In terms of the profile:

.. math::

    E_1(a, b) = \psi(b) - \psi(a) - \pi - 2\pi m = 0, \qquad
    E_2(a, b) = (\alpha(b) - \alpha(a)) \cdot T(a) = 0,

with b on the inner side of a. :func:`antipodal_pairs` solves E_1 on every
monotonic piece of psi (between inflections; several points share a tangent
direction on non-convex outlines), follows b(a) over the whole grid of a in one
vectorized pass per piece, brackets the sign changes of E_2 and polishes each
pair by Newton's method on the exact curve. Continua (a circle, parallel flat
edges) are reported as ranges.

Grasp quality (``docs/grasp.md``), for a pair with width w = |b - a| and
friction coefficient mu:

* ``margin`` = atan(mu) - max(angle between the chord and n_in(a), angle
  between the reversed chord and n_in(b)); > 0 means force closure;
* ``tolerance_s``: the largest placement error t (metres along the outline)
  allowed at both contacts at once that keeps force closure, to first order:
  shifts delta, epsilon turn the chord angles by (kappa_a - 1/w) delta -
  epsilon/w and (kappa_b - 1/w) epsilon - delta/w, so
  t = min_i (atan(mu) - angle_i) / (|kappa_i - 1/w| + 1/w);
* ``stability`` = 1/kappa_a + 1/kappa_b - w: > 0 resists rotation of the object
  between the fingers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tactloc import defaults
from tactloc._types import FloatArray
from tactloc.geometry.features import constant_pieces, from_start
from tactloc.geometry.newton import newton_2x2
from tactloc.geometry.periodic import runs
from tactloc.geometry.profile import Profile

__all__ = [
    "AntipodalPair",
    "GraspQuality",
    "antipodal_pairs",
    "chord_angles",
    "concentric_families",
    "grasp_quality",
    "in_family",
    "parallel_families",
]


#: Pairs solve the equations to this (rad for E_1, metres * 1e-9 P for E_2).
PAIR_TOL = 1e-10
NEWTON_ITERATIONS = 40


@dataclass(frozen=True)
class GraspQuality:
    """Quality of a two-finger grasp at (a, b) (see the module docstring)."""

    margin: float
    tolerance_s: float
    stability: float
    width: float
    angles: tuple[float, float]


@dataclass(frozen=True)
class AntipodalPair:
    """An antipodal pair, or a continuum of them.

    Attributes
    ----------
    s : (float, float)
        Arc lengths a < b in [0, P).
    points : ((x, y), (x, y))
    quality : GraspQuality
    s_range : ((a0, a1), (b0, b1)) or None
        For a continuum: a runs from a0 to a1 while b runs from b0 to b1 (a circle:
        both forward; antiparallel edges: b backward); ``s`` is its middle pair.
    """

    s: tuple[float, float]
    points: tuple[tuple[float, float], tuple[float, float]]
    quality: GraspQuality
    s_range: tuple[tuple[float, float], tuple[float, float]] | None = None


def chord_angles(
    profile: Profile, a: FloatArray, b: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Angles between the chord and the inward normals at a and b (rad), and the width (m)."""
    ea, eb = profile.evaluate(a), profile.evaluate(b)
    d = eb.point - ea.point
    w = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = d / w[:, None]
    na = np.column_stack([-np.sin(ea.psi), np.cos(ea.psi)])
    nb = np.column_stack([-np.sin(eb.psi), np.cos(eb.psi)])
    ang_a = np.arccos(np.clip(np.sum(c * na, axis=1), -1.0, 1.0))
    ang_b = np.arccos(np.clip(-np.sum(c * nb, axis=1), -1.0, 1.0))
    return ang_a, ang_b, w


def grasp_quality(profile: Profile, a: float, b: float, friction: float) -> GraspQuality:
    """Margin, tolerance, stability and width of the grasp at (a, b)."""
    ang_a, ang_b, w = chord_angles(profile, np.array([a]), np.array([b]))
    ka, kb = profile.curvature(np.array([a, b]))
    half = math.atan(friction)
    width = float(w[0])
    margin = half - max(float(ang_a[0]), float(ang_b[0]))
    tol = min(
        (half - float(ang_a[0])) / (abs(ka - 1 / width) + 1 / width),
        (half - float(ang_b[0])) / (abs(kb - 1 / width) + 1 / width),
    )
    with np.errstate(divide="ignore"):
        stab = float(1 / ka + 1 / kb - width) if ka != 0 and kb != 0 else math.inf
    return GraspQuality(
        margin,
        max(tol, 0.0) if margin > 0 else 0.0,
        stab,
        width,
        (float(ang_a[0]), float(ang_b[0])),
    )


def antipodal_pairs(profile: Profile, friction: float = defaults.FRICTION) -> list[AntipodalPair]:
    """Every antipodal pair of the outline, each once, with its grasp quality."""
    n = profile.resolution
    h = profile.h
    p = profile.perimeter
    psi = np.asarray(profile.psi)
    pts = np.asarray(profile.points)
    tang = np.column_stack([np.cos(psi), np.sin(psi)])
    two_pi = 2 * math.pi
    starts_a: list[FloatArray] = []
    starts_b: list[FloatArray] = []
    cont: list[tuple[float, float]] = []
    kappa = np.asarray(profile.kappa)
    for lo, hi in _kappa_pieces(kappa):  # a few pieces; each pass is vectorized over a
        k = np.arange(lo, hi + 1)
        vals = psi[k % n] + two_pi * (k // n)
        sp = k * h
        rising = vals[-1] >= vals[0]
        xs, ss = (vals, sp) if rising else (vals[::-1], sp[::-1])
        xs = np.maximum.accumulate(xs)
        vmin, vmax = xs[0], xs[-1]
        # shift each target by whole turns into the piece's range; a convex piece of a
        # non-convex outline turns by more than 2 pi, so a target may fit twice
        base = psi + math.pi
        base = base - two_pi * np.floor((base - vmin) / two_pi)
        for extra in range(int((vmax - vmin) // two_pi) + 1):  # once or twice
            target = base + two_pi * extra
            inside = target <= vmax
            b = np.interp(target, xs, ss)
            pb = np.column_stack([np.interp(b, sp, pts[k % n, 0]), np.interp(b, sp, pts[k % n, 1])])
            e2 = np.sum((pb - pts) * tang, axis=1)
            e2n = np.roll(e2, -1)
            ok = inside & np.roll(inside, -1)
            cross = ok & (np.signbit(e2) != np.signbit(e2n))
            j = np.flatnonzero(cross)
            if j.size:
                w = e2[j] / (e2[j] - e2n[j])
                starts_a.append(j * h + w * h)
                starts_b.append(b[j] + w * (np.roll(b, -1)[j] - b[j]))
            # continua: E_2 flat at zero over a run of samples
            flat = ok & (np.abs(e2) <= 1e-9 * p)
            cont += [(r0 * h, r1 * h) for r0, r1 in runs(flat, 8)]
    pairs: list[AntipodalPair] = []
    if starts_a:
        a0 = np.concatenate(starts_a)
        b0 = np.concatenate(starts_b)
        a, b = _newton(profile, a0, b0)
        # keep b on the inner side of a (the chord along the inward normal), a != b
        ev = profile.evaluate(a)
        eb = profile.evaluate(b)
        d = eb.point - ev.point
        inward = np.sum(d * np.column_stack([-np.sin(ev.psi), np.cos(ev.psi)]), axis=1) > 0
        far = np.hypot(d[:, 0], d[:, 1]) > 1e-9 * p
        a, b = a[inward & far], b[inward & far]
        for r0, r1 in cont:  # pairs inside a continuum are part of it
            inside_c = (np.mod(a - r0, p) <= r1 - r0) | (np.mod(b - r0, p) <= r1 - r0)
            a, b = a[~inside_c], b[~inside_c]
        a = np.where(a > p * (1 - 1e-12), 0.0, a)  # P itself is the start point
        b = np.where(b > p * (1 - 1e-12), 0.0, b)
        lo_s = np.minimum(a, b)
        hi_s = np.maximum(a, b)
        seen: list[tuple[float, float]] = []
        for x, y in sorted(zip(lo_s.tolist(), hi_s.tolist(), strict=True)):  # pairs: a few dozen
            if any(abs(x - u) < 1e-9 * p and abs(y - v) < 1e-9 * p for u, v in seen):
                continue
            seen.append((x, y))
            pairs.append(_pair(profile, x, y, friction))
    families = parallel_families(profile) + concentric_families(profile)
    if families:  # pairs found on parallel edges or concentric arcs are points of their family
        pairs = [pp for pp in pairs if not any(in_family(profile, pp.s, f) for f in families)]
        for ra, rb in families:
            fx, fy = profile.wrap(np.array([0.5 * (ra[0] + ra[1]), 0.5 * (rb[0] + rb[1])]))
            mx, my = float(fx), float(fy)  # the middle of the family
            if mx > my:
                mx, my, ra, rb = my, mx, rb, ra
            rng = (from_start(profile, ra), from_start(profile, rb))
            pairs.append(_pair(profile, mx, my, friction, rng))
    return pairs


#: Two edges are antiparallel when their directions differ from opposite by less than this (rad).
PARALLEL_TOLERANCE = 1e-9


def parallel_families(
    profile: Profile,
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The continua of antipodal pairs on pairs of antiparallel straight edges.

    Two straight edges (:func:`tactloc.geometry.features.constant_pieces`)
    whose tangents are opposite face each other across the part; every point a
    of the one whose inward normal meets the other at b (the stretch where
    their projections on the edge's direction overlap) is antipodal with b.
    Returns ``((a0, a1), (b0, b1))`` per family: a runs from a0 to a1 (arc
    length, metres) while b runs from b0 to b1 (the other way along its edge).
    """
    edges, _ = constant_pieces(profile)
    out = []
    tol = 1e-9 * profile.perimeter
    for i in range(len(edges)):  # edges of a part: a handful
        for j in range(i + 1, len(edges)):
            (a0, a1), (b0, b1) = edges[i], edges[j]
            ea = profile.evaluate(np.array([a0, a1]))
            eb = profile.evaluate(np.array([b0, b1]))
            turn = (eb.psi[0] - ea.psi[0] - math.pi) % (2 * math.pi)
            if min(turn, 2 * math.pi - turn) > PARALLEL_TOLERANCE:
                continue
            t = np.array([math.cos(ea.psi[0]), math.sin(ea.psi[0])])
            n_in = np.array([-t[1], t[0]])
            if float((eb.point[0] - ea.point[0]) @ n_in) <= tol:
                continue  # b's edge is not on a's inner side
            # positions along t: a's edge runs forward, b's backward
            pa0, pb0 = float(ea.point[0] @ t), float(eb.point[0] @ t)
            lo = max(pa0, float(eb.point[1] @ t))
            hi = min(float(ea.point[1] @ t), pb0)
            if hi - lo <= tol:
                continue
            out.append(((a0 + lo - pa0, a0 + hi - pa0), (b0 + pb0 - lo, b0 + pb0 - hi)))
    return out


#: Two arcs are concentric when their centres are closer than this fraction of the
#: perimeter (their own points are exact to rounding: 1e-9 leaves room for a drawing's).
CONCENTRIC_TOLERANCE = 1e-9


def concentric_families(
    profile: Profile,
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The continua of antipodal pairs on concentric circular arcs.

    On arcs (:func:`tactloc.geometry.features.constant_pieces`) with one centre
    c, a point ``c + r u`` of a convex arc is antipodal with the point on the
    same line through c where another arc's normal is opposite: ``c - r' u`` on
    a convex arc (a disc's rim with itself: every diameter), or ``c + r' u``
    with ``r' < r`` on a concave arc (the wall of a ring). For each such pair
    of arcs the directions u that both cover form the family. Returns
    ``((a0, a1), (b0, b1))`` per family, as :func:`parallel_families` (a and b
    linear in the direction; b may run either way).
    """
    _, arcs = constant_pieces(profile)
    p = profile.perimeter
    tol = CONCENTRIC_TOLERANCE * p
    info = []
    for s0, s1, k in arcs:  # arcs of a part: a handful
        ev = profile.evaluate(np.array([s0]))
        n_in = np.array([-math.sin(ev.psi[0]), math.cos(ev.psi[0])])
        centre = ev.point[0] + n_in / k
        u0 = ev.point[0] - centre
        phi0 = math.atan2(u0[1], u0[0])
        r = 1.0 / abs(k)
        # the direction from the centre turns with s: counterclockwise on a convex arc
        info.append((s0, s1, k, centre, r, phi0, 1.0 if k > 0 else -1.0))
    out = []
    for i in range(len(info)):
        for j in range(i, len(info)):
            si0, si1, ki, ci, ri, fi, di = info[i]
            sj0, sj1, kj, cj, rj, fj, dj = info[j]
            if float(np.hypot(*(ci - cj))) > tol:
                continue
            if ki > 0 and kj > 0:
                shift = math.pi  # opposite sides of the centre
            elif ki * kj < 0 and (ri > rj if ki > 0 else rj > ri):
                shift = 0.0  # the same side: a convex arc outside a concave one
            else:
                continue
            # directions phi covered by i, and phi + shift covered by j
            ai = sorted((fi, fi + di * (si1 - si0) / ri))
            aj = sorted((fj, fj + dj * (sj1 - sj0) / rj))
            for lo, hi, turns in _angle_overlaps(ai, (aj[0] - shift, aj[1] - shift)):
                if (hi - lo) * min(ri, rj) <= tol:
                    continue

                def s_of(phi: float, s0: float, f0: float, d: float, r: float) -> float:
                    return s0 + d * (phi - f0) * r

                a = (s_of(lo, si0, fi, di, ri), s_of(hi, si0, fi, di, ri))
                back = shift - turns  # phi + shift in j's own angle range
                b = (s_of(lo + back, sj0, fj, dj, rj), s_of(hi + back, sj0, fj, dj, rj))
                if i == j and min(b) < min(a):
                    continue  # one arc with itself: each pair once (a before b)
                out.append((a, b))
    return out


def _angle_overlaps(a: list[float], b: tuple[float, float]) -> list[tuple[float, float, float]]:
    """Stretches (lo, hi) of angle range ``a`` that lie in range ``b`` moved by whole
    turns, each with the turns it was moved by (radians)."""
    out = []
    two_pi = 2.0 * math.pi
    for k in range(-2, 3):  # ranges of at most one turn each: a few shifts cover all
        lo, hi = max(a[0], b[0] + k * two_pi), min(a[1], b[1] + k * two_pi)
        if hi > lo:
            out.append((lo, hi, k * two_pi))
    return out


def _pair(
    profile: Profile,
    a: float,
    b: float,
    friction: float,
    s_range: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> AntipodalPair:
    """The pair (a, b) with its points and grasp quality (a continuum's middle with its range)."""
    pt = profile.point(np.array([a, b]))
    return AntipodalPair(
        (a, b),
        ((float(pt[0, 0]), float(pt[0, 1])), (float(pt[1, 0]), float(pt[1, 1]))),
        grasp_quality(profile, a, b, friction),
        s_range=s_range,
    )


def in_family(
    profile: Profile,
    s: tuple[float, float],
    family: tuple[tuple[float, float], tuple[float, float]],
) -> bool:
    """Whether the pair (either order) lies in the family's ranges."""
    p = profile.perimeter
    tol = 1e-9 * p

    def within(x: float, r: tuple[float, float]) -> bool:
        lo, hi = min(r), max(r)
        return bool((x - lo) % p <= (hi - lo) + tol or (lo - x) % p <= tol)

    (ra, rb) = family
    return (within(s[0], ra) and within(s[1], rb)) or (within(s[1], ra) and within(s[0], rb))


def _kappa_pieces(kappa: FloatArray) -> list[tuple[int, int]]:
    """Cyclic node ranges [lo, hi] on which kappa keeps its sign (psi monotone)."""
    n = kappa.size
    sign = np.where(kappa >= 0, 1, -1)
    turns = np.flatnonzero(sign != np.roll(sign, 1))
    if turns.size == 0:
        return [(0, n)]
    ends = np.r_[turns[1:], turns[0] + n]
    return [(int(a), int(b)) for a, b in zip(turns, ends, strict=True)]


def _residuals(profile: Profile, a: FloatArray, b: FloatArray) -> tuple[FloatArray, ...]:
    """E_1, E_2 and their Jacobian at (a, b).

    dE_1 = kappa_b db - kappa_a da; dE_2 = (T_b . T_a) db - da + kappa_a (d . N_a) da.
    """
    ea, eb = profile.evaluate(a), profile.evaluate(b)
    turn = eb.psi - ea.psi - math.pi
    e1 = turn - 2 * math.pi * np.round(turn / (2 * math.pi))
    ta = np.column_stack([np.cos(ea.psi), np.sin(ea.psi)])
    na = np.column_stack([-np.sin(ea.psi), np.cos(ea.psi)])
    tb = np.column_stack([np.cos(eb.psi), np.sin(eb.psi)])
    d = eb.point - ea.point
    e2 = np.sum(d * ta, axis=1)
    j21 = -1.0 + ea.kappa * np.sum(d * na, axis=1)
    return e1, e2, -ea.kappa, eb.kappa, j21, np.sum(tb * ta, axis=1)


def _newton(profile: Profile, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    a, b = newton_2x2(
        lambda x, y: _residuals(profile, x, y), a, b, 4 * profile.h, NEWTON_ITERATIONS
    )
    e1, e2 = _residuals(profile, a, b)[:2]
    good = (np.abs(e1) < PAIR_TOL) & (np.abs(e2) < 1e-9 * profile.perimeter)
    return profile.wrap(a[good]), profile.wrap(b[good])
