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
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc.errors import NoSolutionError, TactlocError
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import single_contact_problem
from tactloc.localize.fit import Noise, OneFingerFit, fit_one_finger
from tactloc.localize.one_finger import grid_window, runs, search_segments
from tactloc.localize.readings import Readings

__all__ = [
    "BAND_SIGMAS",
    "CHI2_QUANTILE",
    "Candidate",
    "Contact",
    "Localization",
    "localize_one_finger",
]

FloatArray = NDArray[np.float64]

#: Seeds are taken where |phi_L - theta| is within this many sigma of the noise.
BAND_SIGMAS = 6.0
#: Candidates are kept while chi2 is within this quantile of chi2(dof).
CHI2_QUANTILE = 0.999
#: Most seeds refined (the closest to theta first); far more than any outline needs.
MAX_SEEDS = 400
#: A run of at least this many grid samples inside the noise band ...
CONTINUUM_MIN_RUN = 8
#: ... over which the window varies by less than this fraction of the band is a
#: continuum (a circular arc longer than the segment), not a string of roots.
FLAT_FRACTION = 0.01
#: Path samples per candidate for the feasibility check.
FEASIBILITY_SAMPLES = 64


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
    covariance: tuple[tuple[float, float], tuple[float, float]] | None = None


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
    lm = (ag <= np.roll(ag, 1)) & (ag <= np.roll(ag, -1)) & inband & ~covered
    idx = np.flatnonzero(lm)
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
    from tactloc.localize.fit import NOISE_FLOOR, wrap_angle

    r = readings.radii[finger]
    u = readings.u[finger]
    y = readings.angle[finger] + u
    su, sa = max(noise.u, NOISE_FLOOR), max(noise.angle, NOISE_FLOOR)
    s = sigmas[:, None] - r * u[None, :]
    ev = profile.evaluate(s.ravel())
    psi = ev.psi.reshape(s.shape)
    w = 1.0 / np.sqrt(sa**2 + su**2 * (1.0 + r * ev.kappa.reshape(s.shape)) ** 2)
    c = np.angle(np.sum(w**2 * np.exp(1j * (y[None, :] - psi)), axis=1))
    return np.asarray(np.sum((w * wrap_angle(y[None, :] - psi - c[:, None])) ** 2, axis=1))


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
    r = readings.radii[finger]
    lengths, thetas = readings.rolled(finger)
    length, theta = float(lengths[-1]), float(thetas[-1])
    su, sa = noise.u, noise.angle
    kmax = float(np.max(np.abs(profile.kappa)))
    # theta = d(angle) + d(u) carries two readings' noise each; the end of the window
    # moves by r * du, which changes phi_L by up to kappa * r * du
    sigma_theta = math.sqrt(2 * sa**2 + 2 * su**2 * (1 + (r * kmax) ** 2))
    band = BAND_SIGMAS * max(sigma_theta, 1e-9)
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
    cands = [_candidate(profile, readings, noise, f, finger) for f in kept]
    cands += [_continuum_candidate(profile, readings, c, finger, dof) for c in continua]
    if not cands:
        best = fits[0].chi2 if fits else math.inf
        raise NoSolutionError(
            f"no location fits the readings: the best chi2 is {best:.4g} with {dof} degrees of "
            f"freedom, and the noise (u {su:g} rad, angle {sa:g} rad) allows at most {limit:.4g}; "
            "the log may come from another object, or the finger slipped"
        )
    cands.sort(key=lambda c: (not c.feasible, c.chi2))
    return Localization(
        fingers=1,
        object_free=False,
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
