"""A stationary object: every location of one finger, and of two fingers each on its own.

1. the first and last readings give (L, theta); every start whose window
   value comes within a few sigma of theta is a seed (all exact roots from the
   complete segment search, plus every local minimum of |phi_L - theta| on the
   grid inside the noise band: with noise, roots near tangencies move or vanish);
2. each seed is refined by least squares over all readings
   (:func:`tactloc.localize.fit.fit_one_finger`);
3. distinct fits with chi2 inside the acceptance quantile are kept, ranked by
   chi2, with the 1-sigma uncertainty of each contact and a feasibility check.

Two fingers on a stationary object are two such localizations, combined.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.geometry.periodic import runs
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import single_contact_problem
from tactloc.localize.fit import OneFingerFit, fit_one_finger
from tactloc.localize.noise import (
    NO_PRIOR,
    FingerPrior,
    Noise,
    calibrated_chi2,
    reading_weights,
    theta_sigma,
)
from tactloc.localize.one_finger import grid_window, search_segments
from tactloc.localize.pipeline import (
    FALLBACK_SEEDS,
    FEASIBILITY_SAMPLES,
    MAX_FIT_READINGS,
    SCREEN_FACTOR,
    distinct_minima,
    gain_band,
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
    ONE_FINGER_METHODS,
    Candidate,
    Contact,
    Fitted,
    Localization,
    Method,
    acceptance_limit,
    fitted_of,
    ranked,
)

__all__ = [
    "BAND_SIGMAS",
    "localize_one_finger",
    "localize_stationary_pair",
]

#: Seeds are taken where |phi_L - theta| is within this many sigma of the noise.
BAND_SIGMAS = 6.0


#: Most seeds refined (the closest to theta first); far more than any outline needs.
MAX_SEEDS = 400


#: A run of at least this many grid samples inside the noise band ...
CONTINUUM_MIN_RUN = 8


#: ... over which the window varies by less than this fraction of the band is a
#: continuum (a circular arc longer than the segment), not a string of roots.
FLAT_FRACTION = 0.01


def _flat_parts(g: FloatArray, a: int, b: int, tolerance: float) -> list[tuple[int, int]]:
    """The sub-runs [lo, hi] (grid indices, hi may pass the end) of the run [a, b] of the
    window function ``g`` over which it varies by at most ``tolerance``.

    A whole run that is flat is one part (an arc longer than the roll). A run can
    also hold a flat core and sloped ends: a straight edge (kappa = 0) between
    fillets, whose window is 0 along the edge and rises, within the noise band,
    as the window reaches a fillet; the core alone is the continuum. Parts are
    maximal stretches where every step of ``g`` is below ``tolerance /
    CONTINUUM_MIN_RUN`` and the stretch's range below ``tolerance``, at least
    :data:`CONTINUUM_MIN_RUN` samples long.
    """
    idx = np.arange(a, b + 1) % g.size
    vals = g[idx]
    if np.ptp(vals) <= tolerance:
        return [(a, b)]
    still = np.abs(np.diff(vals)) <= tolerance / CONTINUUM_MIN_RUN  # step k: vals[k] -> [k+1]
    edges = np.diff(np.r_[0, still.astype(np.int8), 0])
    out = []
    for i, j in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        # steps i .. j - 1 are still: samples i .. j
        if j - i + 1 >= CONTINUUM_MIN_RUN and np.ptp(vals[i : j + 1]) <= tolerance:
            out.append((a + int(i), a + int(j)))
    return out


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
        for lo, hi in _flat_parts(g, a, b, FLAT_FRACTION * band):
            flat.append((lo * profile.h, hi * profile.h))
            if (lo, hi) == (a, b):
                # a whole flat run: no root of its own to seed; a flat core of a sloped
                # run keeps its seeds (near an extremum of the window a smooth outline is
                # flat too, and there the fit finds the one root; on a straight edge
                # the fits join the continuum when it is confirmed)
                covered[np.arange(lo, hi + 1) % g.size] = True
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


#: Radius errors (in prior sigmas) at which seeds are screened when the radius is fitted.
SCREEN_EPS = (-2.0, -1.0, 0.0, 1.0, 2.0)


def _chi2_at(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    sigmas: FloatArray,
    finger: int,
    eps: FloatArray | None = None,
    prior: FingerPrior = NO_PRIOR,
) -> FloatArray:
    """chi2 of each sigma = s + r u (and radius error eps) with the offset C fitted.

    One vectorized pass for all; the path is referred to the last reading as in
    :func:`~tactloc.localize.fit.fit_one_finger`, and the prior's term is added
    when it is fitted.
    """
    r = readings.radii[finger]
    u = readings.u[finger]
    y = readings.angle[finger] + u
    s = sigmas[:, None] - r * u[None, :]
    if eps is not None:
        s = s - r * eps[:, None] * (u - u[-1])[None, :]
    ev = profile.evaluate(s.ravel())
    psi = ev.psi.reshape(s.shape)
    w = reading_weights(noise, r, ev.kappa.reshape(s.shape), readings.variance_factors(finger))
    columns: list[FloatArray] = []
    widths: list[float] = []  # the priors' 1-sigma
    if prior.gain_fitted:  # y - gamma (u - u_K), as the fit has it
        columns.append(-(u - u[-1]))
        widths.append(prior.gain_sigma)
    if prior.latency_fitted:
        columns.append(readings.rates()[finger])
        widths.append(prior.latency_sigma)
    chi2 = calibrated_chi2(w, y[None, :] - psi, True, columns, widths)
    if eps is not None and prior.fitted:
        chi2 = chi2 + ((eps - prior.mean) / prior.sigma) ** 2
    return chi2


def _screen(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    sigmas: FloatArray,
    finger: int,
    limit: float,
    prior: FingerPrior = NO_PRIOR,
) -> FloatArray:
    """The seeds worth refining: cheap chi2 within :data:`SCREEN_FACTOR` of the limit.

    With a fitted radius, a seed's chi2 is the best over radius errors
    :data:`SCREEN_EPS` prior sigmas from the prior's mean.
    """
    if sigmas.size == 0:
        return sigmas
    if prior.fitted:
        grid = prior.mean + prior.sigma * np.asarray(SCREEN_EPS)
        ss = np.repeat(sigmas, grid.size)
        ee = np.tile(grid, sigmas.size)
        chi2 = _chi2_at(profile, readings, noise, ss, finger, ee, prior)
        chi2 = chi2.reshape(sigmas.size, grid.size).min(axis=1)
    else:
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
    """The parts (a, b, best chi2) of each continuum of starts where every reading fits.

    The readings are despiked first (:meth:`Readings.despiked`): an isolated spike
    is not a misfit of the continuum (the fits leave spikes out the same way).
    """
    out = []
    readings = readings.despiked()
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


def localize_one_finger(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    *,
    method: str = "search",
    finger: int = 0,
    prior: FingerPrior = NO_PRIOR,
    seeds: FloatArray | None = None,
    sigmas: bool = True,
    diagnose: bool = True,
) -> Localization:
    """Every location of one finger on a stationary object consistent with ``readings``.

    With ``prior.fitted`` the finger's effective radius is fitted with the
    location (:mod:`tactloc.localize.fit`); the search stays complete for
    radius errors within :data:`RADIUS_PRIOR_RANGE` prior sigmas.

    ``seeds`` (S,), when given, replaces the search: the fits start there
    (``s + r u`` at the last reading, metres), as when candidates already
    known are refined on more readings (:class:`tactloc.localize.online.Localizer`).
    ``sigmas=False`` leaves out the profile likelihood of the calibration
    (:func:`~tactloc.localize.pipeline.profiled`): the candidates' sigmas are then
    the linearized ones (a localization whose noise is about to be estimated
    afresh, whose sigmas nobody reads). ``diagnose=False``: a refusal leaves out the
    latency probe (the refit that tells a late contact stream from a misfit), for a
    caller that only asks whether the readings fit (a slip's shortest prefix).

    Raises
    ------
    NoSolutionError
        When no location fits within the noise (the message gives the best chi2
        and what the noise allows).
    """
    method = Method.parse(method, ONE_FINGER_METHODS, "one finger on a stationary object")
    full, readings = readings, thinned(readings, MAX_FIT_READINGS)
    r = readings.radii[finger]
    lengths, thetas = readings.despiked().rolled(finger)
    length, theta = float(lengths[-1]), float(thetas[-1])
    band = BAND_SIGMAS * max(theta_sigma(profile, noise, r), 1e-9)
    band += radius_band(profile, length, prior) + latency_band(profile, readings, finger, prior)
    band += gain_band(profile, readings, finger, prior)
    dof = readings.count - 2
    limit = acceptance_limit(dof)
    u0 = float(readings.u[finger, 0])
    if seeds is None:
        starts, intervals = _seeds(profile, length, theta, band, method)
        continua = _continua(profile, readings, noise, intervals, finger, limit)
        starts = starts[~_inside(profile, starts, continua)]
        # seeds are starts at the first reading (sigma = s + r u, the same at eps = 0)
        refs = _screen(profile, readings, noise, starts + r * u0, finger, limit, prior)
    else:
        refs, continua = np.asarray(seeds, dtype=float).reshape(-1), []
    fits = [fit_one_finger(profile, readings, noise, float(sg), finger, prior) for sg in refs]
    with_eps = (0,) if prior.fitted else ()

    def chi2_on(rd: Readings) -> Callable[[FloatArray], FloatArray]:
        def chi2(x: FloatArray) -> FloatArray:
            eps = x[:, 1] if prior.fitted else None
            return _chi2_at(profile, rd, noise, x[:, 0], finger, eps, prior)

        return chi2

    # (none fits: a refusal reports the best distinct minimum only)
    most = None if any(f.chi2 <= limit for f in fits) else 1
    fits = distinct_minima(fits, chi2_on(readings), profile.perimeter, with_eps, most)
    rate0 = readings.rates()[finger][:1] if prior.latency_fitted else None
    accepted = [f for f in fits if f.chi2 <= limit]
    starts = np.array([float(f.s_at(np.array([u0]), r, rate0)[0]) for f in accepted])
    on, continua = _absorbed(profile, starts, continua, abs(length))
    kept = [f for f, inside in zip(accepted, on, strict=True) if not inside]
    if full is not readings and kept:
        fits, kept, dof, limit = refined(
            [
                fit_one_finger(profile, full, noise, f.sigma_ref, finger, prior, x0=f.parameters)
                for f in kept
            ],
            full.count - 2,
            lambda fs: distinct_minima(fs, chi2_on(full), profile.perimeter, with_eps),
        )

    def refit(f: OneFingerFit, pr: tuple[FingerPrior, ...]) -> OneFingerFit:
        return fit_one_finger(profile, full, noise, f.sigma_ref, finger, pr[0])

    def pinned(f: OneFingerFit) -> Callable[[int, float], OneFingerFit]:
        def held(_: int, value: float) -> OneFingerFit:
            return fit_one_finger(
                profile, full, noise, f.sigma_ref, finger, prior, value, f.outliers,
                x0=held_start(f, 0, value),
            )  # fmt: skip

        return held

    if sigmas and (prior.fitted or prior.latency_fitted or prior.gain_fitted):
        kept = [profiled(f, pinned(f), 1) for f in kept]

    late = latency_instead("location", kept[0], full, (prior,), refit) if kept else None
    if late is not None:
        raise late
    cands = [_candidate(profile, full, noise, f, finger) for f in kept]
    cands += [_continuum_candidate(profile, full, c, finger, dof) for c in continua]
    if not cands:
        raise refusal(
            "location", fits, dof, noise, limit, full, (prior,), refit if diagnose else None
        )
    return ranked(full, noise, method, cands, 1, False, profile.perimeter)


def _absorbed(
    profile: Profile,
    starts: FloatArray,
    continua: list[tuple[float, float, float]],
    reach: float,
) -> tuple[NDArray[np.bool_], list[tuple[float, float, float]]]:
    """Which fits (by their starts) belong to a continuum, and the continua grown to hold them.

    A fit whose start lies on a continuum, or within ``reach`` (the roll's length)
    of one of its ends, is in the same valley: where a straight edge meets a
    fillet the readings' window starts to overlap the fillet, and a fit can
    settle there, at the valley's end, with a small linearized sigma that the
    flat valley beside it belies. It is reported as part of the continuum
    (which is extended to its start), not as a location of its own.
    """
    p = profile.perimeter
    on = np.zeros(starts.shape, dtype=bool)
    grown = []
    for a, b, chi2 in continua:  # a handful
        width = b - a
        d = np.mod(starts - a, p)  # in [0, p): past a
        after = d <= width + reach
        before = d >= p - reach
        hit = after | before
        on |= hit
        lo = a - float(np.max(p - d[before])) if np.any(before) else a
        hi = a + max(width, float(np.max(d[after]))) if np.any(after) else b
        grown.append((lo, hi, chi2))
    return on, grown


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
    lagged = math.isfinite(fit.latency_sigma)
    s_path = fit.s_at(u, r, readings.rates()[finger] if lagged else None)
    var_ref = float(fit.covariance[0, 0]) if np.isfinite(fit.covariance[0, 0]) else math.inf
    sigma_s = math.sqrt(max(var_ref, 0.0) + (r * noise.u) ** 2)
    ends = profile.point(np.array([s_path[0], s_path[-1]]))
    lo, hi = float(min(s_path[0], s_path[-1])), float(max(s_path[0], s_path[-1]))
    problem = single_contact_problem(profile, np.linspace(lo, hi, FEASIBILITY_SAMPLES), r)
    fitted = math.isfinite(fit.radius_error_sigma)
    contact = Contact(
        finger=finger,
        radius=r,
        s_start=float(profile.wrap(s_path[0])),
        s_end=float(profile.wrap(s_path[-1])),
        sigma_s=sigma_s,
        point_start=(float(ends[0, 0]), float(ends[0, 1])),
        point_end=(float(ends[1, 0]), float(ends[1, 1])),
        radius_fitted=r * (1.0 + fit.radius_error) if fitted else None,
        radius_sigma=r * fit.radius_error_sigma if fitted else None,
        latency=fit.latency if lagged else None,
        latency_sigma=fit.latency_sigma if lagged else None,
        u_gain=fit.u_gain if math.isfinite(fit.u_gain_sigma) else None,
        u_gain_sigma=fit.u_gain_sigma if math.isfinite(fit.u_gain_sigma) else None,
    )
    return Candidate(
        residual=fit.residual,
        chi2=fit.chi2,
        dof=fit.dof,
        feasible=problem is None,
        fitted=_published(fit, contact, finger),
        contacts=(contact,),
        reason=None if problem is None else f"finger {finger}: {problem[1]}",
        outliers=tuple(float(readings.t[k]) for k in fit.outliers),
        noise_correlation_time=fit.correlation_time,
        noise_like=fit.noise_like,
    )


def _published(fit: OneFingerFit, contact: Contact, finger: int) -> Fitted:
    """The fit's parameters as a localization publishes them (:class:`Fitted`): the same
    ones (s at the last reading differs from sigma_ref by the datum r u_K)."""
    names = [f"s{finger}", "offset"]
    values = [contact.s_end, fit.offset]
    if math.isfinite(fit.eps_sigma):
        names.append(f"eps{finger}")
        values.append(fit.eps)
    if math.isfinite(fit.latency_sigma):
        names.append(f"latency{finger}")
        values.append(fit.latency)  # the prior's mean is added with the priors
    if math.isfinite(fit.u_gain_sigma):
        names.append(f"gamma{finger}")
        values.append(fit.u_gain / (1.0 + fit.u_gain))
    return fitted_of(names, np.array(values), fit.covariance)


def localize_stationary_pair(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    *,
    method: str = "search",
    priors: tuple[FingerPrior, FingerPrior] = (NO_PRIOR, NO_PRIOR),
    seeds: FloatArray | None = None,
    sigmas: bool = True,
    diagnose: bool = True,
) -> Localization:
    """Two fingers on a stationary object: each finger on its own, then every combination.

    ``seeds`` (S, 2), when given, replaces the searches: each finger's fits start
    at its column's distinct values (as for :func:`localize_one_finger`);
    ``sigmas`` and ``diagnose`` as there.
    """
    per = []
    for i in range(2):
        mine = None if seeds is None else np.unique(np.asarray(seeds, dtype=float)[:, i])
        one = dataclasses.replace(readings.finger(i), rate=None, spans=(), notes=())
        per.append(
            localize_one_finger(
                profile,
                one,
                noise,
                method=method,
                prior=priors[i],
                seeds=mine,
                sigmas=sigmas,
                diagnose=diagnose,
            ).candidates
        )
    cands = []
    for a in per[0]:  # products of a few candidates each
        for b in per[1]:
            ka = a.contacts[0]
            kb = Contact(**{**b.contacts[0].__dict__, "finger": 1})
            paths = [
                _path(profile, readings, 0, ka),
                _path(profile, readings, 1, kb),
            ]
            conflict = pair_conflict(profile, readings, paths)
            reasons = [x for x in (a.reason, b.reason, conflict) if x]
            cands.append(
                Candidate(
                    fitted=_pair_published(a.fitted, b.fitted),
                    residual=math.sqrt((a.residual**2 + b.residual**2) / 2),
                    chi2=a.chi2 + b.chi2,
                    dof=a.dof + b.dof,
                    feasible=a.feasible and b.feasible and conflict is None,
                    contacts=(ka, kb),
                    reason="; ".join(reasons) if reasons else None,
                    covariance=((ka.sigma_s**2, 0.0), (0.0, kb.sigma_s**2)),
                )
            )
    return ranked(readings, noise, method, cands, 2, False, profile.perimeter)


def _pair_published(a: Fitted | None, b: Fitted | None) -> Fitted | None:
    """Two fingers fitted apart (a stationary object): their parameters side by side,
    finger 1's renamed (each its own ``offset{i}``), the covariance block-diagonal."""
    if a is None or b is None:
        return None

    def renamed(f: Fitted, finger: int) -> list[str]:
        out = []
        for name in f.names:
            base = name.rstrip("0123456789")
            out.append(f"{base}{finger}")
        return out

    names = renamed(a, 0) + renamed(b, 1)
    n, m = len(a.names), len(b.names)
    cov = np.zeros((n + m, n + m))
    cov[:n, :n] = np.array(a.covariance)
    cov[n:, n:] = np.array(b.covariance)
    return fitted_of(names, np.r_[a.values, b.values], cov)


def _path(profile: Profile, readings: Readings, finger: int, contact: Contact) -> FloatArray:
    r = readings.radii[finger]
    u = readings.u[finger]
    return np.asarray(contact.s_start + r * u[0] - r * u, dtype=float)
