r"""Measured outline points -> a closed B-spline outline, with the fit's own uncertainty.

Points of a closed outline (a coordinate-measuring machine, a laser scan, a
camera contour), ordered or not, are put in order along the outline
(:func:`order_points`), turned counterclockwise, and approximated by a
periodic cubic smoothing spline (scipy's FITPACK ``splprep`` with ``per=1``):
with weights ``1 / noise`` the smoothing condition ``s = m`` (m points) asks
the residuals to be as large as the stated noise, no larger, and FITPACK
places as few knots as that needs.

The fit's own uncertainty (:attr:`OutlineFit.psi_sigma`): on the fit's knots
the spline is (at most as uncertain as) the least-squares fit of the normal
offsets, whose control points have covariance
:math:`C = \sigma^2 (B^T B)^{-1}` (B the periodic design matrix at the
points' parameters). The normal offset of the outline is
:math:`\delta(u) = b(u)^T e` and its tangent angle error
:math:`\delta\psi = d\delta/ds = b'(u)^T e / |\alpha'(u)|`, so
:math:`\sigma_\psi(u)^2 = b'^T C b' / |\alpha'|^2`; the largest over the
outline, times :data:`BIAS_ALLOWANCE` for the smoothing's bias, is reported (and
the largest normal-offset sigma, likewise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from tactloc._types import FloatArray
from tactloc.errors import ShapeError

__all__ = ["MIN_FIT_POINTS", "OutlineFit", "fit_outline", "order_points"]

#: Fewest points fitted: a closed cubic spline needs several per lobe.
MIN_FIT_POINTS = 16
#: Points in order lie about one spacing apart: their median step is at most this
#: many median nearest-neighbour distances (out of order, steps cross the part)...
MEDIAN_STEP_RATIO = 3.0
#: ... and no step is longer than this many (a gap in the measurement, or several
#: outlines; random sampling along an outline leaves gaps of about ln(m) spacings).
MAX_STEP_RATIO = 50.0
#: The first, rough fit smooths this many times more than the noise asks for: it
#: only has to put the points in order and give them parameters.
ROUGH_SMOOTHING = 4.0
#: Refits, each with the points' parameters from their feet on the fit before.
REPARAMETERIZE = 2
#: The reported uncertainty is this many times the least-squares sigma: the
#: smoothing's bias where the curvature is tight is not in that variance (measured,
#: 2000 points with 0.05 mm noise on the kidney, ellipse, clover and plate, 2 seeds
#: each: the true psi error's RMS was 0.24 to 1.02 times the largest LS sigma).
BIAS_ALLOWANCE = 2.0
#: Stretches of arc length over which the psi uncertainty along s is reported.
ALONG_BINS = 64
#: Parameters at which the fit's uncertainty is evaluated along the outline.
UNCERTAINTY_SAMPLES = 2048


@dataclass(frozen=True)
class OutlineFit:
    """A closed outline fitted to measured points.

    Attributes
    ----------
    control_points : ndarray, shape (n, 2)
        The periodic cubic B-spline's control points, metres.
    knots : ndarray, shape (n + 1,)
        One period of strictly increasing knots (shape format 1's ``bspline``).
    order : str
        How the points were put in order: ``given``, ``angle`` (about their
        centroid) or ``nearest`` (nearest-neighbour chaining).
    points : int
        How many points were fitted.
    noise : float
        The stated point noise (1-sigma per coordinate, metres).
    rms, max_deviation : float
        Distances of the points from the fitted outline, metres.
    psi_sigma : float
        The largest 1-sigma of the outline's tangent angle from the fit itself
        (radians): how far the fitted outline's psi may be off.
    position_sigma : float
        The largest 1-sigma of its normal position, metres.
    psi_sigma_along : ndarray, shape (K, 2)
        The psi uncertainty along the outline: rows ``[s, sigma]`` (metres from
        the fitted outline's start, radians), the largest sigma over each of
        :data:`ALONG_BINS` equal stretches of arc length, at each stretch's start.
    """

    control_points: FloatArray
    knots: FloatArray
    order: str
    points: int
    noise: float
    rms: float
    max_deviation: float
    psi_sigma: float
    position_sigma: float
    psi_sigma_along: FloatArray


def _steps(pts: FloatArray) -> FloatArray:
    return np.asarray(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1), dtype=float)


def _plausible(pts: FloatArray, spacing: float) -> bool:
    """Whether consecutive points (cyclically) lie about one ``spacing`` apart."""
    d = _steps(pts)
    return bool(
        float(np.median(d)) <= MEDIAN_STEP_RATIO * spacing
        and float(np.max(d)) <= MAX_STEP_RATIO * spacing
    )


def order_points(points: ArrayLike) -> tuple[FloatArray, str]:
    """The points in order along the outline, and how they were ordered.

    Tried in turn, the first whose steps look like the points' spacing (the
    median nearest-neighbour distance: median step within
    :data:`MEDIAN_STEP_RATIO`, every step within :data:`MAX_STEP_RATIO` of it):
    the order given; by angle about the centroid (a star-shaped
    outline); nearest-neighbour chaining from the first point (scipy's
    ``cKDTree``).

    Raises
    ------
    ShapeError
        When no order makes the points one closed outline (a gap, or several
        outlines).
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=float)
    tree = cKDTree(pts)
    near, _ = tree.query(pts, k=2)
    spacing = max(float(np.median(near[:, 1])), 1e-300)  # the median nearest-neighbour distance
    if _plausible(pts, spacing):
        return pts, "given"
    c = pts.mean(axis=0)
    by_angle = pts[np.argsort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]), kind="stable")]
    if _plausible(by_angle, spacing):
        return by_angle, "angle"
    n = pts.shape[0]
    seen = np.zeros(n, dtype=bool)
    order = [0]
    seen[0] = True
    for _ in range(n - 1):  # one query per point, widening until an unvisited one turns up
        k = 8
        while True:
            _, idx = tree.query(pts[order[-1]], k=min(k, n))
            free = [int(i) for i in np.atleast_1d(idx) if not seen[int(i)]]
            if free or k >= n:
                break
            k *= 4
        nxt = free[0]
        seen[nxt] = True
        order.append(nxt)
    chained = pts[order]
    if _plausible(chained, spacing):
        return chained, "nearest"
    d = _steps(chained)
    k = int(np.argmax(d))
    raise ShapeError(
        f"the points do not form one closed outline: in the best order found a step of "
        f"{d[k]:.3g} m (from ({chained[k, 0]:.6g}, {chained[k, 1]:.6g})) is "
        f"{d[k] / spacing:.0f} times the points' spacing {spacing:.3g} m (at most "
        f"{MAX_STEP_RATIO:.0f}: a gap in the measurement, or several outlines)"
    )


