"""Two fingers on a free object: every pair of contact locations consistent with the readings.

The object's rotation cancels in the difference of the two fingers' readings.
Seeds come from the complete pair search on the equations of a few instant
triples; each is refined by least squares over all readings
(:func:`tactloc.localize.fit.fit_two_fingers`); ``method="lm"`` is the earlier
paper's multi-start baseline instead.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from tactloc import defaults
from tactloc._types import FloatArray
from tactloc.geometry.periodic import cyclic_difference, wrap_angle
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import single_contact_problem
from tactloc.localize.continua import pair_continua, piece_seeds
from tactloc.localize.fit import (
    FIT_XTOL,
    SEED_XTOL,
    TwoFingerFit,
    fit_two_finger_seeds,
    fit_two_fingers,
)
from tactloc.localize.noise import (
    NO_PRIOR,
    FingerPrior,
    Noise,
    calibrated_chi2,
    offset_chi2,
    pair_theta_sigma,
    pair_variance,
    variance_scale,
)
from tactloc.localize.pipeline import (
    FALLBACK_SEEDS,
    FEASIBILITY_SAMPLES,
    MAX_FIT_READINGS,
    SAME_MINIMUM_RISE,
    SCREEN_FACTOR,
    distinct_minima,
    held_start,
    latency_band,
    latency_instead,
    pair_conflict,
    profiled,
    radius_band,
    refined,
    refusal,
)
from tactloc.localize.readings import Readings, thinned
from tactloc.localize.result import (
    TWO_FINGER_METHODS,
    Candidate,
    Contact,
    Fitted,
    Localization,
    Method,
    acceptance_limit,
    fitted_of,
    ranked,
)
from tactloc.localize.two_finger import PairProblem, search_pairs

__all__ = ["localize_two_fingers"]

#: The same for the second equation along the branches of the first (two
#: fingers): wider, since the first equation is itself off by the noise.
PAIR_BAND_SIGMAS = 12.0


#: Two-finger seeds always refined, the best distinct ones by their screening chi2.
PAIR_MIN_FITS = 12
#: Seeds closer than this fraction of the perimeter (both contacts) are one seed
#: (the best screened): the instant triples find each pair again, and fits from
#: such twins end in one minimum. Far below the spacing of distinct minima.
SEED_CELL = 1e-3


def _distinct_seeds(
    seeds: FloatArray, chi2: FloatArray, cell: float
) -> tuple[FloatArray, FloatArray]:
    """The seeds (S, 2) with one per cell of side ``cell`` (m) of the two contacts, the
    best (lowest ``chi2``) of each; in the order of ``chi2``."""
    order = np.argsort(chi2, kind="stable")
    keys = np.floor(np.asarray(seeds)[order] / cell).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    pick = order[np.sort(first)]
    return seeds[pick], chi2[pick]


#: When no seed fits on the few readings, this many of the best are still refined on
#: all of them, for the refusal to report the misfit (the best on the few was the
#: best on all in every bundled wrong-shape case; a refinement costs a fifth of a search).
REPORT_REFITS = 2

#: A refusal's best minima refitted, from where they are, to tell whether a search
#: under a larger noise could find anything (:class:`~tactloc.errors.NoSolutionError`
#: ``fits_under``): the minimizers of a larger noise's chi2 are the smaller's (every
#: reading's weight scales alike; only the priors' share grows), so the best one
#: stands for the search. (The second best, on a wrong shape, wanders for 70 steps.)
RETRY_SEEDS = 1

#: Readings the seeds' fits use (evenly spread): a seed's fit only has to find its
#: minimum; the fits that fit (at SEED_QUANTILE) are refined on all readings. Two
#: fingers' fits are most of a localization's time, and cost about linearly in this.
PAIR_SEED_READINGS = 160
#: The acceptance quantile of the seeds' fits on the few readings: looser than the
#: final test, so that a pair that fits all readings is not lost to the subset's noise.
SEED_QUANTILE = 0.99999


#: Seconds at the end of the readings over which the object's angular velocity is estimated.
OMEGA_WINDOW = 1.0


def _instant_pairs(count: int) -> list[tuple[int, int]]:
    """The (k1, k2) instants (after the first) whose equations seed the two-finger search."""
    k = count - 1
    if k < 2:
        return []
    cands = [(k // 2, k), (k // 3, (2 * k) // 3), (k // 4, k), ((3 * k) // 4, k)]
    out = []
    for a, b in cands:  # at most four
        if 0 < a < b <= k and (a, b) not in out:
            out.append((a, b))
    return out


def object_omega(
    profile: Profile, readings: Readings, s_path: FloatArray, finger: int
) -> tuple[float, float]:
    """Slope of theta_B = angle + u - psi(s) - pi/2 over the last second, and its standard error."""
    t = readings.t
    sel = t >= t[-1] - OMEGA_WINDOW
    if np.count_nonzero(sel) < 3:
        sel = np.ones_like(t, dtype=bool)
    if np.count_nonzero(sel) < 3:
        return math.nan, math.inf
    theta = readings.angle[finger] + readings.u[finger] - profile.tangent_angle(s_path)
    tt, yy = t[sel], np.unwrap(theta[sel])
    a = np.column_stack([tt - tt.mean(), np.ones_like(tt)])
    coef, *_ = np.linalg.lstsq(a, yy, rcond=None)
    res = yy - a @ coef
    dof = max(tt.size - 2, 1)
    var = float(res @ res) / dof
    se = math.sqrt(var / float(np.sum((tt - tt.mean()) ** 2)))
    return float(coef[0]), se


#: Readings on each side of an instant averaged (by a local straight-line fit) when
#: the seeding equations are formed: noise shrinks by about sqrt(2 W + 1).
SMOOTH_FRACTION = 0.05


def _smoothed(readings: Readings, k: int, width: int) -> tuple[FloatArray, FloatArray]:
    """u and angle of every finger at instant k from a straight-line fit over nearby readings."""
    lo = max(0, min(k - width, readings.count - 2 * width - 1))
    hi = min(readings.count, lo + 2 * width + 1)
    t = readings.t[lo:hi]
    tk = readings.t[k]
    a = np.column_stack([t - tk, np.ones_like(t)])
    out = []
    for arr in (readings.u, readings.angle):
        coef, *_ = np.linalg.lstsq(a, arr[:, lo:hi].T, rcond=None)
        out.append(np.asarray(coef[1], dtype=float))
    return out[0], out[1]


def _pair_problem_at(readings: Readings, k1: int, k2: int, width: int = 0) -> PairProblem:
    """The seeding equations of instants (0, k1, k2), each reading smoothed over +-width."""
    if width > 0:
        vals = [_smoothed(readings, k, width) for k in (0, k1, k2)]
        u = np.array([v[0] for v in vals]).T
        ang = np.array([v[1] for v in vals]).T
    else:
        u = readings.u[:, [0, k1, k2]]
        ang = readings.angle[:, [0, k1, k2]]
    du = u - u[:, :1]
    da = ang - ang[:, :1]
    lengths = -np.array(readings.radii)[:, None] * du
    turn = da + du
    d = turn[0] - turn[1]
    return PairProblem(
        (float(lengths[0, 1]), float(lengths[0, 2])),
        (float(lengths[1, 1]), float(lengths[1, 2])),
        (float(d[1]), float(d[2])),
    )


def _pair_chi2(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    starts: FloatArray,
    calibrated: bool,
    priors: tuple[FingerPrior, FingerPrior] = (NO_PRIOR, NO_PRIOR),
    eps: FloatArray | None = None,
) -> FloatArray:
    """chi2 of each (sigma_0, sigma_1) with the offset D fitted (or 0), vectorized.

    ``eps`` (M, 2) are the fingers' radius errors (paths referred to the last
    reading, as in :func:`~tactloc.localize.fit.fit_two_fingers`); the fitted
    priors' terms are added.
    """
    r0, r1 = readings.radii[0], readings.radii[1]
    u0, u1 = readings.u[0], readings.u[1]
    y = (readings.angle[0] + u0) - (readings.angle[1] + u1)
    s0 = starts[:, :1] - r0 * u0[None, :]
    s1 = starts[:, 1:2] - r1 * u1[None, :]
    extra = np.zeros(starts.shape[0])
    if eps is not None:
        s0 = s0 - r0 * eps[:, :1] * (u0 - u0[-1])[None, :]
        s1 = s1 - r1 * eps[:, 1:2] * (u1 - u1[-1])[None, :]
        for i in range(2):
            if priors[i].fitted:
                extra = extra + ((eps[:, i] - priors[i].mean) / priors[i].sigma) ** 2
    e0 = profile.evaluate(s0.ravel())
    e1 = profile.evaluate(s1.ravel())
    shape = (starts.shape[0], u0.size)
    m = (e0.psi - e1.psi).reshape(shape)
    factors = (readings.variance_factors(0), readings.variance_factors(1))
    var = pair_variance(noise, (r0, r1), e0.kappa.reshape(shape), e1.kappa.reshape(shape), factors)
    w = 1.0 / np.sqrt(var)
    columns: list[FloatArray] = []
    sigmas: list[float] = []
    rates = readings.rates() if any(p.latency_fitted for p in priors) else None
    for i, (p, sign) in enumerate(zip(priors, (1.0, -1.0), strict=True)):
        if p.gain_fitted:  # absolute u, as the fit has it
            columns.append(-sign * readings.u[i])
            sigmas.append(p.gain_sigma)
        if p.latency_fitted and rates is not None:
            columns.append(sign * rates[i])
            sigmas.append(p.latency_sigma)
    return calibrated_chi2(w, y[None, :] - m, not calibrated, columns, sigmas) + extra


#: Besides the equations' solutions and near-solutions, the search seeds points this
#: fraction of the perimeter apart along each branch of the first equation (of the
#: first, whole-roll, instant triple) wherever the second is within the noise band
#: (not widened for the calibration, which on long rolls covers most of a branch): noise
#: moves an instant solution far along a long, flat
#: valley (both contacts where the curvature hardly changes), past a basin that all
#: the readings tell apart (an ellipse, 0.6 s: the truth's basin, chi2 70.8 behind a
#: ridge of 164, had no seed within 35 mm; the valley steps reach 1-2 % of it).
ALONG_SPACING = 0.02


#: Readings the radius-error screen of two-finger seeds uses at most.
SCREEN_READINGS = 100
#: Radius errors (prior sigmas) at which two-finger seeds are screened, per finger.
PAIR_SCREEN_EPS = (-2.0, 0.0, 2.0)


#: Before they are screened, the seeds are moved by at most this many damped
#: Gauss-Newton (Levenberg-Marquardt) steps of chi2 (offset fitted, the calibration at
#: its prior mean; a step is taken only where it lowers chi2, so a seed stays in the
#: basin it was found in). On a short roll the instant equations place a seed
#: millimetres off along the long valley of two correlated contacts, where its chi2 is
#: thousands of times the limit and it ranks behind wrong seeds: on the first 0.44 s of
#: the noisy kidney log (calibrated angles) the true pair was not fitted, and one wrong
#: pair was reported alone. With both contacts on near arcs (a c-clip's two rims) the
#: equations leave a seed 15 mm off and it needs 5-6 steps: three left the truth out.
POLISH_STEPS = 8
#: Levenberg-Marquardt damping of those steps at its smallest (a near Gauss-Newton
#: step); a step that does not lower chi2 is retried with POLISH_BACKOFF times the
#: damping, a step that does has it divided by that again.
POLISH_DAMPING = 1e-3
POLISH_BACKOFF = 10.0
#: A seed stops once a step lowers its chi2 by less than this fraction (it is at the
#: bottom of its valley to the screen's needs), or its damping passes POLISH_STUCK.
POLISH_CONVERGED = 0.02
POLISH_STUCK = 1e3
#: The most one step moves a contact, as a fraction of the perimeter (a step too long
#: for the quadratic model could leap a ridge).
POLISH_MAX_STEP = 0.03
#: Readings the steps use (evenly spread): they only have to follow the valley, which
#: a few dozen readings of the roll define.
POLISH_READINGS = 40


def _polished(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    seeds: FloatArray,
    calibrated: bool,
) -> FloatArray:
    """The seeds (S', 2), one per :data:`SEED_CELL` (the instant triples find each pair
    again), after at most :data:`POLISH_STEPS` damped Gauss-Newton steps of their chi2,
    vectorized over the seeds still moving, on at most :data:`POLISH_READINGS`
    readings; a step is kept only where it lowers chi2.

    The residual of reading k is ``y_k - psi(a - r0 u0_k) + psi(b - r1 u1_k) - D``, so
    its derivatives are ``-kappa_0`` in a and ``+kappa_1`` in b; the offset D (fitted
    unless the angles are calibrated) is profiled out by centring the weighted columns.
    """
    few = thinned(readings, POLISH_READINGS)
    r0, r1 = few.radii[0], few.radii[1]
    u0, u1 = few.u[0], few.u[1]
    y = (few.angle[0] + u0) - (few.angle[1] + u1)
    factors = (few.variance_factors(0), few.variance_factors(1))
    order = np.zeros(len(seeds))  # (no screen yet: the first of each cell)
    x = np.array(_distinct_seeds(np.asarray(seeds), order, SEED_CELL * profile.perimeter)[0])

    def at(x: FloatArray) -> tuple[FloatArray, ...]:
        shape = (x.shape[0], u0.size)
        p0, k0 = profile.psi_kappa((x[:, :1] - r0 * u0[None, :]).ravel())
        p1, k1 = profile.psi_kappa((x[:, 1:2] - r1 * u1[None, :]).ravel())
        p0, k0, p1, k1 = (v.reshape(shape) for v in (p0, k0, p1, k1))
        w = 1.0 / np.sqrt(pair_variance(noise, (r0, r1), k0, k1, factors))
        res = y[None, :] - (p0 - p1)
        if not calibrated:
            res = res - np.angle(np.sum(w**2 * np.exp(1j * res), axis=1))[:, None]
        z = w * wrap_angle(res)
        return z, w, k0, k1, np.sum(z * z, axis=1)

    z, w, k0, k1, chi2 = at(x)
    damping = np.full(x.shape[0], POLISH_DAMPING)
    active = np.arange(x.shape[0])
    limit = POLISH_MAX_STEP * profile.perimeter
    for _ in range(POLISH_STEPS):
        if active.size == 0:
            break
        wa, za = w[active], z[active]
        ja, jb = -wa * k0[active], wa * k1[active]
        if not calibrated:
            ww = np.sum(wa * wa, axis=1, keepdims=True)
            ja = ja - wa * (np.sum(wa * ja, axis=1, keepdims=True) / ww)
            jb = jb - wa * (np.sum(wa * jb, axis=1, keepdims=True) / ww)
        aa = np.sum(ja * ja, axis=1) * (1.0 + damping[active])
        bb = np.sum(jb * jb, axis=1) * (1.0 + damping[active])
        ab = np.sum(ja * jb, axis=1)
        ga, gb = np.sum(ja * za, axis=1), np.sum(jb * za, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            det = aa * bb - ab * ab
            step = -np.column_stack([bb * ga - ab * gb, aa * gb - ab * ga]) / det[:, None]
            big = np.max(np.abs(step), axis=1, keepdims=True)
            step = step * np.minimum(1.0, limit / big)
        step[~np.isfinite(step)] = 0.0
        tz, tw, tk0, tk1, tchi2 = at(x[active] + step)
        better = tchi2 < chi2[active]
        took = active[better]
        x[took] += step[better]
        z[took], w[took], k0[took], k1[took] = tz[better], tw[better], tk0[better], tk1[better]
        gain = np.where(better, 1.0 - tchi2 / np.maximum(chi2[active], 1e-300), 0.0)
        chi2[took] = tchi2[better]
        damping[active] = np.where(
            better,
            np.maximum(damping[active] / POLISH_BACKOFF, POLISH_DAMPING),
            damping[active] * POLISH_BACKOFF,
        )
        moving = np.where(better, gain >= POLISH_CONVERGED, damping[active] <= POLISH_STUCK)
        active = active[moving]
    return x


#: Radius errors (prior sigmas, both fingers alike) at which the seeds are also polished
#: when radii are fitted: the steps follow the valley to where the stated radius puts
#: the contacts, and a radius one prior sigma off puts them elsewhere along it (two
#: fingers on a NURBS lobe of 42 cm, the radius stated 3 % too large: polished at the
#: stated radius the seeds ended 7 mm from the truth, and their fits, the radius freed,
#: went down into a wrong pair 9 and 12 mm off, the radii 3-5 % above the stated ones,
#: the truth's basin never entered).
POLISH_EPS = (-1.5, 1.5)
#: The best screened seeds (after the stated radii's polish) polished so: the truth's
#: seeds screen among the best few (the lobe's ranked 1-4 of 240).
PAIR_RADIUS_SEEDS = 8
#: ... those of them whose screen chi2 is at most this multiple of the acceptance limit
#: (the lobe's screened at 0.86 of it; on a wrong outline, whose refusal should not pay
#: for them, the best seeds of the speed benchmark's two-finger log screen at 12-800).
PAIR_RADIUS_SCREEN = 4.0


def _polished_at_radii(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    seeds: FloatArray,
    calibrated: bool,
    priors: tuple[FingerPrior, FingerPrior],
) -> FloatArray:
    """The ``seeds`` (S, 2) :func:`_polished` at each radius error of :data:`POLISH_EPS`
    of the fingers whose radius is fitted (the seeds then stand for the contacts at the
    last reading whichever radius the prior allows); none when no radius is fitted.
    In the stated radii's reference coordinates, ``a = s_last + r u_last``: at
    ``r (1 + eps)`` the path is ``s_k = s_last - r (1 + eps) (u_k - u_last)``, so there
    ``a' = a + r eps u_last``. Shape (S', 2)."""
    if not any(p.fitted for p in priors):
        return np.empty((0, 2))
    out = []
    r = np.asarray(readings.radii[:2], dtype=float)
    u_last = np.array([readings.u[0][-1], readings.u[1][-1]])
    for k in POLISH_EPS:
        eps = np.array([p.mean + k * p.sigma if p.fitted else 0.0 for p in priors])
        moved = dataclasses.replace(readings, radii=tuple(r * (1.0 + eps)))
        shift = r * eps * u_last
        out.append(_polished(profile, moved, noise, seeds + shift, calibrated) - shift)
    return np.concatenate(out)


def _screen_chi2(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    seeds: FloatArray,
    calibrated: bool,
    priors: tuple[FingerPrior, FingerPrior],
) -> FloatArray:
    """Each seed's chi2, the best over a grid of radius errors when radii are fitted.

    The grid is evaluated on at most :data:`SCREEN_READINGS` readings (the chi2
    scaled back to all of them) and from one evaluation per seed: a radius
    error eps moves each path by ``ds = -r eps (u - u_last)`` (millimetres), so
    psi and kappa there are taken to second and first order in ds from psi,
    kappa and kappa' at eps = 0. A screen needs the order of magnitude only.
    """
    if not any(p.fitted for p in priors):
        return _pair_chi2(profile, readings, noise, seeds, calibrated)
    few = thinned(readings, SCREEN_READINGS)
    scale = readings.count / few.count
    r0, r1 = few.radii[0], few.radii[1]
    u0, u1 = few.u[0], few.u[1]
    y = (few.angle[0] + u0) - (few.angle[1] + u1)
    shape = (seeds.shape[0], u0.size)
    e0 = profile.evaluate((seeds[:, :1] - r0 * u0[None, :]).ravel())
    e1 = profile.evaluate((seeds[:, 1:2] - r1 * u1[None, :]).ravel())
    # paths referred to the last reading, as in the fits
    lever0 = -r0 * (u0 - u0[-1])[None, :]
    lever1 = -r1 * (u1 - u1[-1])[None, :]
    grids = [
        p.mean + p.sigma * np.asarray(PAIR_SCREEN_EPS) if p.fitted else np.zeros(1) for p in priors
    ]
    p0, k0, dk0 = (v.reshape(shape) for v in (e0.psi, e0.kappa, e0.dkappa))
    p1, k1, dk1 = (v.reshape(shape) for v in (e1.psi, e1.kappa, e1.dkappa))
    factors = (few.variance_factors(0), few.variance_factors(1))
    best = np.full(seeds.shape[0], np.inf)
    for a in grids[0]:
        d0 = a * lever0
        psi0 = p0 + d0 * (k0 + 0.5 * d0 * dk0)
        kap0 = k0 + d0 * dk0
        for b in grids[1]:
            d1 = b * lever1
            psi1 = p1 + d1 * (k1 + 0.5 * d1 * dk1)
            var = pair_variance(noise, (r0, r1), kap0, k1 + d1 * dk1, factors)
            chi2 = offset_chi2(1.0 / np.sqrt(var), y[None, :] - (psi0 - psi1), not calibrated)
            pairs = ((a, priors[0]), (b, priors[1]))
            extra = sum(((e - p.mean) / p.sigma) ** 2 for e, p in pairs if p.fitted)
            best = np.minimum(best, chi2 + extra)
    return np.asarray(scale * best)


#: Seeds (after the valley steps and the screen, best first) closer than this fraction
#: of the perimeter to a better one, with chi2 monotone all the way along the straight
#: line between them, are not fitted (:func:`_basin_twins_dropped`): the instant triples
#: find one pair again and again, and the steps gather such seeds a millimetre apart in
#: one basin, whose fits end in one minimum that distinct_minima then keeps once (the
#: speed run's logs: 20 -> 17 fits on the kidney, 19 -> 15 on the limacon refusal). Of
#: benchmarks/short_rolls.py's 168 cases, 5 (28-100 candidates each, on plateaus) list
#: one fewer (one examined: within its sigma, 1-4 mm, of others); at 5e-3, 11 listed 1-4
#: fewer.
TWIN_SEED_CELL = 2e-3
#: The points of that line at which chi2 must not rise (ends excluded): dense, so that a
#: basin between the two (a dip, then a rise) shows.
TWIN_SEED_POINTS = 7


def _basin_twins_dropped(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    seeds: FloatArray,
    calibrated: bool,
    priors: tuple[FingerPrior, FingerPrior],
) -> FloatArray:
    """The seeds (S, 2, best first) without those within :data:`TWIN_SEED_CELL` of a
    better kept seed (both contacts) with chi2 (on ``readings``, the calibration at its
    prior mean) monotone along the straight line between the two, at
    :data:`TWIN_SEED_POINTS` points (:data:`~tactloc.localize.pipeline.SAME_MINIMUM_RISE`
    of slack): one slope of one basin. A seed beyond a ridge, or beyond a basin between
    the two (chi2 falls, then rises), is kept. (The screen's order is not this chi2's:
    it takes the best of a grid of radius errors.)"""
    p = profile.perimeter
    n = seeds.shape[0]
    if n < 2:
        return seeds
    gap = cyclic_difference(seeds[None, :, :], seeds[:, None, :], p)  # [i, j] = j - i
    close = np.tril(np.max(np.abs(gap), axis=2) < TWIN_SEED_CELL * p, -1)  # j < i
    i, j = np.nonzero(close)
    if i.size == 0:
        return seeds
    t = np.linspace(0.0, 1.0, TWIN_SEED_POINTS + 2)
    line = seeds[i][:, None, :] + t[None, :, None] * gap[i, j][:, None, :]
    eps = np.array([[p_.mean if p_.fitted else 0.0 for p_ in priors]])
    c = _pair_chi2(
        profile, readings, noise, line.reshape(-1, 2), calibrated, priors,
        np.repeat(eps, line.shape[0] * line.shape[1], axis=0),
    ).reshape(line.shape[:2])  # fmt: skip
    slack = SAME_MINIMUM_RISE * (1.0 + c[:, :-1])
    step = np.diff(c, axis=1)
    monotone = np.all(step <= slack, axis=1) | np.all(step >= -slack, axis=1)
    dropped = np.zeros(n, dtype=bool)
    for a, b, ok in zip(i, j, monotone, strict=True):  # (pairs in order of i, then j)
        if ok and not dropped[b]:
            dropped[a] = True
    return seeds[~dropped]


def localize_two_fingers(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    *,
    method: str = "search",
    calibrated: bool = False,
    starts: int = defaults.LM_STARTS,
    seed: int | None = 0,
    priors: tuple[FingerPrior, FingerPrior] = (NO_PRIOR, NO_PRIOR),
    seeds: FloatArray | None = None,
    sigmas: bool = True,
    diagnose: bool = True,
) -> Localization:
    """Every pair of locations of two fingers on a free object consistent with ``readings``.

    Seeds come from the complete pair search on the equations of a few instant
    triples (first instant plus two later ones); each is refined over all
    readings by :func:`tactloc.localize.fit.fit_two_fingers`. ``method="lm"`` is
    the earlier paper's baseline instead: Levenberg-Marquardt from ``starts``
    random pairs (seeded), keeping the distinct minima. With calibrated
    angles the absolute relation psi(s_k) - psi(sigma_k) = (angle_0 + u_0)_k -
    (angle_1 + u_1)_k is used at every reading (one unknown fewer). A finger
    whose radius has a prior (``priors``) has its effective radius fitted too;
    the seeding band is widened by what radius errors within
    :data:`~tactloc.localize.pipeline.RADIUS_PRIOR_RANGE` prior sigmas change
    the equations by.

    ``seeds`` (S, 2), when given, replaces the search: the fits start there
    (``s + r u`` of each finger at the last reading, metres), as when the same
    readings are localized again with a smaller noise (the candidates of the
    larger noise hold every one of the smaller's). ``sigmas=False`` and
    ``diagnose=False``: as for :func:`~tactloc.localize.stationary.localize_one_finger`.

    Raises
    ------
    NoSolutionError
        When no pair fits within the noise.
    """
    method = Method.parse(method, TWO_FINGER_METHODS, "two fingers on a free object")
    full, readings = readings, thinned(readings, MAX_FIT_READINGS)
    r0, r1 = readings.radii[0], readings.radii[1]
    unknowns = 2 if calibrated else 3
    dof = readings.count - unknowns
    limit = acceptance_limit(dof)
    u_first = np.array([r0 * readings.u[0, 0], r1 * readings.u[1, 0]])
    # each equation carries two readings of each finger's angle and u (cf. one finger)
    width = int(SMOOTH_FRACTION * readings.count) if not readings.explicit else 0
    band = PAIR_BAND_SIGMAS * max(
        pair_theta_sigma(profile, noise, (r0, r1)) / math.sqrt(2 * width + 1), 1e-9
    )
    noise_band = band  # (the along-branch seeds: where noise alone leaves the equations)
    lengths = [float(np.ptp(readings.radii[i] * readings.u[i])) for i in range(2)]
    band += sum(
        radius_band(profile, lengths[i], priors[i]) + latency_band(profile, readings, i, priors[i])
        for i in range(2)
    )
    with_eps = tuple(i for i in range(2) if priors[i].fitted)
    if seeds is not None:
        seeds_ref = np.asarray(seeds, dtype=float).reshape(-1, 2)
    elif method == "lm":
        rng = np.random.default_rng(seed)
        seeds_ref = rng.uniform(0.0, profile.perimeter, (int(starts), 2)) + u_first
    else:
        found: list[FloatArray] = []
        despiked = readings.despiked()
        spacing = ALONG_SPACING * profile.perimeter
        for k, (k1, k2) in enumerate(_instant_pairs(readings.count)):  # up to four triples
            problem = _pair_problem_at(despiked, k1, k2, width)
            # (the branch samples of the first, the whole roll's, triple only: the others
            # sample the same valleys again)
            banded = search_pairs(profile, problem, band, spacing if k == 0 else 0.0, noise_band)
            if method == "global":
                from tactloc.localize.two_finger import global_pairs

                pairs = global_pairs(profile, problem)
            else:
                pairs = banded
            found.append(np.column_stack([pairs.s, pairs.sigma]) + u_first)
            found.append(banded.near + u_first)
            found.append(banded.along + u_first)
        # rolls that stay on pieces of constant curvature (straight edges, arcs) leave
        # flat valleys the instant search finds only in part: seed every pair of such
        # pieces long enough for the two rolls, each roll centred on its piece
        found.append(piece_seeds(profile, readings))
        seeds_ref = np.concatenate(found) if found else np.empty((0, 2))
        if seeds_ref.shape[0] == 0:
            # nothing near: a few random starts, to report the best residual
            rng = np.random.default_rng(seed)
            seeds_ref = rng.uniform(0.0, profile.perimeter, (FALLBACK_SEEDS, 2)) + u_first
        if seeds_ref.shape[0]:
            # the chi2 valley of two fingers can be long and narrow (the contacts are
            # correlated): keep the seeds inside the screen and always the best few,
            # each screened a few steps down the valley from where it was found
            seeds_ref = _polished(profile, readings, noise, seeds_ref, calibrated)
            chi2 = _screen_chi2(profile, readings, noise, seeds_ref, calibrated, priors)
            seeds_ref, chi2 = _distinct_seeds(seeds_ref, chi2, SEED_CELL * profile.perimeter)
            # (none inside is no sign that nothing fits: on a long log a seed a grid cell
            # off screens far above the limit, and the truth is among the best few)
            keep = np.union1d(
                np.flatnonzero(chi2 <= SCREEN_FACTOR * max(limit, 1.0)),
                np.argsort(chi2)[:PAIR_MIN_FITS],
            )
            seeds_ref = seeds_ref[keep]
            # the best of them that may fit also polished where the prior's other radii
            # put them
            order = np.argsort(chi2[keep], kind="stable")[:PAIR_RADIUS_SEEDS]
            top = seeds_ref[order[chi2[keep][order] <= PAIR_RADIUS_SCREEN * max(limit, 1.0)]]
            seeds_ref = np.concatenate(
                [seeds_ref, _polished_at_radii(profile, readings, noise, top, calibrated, priors)]
            )
    # the search's seeds are fitted on a few readings (to SEED_XTOL: a misfit converges
    # only linearly, and most seeds misfit), the survivors refined on all of them; given
    # seeds (earlier minima, few) are fitted on all readings at once
    searched = seeds is None
    few = thinned(full, PAIR_SEED_READINGS) if searched else full
    seed_limit = acceptance_limit(few.count - unknowns)
    if searched and method != "lm":
        # the search's seeds: twins dropped, the rest fitted in one batch (every seed's
        # step at once); the earlier paper's baseline fits every one of its random starts,
        # and given seeds are fitted to the final tolerance, one by one with MINPACK
        seeds_ref = _basin_twins_dropped(profile, few, noise, seeds_ref, calibrated, priors)
        fits = fit_two_finger_seeds(
            profile, few, noise, seeds_ref, calibrated, priors, seed_limit, SEED_XTOL
        )
    else:
        tol = SEED_XTOL if searched else FIT_XTOL
        fits = [
            fit_two_fingers(
                profile,
                few,
                noise,
                (float(a), float(b)),
                calibrated,
                priors,
                limit=seed_limit,
                tol=tol,
            )
            for a, b in seeds_ref
        ]

    def chi2_on(rd: Readings) -> Callable[[FloatArray], FloatArray]:
        def chi2(x: FloatArray) -> FloatArray:
            if not with_eps:
                return _pair_chi2(profile, rd, noise, x, calibrated, priors)
            eps = np.zeros((x.shape[0], 2))
            for k, i in enumerate(with_eps):
                eps[:, i] = x[:, 2 + k]
            return _pair_chi2(profile, rd, noise, x[:, :2], calibrated, priors, eps)

        return chi2

    loose = acceptance_limit(few.count - unknowns, SEED_QUANTILE)
    # (none within the seeds' test: a refusal reports and refines the best few distinct
    # minima only; comparing the rest, line by line, took a twentieth of its time)
    most = None if any(f.chi2 <= loose for f in fits) else REPORT_REFITS
    fits = distinct_minima(fits, chi2_on(few), profile.perimeter, with_eps, most)
    chosen = [f for f in fits if f.chi2 <= loose]
    if not searched or (few is full and not chosen):
        # (the search's seeds fitted on every reading already: their misfit is reported
        # as it stands)
        kept = [f for f in fits if f.chi2 <= limit]
    else:
        # none does: the best few are refined to report their misfit on all readings (to
        # the seeds' tolerance: a misfit's chi2 is reported to 4 digits)
        stop = None if chosen else acceptance_limit(full.count - unknowns)
        fits, kept, dof, limit = refined(
            [
                fit_two_fingers(
                    profile,
                    full,
                    noise,
                    f.sigma_ref,
                    calibrated,
                    priors,
                    limit=stop,
                    x0=f.parameters,
                    tol=FIT_XTOL if chosen else SEED_XTOL,
                )
                for f in chosen or fits[:REPORT_REFITS]
            ],
            full.count - unknowns,
            lambda fs: distinct_minima(fs, chi2_on(full), profile.perimeter, with_eps),
        )

    def refit(f: TwoFingerFit, pr: tuple[FingerPrior, ...]) -> TwoFingerFit:
        return fit_two_fingers(profile, full, noise, f.sigma_ref, calibrated, (pr[0], pr[1]))

    def pinned(f: TwoFingerFit) -> Callable[[int, float], TwoFingerFit]:
        def held(j: int, value: float) -> TwoFingerFit:
            return fit_two_fingers(
                profile, full, noise, f.sigma_ref, calibrated, priors, (j, value), f.outliers,
                x0=held_start(f, j, value),
            )  # fmt: skip

        return held

    if sigmas and any(p.fitted or p.latency_fitted or p.gain_fitted for p in priors):
        kept = [profiled(f, pinned(f), 2) for f in kept]

    if not kept:
        exc = refusal(
            "pair of locations", fits, dof, noise, limit, full, priors, refit if diagnose else None
        )
        best, stop = fits[:RETRY_SEEDS], limit

        def fits_under(other: Noise) -> bool:
            # (no refit where even the bound says it cannot fit: chi2 falls by at most
            # the variances' growth)
            scale = variance_scale(noise, other)
            return any(
                f.chi2 <= scale * stop
                and fit_two_fingers(
                    profile, full, other, f.sigma_ref, calibrated, priors, limit=stop,
                    x0=f.parameters,
                ).chi2 <= stop
                for f in best
            )  # fmt: skip

        exc.fits_under = fits_under
        raise exc
    late = latency_instead("pair of locations", kept[0], full, priors, refit)
    if late is not None:
        raise late
    cands = pair_continua(profile, [_pair_candidate(profile, full, noise, f) for f in kept])
    return ranked(full, noise, method, cands, 2, True, profile.perimeter)


def _pair_candidate(
    profile: Profile, readings: Readings, noise: Noise, fit: TwoFingerFit
) -> Candidate:
    contacts = []
    paths = []
    problems = []
    for i in range(2):
        r = readings.radii[i]
        rate = readings.rates()[i] if math.isfinite(fit.latency_sigma[i]) else None
        s_path = fit.s_at(i, readings.u[i], r, rate)
        paths.append(s_path)
        fitted = math.isfinite(fit.radius_error_sigma[i])
        var = float(fit.covariance[i, i]) if np.isfinite(fit.covariance[i, i]) else math.inf
        ends = profile.point(np.array([s_path[0], s_path[-1]]))
        contacts.append(
            Contact(
                finger=i,
                radius=r,
                s_start=float(profile.wrap(s_path[0])),
                s_end=float(profile.wrap(s_path[-1])),
                sigma_s=math.sqrt(max(var, 0.0) + (r * noise.u) ** 2),
                point_start=(float(ends[0, 0]), float(ends[0, 1])),
                point_end=(float(ends[1, 0]), float(ends[1, 1])),
                radius_fitted=r * (1.0 + fit.radius_error[i]) if fitted else None,
                radius_sigma=r * fit.radius_error_sigma[i] if fitted else None,
                latency=fit.latency[i] if rate is not None else None,
                latency_sigma=fit.latency_sigma[i] if rate is not None else None,
                u_gain=fit.u_gain[i] if math.isfinite(fit.u_gain_sigma[i]) else None,
                u_gain_sigma=fit.u_gain_sigma[i] if math.isfinite(fit.u_gain_sigma[i]) else None,
            )
        )
        lo, hi = float(min(s_path[0], s_path[-1])), float(max(s_path[0], s_path[-1]))
        problem = single_contact_problem(profile, np.linspace(lo, hi, FEASIBILITY_SAMPLES), r)
        if problem is not None:
            problems.append(f"finger {i}: {problem[1]}")
    reason = pair_conflict(profile, readings, paths)
    if reason:
        problems.append(reason)
    omega, se = object_omega(profile, readings, paths[0], 0)
    cov = fit.covariance
    return Candidate(
        fitted=_published(fit, readings, contacts),
        residual=fit.residual,
        chi2=fit.chi2,
        dof=fit.dof,
        feasible=not problems,
        contacts=tuple(contacts),
        reason="; ".join(problems) if problems else None,
        covariance=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        object_angular_velocity=omega,
        object_angular_velocity_stderr=se,
        outliers=tuple(float(readings.t[k]) for k in fit.outliers),
        noise_correlation_time=fit.correlation_time,
        noise_like=fit.noise_like,
    )


def _published(fit: TwoFingerFit, readings: Readings, contacts: list[Contact]) -> Fitted | None:
    """The fit's parameters as a localization publishes them (:class:`Fitted`): each
    finger's contact at the last reading (sigma_i - r_i u_iK: the same derivatives), and
    the offset referred to the last reading's u when a gain is fitted (the fit's gain
    term is on absolute u: D + sum_i sign_i gamma_i u_iK)."""
    if fit.parameters is None or fit.parameter_covariance is None:
        return None
    names = list(fit.names)
    values = fit.parameters.copy()
    values[0], values[1] = contacts[0].s_end, contacts[1].s_end
    grad = np.eye(values.size)
    if "offset" in names:
        o = names.index("offset")
        for i, sign in ((0, 1.0), (1, -1.0)):
            if f"gamma{i}" in names:
                g = names.index(f"gamma{i}")
                u_last = float(readings.u[i, -1])
                values[o] += sign * fit.parameters[g] * u_last
                grad[o, g] = sign * u_last
    return fitted_of(names, values, fit.parameter_covariance, grad)
