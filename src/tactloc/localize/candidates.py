"""From readings to ranked candidate locations.

One finger on a stationary object:

1. the first and last readings give (L, theta); every start whose window
   value comes within a few sigma of theta is a seed (all exact roots from the
   complete segment search, plus every local minimum of |phi_L - theta| on the
   grid inside the noise band: with noise, roots near tangencies move or vanish);
2. each seed is refined by least squares over all readings
   (:func:`tactloc.localize.fit.fit_one_finger`);
3. distinct fits with chi2 inside the 0.999 quantile are kept, ranked by chi2,
   with the 1-sigma uncertainty of each contact and a feasibility check.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from tactloc.errors import NoSolutionError, TactlocError
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import disk_centre, single_contact_problem
from tactloc.localize.fit import (
    Noise,
    OneFingerFit,
    TwoFingerFit,
    fit_one_finger,
    fit_two_fingers,
)
from tactloc.localize.one_finger import grid_window, runs, search_segments
from tactloc.localize.readings import Readings, thinned
from tactloc.localize.two_finger import PairProblem, search_pairs

__all__ = [
    "BAND_SIGMAS",
    "CHI2_QUANTILE",
    "Candidate",
    "Contact",
    "Localization",
    "localize_one_finger",
    "localize_stationary_pair",
    "localize_two_fingers",
]

FloatArray = NDArray[np.float64]

#: Seeds are taken where |phi_L - theta| is within this many sigma of the noise.
BAND_SIGMAS = 6.0
#: The same for the second equation along the branches of the first (two
#: fingers): wider, since the first equation is itself off by the noise.
PAIR_BAND_SIGMAS = 12.0
#: Two-finger seeds always refined, the best by their screening chi2.
PAIR_MIN_FITS = 24
#: Candidates are kept while chi2 is within this quantile of chi2(dof).
CHI2_QUANTILE = 0.999
#: Most seeds refined (the closest to theta first); far more than any outline needs.
MAX_SEEDS = 400
#: When no start comes near, this many of the closest are still refined, so that
#: "no fit" can report the best residual.
FALLBACK_SEEDS = 5
#: A run of at least this many grid samples inside the noise band ...
CONTINUUM_MIN_RUN = 8
#: ... over which the window varies by less than this fraction of the band is a
#: continuum (a circular arc longer than the segment), not a string of roots.
FLAT_FRACTION = 0.01
#: Path samples per candidate for the feasibility check.
FEASIBILITY_SAMPLES = 64
#: Seeding, screening and the many-candidate fits use at most this many readings
#: (evenly spread); the candidates that fit are then refined on all of them. A
#: 10-minute log at 1 kHz has 600 000: the seeds x readings arrays stay small.
MAX_FIT_READINGS = 4000


@dataclass(frozen=True)
class Contact:
    """One finger's contact in a candidate (metres; points in the object frame)."""

    finger: int
    radius: float
    s_start: float
    s_end: float
    sigma_s: float
    point_start: tuple[float, float]
    point_end: tuple[float, float]
    #: for a continuum of equally good locations (a circular arc longer than the
    #: segment): the interval of starts and of ends; the upper end may exceed P
    #: when the interval wraps past s = 0
    s_start_range: tuple[float, float] | None = None
    s_end_range: tuple[float, float] | None = None


@dataclass(frozen=True)
class Candidate:
    """A location consistent with the readings."""

    residual: float
    chi2: float
    dof: int
    feasible: bool
    contacts: tuple[Contact, ...]
    reason: str | None = None
    #: 2x2 covariance of the two fingers' start contacts (two fingers only), m^2
    covariance: tuple[tuple[float, float], tuple[float, float]] | None = None
    #: the object's angular velocity over the last second of the readings, rad/s
    object_angular_velocity: float = 0.0
    object_angular_velocity_stderr: float = 0.0