def fit_outline(points: ArrayLike, noise: float) -> OutlineFit:
    """A periodic cubic smoothing B-spline through measured outline points.

    Parameters
    ----------
    points : array_like, shape (m, 2)
        Points of one closed outline, metres, in any order.
    noise : float
        Their 1-sigma noise per coordinate, metres (> 0).

    Raises
    ------
    ShapeError
        Too few or non-finite points, a noise <= 0, points that form no single
        closed outline, or a fit FITPACK cannot make.
    """
    from scipy.interpolate import splev

    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ShapeError(f"points must be pairs (x, y): got an array of shape {pts.shape}")
    if pts.shape[0] < MIN_FIT_POINTS:
        raise ShapeError(f"{pts.shape[0]} points: a closed outline needs at least {MIN_FIT_POINTS}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(pts), axis=1))[0])
        raise ShapeError(f"point {bad} is not finite: {pts[bad].tolist()}")
    if not (math.isfinite(noise) and noise > 0):
        raise ShapeError(
            f"`noise` = {noise!r} must be the points' 1-sigma noise > 0 (metres)",
            parameters=("noise",),
        )
    # the same point twice (a scan's overlap) would make a zero step: once is enough
    _, first = np.unique(np.round(pts / (1e-6 * noise)), axis=0, return_index=True)
    pts = pts[np.sort(first)]
    ordered, how = order_points(pts)
    x, y = ordered[:, 0], ordered[:, 1]
    if 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) < 0:
        ordered = ordered[::-1]  # counterclockwise, still starting at the same point
        ordered = np.roll(ordered, 1, axis=0)
    m = ordered.shape[0]
    tck, u = _fitted(ordered, noise, None, 2.0 * m * ROUGH_SMOOTHING)
    for _ in range(REPARAMETERIZE):
        # the points' parameters from their feet on the last fit (monotone along the
        # outline, unlike chord lengths between noisy neighbours, which step back and
        # forth and make a tight fit loop), in order of those parameters
        ordered, u = _feet(ordered, tck)
        tck, u = _fitted(ordered, noise, u, m - math.sqrt(2.0 * m))
    t, c, k = tck
    c = np.column_stack(c)
    n = len(t) - 2 * k - 1  # control points of one period
    knots: FloatArray = np.asarray(t[k : k + n + 1], dtype=np.float64)
    if np.any(np.diff(knots) <= 0):
        raise ShapeError("the fit placed two knots together: give more points or a larger noise")
    control: FloatArray = np.asarray(
        c[k : k + n], dtype=np.float64
    )  # P_i weights the basis from knot u_i
    # distances of the points from the outline: nearest of a dense sampling (its spacing
    # P / 64 m is far below the noise: the chord error is spacing^2 / (8 R))
    dense = np.column_stack(splev(np.linspace(0.0, 1.0, 64 * m, endpoint=False), tck))
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(dense).query(ordered)
    psi_sigma, pos_sigma, along = _uncertainty(t, k, n, np.asarray(u), noise, tck)
    return OutlineFit(
        control_points=control,
        knots=knots,
        order=how,
        points=m,
        noise=float(noise),
        rms=float(np.sqrt(np.mean(dist**2))),
        max_deviation=float(np.max(dist)),
        psi_sigma=psi_sigma,
        position_sigma=pos_sigma,
        psi_sigma_along=along,
    )


