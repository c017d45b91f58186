r"""Features of an outline: inflections, vertices, concavity and the largest finger.

* Inflections: arc lengths where :math:`\kappa` changes sign.
* Vertices: local extrema of :math:`\kappa` (where :math:`\kappa'` changes sign;
  on a cubic spline :math:`\kappa'` may jump at a knot, which then is the vertex).
* :func:`min_concave_radius`: :math:`1 / \max(-\kappa)` over the concave parts.
* :func:`max_finger_radius`: the largest disk radius r such that a disk touching
  the outline from outside at any point touches it nowhere else.

All are located to :data:`ROOT_XTOL` of the perimeter by a bracketing root finder
(:func:`scipy.optimize.elementwise.find_root`) on the exact curve evaluator.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tactloc._types import FloatArray
from tactloc.geometry.profile import Profile

__all__ = [
    "ROOT_XTOL",
    "ZERO_CURVATURE",
    "Features",
    "features",
    "inflections",
    "max_finger_radius",
    "min_concave_radius",
    "self_intersection",
    "sign_change_roots",
    "vertices",
]


#: Roots (inflections, vertices) are located to this fraction of the perimeter.
ROOT_XTOL = 1e-12
#: |kappa| below this times 2 pi / P counts as zero: a straight edge has no
#: inflections inside it, and rounding on a circle makes no vertices.
ZERO_CURVATURE = 1e-9
#: Samples per axis of the brute-force pair scan for :func:`max_finger_radius`.
FINGER_SCAN_SAMPLES = 1536
#: Polyline samples used by the self-intersection test.
SIMPLE_TEST_SAMPLES = 2048


def sign_change_roots(
    profile: Profile,
    grid_values: FloatArray,
    func: Callable[[FloatArray], FloatArray],
    zero: float,
) -> FloatArray:
    """Roots of ``func`` where its samples on the uniform grid change sign.

    Parameters
    ----------
    profile : Profile
    grid_values : ndarray, shape (N,)
        ``func`` sampled at ``profile.s``.
    func : callable
        Exact evaluator of the function at arc lengths (vectorized).
    zero : float
        Magnitudes below this count as zero (no sign): a sign change is only
        counted between two samples that are clearly of opposite sign, and runs of
        "zero" samples between them are bridged.

    Returns
    -------
    ndarray
        Sorted arc lengths in [0, P).
    """
    sign = np.where(grid_values > zero, 1, np.where(grid_values < -zero, -1, 0))
    nz = np.flatnonzero(sign)
    if nz.size < 2:
        return np.empty(0)
    # consecutive non-zero samples (cyclically) with opposite signs bracket a root
    nxt = np.roll(nz, -1)
    change = sign[nz] != sign[nxt]
    lo_idx = nz[change]
    hi_idx = nxt[change]
    h = profile.h
    lo = lo_idx * h
    hi = hi_idx * h
    hi = np.where(hi_idx <= lo_idx, hi + profile.perimeter, hi)
    from scipy.optimize import elementwise

    xtol = ROOT_XTOL * profile.perimeter
    res = elementwise.find_root(
        func, (lo, hi), tolerances={"xatol": xtol, "xrtol": 0.0, "fatol": 0.0, "frtol": 0.0}
    )
    roots = profile.wrap(np.asarray(res.x))
    return np.sort(roots)


def _curvature_scale(profile: Profile) -> float:
    return 2.0 * math.pi / profile.perimeter


def inflections(profile: Profile) -> FloatArray:
    """Arc lengths of the inflections (sign changes of kappa), sorted, in [0, P)."""
    zero = ZERO_CURVATURE * _curvature_scale(profile)
    return sign_change_roots(profile, np.asarray(profile.kappa), profile.curvature, zero)


def vertices(profile: Profile) -> FloatArray:
    """Arc lengths of the vertices (local extrema of kappa), sorted, in [0, P).

    Where the curvature jumps (the tangent joints of lines and arcs), a jump
    counts as a kappa' of its sign and the grid's kappa' next to it (the
    profile's smoothing of the jump rings there) is not used: a constant piece
    between a jump up and a jump down is a maximum, between a jump down and a
    jump up a minimum -- a continuum of vertices, reported by its middle (the
    piece itself is listed in :func:`constant_pieces`).
    """
    zero = ZERO_CURVATURE * _curvature_scale(profile) / profile.perimeter
    dk = np.asarray(profile.dkappa)
    jumps = curvature_jumps(profile)
    if not jumps:
        return sign_change_roots(profile, dk, lambda s: profile.evaluate(s).dkappa, zero)
    p, h = profile.perimeter, profile.h
    sign = np.where(dk > zero, 1, np.where(dk < -zero, -1, 0))
    js = np.array([j[0] for j in jumps])
    d = np.abs((profile.s[:, None] - js[None, :] + p / 2) % p - p / 2)
    sign[np.any(d <= 2 * h, axis=1)] = 0  # the smoothing's ringing about each jump
    keep = np.flatnonzero(sign)
    pos = np.r_[keep * h, js]
    sg = np.r_[sign[keep], np.sign([j[2] - j[1] for j in jumps]).astype(int)]
    is_jump = np.r_[np.zeros(keep.size, dtype=bool), np.ones(js.size, dtype=bool)]
    order = np.argsort(pos)
    pos, sg, is_jump = pos[order], sg[order], is_jump[order]
    if pos.size < 2:
        return np.empty(0)
    nxt = np.roll(np.arange(pos.size), -1)
    change = np.flatnonzero(sg != sg[nxt])
    out = []
    smooth = [(pos[i], pos[nxt[i]] + (p if nxt[i] <= i else 0.0)) for i in change
              if not (is_jump[i] or is_jump[nxt[i]])]  # fmt: skip
    if smooth:
        from scipy.optimize import elementwise

        lo, hi = np.array(smooth).T
        xtol = ROOT_XTOL * p
        res = elementwise.find_root(
            lambda x: profile.evaluate(x).dkappa,
            (lo, hi),
            tolerances={"xatol": xtol, "xrtol": 0.0, "fatol": 0.0, "frtol": 0.0},
        )
        out.append(np.asarray(res.x))
    jumpy = [0.5 * (pos[i] + pos[nxt[i]] + (p if nxt[i] <= i else 0.0)) for i in change
             if is_jump[i] or is_jump[nxt[i]]]  # fmt: skip
    out.append(np.asarray(jumpy, dtype=float))
    return np.sort(profile.wrap(np.concatenate(out)))


def min_concave_radius(profile: Profile, vertex_s: FloatArray | None = None) -> float | None:
    """Smallest radius of curvature over the concave parts, metres; None when convex.

    The minimum of kappa is at a vertex (or a grid sample when kappa has no
    interior extremum), so it is taken over the vertices and the grid.
    """
    zero = ZERO_CURVATURE * _curvature_scale(profile)
    vs = vertices(profile) if vertex_s is None else vertex_s
    kmin = float(np.min(profile.kappa))
    if vs.size:
        kmin = min(kmin, float(np.min(profile.curvature(vs))))
    if kmin >= -zero:
        return None
    return -1.0 / kmin


def _disk_limit(p: FloatArray, n_out: FloatArray, q: FloatArray) -> FloatArray:
    """Largest r with |q - (p + r n)| >= r: |q - p|^2 / (2 (q - p).n), inf when (q - p).n <= 0."""
    d = q - p
    num = np.sum(d * d, axis=-1)
    den = 2.0 * np.sum(d * n_out, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, np.inf)


def max_finger_radius(profile: Profile) -> float | None:
    r"""The largest disk radius that touches the outline at one point only, from any point.

    For a disk touching at :math:`\alpha(s)` from outside (centre
    :math:`\alpha(s) + r\,n_{out}(s)`) to stay clear of a point q it needs
    :math:`r \le |q - \alpha(s)|^2 / (2 (q - \alpha(s)) \cdot n_{out}(s))`
    whenever the denominator is positive. The answer is the minimum of that
    bound over all pairs (s, q); as q approaches s it tends to the local limit
    :math:`1/(-\kappa(s))` on concave parts. Computed by a brute-force scan of
    sample pairs, refined by a local minimization on the exact curve.

    Returns
    -------
    float or None
        Metres; None when the outline is convex (no limit).
    """
    local = min_concave_radius(profile)
    if local is None:
        return None
    m = min(FINGER_SCAN_SAMPLES, profile.resolution)
    idx = np.linspace(0, profile.resolution, m, endpoint=False).astype(int)
    pts = np.asarray(profile.points)[idx]
    psi = np.asarray(profile.psi)[idx]
    nout = np.column_stack([np.sin(psi), -np.cos(psi)])
    best = math.inf
    best_pair = (0.0, 0.0)
    chunk = 256
    for start in range(0, m, chunk):  # chunks of rows bound memory; not a loop over samples
        rows = slice(start, min(start + chunk, m))
        lim = _disk_limit(pts[rows, None, :], nout[rows, None, :], pts[None, :, :])
        # exclude the point itself and its immediate neighbours (the local limit
        # is handled exactly through the curvature)
        ii = np.arange(rows.start, rows.stop)[:, None]
        jj = np.arange(m)[None, :]
        gap = np.abs(ii - jj)
        gap = np.minimum(gap, m - gap)
        lim = np.where(gap <= 2, np.inf, lim)
        k = int(np.argmin(lim))
        if lim.flat[k] < best:
            best = float(lim.flat[k])
            r, c = divmod(k, m)
            best_pair = (float(profile.s[idx[rows.start + r]]), float(profile.s[idx[c]]))
    if not math.isfinite(best) or best >= local:
        return local
    from scipy.optimize import minimize

    def objective(x: FloatArray) -> float:
        ev = profile.evaluate(x)
        val = _disk_limit(ev.point[0], ev.normal_out[0], ev.point[1])
        return float(val) if np.isfinite(val) else 1e300

    res = minimize(
        objective,
        np.array(best_pair),
        method="Nelder-Mead",
        options={"xatol": 1e-12 * profile.perimeter, "fatol": 1e-15 * best, "maxiter": 4000},
    )
    refined = min(best, float(res.fun))
    return min(local, refined)


def self_intersection(profile: Profile) -> tuple[float, float] | None:
    """A pair of arc lengths where the outline crosses itself, or None when simple.

    Tests the chords of a polyline of :data:`SIMPLE_TEST_SAMPLES` points: only
    pairs of chords whose midpoints are closer than one chord length can cross,
    so a k-d tree (:meth:`scipy.spatial.cKDTree.query_pairs`) lists those and
    the orientation test runs on them alone.
    """
    from scipy.spatial import cKDTree

    m = min(SIMPLE_TEST_SAMPLES, profile.resolution)
    idx = np.linspace(0, profile.resolution, m, endpoint=False).astype(int)
    p = np.asarray(profile.points)[idx]
    q = np.roll(p, -1, axis=0)
    reach = float(np.max(np.linalg.norm(q - p, axis=1)))
    pairs = cKDTree(0.5 * (p + q)).query_pairs(reach * (1 + 1e-9), output_type="ndarray")
    if pairs.size == 0:
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.abs(i - j)
    keep = np.minimum(gap, m - gap) > 1  # neighbours share an end point
    i, j = i[keep], j[keep]

    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    cross = (orient(p[i], q[i], p[j]) * orient(p[i], q[i], q[j]) < 0) & (
        orient(p[j], q[j], p[i]) * orient(p[j], q[j], q[i]) < 0
    )
    hits = np.flatnonzero(cross)
    if hits.size:
        k = hits[0]
        a_s, b_s = sorted((float(profile.s[idx[i[k]]]), float(profile.s[idx[j[k]]])))
        return a_s, b_s
    return None


@dataclass(frozen=True)
class Features:
    """The features of one outline (see the module docstring).

    Attributes
    ----------
    perimeter : float
        Metres.
    curvature_min, curvature_max : float
        1/m.
    inflections, vertices : ndarray
        Sorted arc lengths in [0, P), metres.
    min_concave_radius : float or None
        Metres; None for a convex outline.
    max_finger_radius : float or None
        Metres; None for a convex outline (no limit).
    edges : tuple of (s0, s1)
        Straight pieces (:func:`constant_pieces`), metres.
    arcs : tuple of (s0, s1, kappa)
        Circular pieces (constant curvature kappa, 1/m).
    curvature_jumps : tuple of (s, kappa before, kappa after)
        Where the curvature jumps (:func:`curvature_jumps`).
    """

    perimeter: float
    curvature_min: float
    curvature_max: float
    inflections: FloatArray
    vertices: FloatArray
    min_concave_radius: float | None
    max_finger_radius: float | None
    edges: tuple[tuple[float, float], ...] = ()
    arcs: tuple[tuple[float, float, float], ...] = ()
    curvature_jumps: tuple[tuple[float, float, float], ...] = ()


#: A stretch counts as constant curvature where kappa' stays below this fraction of
#: the outline's largest curvature per perimeter (rounding of an exact line or arc is
#: 1e-9 of it; a smooth outline's kappa' is of the order of the curvature itself).
CONSTANT_CURVATURE = 1e-6
#: ... over at least this many grid samples.
CONSTANT_MIN_SAMPLES = 4


def constant_pieces(
    profile: Profile,
) -> tuple[tuple[tuple[float, float], ...], tuple[tuple[float, float, float], ...]]:
    """The straight edges ``(s0, s1)`` and arcs ``(s0, s1, kappa)`` of the outline: the
    stretches of constant curvature (0: an edge), arc lengths in metres (``s1`` may pass
    the perimeter when a piece wraps through s = 0)."""
    from tactloc.geometry.periodic import runs

    kmax = max(float(np.max(np.abs(profile.kappa))), 1.0 / profile.perimeter)
    flat = np.abs(profile.dkappa) * profile.perimeter <= CONSTANT_CURVATURE * kmax
    # ... and no jump to the next sample (a joint: kappa' is 0 on both sides of it)
    flat &= np.abs(np.roll(profile.kappa, -1) - profile.kappa) <= 10 * CONSTANT_CURVATURE * kmax
    edges, arcs = [], []
    h = profile.h
    for a, b in runs(flat, CONSTANT_MIN_SAMPLES):  # pieces of the outline: a handful
        idx = np.arange(a, b + 1) % profile.resolution
        k = float(np.median(profile.kappa[idx]))
        if np.ptp(profile.kappa[idx]) > CONSTANT_CURVATURE * kmax * 10:
            continue  # curvature creeping (kappa' tiny but not zero): not one piece
        span = (a * h, (b + 1) * h if b + 1 - a < profile.resolution else profile.perimeter)
        if abs(k) <= CONSTANT_CURVATURE * kmax:
            edges.append(span)
        else:
            arcs.append((*span, k))
    jumps = curvature_jumps(profile)
    if jumps:  # a piece ends at a joint: where the jump is, not at the grid sample before it
        at = np.array([j[0] for j in jumps])

        def snap(x: float) -> float:
            d = (at - x + profile.perimeter / 2) % profile.perimeter - profile.perimeter / 2
            k = int(np.argmin(np.abs(d)))
            return x + float(d[k]) if abs(d[k]) <= 2 * profile.h else x

        edges = [from_start(profile, (snap(a), snap(b))) for a, b in edges]
        arcs = [(*from_start(profile, (snap(a), snap(b))), k) for a, b, k in arcs]
    return tuple(sorted(edges)), tuple(sorted(arcs))


def curvature_jumps(profile: Profile) -> tuple[tuple[float, float, float], ...]:
    """Where the curvature jumps, ``(s, kappa before, kappa after)``: at the curve's
    breakpoints whose one-sided curvatures differ (by more than CONSTANT_CURVATURE of
    the largest): the tangent joints of lines and arcs."""
    curve = profile.curve
    bps = np.asarray(curve.breakpoints, dtype=float)
    if bps.size == 0:
        return ()
    kmax = max(float(np.max(np.abs(profile.kappa))), 1.0 / profile.perimeter)

    def kappa(t: FloatArray) -> FloatArray:
        d = curve.derivatives(t, 2)
        d1, d2 = d[1], d[2]
        return np.asarray((d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(*d1.T) ** 3)

    before = kappa(np.where(bps > 0, np.nextafter(bps, -np.inf), np.nextafter(curve.period, 0)))
    after = kappa(np.nextafter(bps, np.inf))
    s = np.interp(bps, profile._node_t, profile._node_s)
    jump = np.abs(after - before) > CONSTANT_CURVATURE * kmax
    return tuple(
        (float(si), float(k0), float(k1))
        for si, k0, k1 in zip(s[jump], before[jump], after[jump], strict=True)
    )


def from_start(profile: Profile, r: tuple[float, float]) -> tuple[float, float]:
    """A range (x0, x1) moved by whole perimeters so that x0 lies in [0, P), x1 - x0 kept
    (x1 past P for a piece through s = 0)."""
    shift = math.floor(r[0] / profile.perimeter + 1e-12) * profile.perimeter
    return max(r[0] - shift, 0.0), r[1] - shift


def features(profile: Profile) -> Features:
    """All the features of ``profile``'s outline."""
    vs = vertices(profile)
    edges, arcs = constant_pieces(profile)
    jumps = curvature_jumps(profile)
    kv = profile.curvature(vs) if vs.size else np.empty(0)
    kmin = float(min(np.min(profile.kappa), np.min(kv) if kv.size else math.inf))
    kmax = float(max(np.max(profile.kappa), np.max(kv) if kv.size else -math.inf))
    return Features(
        perimeter=profile.perimeter,
        curvature_min=kmin,
        curvature_max=kmax,
        inflections=inflections(profile),
        vertices=vs,
        min_concave_radius=min_concave_radius(profile, vs),
        max_finger_radius=max_finger_radius(profile),
        edges=edges,
        arcs=arcs,
        curvature_jumps=tuple(sorted(jumps)),
    )