@dataclass(frozen=True)
class Localization:
    """The result of localizing one log (see ``docs/results.md``)."""

    fingers: int
    object_free: bool
    t_ref_ns: int
    t_start: float
    t_end: float
    readings: int
    method: str
    noise: Noise
    candidates: tuple[Candidate, ...]
    #: the last instant (s after t_ref) of the readings localized on, when the
    #: later readings stop fitting (a slip); None when all fit
    consistent_until: float | None = None
    #: what the user should know about how the result was obtained
    notes: tuple[str, ...] = ()

    @property
    def ambiguous(self) -> bool:
        """More than one feasible candidate is kept, or one stands for a continuum."""
        feasible = [c for c in self.candidates if c.feasible]
        continuum = any(k.s_start_range is not None for c in feasible for k in c.contacts)
        return len(feasible) > 1 or continuum


def _seeds(
    profile: Profile, length: float, theta: float, band: float, method: str
) -> tuple[FloatArray, FloatArray]:
    """Seeds for the fit, and the continua (intervals of starts) of the exact search."""
    if method == "marching":
        from tactloc.localize.marching import march_segments

        exact = march_segments(profile, length, theta)
    else:
        exact = search_segments(profile, length, theta)
    g = grid_window(profile, length) - theta
    # continua under noise: long runs inside the band over which the window is flat
    inband = np.abs(g) <= band
    flat: list[tuple[float, float]] = []
    covered = np.zeros(g.size, dtype=bool)
    for a, b in runs(inband, CONTINUUM_MIN_RUN):  # a handful of runs
        idx = np.arange(a, b + 1) % g.size
        if np.ptp(g[idx]) <= FLAT_FRACTION * band:
            flat.append((a * profile.h, b * profile.h))
            covered[idx] = True
    seeds = [exact.starts[~covered[np.floor(exact.starts / profile.h).astype(int) % g.size]]]
    ag = np.abs(g)
    minima = (ag <= np.roll(ag, 1)) & (ag <= np.roll(ag, -1)) & ~covered
    idx = np.flatnonzero(minima & inband)
    if idx.size == 0 and exact.starts.size == 0 and not flat and not len(exact.intervals):
        # nothing near: refine the closest few anyway, to report the best residual
        idx = np.flatnonzero(minima)
        idx = idx[np.argsort(ag[idx])[:FALLBACK_SEEDS]]
    if idx.size > MAX_SEEDS:
        idx = idx[np.argsort(ag[idx])[:MAX_SEEDS]]
    seeds.append(np.asarray(idx * profile.h, dtype=float))
    intervals = np.r_[
        np.asarray(exact.intervals, dtype=float).reshape(-1, 2),
        np.asarray(flat, dtype=float).reshape(-1, 2),
    ]
    return np.concatenate(seeds), intervals


#: Seeds whose chi2 (offset fitted, position as seeded) exceeds this multiple
#: of the acceptance limit are not refined: one grid cell of error costs far less.
SCREEN_FACTOR = 50.0


def _chi2_at(
    profile: Profile, readings: Readings, noise: Noise, sigmas: FloatArray, finger: int
) -> FloatArray:
    """chi2 of each sigma = s + r u with the offset C fitted (one vectorized pass for all)."""
    from tactloc.localize.fit import NOISE_FLOOR

    r = readings.radii[finger]
    u = readings.u[finger]
    y = readings.angle[finger] + u
    su, sa = max(noise.u, NOISE_FLOOR), max(noise.angle, NOISE_FLOOR)
    s = sigmas[:, None] - r * u[None, :]
    ev = profile.evaluate(s.ravel())
    psi = ev.psi.reshape(s.shape)
    w = 1.0 / np.sqrt(sa**2 + su**2 * (1.0 + r * ev.kappa.reshape(s.shape)) ** 2)
    return _offset_chi2(w, y[None, :] - psi, fit_offset=True)


def _offset_chi2(w: FloatArray, res: FloatArray, fit_offset: bool) -> FloatArray:
    """Per row of residual angles ``res`` (S, K) with weights ``w``: chi2 after the best offset.

    The offset minimizing the weighted sum of wrapped squares is, to first order,
    the weighted circular mean; without ``fit_offset`` it is 0.
    """
    from tactloc.localize.fit import wrap_angle

    if fit_offset:
        res = res - np.angle(np.sum(w**2 * np.exp(1j * res), axis=1))[:, None]
    return np.asarray(np.sum((w * wrap_angle(res)) ** 2, axis=1))