def _fitted(
    ordered: FloatArray, noise: float, u: FloatArray | None, smoothing: float
) -> tuple[Any, FloatArray]:
    """FITPACK's periodic smoothing spline through the ordered points (parameters ``u`` in
    [0, 1), or chord lengths): (tck, the points' parameters)."""
    from scipy.interpolate import splprep

    m = ordered.shape[0]
    closed = np.vstack([ordered, ordered[:1]])  # splprep(per=1) ignores the repeated last point
    w = np.full(m + 1, 1.0 / noise)
    uu = None if u is None else np.r_[u, 1.0]
    try:
        (tck, got), _, ier, msg = splprep(
            [closed[:, 0], closed[:, 1]], w=w, u=uu, s=smoothing, per=1, k=3,
            full_output=1, quiet=1,
        )  # fmt: skip
    except (ValueError, TypeError) as exc:  # FITPACK's input checks
        raise ShapeError(f"the outline cannot be fitted ({exc})") from None
    if ier > 0 and ier not in (1, 2, 3):  # 1-3: s met only approximately; >= 10: bad input
        raise ShapeError(f"the outline cannot be fitted (FITPACK: {msg})")
    return tck, np.asarray(got[:-1], dtype=float)


def _feet(ordered: FloatArray, tck: Any) -> tuple[FloatArray, FloatArray]:
    """The points sorted by where they project onto the fit, and those places as
    parameters in [0, 1) proportional to arc length (dense sampling: P / 64 m spacing)."""
    from scipy.interpolate import splev
    from scipy.spatial import cKDTree

    m = ordered.shape[0]
    grid = np.linspace(0.0, 1.0, 64 * m, endpoint=False)
    dense = np.column_stack(splev(grid, tck))
    arc = np.r_[
        0.0, np.cumsum(np.linalg.norm(np.diff(np.vstack([dense, dense[:1]]), axis=0), axis=1))
    ]
    _, idx = cKDTree(dense).query(ordered)
    u = arc[idx] / arc[-1]
    order = np.argsort(u, kind="stable")
    u = u[order]
    u = u - u[0]  # the first point in parameter order starts the outline
    if np.any(np.diff(u) <= 0):  # two points with one foot: spread them by a hair
        u = u + np.arange(m) * 1e-12
    return np.asarray(ordered[order], dtype=float), u


def _uncertainty(
    t: FloatArray, k: int, n: int, u: FloatArray, noise: float, tck: Any
) -> tuple[float, float, FloatArray]:
    """(largest sigma of psi, rad; of the normal position, m; psi's along s) of the LS fit on
    the knots ``t`` of the offsets at parameters ``u`` (see the module docstring)."""
    from scipy.interpolate import BSpline, splev

    eye = np.eye(n + k)
    basis = BSpline(t, eye, k)

    def folded(values: FloatArray) -> FloatArray:
        out = np.array(values[:, :n], dtype=float)
        out[:, :k] += values[:, n:]  # coefficient j + n is coefficient j (periodic)
        return out

    design = folded(basis(u))
    gram = design.T @ design
    cov = noise**2 * np.linalg.pinv(gram)
    uu = np.linspace(0.0, 1.0, UNCERTAINTY_SAMPLES, endpoint=False)
    b = folded(basis(uu))
    db = folded(basis.derivative()(uu))
    d1 = np.column_stack(splev(uu, tck, der=1))
    speed = np.hypot(d1[:, 0], d1[:, 1])
    var_n = np.einsum("ij,jk,ik->i", b, cov, b)
    var_psi = np.einsum("ij,jk,ik->i", db, cov, db) / speed**2
    sig_psi = BIAS_ALLOWANCE * np.sqrt(var_psi)
    # arc length along the fit (trapezoids of the speed), then the largest sigma per stretch
    arc = np.r_[0.0, np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(uu))]
    total = float(arc[-1] + 0.5 * (speed[-1] + speed[0]) * (1.0 - uu[-1]))
    bins = np.minimum((arc / total * ALONG_BINS).astype(int), ALONG_BINS - 1)
    along = np.zeros((ALONG_BINS, 2))
    along[:, 0] = np.arange(ALONG_BINS) * total / ALONG_BINS
    np.maximum.at(along[:, 1], bins, sig_psi)
    return (
        float(np.max(sig_psi)),
        BIAS_ALLOWANCE * float(np.sqrt(np.max(var_n))),
        along,
    )
