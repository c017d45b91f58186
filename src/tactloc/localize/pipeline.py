"""What the localization pipelines share: limits, the radius band, merging fits, feasibility.

:mod:`tactloc.localize.stationary` (one finger; two on a stationary object) and
:mod:`tactloc.localize.free_object` (two fingers on a free object) both seed,
screen, fit and rank; the pieces they do alike are here, once.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.errors import NoSolutionError
from tactloc.geometry.periodic import cyclic_difference
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import disks_conflict
from tactloc.localize.fit import OneFingerFit, TwoFingerFit, conditional_start
from tactloc.localize.noise import FingerPrior, Noise
from tactloc.localize.readings import Readings
from tactloc.localize.result import acceptance_limit, no_fit_error

__all__ = [
    "FALLBACK_SEEDS",
    "FEASIBILITY_SAMPLES",
    "LATENCY_PROBE_SIGMA",
    "MAX_FIT_READINGS",
    "MAX_PLAUSIBLE_LATENCY",
    "RADIUS_PRIOR_RANGE",
    "SAME_MINIMUM_RISE",
    "SCREEN_FACTOR",
    "distinct_minima",
    "fit_coordinates",
    "gain_band",
    "gain_departures",
    "gain_hint",
    "held_start",
    "implausible_latency",
    "latency_band",
    "latency_departures",
    "latency_instead",
    "pair_conflict",
    "profiled",
    "radius_band",
    "radius_departures",
    "refined",
    "refusal",
    "same_minima",
    "same_minimum",
]

#: A fit that needs a radius this many prior sigmas from its prior's mean is a
#: calibration problem: the prior, not the readings, stops the radius there.
CALIBRATION_SIGMAS = 3.0


def radius_departures(
    fitted: list[tuple[int, float, float]], priors: tuple[FingerPrior, ...]
) -> list[str]:
    """The fingers whose fitted radius is beyond :data:`CALIBRATION_SIGMAS` of its prior.

    ``fitted`` holds (finger, stated radius in metres, fitted eps) per finger;
    returns one description per finger that departs (empty: none does).
    """
    out = []
    for i, r, e in fitted:
        p = priors[i] if i < len(priors) else FingerPrior()
        if p.fitted and abs(e - p.mean) > CALIBRATION_SIGMAS * p.sigma:
            out.append(
                f"finger {i}'s effective radius at {1000 * r * (1 + e):.4g} mm, "
                f"{100 * e:+.1f}% off the stated {1000 * r:.4g} mm (prior 1-sigma "
                f"{100 * p.sigma:.3g}%)"
            )
    return out


def gain_departures(fitted: list[tuple[int, float]], priors: tuple[FingerPrior, ...]) -> list[str]:
    """The fingers whose fitted contact-angle gain is beyond :data:`CALIBRATION_SIGMAS` of
    its prior: ``fitted`` holds (finger, gain) per finger; one description per departure.

    Such a fit is where the prior stops the gain: the location that goes with it
    can be far off (a clean log on a random outline ended 33 sigma off with its
    gain at the prior's 3 sigmas).
    """
    out = []
    for i, g in fitted:
        p = priors[i] if i < len(priors) else FingerPrior()
        if p.gain_fitted and abs(g) >= CALIBRATION_SIGMAS * p.gain_sigma * GAIN_EDGE:
            out.append(
                f"finger {i}'s contact angle recorded {100 * g:+.1f}% off its scale (prior "
                f"1-sigma {100 * p.gain_sigma:.3g}%)"
            )
    return out


#: A gain this close to the prior's :data:`CALIBRATION_SIGMAS` counts as stopped
#: there (fits that want more end just inside it).
GAIN_EDGE = 0.95


#: When no start comes near, this many of the closest are still refined, so that
#: "no fit" can report the best residual.
FALLBACK_SEEDS = 5


#: Path samples per candidate for the feasibility check.
FEASIBILITY_SAMPLES = 64


#: Seeding, screening and the many-candidate fits use at most this many readings
#: (evenly spread); the candidates that fit are then refined on all of them. A
#: 10-minute log at 1 kHz has 600 000: the seeds x readings arrays stay small.
MAX_FIT_READINGS = 4000


#: Seeds whose chi2 (offset fitted, position as seeded) exceeds this multiple
#: of the acceptance limit are not refined: one grid cell of error costs far less.
SCREEN_FACTOR = 50.0


#: The searches are complete for radius errors within this many prior sigmas:
#: their noise band is widened by what such an error changes theta by.
RADIUS_PRIOR_RANGE = 3.0


def radius_band(profile: Profile, length: float, prior: FingerPrior) -> float:
    """How far (rad) a radius error within :data:`RADIUS_PRIOR_RANGE` prior sigmas moves theta.

    The rolled length L = r (1 + eps) |du| changes by L |eps - 0|, which moves
    the window's end and so theta by at most kappa_max times that.
    """
    if not prior.fitted:
        return 0.0
    kmax = float(np.max(np.abs(profile.kappa)))
    reach = abs(prior.mean) + RADIUS_PRIOR_RANGE * prior.sigma
    return kmax * abs(length) * reach


def latency_band(profile: Profile, readings: Readings, finger: int, prior: FingerPrior) -> float:
    """How far (rad) a latency within :data:`RADIUS_PRIOR_RANGE` prior sigmas moves theta.

    A latency tau moves each reading's u by tau du/dt; between two readings
    theta moves by tau times the change of du/dt, and the rolled length by r
    times that, which moves the window's end by kappa_max times it.
    """
    if not prior.latency_fitted:
        return 0.0
    rate = readings.rates()[finger]
    kmax = float(np.max(np.abs(profile.kappa)))
    change = float(np.max(np.abs(rate - rate[0])))
    return RADIUS_PRIOR_RANGE * prior.latency_sigma * change * (1.0 + readings.radii[finger] * kmax)


def gain_band(profile: Profile, readings: Readings, finger: int, prior: FingerPrior) -> float:
    """How far (rad) a contact-angle gain within :data:`RADIUS_PRIOR_RANGE` prior sigmas
    moves theta: g |du| itself, and r g |du| of rolled length times kappa_max."""
    if not prior.gain_fitted:
        return 0.0
    u = readings.u[finger]
    swing = float(np.max(np.abs(u - u[0])))
    kmax = float(np.max(np.abs(profile.kappa)))
    return RADIUS_PRIOR_RANGE * prior.gain_sigma * swing * (1.0 + readings.radii[finger] * kmax)


_Fit = TypeVar("_Fit", OneFingerFit, TwoFingerFit)


#: Two fits are the same minimum when the chi2 on the straight line between them
#: rises by no more than this (absolute, plus the same relative to their chi2)
#: above the higher of the two: LM stops within 1e-12 m of a minimum, so one
#: minimum found twice shows no rise at all, while the ridge between two distinct
#: exact solutions a grid cell apart rises by far more.
SAME_MINIMUM_RISE = 1e-3


#: Points on that line at which chi2 is evaluated (ends excluded).
SAME_MINIMUM_POINTS = (0.25, 0.5, 0.75)


#: Fits closer than this fraction of the perimeter are one minimum without a check.
SAME_MINIMUM_DISTANCE = 1e-9


def same_minimum(
    chi2: Callable[[FloatArray], FloatArray],
    a: FloatArray,
    b: FloatArray,
    perimeter: float,
    periodic: int | None = None,
) -> bool:
    """Whether fitted parameters ``a`` and ``b`` (d,) lie in one basin of ``chi2``.

    ``chi2`` maps points (M, d) to (M,); the first ``periodic`` coordinates
    (default: all) are arc lengths, so ``b`` is first taken to its copy nearest
    ``a`` in them. Distinct minima are separated by a ridge; one minimum found
    from two seeds is not.
    """
    return bool(same_minima(chi2, a, np.atleast_2d(b), perimeter, periodic)[0])


def same_minima(
    chi2: Callable[[FloatArray], FloatArray],
    a: FloatArray,
    others: FloatArray,
    perimeter: float,
    periodic: int | None = None,
) -> NDArray[np.bool_]:
    """:func:`same_minimum` of ``a`` (d,) with each row of ``others`` (K, d), shape (K,),
    from one evaluation of ``chi2`` for all the lines (its fixed cost once)."""
    n = a.size if periodic is None else periodic
    b = np.array(others, dtype=float).reshape(-1, a.size)
    if b.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    b[:, :n] = a[:n] + cyclic_difference(b[:, :n], a[:n], perimeter)
    near = np.max(np.abs(b - a), axis=1) <= SAME_MINIMUM_DISTANCE * perimeter
    same: NDArray[np.bool_] = near.copy()
    far = np.flatnonzero(~near)
    if far.size:
        t = np.array([0.0, *SAME_MINIMUM_POINTS, 1.0])
        pts = a[None, None, :] + t[None, :, None] * (b[far] - a)[:, None, :]  # (F, T, d)
        c = chi2(pts.reshape(-1, a.size)).reshape(far.size, t.size)
        top = np.maximum(c[:, 0], c[:, -1])
        same[far] = np.max(c[:, 1:-1], axis=1) <= top + SAME_MINIMUM_RISE * (1.0 + top)
    return same


def fit_coordinates(f: OneFingerFit | TwoFingerFit, with_eps: tuple[int, ...]) -> FloatArray:
    """A fit's arc-length parameters, then the radius errors of the fingers ``with_eps``."""
    sig = np.atleast_1d(np.asarray(f.sigma_ref, dtype=float))
    eps = np.atleast_1d(np.asarray(f.eps, dtype=float))
    return np.r_[sig, eps[list(with_eps)]] if with_eps else sig


def distinct_minima(
    fits: list[_Fit],
    chi2: Callable[[FloatArray], FloatArray],
    perimeter: float,
    with_eps: tuple[int, ...] = (),
    most: int | None = None,
) -> list[_Fit]:
    """The fits, best first, with every one that converged to a minimum already kept dropped.

    ``chi2`` takes :func:`fit_coordinates` (the fitted radius errors of the
    fingers ``with_eps`` after the arc lengths). Distinct minima are all kept,
    however close: their uncertainty boxes may overlap
    (:func:`tactloc.localize.result.ranked` says so), but merging them would
    lose exact solutions. ``most``: only the best ``most`` distinct minima (the
    rest are not looked at): what a refusal reports of fits none of which fits.
    """
    kept: list[_Fit] = []
    coords: list[FloatArray] = []
    periodic = len(np.atleast_1d(np.asarray(fits[0].sigma_ref))) if fits else 0
    for f in sorted(fits, key=lambda f: f.chi2):  # a few dozen fits, hundreds on a few readings
        if most is not None and len(kept) >= most:
            break
        x = fit_coordinates(f, with_eps)
        # (the kept fits within reach, their lines checked in one evaluation of chi2)
        near = [i for i, k in enumerate(kept) if _within(f, k, periodic, perimeter)]
        if (
            not near
            or not same_minima(
                chi2, x, np.array([coords[i] for i in near]), perimeter, periodic
            ).any()
        ):
            kept.append(f)
            coords.append(x)
    return kept


#: Two fits farther apart than this many of their position sigmas are never one
#: minimum: the line between them is sampled at three points only, and a narrow
#: ridge between two minima centimetres apart fell between them (a limacon: the
#: truth's fit, chi2 282, merged into one 13 mm and 10 sigma away, chi2 276 —
#: a confident wrong answer).
SAME_MINIMUM_SIGMAS = 3.0


def _within(a: _Fit, b: _Fit, count: int, perimeter: float) -> bool:
    """Whether fits ``a`` and ``b`` lie within :data:`SAME_MINIMUM_SIGMAS` of each other
    in every contact (by the larger of their linearized sigmas)."""
    xa = np.atleast_1d(np.asarray(a.sigma_ref, dtype=float))
    xb = np.atleast_1d(np.asarray(b.sigma_ref, dtype=float))
    sa = np.sqrt(np.abs(np.diag(np.atleast_2d(a.covariance))[:count]))
    sb = np.sqrt(np.abs(np.diag(np.atleast_2d(b.covariance))[:count]))
    reach = SAME_MINIMUM_SIGMAS * np.maximum(sa, sb)
    gap = np.abs(cyclic_difference(xa, xb, perimeter))
    return bool(np.all(~np.isfinite(reach) | (gap <= reach)))


def refined(
    refits: list[_Fit], dof: int, dedupe: Callable[[list[_Fit]], list[_Fit]]
) -> tuple[list[_Fit], list[_Fit], int, float]:
    """Fits refined on all readings (after seeding on a thinned set): (fits, kept, dof, limit)."""
    limit = acceptance_limit(dof)
    fits = dedupe(refits)
    return fits, [f for f in fits if f.chi2 <= limit], dof, limit


#: Where a kept fit's profile likelihood is checked: this many linearized
#: sigmas either side of each current contact (beyond 1, so that a curved valley shows).
PROFILE_STEP = 2.0
#: The smallest mean chi2 rise (per independent reading) a profile step is taken
#: to show: a flatter valley widens the sigma by at most PROFILE_STEP / sqrt(this) a round.
PROFILE_MIN_RISE = 0.25
#: Rounds of profile steps, each at the sigma the last one found when that grew
#: by more than PROFILE_GROWTH: a long flat valley is followed this far.
PROFILE_ROUNDS = 3
PROFILE_GROWTH = 1.25
#: A profile's vertex this many (profile) sigmas from the fit moves the fit there:
#: the fit had stopped short of its minimum (its weights follow the solution).
PROFILE_RECENTRE = 0.25


def held_start(fit: OneFingerFit | TwoFingerFit, j: int, value: float) -> FloatArray | None:
    """The warm start of ``fit`` refitted with its parameter ``j`` held at ``value``
    (:func:`~tactloc.localize.fit.conditional_start`; None when the fit kept no
    parameters)."""
    if fit.parameters is None:
        return None
    cov = fit.parameter_covariance if isinstance(fit, TwoFingerFit) else fit.covariance
    if cov is None:
        return None
    return conditional_start(fit.parameters, cov, j, value)


def profiled(fit: _Fit, pinned: Callable[[int, float], _Fit], count: int) -> _Fit:
    """``fit`` at the minimum of its profile likelihood, with the sigmas that profile gives.

    The covariance of a fit is the linearized one where it stopped. Where the
    model is not linear across the uncertainty (a radius error, a latency or an
    offset that trade against position along a curved valley of chi2), the
    linearized sigma is too small and the truth can lie many sigmas away with
    chi2 barely higher. So each of the first ``count`` parameters (the current
    contacts, metres) is held at k = ``PROFILE_STEP`` sigmas either side and the
    rest refitted (``pinned(j, value)``), giving chi2 rises R- and R+ (per
    independent reading: divided by the fit's correlation ``inflation``).

    1. The parabola through them has its vertex (R- - R+) k / (2 (R- + R+))
       from the fit, whatever the curvature. A vertex beyond
       ``PROFILE_RECENTRE`` sigmas with a lower chi2 replaces the fit (held
       there; the fit had stopped short, its weights following the solution),
       and the rises are taken again around it.
    2. The flatter side counts (an asymmetric valley has a long tail on one
       side): the profile's sigma is k / sqrt(min(R-, R+)); while that grows by
       more than ``PROFILE_GROWTH`` the step is retaken at the new sigma, up to
       ``PROFILE_ROUNDS`` times.

    Sigmas only grow (a linear model's rises are k^2 exactly), and each
    parameter's row and column of the covariance are scaled together, so
    correlations stay.
    """
    factors = np.ones(np.asarray(fit.covariance).shape[0])
    for j in range(count):
        cov = np.asarray(fit.covariance, dtype=float)
        sd = math.sqrt(cov[j, j]) if np.isfinite(cov[j, j]) and cov[j, j] > 0 else 0.0
        if sd == 0.0:
            continue
        f = 1.0
        recentred = False
        rounds = 0
        while rounds < PROFILE_ROUNDS:
            centre = float(np.atleast_1d(np.asarray(fit.sigma_ref, dtype=float))[j])
            k = PROFILE_STEP * f * sd
            lo, hi = (
                (pinned(j, centre + sign * k).chi2 - fit.chi2) / fit.inflation
                for sign in (-1.0, 1.0)
            )
            vertex = float(np.clip((lo - hi) * k / (4.0 * max(0.5 * (lo + hi), 1e-12)), -k, k))
            if not recentred and abs(vertex) > PROFILE_RECENTRE * f * sd:
                recentred = True
                moved = pinned(j, centre + vertex)
                if moved.chi2 < fit.chi2:
                    fit = moved
                    continue  # the rises again, around the vertex
            rounds += 1
            grown = PROFILE_STEP * f / math.sqrt(max(min(lo, hi), PROFILE_MIN_RISE))
            if grown <= PROFILE_GROWTH * f:
                f = max(f, grown)
                break
            f = grown
        factors[j] = f
    if np.all(factors == 1.0):
        return fit
    cov = np.asarray(fit.covariance, dtype=float)
    return dataclasses.replace(fit, covariance=cov * np.outer(factors, factors))


def pair_conflict(profile: Profile, readings: Readings, paths: list[FloatArray]) -> str | None:
    """Why the two contacts (or disks) cannot be where a candidate puts them, if they cannot."""
    idx = np.unique(np.linspace(0, readings.count - 1, min(readings.count, 64)).astype(int))
    radii = (readings.radii[0], readings.radii[1])
    bad = disks_conflict(profile, paths[0][idx], paths[1][idx], radii)
    if bad is None:
        return None
    t = readings.t[idx[bad.index]]
    if bad.kind == "cross":
        return f"the two contacts would meet or cross at t = {t:.4g} s"
    return f"the two disks would overlap at t = {t:.4g} s"


#: The latency prior (s) of the probe that asks whether readings that fit
#: nowhere fit with a late contact stream: free for tens of milliseconds.
LATENCY_PROBE_SIGMA = 0.1


#: A latency is taken as found when freeing it lowers chi2 beyond this upper
#: quantile of chi2 with as many degrees of freedom as latencies freed (3 sigma).
LATENCY_EVIDENCE = 2.7e-3


#: Latencies (s) beyond this are not taken for a calibration problem: tactile
#: pipelines lag their encoders by tens of milliseconds, while readings from
#: another object can fit with a contact stream shifted by a tenth of a second.
MAX_PLAUSIBLE_LATENCY = 0.05


def latency_departures(
    fitted: list[tuple[int, float, float]], priors: tuple[FingerPrior, ...]
) -> tuple[list[str], list[str]]:
    """The fingers whose fitted latency is beyond :data:`CALIBRATION_SIGMAS` of its prior.

    ``fitted`` holds (finger, latency left after realignment, its 1-sigma) per
    finger, seconds. Returns descriptions of those within
    :data:`MAX_PLAUSIBLE_LATENCY` (a calibration problem) and of those beyond it.
    """
    plausible: list[str] = []
    beyond: list[str] = []
    for i, lag, sd in fitted:
        p = priors[i] if i < len(priors) else FingerPrior()
        if p.latency_fitted and abs(lag) > CALIBRATION_SIGMAS * p.latency_sigma:
            total = p.latency + lag
            text = _late(i, total, sd) + f" (prior {_ms(p.latency)} +- {_ms(p.latency_sigma)})"
            (plausible if abs(total) <= MAX_PLAUSIBLE_LATENCY else beyond).append(text)
    return plausible, beyond


def gain_hint(off: list[str], priors: tuple[FingerPrior, ...]) -> str:
    """What to add to a refusal naming a radius when the gain was not fitted: a contact
    angle recorded off its scale looks like a radius error where the curvature is constant."""
    if any("effective radius" in o for o in off) and not all(p.gain_fitted for p in priors):
        return (
            " (a contact angle recorded off its scale looks like a radius error: "
            "`gain_sigma` fits its gain)"
        )
    return ""


def implausible_latency(what: str, beyond: list[str], chi2: float, dof: int) -> NoSolutionError:
    """The refusal when readings fit only with a contact stream shifted implausibly far."""
    return NoSolutionError(
        f"no {what} fits the readings with a plausible calibration: the best fit (chi2 "
        f"{chi2:.4g} with {dof} degrees of freedom) needs {'; '.join(beyond)}, beyond the "
        f"{_ms(MAX_PLAUSIBLE_LATENCY)} a contact stream plausibly lags: the readings are "
        "likely from another object (or a finger slipped)",
        chi2=chi2,
        dof=dof,
    )


def _ms(seconds: float) -> str:
    return f"{1000 * seconds:.3g} ms"


def _late(finger: int, lag: float, sd: float) -> str:
    when = "late" if lag >= 0 else "early"
    return f"finger {finger}'s contact stream about {_ms(abs(lag))} {when} (+- {_ms(sd)})"


def _latency_probe(
    best: _Fit,
    priors: tuple[FingerPrior, ...],
    refit: Callable[[_Fit, tuple[FingerPrior, ...]], _Fit],
) -> tuple[_Fit, list[str]] | None:
    """The fit with the latency of every finger without a latency prior let free, and the
    fingers found late, when that fit is accepted and some latency is significant."""
    free = [i for i, p in enumerate(priors) if not p.latency_fitted]
    if not free:
        return None
    probe = tuple(
        dataclasses.replace(p, latency_sigma=LATENCY_PROBE_SIGMA) if i in free else p
        for i, p in enumerate(priors)
    )
    f = refit(best, probe)
    lags = np.atleast_1d(np.asarray(f.latency, dtype=float))
    sds = np.atleast_1d(np.asarray(f.latency_sigma, dtype=float))
    # the likelihood ratio of the freed latencies (one combination of two fingers'
    # lags may be sharp while each alone is not)
    gain = best.chi2 - (f.chi2 - _latency_terms(f, free))
    from scipy.special import chdtri

    if gain <= float(chdtri(len(free), LATENCY_EVIDENCE)):
        return None
    if any(abs(lags[i]) > MAX_PLAUSIBLE_LATENCY for i in free if i < lags.size):
        return None
    if f.chi2 - f.prior_chi2 > acceptance_limit(f.dof):
        return None
    return f, [_late(i, float(lags[i]), float(sds[i])) for i in free if i < lags.size]


def _latency_terms(f: _Fit, free: list[int]) -> float:
    """The probe prior's part of a fit's chi2 (the freed latencies')."""
    lags = np.atleast_1d(np.asarray(f.latency, dtype=float))
    return float(sum((lags[i] / LATENCY_PROBE_SIGMA) ** 2 for i in free if i < lags.size))


def _latency_refusal(what: str, f: _Fit, late: list[str]) -> NoSolutionError:
    return NoSolutionError(
        f"no {what} fits with the contact streams in step with the finger angles, but the "
        f"readings fit (chi2 {f.chi2 - f.prior_chi2:.4g} with {f.dof} degrees of freedom) "
        f"with {'; '.join(late)}: a calibration problem, not another object; state the "
        "latency (the log's `finger{i}_contact_latency`) or give it a prior with "
        "`latency_sigma`",
        parameters=("latency_sigma",),
        chi2=f.chi2 - f.prior_chi2,
        dof=f.dof,
        cause="calibration",
    )


def latency_instead(
    what: str,
    best: _Fit,
    readings: Readings,
    priors: tuple[FingerPrior, ...],
    refit: Callable[[_Fit, tuple[FingerPrior, ...]], _Fit],
) -> NoSolutionError | None:
    """The refusal naming a latency when the best accepted fit needs a radius far off its
    prior but the readings fit with the radius inside it and a contact stream late.

    A constant lag at constant speeds leaves a misfit a radius error can absorb
    on calibrated angles; blaming the radius would send the user the wrong way.
    None when that is not so.
    """
    eps = np.atleast_1d(np.asarray(best.radius_error, dtype=float))
    if not radius_departures([(i, readings.radii[i], float(e)) for i, e in enumerate(eps)], priors):
        return None
    probe = _latency_probe(best, priors, refit)
    if probe is None:
        return None
    f, late = probe
    eps = np.atleast_1d(np.asarray(f.radius_error, dtype=float))
    if radius_departures([(i, readings.radii[i], float(e)) for i, e in enumerate(eps)], priors):
        return None
    return _latency_refusal(what, f, late)


def refusal(
    what: str,
    fits: list[_Fit],
    dof: int,
    noise: Noise,
    limit: float,
    readings: Readings,
    priors: tuple[FingerPrior, ...],
    refit: Callable[[_Fit, tuple[FingerPrior, ...]], _Fit] | None = None,
) -> NoSolutionError:
    """Why nothing fits: the best fit's readings fit, but only with a radius or a latency
    far off its prior, or with a latency where none was allowed (a calibration problem);
    or they do not (:func:`~tactloc.localize.result.no_fit_error`).

    ``refit(fit, priors)`` refits a fit under other priors (for the latency probe).
    """
    if not fits:
        return no_fit_error(what, math.inf, dof, noise, limit)
    best = fits[0]
    data = best.chi2 - best.prior_chi2
    eps = np.atleast_1d(np.asarray(best.radius_error, dtype=float))
    lags = np.atleast_1d(np.asarray(best.latency, dtype=float))
    sds = np.atleast_1d(np.asarray(best.latency_sigma, dtype=float))
    off = radius_departures([(i, readings.radii[i], float(e)) for i, e in enumerate(eps)], priors)
    late, _ = latency_departures(
        [(i, float(lags[i]), float(sds[i])) for i in range(lags.size)], priors
    )
    off += late
    gains = np.atleast_1d(np.asarray(best.u_gain, dtype=float))
    off += gain_departures([(i, float(g)) for i, g in enumerate(gains)], priors)
    if off and data <= limit and refit is not None:
        # a radius far off that a late contact stream explains as well: name the latency
        # (as for an accepted fit, :func:`latency_instead`)
        late_instead = latency_instead(what, best, readings, priors, refit)
        if late_instead is not None:
            return late_instead
    if off and data <= limit:
        return NoSolutionError(
            f"no {what} fits with the calibration within its prior, but the readings fit "
            f"(chi2 {data:.4g} with {best.dof} degrees of freedom) with {'; '.join(off)}"
            f"{gain_hint(off, priors)}: a "
            "calibration problem, not another object; state the right radius (or the part's "
            "size) or latency, or widen `radius_sigma`, `latency_sigma` or `gain_sigma`",
            parameters=("radius_sigma", "latency_sigma", "gain_sigma"),
            chi2=data,
            dof=best.dof,
            cause="calibration",
        )
    probe = _latency_probe(best, priors, refit) if refit is not None else None
    if probe is not None:
        return _latency_refusal(what, *probe)
    exc = no_fit_error(what, best.chi2, best.dof, noise, limit, noise_like=best.noise_like)
    exc.chi2 = data  # the readings' part: what a noise estimate may use
    return exc