def _screen(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    sigmas: FloatArray,
    finger: int,
    limit: float,
) -> FloatArray:
    """The seeds worth refining: cheap chi2 within :data:`SCREEN_FACTOR` of the limit."""
    if sigmas.size == 0:
        return sigmas
    chi2 = _chi2_at(profile, readings, noise, sigmas, finger)
    keep = np.flatnonzero(chi2 <= SCREEN_FACTOR * max(limit, 1.0))
    if keep.size == 0:  # nothing close: refine the best few, to report the best chi2
        keep = np.argsort(chi2)[:3]
    return np.asarray(sigmas[keep], dtype=float)


#: Samples along a continuum of starts at which the readings are checked.
CONTINUUM_SAMPLES = 65


def _continua(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    intervals: FloatArray,
    finger: int,
    limit: float,
) -> list[tuple[float, float, float]]:
    """The parts (a, b, best chi2) of each continuum of starts where every reading fits."""
    out = []
    r = readings.radii[finger]
    u0 = float(readings.u[finger, 0])
    for a, b in intervals:  # a handful of intervals
        s = np.linspace(a, b, CONTINUUM_SAMPLES)
        chi2 = _chi2_at(profile, readings, noise, s + r * u0, finger)
        ok = chi2 <= limit
        if np.count_nonzero(ok) >= 2:
            idx = np.flatnonzero(ok)
            out.append((float(s[idx[0]]), float(s[idx[-1]]), float(chi2[ok].min())))
    return out


def _dedupe_fits(fits: list[OneFingerFit], perimeter: float) -> list[OneFingerFit]:
    fits = sorted(fits, key=lambda f: f.chi2)
    kept: list[OneFingerFit] = []
    for f in fits:  # a few dozen fits at most
        sd = math.sqrt(max(f.covariance[0, 0], 0.0)) if np.isfinite(f.covariance[0, 0]) else 0.0
        eps = max(3 * sd, 1e-9 * perimeter)
        if all(
            abs((f.sigma_ref - k.sigma_ref + perimeter / 2) % perimeter - perimeter / 2) > eps
            for k in kept
        ):
            kept.append(f)
    return kept


_Fit = TypeVar("_Fit", OneFingerFit, TwoFingerFit)


def _refined(
    refits: list[_Fit], dof: int, dedupe: Callable[[list[_Fit]], list[_Fit]]
) -> tuple[list[_Fit], list[_Fit], int, float]:
    """Fits refined on all readings (after seeding on a thinned set): (fits, kept, dof, limit)."""
    from scipy.special import chdtri

    limit = float(chdtri(dof, 1.0 - CHI2_QUANTILE))
    fits = dedupe(refits)
    return fits, [f for f in fits if f.chi2 <= limit], dof, limit


def theta_sigma(profile: Profile, noise: Noise, radius: float) -> float:
    """1-sigma noise (rad) of one finger's total curvature between two readings.

    theta = d(angle) + d(u) carries two readings' noise each; the end of the
    window moves by r du, which changes phi_L by up to kappa r du.
    """
    kmax = float(np.max(np.abs(profile.kappa)))
    return math.sqrt(2 * noise.angle**2 + 2 * noise.u**2 * (1 + (radius * kmax) ** 2))


def localize_one_finger(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    *,
    method: str = "search",
    finger: int = 0,
) -> Localization:
    """Every location of one finger on a stationary object consistent with ``readings``.

    Raises
    ------
    NoSolutionError
        When no location fits within the noise (the message gives the best chi2
        and what the noise allows).
    """
    from scipy.special import chdtri  # chi2 quantiles without importing scipy.stats

    if method not in ("search", "marching"):
        raise TactlocError(f"unknown method {method!r}; valid: search, marching")
    full, readings = readings, thinned(readings, MAX_FIT_READINGS)
    r = readings.radii[finger]
    lengths, thetas = readings.rolled(finger)
    length, theta = float(lengths[-1]), float(thetas[-1])
    band = BAND_SIGMAS * max(theta_sigma(profile, noise, r), 1e-9)
    dof = readings.count - 2
    # with as many unknowns as readings, only exact fits
    limit = float(chdtri(dof, 1.0 - CHI2_QUANTILE)) if dof > 0 else 1e-6
    seeds, intervals = _seeds(profile, length, theta, band, method)
    continua = _continua(profile, readings, noise, intervals, finger, limit)
    seeds = seeds[~_inside(profile, seeds, continua)]
    u0 = float(readings.u[finger, 0])
    sigmas = _screen(profile, readings, noise, seeds + r * u0, finger, limit)
    fits = [fit_one_finger(profile, readings, noise, float(sg), finger) for sg in sigmas]
    fits = _dedupe_fits(fits, profile.perimeter)
    kept = [
        f
        for f in fits
        if f.chi2 <= limit and not _inside(profile, np.array([f.sigma_ref - r * u0]), continua)[0]
    ]
    if full is not readings and kept:
        fits, kept, dof, limit = _refined(
            [fit_one_finger(profile, full, noise, f.sigma_ref, finger) for f in kept],
            full.count - 2,
            lambda fs: _dedupe_fits(fs, profile.perimeter),
        )
    cands = [_candidate(profile, full, noise, f, finger) for f in kept]
    cands += [_continuum_candidate(profile, full, c, finger, dof) for c in continua]
    if not cands:
        raise _no_fit("location", fits[0].chi2 if fits else math.inf, dof, noise, limit)
    return _result(full, noise, method, cands, 1, False)


def _no_fit(what: str, best: float, dof: int, noise: Noise, limit: float) -> NoSolutionError:
    return NoSolutionError(
        f"no {what} fits the readings: the best chi2 is {best:.4g} with {dof} degrees of "
        f"freedom, and the noise (u {noise.u:g} rad, angle {noise.angle:g} rad) allows at most "
        f"{limit:.4g}; the log may come from another object, or a finger slipped"
    )


def _result(
    readings: Readings, noise: Noise, method: str, cands: list[Candidate], fingers: int, free: bool
) -> Localization:
    """Rank (feasible first, then by chi2) and wrap up."""
    cands = sorted(cands, key=lambda c: (not c.feasible, c.chi2))
    return Localization(
        fingers=fingers,
        object_free=free,
        t_ref_ns=readings.t_ref_ns,
        t_start=float(readings.t[0]),
        t_end=float(readings.t[-1]),
        readings=readings.count,
        method=method,
        noise=noise,
        candidates=tuple(cands),
    )


def _inside(
    profile: Profile, s: FloatArray, continua: list[tuple[float, float, float]]
) -> NDArray[np.bool_]:
    """Which starts lie on one of the continua (allowing for wrapping)."""
    out = np.zeros(s.shape, dtype=bool)
    for a, b, _ in continua:  # a handful
        d = np.mod(s - a, profile.perimeter)
        out |= d <= (b - a) + 1e-9 * profile.perimeter
    return out


def _continuum_candidate(
    profile: Profile, readings: Readings, cont: tuple[float, float, float], finger: int, dof: int
) -> Candidate:
    """A candidate standing for a whole interval of equally good starts."""
    a, b, chi2 = cont
    r = readings.radii[finger]
    du = float(readings.u[finger, -1] - readings.u[finger, 0])
    ends = profile.point(np.array([a, a - r * du]))
    span = min(b - a, profile.perimeter)
    contact = Contact(
        finger=finger,
        radius=r,
        s_start=float(profile.wrap(a)),
        s_end=float(profile.wrap(a - r * du)),
        sigma_s=math.inf,
        point_start=(float(ends[0, 0]), float(ends[0, 1])),
        point_end=(float(ends[1, 0]), float(ends[1, 1])),
        s_start_range=(float(profile.wrap(a)), float(profile.wrap(a)) + span),
        s_end_range=(float(profile.wrap(a - r * du)), float(profile.wrap(a - r * du)) + span),
    )
    return Candidate(
        residual=math.nan,
        chi2=chi2,
        dof=dof,
        feasible=True,
        contacts=(contact,),
        reason=None,
    )


def _candidate(
    profile: Profile, readings: Readings, noise: Noise, fit: OneFingerFit, finger: int
) -> Candidate:
    r = readings.radii[finger]
    u = readings.u[finger]
    s_path = fit.s_at(u, r)
    var_ref = float(fit.covariance[0, 0]) if np.isfinite(fit.covariance[0, 0]) else math.inf
    sigma_s = math.sqrt(max(var_ref, 0.0) + (r * noise.u) ** 2)
    ends = profile.point(np.array([s_path[0], s_path[-1]]))
    lo, hi = float(min(s_path[0], s_path[-1])), float(max(s_path[0], s_path[-1]))
    problem = single_contact_problem(profile, np.linspace(lo, hi, FEASIBILITY_SAMPLES), r)
    contact = Contact(
        finger=finger,
        radius=r,
        s_start=float(profile.wrap(s_path[0])),
        s_end=float(profile.wrap(s_path[-1])),
        sigma_s=sigma_s,
        point_start=(float(ends[0, 0]), float(ends[0, 1])),
        point_end=(float(ends[1, 0]), float(ends[1, 1])),
    )
    return Candidate(
        residual=fit.residual,
        chi2=fit.chi2,
        dof=fit.dof,
        feasible=problem is None,
        contacts=(contact,),
        reason=None if problem is None else f"finger {finger}: {problem[1]}",
    )


# --- two fingers ---------------------------------------------------------------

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


def _object_omega(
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
    profile: Profile, readings: Readings, noise: Noise, starts: FloatArray, calibrated: bool
) -> FloatArray:
    """chi2 of each (sigma_0, sigma_1) with the offset D fitted (or 0), vectorized."""
    from tactloc.localize.fit import NOISE_FLOOR

    r0, r1 = readings.radii[0], readings.radii[1]
    u0, u1 = readings.u[0], readings.u[1]
    y = (readings.angle[0] + u0) - (readings.angle[1] + u1)
    su, sa = max(noise.u, NOISE_FLOOR), max(noise.angle, NOISE_FLOOR)
    e0 = profile.evaluate((starts[:, :1] - r0 * u0[None, :]).ravel())
    e1 = profile.evaluate((starts[:, 1:2] - r1 * u1[None, :]).ravel())
    shape = (starts.shape[0], u0.size)
    m = (e0.psi - e1.psi).reshape(shape)
    var = 2 * sa**2 + su**2 * ((1 + r0 * e0.kappa) ** 2 + (1 + r1 * e1.kappa) ** 2)
    w = 1.0 / np.sqrt(var.reshape(shape))
    return _offset_chi2(w, y[None, :] - m, fit_offset=not calibrated)


def localize_two_fingers(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    *,
    method: str = "search",
    calibrated: bool = False,
    starts: int = 100,
    seed: int | None = 0,
) -> Localization:
    """Every pair of locations of two fingers on a free object consistent with ``readings``.

    Seeds come from the complete pair search on the equations of a few instant
    triples (first instant plus two later ones); each is refined over all
    readings by :func:`tactloc.localize.fit.fit_two_fingers`. ``method="lm"`` is
    the earlier paper's baseline instead: Levenberg-Marquardt from ``starts``
    random pairs (seeded), keeping the distinct minima. With calibrated
    angles the absolute relation psi(s_k) - psi(sigma_k) = (angle_0 + u_0)_k -
    (angle_1 + u_1)_k is used at every reading (one unknown fewer).

    Raises
    ------
    NoSolutionError
        When no pair fits within the noise.
    """
    from scipy.special import chdtri

    if method not in ("search", "global", "lm"):
        raise TactlocError(f"unknown method {method!r}; valid: search, global, lm")
    full, readings = readings, thinned(readings, MAX_FIT_READINGS)
    r0, r1 = readings.radii[0], readings.radii[1]
    unknowns = 2 if calibrated else 3
    dof = readings.count - unknowns
    limit = float(chdtri(dof, 1.0 - CHI2_QUANTILE)) if dof > 0 else 1e-6
    u_first = np.array([r0 * readings.u[0, 0], r1 * readings.u[1, 0]])
    kmax = float(np.max(np.abs(profile.kappa)))
    rmax = max(r0, r1)
    # each equation carries two readings of each finger's angle and u (cf. one finger)
    width = int(SMOOTH_FRACTION * readings.count) if not readings.explicit else 0
    band = PAIR_BAND_SIGMAS * max(
        math.sqrt(4 * noise.angle**2 + 4 * noise.u**2 * (1 + (rmax * kmax) ** 2))
        / math.sqrt(2 * width + 1),
        1e-9,
    )
    if method == "lm":
        rng = np.random.default_rng(seed)
        seeds_ref = rng.uniform(0.0, profile.perimeter, (int(starts), 2)) + u_first
    else:
        seeds: list[FloatArray] = []
        for k1, k2 in _instant_pairs(readings.count):  # up to four triples
            problem = _pair_problem_at(readings, k1, k2, width)
            if method == "global":
                from tactloc.localize.two_finger import global_pairs

                pairs = global_pairs(profile, problem)
                near = search_pairs(profile, problem, band).near
            else:
                pairs = search_pairs(profile, problem, band)
                near = pairs.near
            seeds.append(np.column_stack([pairs.s, pairs.sigma]) + u_first)
            seeds.append(near + u_first)
        seeds_ref = np.concatenate(seeds) if seeds else np.empty((0, 2))
        if seeds_ref.shape[0] == 0:
            # nothing near: a few random starts, to report the best residual
            rng = np.random.default_rng(0)
            seeds_ref = rng.uniform(0.0, profile.perimeter, (FALLBACK_SEEDS, 2)) + u_first
        if seeds_ref.shape[0]:
            # the chi2 valley of two fingers can be long and narrow (the contacts are
            # correlated): keep the seeds inside the screen and always the best few
            chi2 = _pair_chi2(profile, readings, noise, seeds_ref, calibrated)
            keep = np.union1d(
                np.flatnonzero(chi2 <= SCREEN_FACTOR * max(limit, 1.0)),
                np.argsort(chi2)[:PAIR_MIN_FITS],
            )
            seeds_ref = seeds_ref[keep]
    fits = [
        fit_two_fingers(profile, readings, noise, (float(a), float(b)), calibrated)
        for a, b in seeds_ref
    ]
    fits = _dedupe_pair_fits(fits, profile.perimeter)
    kept = [f for f in fits if f.chi2 <= limit]
    if full is not readings and kept:
        fits, kept, dof, limit = _refined(
            [fit_two_fingers(profile, full, noise, f.sigma_ref, calibrated) for f in kept],
            full.count - unknowns,
            lambda fs: _dedupe_pair_fits(fs, profile.perimeter),
        )
    if not kept:
        raise _no_fit("pair of locations", fits[0].chi2 if fits else math.inf, dof, noise, limit)
    cands = [_pair_candidate(profile, full, noise, f) for f in kept]
    return _result(full, noise, method, cands, 2, True)


def _dedupe_pair_fits(fits: list[TwoFingerFit], perimeter: float) -> list[TwoFingerFit]:
    fits = sorted(fits, key=lambda f: f.chi2)
    kept: list[TwoFingerFit] = []

    def close(a: float, b: float, eps: float) -> bool:
        return abs((a - b + perimeter / 2) % perimeter - perimeter / 2) <= eps

    for f in fits:  # a few dozen fits at most
        sd = np.sqrt(np.clip(np.diag(f.covariance), 0, None))
        sd = np.where(np.isfinite(sd), sd, 0.0)
        eps = [max(3 * float(x), 1e-9 * perimeter) for x in sd]
        if all(
            not (
                close(f.sigma_ref[0], k.sigma_ref[0], eps[0])
                and close(f.sigma_ref[1], k.sigma_ref[1], eps[1])
            )
            for k in kept
        ):
            kept.append(f)
    return kept


def _pair_candidate(
    profile: Profile, readings: Readings, noise: Noise, fit: TwoFingerFit
) -> Candidate:
    contacts = []
    paths = []
    problems = []
    for i in range(2):
        r = readings.radii[i]
        s_path = fit.sigma_ref[i] - r * readings.u[i]
        paths.append(s_path)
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
            )
        )
        lo, hi = float(min(s_path[0], s_path[-1])), float(max(s_path[0], s_path[-1]))
        problem = single_contact_problem(profile, np.linspace(lo, hi, FEASIBILITY_SAMPLES), r)
        if problem is not None:
            problems.append(f"finger {i}: {problem[1]}")
    reason = _pair_conflict(profile, readings, paths)
    if reason:
        problems.append(reason)
    omega, se = _object_omega(profile, readings, paths[0], 0)
    cov = fit.covariance
    return Candidate(
        residual=fit.residual,
        chi2=fit.chi2,
        dof=fit.dof,
        feasible=not problems,
        contacts=tuple(contacts),
        reason="; ".join(problems) if problems else None,
        covariance=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        object_angular_velocity=omega,
        object_angular_velocity_stderr=se,
    )


def _pair_conflict(profile: Profile, readings: Readings, paths: list[FloatArray]) -> str | None:
    """Why the two contacts (or disks) cannot be where this candidate puts them, if they cannot."""
    idx = np.unique(np.linspace(0, readings.count - 1, min(readings.count, 64)).astype(int))
    p = profile.perimeter
    rel = (paths[1][idx] - paths[0][idx]) / p
    turns = np.floor(rel)
    if np.any(turns != turns[0]):
        k = int(idx[np.flatnonzero(turns != turns[0])[0]])
        return f"the two contacts would meet or cross at t = {readings.t[k]:.4g} s"
    c0 = disk_centre(profile, paths[0][idx], readings.radii[0])
    c1 = disk_centre(profile, paths[1][idx], readings.radii[1])
    gap = np.linalg.norm(c0 - c1, axis=1)
    k = int(np.argmin(gap))
    if gap[k] < readings.radii[0] + readings.radii[1]:
        return f"the two disks would overlap at t = {readings.t[idx[k]]:.4g} s"
    return None


def localize_stationary_pair(
    profile: Profile, readings: Readings, noise: Noise, *, method: str = "search"
) -> Localization:
    """Two fingers on a stationary object: each finger on its own, then every combination."""
    per = []
    for i in range(2):
        one = Readings(
            readings.t_ref_ns,
            readings.t,
            readings.u[i : i + 1],
            readings.angle[i : i + 1],
            (readings.radii[i],),
            readings.explicit,
        )
        per.append(localize_one_finger(profile, one, noise, method=method).candidates)
    cands = []
    for a in per[0]:  # products of a few candidates each
        for b in per[1]:
            ka = a.contacts[0]
            kb = Contact(**{**b.contacts[0].__dict__, "finger": 1})
            paths = [
                _path(profile, readings, 0, ka),
                _path(profile, readings, 1, kb),
            ]
            conflict = _pair_conflict(profile, readings, paths)
            reasons = [x for x in (a.reason, b.reason, conflict) if x]
            cands.append(
                Candidate(
                    residual=math.sqrt((a.residual**2 + b.residual**2) / 2),
                    chi2=a.chi2 + b.chi2,
                    dof=a.dof + b.dof,
                    feasible=a.feasible and b.feasible and conflict is None,
                    contacts=(ka, kb),
                    reason="; ".join(reasons) if reasons else None,
                    covariance=((ka.sigma_s**2, 0.0), (0.0, kb.sigma_s**2)),
                )
            )
    return _result(readings, noise, method, cands, 2, False)


def _path(profile: Profile, readings: Readings, finger: int, contact: Contact) -> FloatArray:
    r = readings.radii[finger]
    u = readings.u[finger]
    return np.asarray(contact.s_start + r * u[0] - r * u, dtype=float)
