"""Localizing readings end to end: the right method, slip detection, and information checks.

:func:`localize_readings` dispatches to one finger, two fingers on a free
object or two on a stationary one (:mod:`tactloc.localize.stationary`,
:mod:`tactloc.localize.free_object`), then:

* **slip or unflagged loss of contact** - when no location fits all the
  readings, the longest prefix that does fit is found by bisection over the
  number of readings. It is taken for a slip when it covers at least
  ``min_consistent`` of the time span *and* fits comfortably (best chi2 within
  the :data:`SLIP_QUANTILE` quantile): before a slip the readings fit as well
  as noise allows, and the jump then breaks the fit at once, whereas readings
  from another object fit a prefix only barely, the misfit creeping up. The
  result is then that prefix's localization with ``consistent_until`` set;
  otherwise :class:`~tactloc.errors.NoSolutionError` is raised (exit status
  3) with the best residual and how far the readings did fit.
* **too little information** - when ``max_candidates`` or more feasible
  candidates remain, :class:`~tactloc.errors.InsufficientDataError` says so and
  estimates how much farther finger 0 must roll.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import numpy as np

from tactloc import defaults
from tactloc.errors import InsufficientDataError, NoSolutionError, ParameterError
from tactloc.geometry.profile import Profile
from tactloc.localize.free_object import localize_two_fingers
from tactloc.localize.noise import NO_PRIOR, FingerPrior, Noise
from tactloc.localize.pipeline import (
    gain_departures,
    gain_hint,
    implausible_latency,
    latency_departures,
    radius_departures,
)
from tactloc.localize.readings import Readings, thinned
from tactloc.localize.result import (
    ONE_FINGER_METHODS,
    TWO_FINGER_METHODS,
    Candidate,
    Contact,
    Fitted,
    Localization,
    Method,
    reordered,
)
from tactloc.localize.stationary import (
    localize_one_finger,
    localize_stationary_pair,
)

__all__ = [
    "MAX_CANDIDATES",
    "MIN_CONSISTENT",
    "MIN_PREFIX_READINGS",
    "SLIP_QUANTILE",
    "candidate_seeds",
    "localize_readings",
    "prefix",
    "too_ambiguous",
    "with_priors",
]

#: With this many feasible candidates or more the readings say too little (the issue's 20).
MAX_CANDIDATES = defaults.MAX_CANDIDATES
#: A consistent prefix shorter than this fraction of the time span is not taken
#: for a slip: too little is left to localize on.
MIN_CONSISTENT = defaults.MIN_CONSISTENT
#: The prefix before a slip must fit this comfortably: its best chi2 within this
#: quantile of chi2(dof). Prefixes of readings from another object fit only
#: barely (measured on the bundled shapes: above the 0.95 quantile every time),
#: while a true slip's prefix is above it only by chance (5 %: those are kept when
#: the prefix ends in a lasting step, :data:`SLIP_STEP_CHI2`).
SLIP_QUANTILE = 0.95
#: Readings the longest prefix that fits may be stepped back when it fits only barely:
#: its last readings can straddle the slip (each stream is interpolated between the
#: samples either side, one of them after the slip), so they carry part of it.
SLIP_STRADDLE = 3
#: A prefix that fits, though not comfortably, still ends at a slip when the next
#: reading alone adds more than this to the best chi2 (the 1e-6 tail of chi2 with
#: one degree of freedom: a step of ~5 sigma, where another object's misfit creeps
#: up a reading at a time), the one after it twice as much (the step lasts: not an
#: isolated spike), and the prefix's chi2 stays within this quantile.
SLIP_STEP_CHI2 = 23.9
SLIP_STEP_QUANTILE = 0.99
#: The readings after a supposed slip (from SLIP_STRADDLE readings past it) must fit
#: somewhere on the object when they span at least this fraction of the log (None: the
#: ``min_consistent`` a slip must leave before it); else no single slip explains the log.
SLIP_AFTER_FRACTION: float | None = None
#: Shortest prefix tried when looking for where the readings stop fitting.
MIN_PREFIX_READINGS = 4
#: Most readings a localization uses, evenly spread over the log (the first and
#: last kept). A 10-minute log at 1 kHz has 600 000 instants: all of them cost
#: minutes and gigabytes of Jacobians for a sigma that correlated sensor noise
#: keeps from shrinking with their number anyway; 10 000 instants (one every
#: 60 ms there) still see any slip or loss of contact longer than that, and the
#: sigmas reported are those of the readings used (a note says how many).
MAX_READINGS = 10_000
#: Locations closer than this fraction of the perimeter count as one candidate; a
#: candidate whose +-3 sigma interval is wider counts as as many as fit in it
#: (two readings leave a few exact roots, each uncertain by centimetres).
DISTINCT_FRACTION = 0.01


def equivalent_candidates(widths: np.ndarray, perimeter: float) -> float:
    """How many distinguishable locations candidates of these widths (m) stand for.

    Each counts ``max(1, width / (DISTINCT_FRACTION * perimeter))``.
    """
    unit = DISTINCT_FRACTION * perimeter
    return float(np.sum(np.maximum(1.0, np.asarray(widths, dtype=float) / unit)))


def fitting_candidates(count: int) -> str:
    """``the N feasible candidates that fit are`` (one: ``candidate that fits is``), the
    subject of the too-little-information refusal's clause."""
    if count == 1:
        return "the 1 feasible candidate that fits is"
    return f"the {count} feasible candidates that fit are"


def too_ambiguous(
    loc: Localization, perimeter: float, max_candidates: int
) -> tuple[int, float] | None:
    """(feasible point candidates, the distinct locations they stand for) when these are
    ``max_candidates`` or more - too little information - else None.

    Continua (circular arcs) are ambiguous by nature (rolling farther does not
    help) and do not count.
    """
    widths = [
        max(6.0 * k.sigma_s for k in c.contacts)
        for c in loc.candidates
        if c.feasible and all(k.s_start_range is None for k in c.contacts)
    ]
    count = equivalent_candidates(np.array(widths), perimeter)
    return (len(widths), count) if count >= max_candidates else None


def prefix(readings: Readings, count: int) -> Readings:
    """The first ``count`` readings, their contact rates from themselves alone: the
    stream's rate near the end of a prefix feels the slip after it."""
    return dataclasses.replace(readings.subset(slice(0, count)), rate=None)


def suffix(readings: Readings, first: int) -> Readings:
    """The readings from index ``first`` on, their contact rates from themselves alone
    (as :func:`prefix`: the rate near the start of a suffix would feel the slip)."""
    return dataclasses.replace(readings.subset(slice(first, readings.count)), rate=None)


def _solve(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    *,
    object_free: bool,
    method: str,
    calibrated: bool,
    starts: int,
    seed: int | None,
    priors: tuple[FingerPrior, ...],
    seeds: np.ndarray | None = None,
    sigmas: bool = True,
    diagnose: bool = True,
) -> Localization:
    """One localization; ``seeds`` (S, F) replace the search (:func:`localize_readings`);
    ``sigmas=False`` skips the calibration's profile likelihood (the sigmas stay linearized:
    a first localization whose noise is then estimated); ``diagnose=False`` skips a
    refusal's latency probe (a caller that only asks whether the readings fit)."""
    pr = (*priors, NO_PRIOR, NO_PRIOR)
    if readings.u.shape[0] == 1:
        one = None if seeds is None else np.asarray(seeds)[:, 0]
        return localize_one_finger(
            profile, readings, noise, method=method, prior=pr[0], seeds=one, sigmas=sigmas,
            diagnose=diagnose,
        )  # fmt: skip
    if not object_free:
        return localize_stationary_pair(
            profile, readings, noise, method=method, priors=(pr[0], pr[1]), seeds=seeds,
            sigmas=sigmas, diagnose=diagnose,
        )  # fmt: skip
    return localize_two_fingers(
        profile,
        readings,
        noise,
        method=method,
        calibrated=calibrated,
        starts=starts,
        seed=seed,
        priors=(pr[0], pr[1]),
        seeds=seeds,
        sigmas=sigmas,
        diagnose=diagnose,
    )


def localize_readings(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    *,
    object_free: bool = False,
    method: str = "search",
    calibrated: bool = False,
    starts: int = defaults.LM_STARTS,
    seed: int | None = 0,
    max_candidates: int | None = MAX_CANDIDATES,
    min_consistent: float = MIN_CONSISTENT,
    priors: tuple[FingerPrior, ...] = (),
    seeds: np.ndarray | None = None,
) -> Localization:
    """Every location consistent with ``readings``, with slip detection.

    Parameters
    ----------
    profile : Profile
    readings : Readings
        One finger (stationary object) or two (``object_free`` says which case).
    noise : Noise
    object_free : bool
        Two fingers on a free object (the object's rotation is unknown).
    method, calibrated, starts, seed
        As in :func:`~tactloc.localize.free_object.localize_two_fingers`.
    max_candidates : int or None
        Refuse when the feasible candidates are as ambiguous as this many
        distinct ones or more (:func:`equivalent_candidates`; None: never).
    min_consistent : float in [0, 1]
        Smallest fraction of the time span the readings must fit for a slip to
        be reported instead of "no location fits".
    priors : tuple of FingerPrior
        Per finger, the prior on its effective radius and its contact stream's
        latency (missing: none, the radius as stated, the streams in step). The
        readings must already be realigned by each latency prior's mean
        (:meth:`tactloc.series.TactileLog.realigned`); the fitted latencies
        reported add it back.
    seeds : ndarray, shape (S, F), optional
        Refine these instead of searching: per candidate, each finger's
        ``s + r u`` at the last reading (metres; :func:`candidate_seeds`). The
        result then holds only the seeds' fits (candidates known from fewer
        readings, refined on more).

    Returns
    -------
    Localization
        ``consistent_until`` is the last instant (s) of the prefix localized on
        when the later readings do not fit, else None.

    Raises
    ------
    NoSolutionError
        No location fits enough of the readings (exit status 3).
    InsufficientDataError
        ``max_candidates`` or more feasible candidates (exit status 1).
    ParameterError
        A method that does not apply to the case, or a limit out of range.
    """
    if not 0.0 <= min_consistent <= 1.0:
        raise ParameterError(
            f"`min_consistent` = {min_consistent!r} must lie in [0, 1]",
            parameters=("min_consistent",),
        )
    if max_candidates is not None and max_candidates < 2:
        raise ParameterError(
            f"`max_candidates` = {max_candidates!r} must be at least 2 (or None)",
            parameters=("max_candidates",),
        )
    every = readings.count
    readings = thinned(readings, MAX_READINGS)
    single = len(readings.radii) == 1 or not object_free
    method = Method.parse(
        method,
        ONE_FINGER_METHODS if single else TWO_FINGER_METHODS,
        "one finger (or a stationary object)" if single else "two fingers on a free object",
    )
    solve = functools.partial(
        _solve,
        object_free=object_free,
        method=method,
        calibrated=calibrated,
        starts=starts,
        seed=seed,
        priors=tuple(priors),
    )
    if seeds is not None:
        solve = functools.partial(solve, seeds=np.asarray(seeds, dtype=float))
    # with no noise stated, the first localization only gives the residuals the noise is
    # estimated from (and the candidates, or the search, of the next): its sigmas' profile
    # likelihood is left for the localization that is kept
    estimating = noise.source == "default"
    try:
        loc = solve(profile, readings, noise, sigmas=not estimating)
    except NoSolutionError as exc:
        if exc.cause == "calibration":
            raise  # the readings fit with another radius: not a slip, not another object
        larger = _noise_from_misfit(exc, noise)
        retried = _solve_or_none(solve, profile, readings, larger, exc.fits_under)
        if retried is None or larger is None:
            loc = _consistent_prefix(
                solve, profile, readings, noise, exc, min_consistent, searched=seeds is None
            )
        else:
            loc = dataclasses.replace(
                retried,
                notes=(
                    *retried.notes,
                    (
                        f"the noise stated (u {noise.u:g}, angle {noise.angle:g} rad) is "
                        f"contradicted by residuals {larger.u / noise.u:.2g} times as large that "
                        f"look like sensor noise; localized with the estimate (u {larger.u:.3g}, "
                        f"angle {larger.angle:.3g} rad)"
                    ),
                ),
            )
    if loc.noise.source == "default" and loc.consistent_until is None:
        # (after a slip the prefix's residuals say nothing of the rest: no estimate)
        loc = _with_estimated_noise(solve, profile, readings, loc, seeds, estimating)
    loc = _check_calibration(loc, priors)
    if readings.count < every:
        loc = dataclasses.replace(
            loc,
            notes=(
                *loc.notes,
                (
                    f"localized on {readings.count} of the {every} readings, evenly spread "
                    f"(at most {MAX_READINGS}; the sigmas are those of the readings used)"
                ),
            ),
        )
    if max_candidates is not None:
        many = too_ambiguous(loc, profile.perimeter, max_candidates)
        if many is not None:
            whole = with_priors(loc, priors, len(readings.radii))
            raise _too_little(profile, readings, whole, *many, max_candidates)
    return with_priors(loc, priors, len(readings.radii))


def with_priors(loc: Localization, priors: tuple[FingerPrior, ...], fingers: int) -> Localization:
    """The localization with the priors it used, and each fitted latency made whole (the
    readings' realignment by the prior's mean added back), with the spike notes."""
    pr = tuple(priors[i] if i < len(priors) else NO_PRIOR for i in range(fingers))

    def whole(k: Contact) -> Contact:
        if k.latency is None:
            return k
        return dataclasses.replace(k, latency=pr[k.finger].latency + k.latency)

    def whole_fitted(f: Fitted | None) -> Fitted | None:
        if f is None:
            return None
        values = list(f.values)
        for i, name in enumerate(f.names):
            if name.startswith("latency"):
                values[i] += pr[int(name[len("latency") :])].latency
        return dataclasses.replace(f, values=tuple(values))

    cands = tuple(
        dataclasses.replace(
            c, contacts=tuple(whole(k) for k in c.contacts), fitted=whole_fitted(c.fitted)
        )
        for c in loc.candidates
    )
    lagged = any(p.latency_fitted or p.latency for p in pr)
    return dataclasses.replace(
        loc,
        candidates=cands,
        radius_sigma=tuple(p.sigma for p in pr),
        latency=tuple(p.latency for p in pr) if lagged else (),
        latency_sigma=tuple(p.latency_sigma for p in pr) if lagged else (),
        gain_sigma=tuple(p.gain_sigma for p in pr) if any(p.gain_fitted for p in pr) else (),
        notes=(*loc.notes, *_spike_notes(loc)),
    )


def _solve_or_none(
    solve: Callable[[Profile, Readings, Noise], Localization],
    profile: Profile,
    readings: Readings,
    noise: Noise | None,
    fits_under: Callable[[Noise], bool] | None = None,
) -> Localization | None:
    """The localization with ``noise``, or None when there is none to try or nothing fits.

    ``fits_under`` (a refusal's, :class:`~tactloc.errors.NoSolutionError`) tells first
    whether the refusal's best minima fit under ``noise``: the minimizers of a larger
    noise's chi2 are those of the smaller (every reading's weight scales alike; only
    the priors' share grows), so when none does, the search would find nothing
    either, and is not run; when one does, the search runs, for every candidate."""
    if noise is None:
        return None
    if fits_under is not None and not fits_under(noise):
        return None
    try:
        return solve(profile, readings, noise)
    except NoSolutionError:
        return None


#: Noise estimated from the residuals may be at most this many times the noise assumed.
MAX_NOISE_FACTOR = 10.0
#: Re-estimations of the noise when the log states none (each one a localization).
NOISE_ITERATIONS = 3
#: The estimate has converged when its scale changes by less than this fraction.
NOISE_TOLERANCE = 0.1


def _scaled(noise: Noise, factor: float) -> Noise:
    return Noise(noise.u * factor, noise.angle * factor, "estimated")


def _noise_from_misfit(exc: NoSolutionError, noise: Noise) -> Noise | None:
    """The noise a refusal's residuals point to, when they look like larger sensor noise."""
    if not exc.noise_like or exc.chi2 is None or not exc.dof or exc.dof <= 0:
        return None
    factor = math.sqrt(exc.chi2 / exc.dof)
    if not 1.0 < factor <= MAX_NOISE_FACTOR:
        return None
    return _scaled(noise, factor)


def candidate_seeds(loc: Localization, readings: Readings) -> np.ndarray | None:
    """Each candidate's ``s + r u`` per finger at the last reading (the fits' start), or None
    when a candidate is a continuum (its seeds would not stand for it)."""
    if any(k.s_start_range is not None for c in loc.candidates for k in c.contacts):
        return None
    last = readings.u[:, -1]
    return np.array(
        [[k.s_end + readings.radii[k.finger] * float(last[k.finger]) for k in c.contacts]
         for c in loc.candidates]
    )  # fmt: skip


def _with_estimated_noise(
    solve: Callable[..., Localization],
    profile: Profile,
    readings: Readings,
    loc: Localization,
    given: np.ndarray | None = None,
    unprofiled: bool = False,
) -> Localization:
    """The log states no noise: rescale it to the best candidate's residuals and localize again.

    ``unprofiled``: ``loc`` was found with ``sigmas=False``; when it is the one kept (the
    noise needs no rescaling, or the residuals say nothing of it), its candidates are
    refitted where they are with the sigmas' profile likelihood.

    The residuals give sigma_a^2 + sigma_u^2 (1 + r kappa)^2, not the two streams
    apart, so both are scaled together. With the noise estimated, chi2 is near
    its degrees of freedom by construction and no longer tests the fit; what
    tells a misfit instead is that the residuals do not look like sensor noise
    (neither white nor AR(1)): then the noise is not estimated from them.
    """
    first = loc

    def kept_first() -> Localization:
        if not unprofiled:
            return first
        seeds = candidate_seeds(first, readings)
        seeds = given if seeds is None else seeds
        try:
            return solve(profile, readings, first.noise, seeds=seeds)
        except NoSolutionError:  # (the same candidates refitted: not expected)
            return solve(profile, readings, first.noise, seeds=given)

    for _ in range(NOISE_ITERATIONS):
        best = min(loc.candidates, key=lambda c: c.chi2)
        if not best.noise_like or best.dof <= 0:
            break
        factor = math.sqrt(best.chi2 / best.dof)
        if abs(factor - 1.0) < NOISE_TOLERANCE:
            break
        if not 1.0 / MAX_NOISE_FACTOR <= factor <= MAX_NOISE_FACTOR:
            return kept_first()
        # a smaller noise keeps a subset of the candidates (every chi2 grows, the weights'
        # ratio stays): they are refitted where they are; a larger one searches again
        seeds = candidate_seeds(loc, readings) if factor < 1.0 else None
        seeds = given if seeds is None else seeds
        try:
            loc = solve(profile, readings, _scaled(loc.noise, factor), seeds=seeds)
        except NoSolutionError:
            return kept_first()
    if loc is first:
        return kept_first()
    return dataclasses.replace(
        loc,
        notes=(
            *loc.notes,
            (
                f"the log states no noise: estimated from the residuals as u {loc.noise.u:.3g}, "
                f"angle {loc.noise.angle:.3g} rad (the assumed ratio of the two kept); candidates "
                "are ranked with this one noise, and chi2 no longer tests the fit"
            ),
        ),
    )


def _departures(c: Candidate, priors: tuple[FingerPrior, ...]) -> tuple[list[str], list[str]]:
    """What of a candidate's fitted calibration lies beyond its prior: (radius, gain and
    latency departures; latencies beyond what a contact stream plausibly lags)."""
    off = radius_departures(
        [
            (k.finger, k.radius, k.radius_fitted / k.radius - 1.0)
            for k in c.contacts
            if k.radius_fitted is not None
        ],
        priors,
    )
    late, beyond = latency_departures(
        [
            (k.finger, k.latency, k.latency_sigma or 0.0)
            for k in c.contacts
            if k.latency is not None
        ],
        priors,
    )
    off += late
    off += gain_departures(
        [(k.finger, k.u_gain) for k in c.contacts if k.u_gain is not None], priors
    )
    return off, beyond


def _check_calibration(loc: Localization, priors: tuple[FingerPrior, ...]) -> Localization:
    """Refuse when every candidate fits only with a radius, gain or latency far outside its
    prior; otherwise list such candidates after the others.

    Such a fit is where the prior stops the calibration, not where the readings
    put it: the location that goes with it can be far off (a stated radius 30 %
    too small gave a location 240 sigma off), so when it is all there is it is
    not reported; the value is named. When another candidate fits with its
    calibration within the prior, the implausible ones stay (a real calibration
    error that large is rare, not impossible: the readings alone cannot tell),
    ranked after the plausible ones, and a note says so.

    Raises
    ------
    NoSolutionError
        With ``cause = "calibration"``.
    """
    feasible = [c for c in loc.candidates if c.feasible] or list(loc.candidates)
    if not feasible:
        return loc
    checked = [(c, *_departures(c, priors)) for c in feasible]
    plausible = [c for c, off, beyond in checked if not off and not beyond]
    best, off, beyond = checked[0]
    if plausible and plausible[0] is not best:
        far = [(c, off + beyond) for c, off, beyond in checked if off or beyond]
        order = plausible + [c for c, _ in far] + [c for c in loc.candidates if c not in feasible]
        moved = reordered(loc, order)
        return dataclasses.replace(
            moved,
            notes=(
                *moved.notes,
                (
                    f"{len(far)} candidate{'s' if len(far) > 1 else ''} that fit better need a "
                    f"calibration beyond 3 prior sigmas ({'; '.join(far[0][1])}) and "
                    f"{'are' if len(far) > 1 else 'is'} listed after the "
                    f"{len(plausible)} that fit within the priors"
                ),
            ),
        )
    if beyond and not off:
        what = "location" if len(best.contacts) == 1 else "pair of locations"
        raise implausible_latency(what, beyond, best.chi2, best.dof)
    if off:
        raise NoSolutionError(
            f"no location fits with the calibration within its prior: the best fit (chi2 "
            f"{best.chi2:.4g} with {best.dof} degrees of freedom) needs {'; '.join(off)}"
            f"{gain_hint(off, priors)}: a "
            "calibration problem, not another object, and the location that goes with such "
            "a value is not to be trusted; state the right radius (or the part's size) or "
            "latency, or widen `radius_sigma`, `latency_sigma` or `gain_sigma`",
            parameters=("radius_sigma", "latency_sigma", "gain_sigma"),
            chi2=best.chi2,
            dof=best.dof,
            cause="calibration",
        )
    return loc


def _spike_notes(loc: Localization) -> list[str]:
    """What to say of the best candidate: readings left out as spikes."""
    feasible = [c for c in loc.candidates if c.feasible] or list(loc.candidates)
    if not feasible:
        return []
    out = []
    spikes = feasible[0].outliers
    if spikes:
        shown = ", ".join(f"{t:.6g}" for t in spikes[:10]) + (", ..." if len(spikes) > 10 else "")
        out.append(
            f"{len(spikes)} readings were isolated spikes and left out of the fit of the best "
            f"candidate (t = {shown} s)"
        )
    return out


def _consistent_prefix(
    solve: Callable[..., Localization],
    profile: Profile,
    readings: Readings,
    noise: Noise,
    failure: NoSolutionError,
    min_consistent: float,
    searched: bool = True,
) -> Localization:
    """The localization of the longest prefix that fits, or ``failure`` made more precise.

    ``searched``: ``solve`` searches the whole outline (no given seeds); only then can
    the readings after a supposed slip, which start elsewhere, be found to fit nowhere.
    """
    n = readings.count
    lo, hi = MIN_PREFIX_READINGS - 1, n  # prefix of `lo` fits (assumed), of `hi` does not
    best: Localization | None = None
    failed = {n: failure.chi2}  # the best chi2 of the prefixes that do not fit
    if n <= MIN_PREFIX_READINGS:
        raise failure
    span = float(readings.t[-1] - readings.t[0])
    # the shortest prefix a slip would leave: when even it does not fit, no slip explains
    # the misfit, and the bisection below (log2(n) localizations) is not needed
    shortest = int(np.searchsorted(readings.t - readings.t[0], min_consistent * span)) + 1
    if MIN_PREFIX_READINGS < shortest < n:
        try:
            # (only whether it fits: its refusal, discarded, needs no latency probe)
            best = solve(profile, prefix(readings, shortest), noise, diagnose=False)
        except NoSolutionError:
            raise NoSolutionError(
                f"{failure}; the readings fit for less than the {100 * min_consistent:.0f}% "
                f"taken for a slip: not even those up to t = {readings.t[shortest - 1]:.6g} s "
                f"(of [{readings.t[0]:.6g}, {readings.t[-1]:.6g}] s) do"
            ) from None
        lo = shortest
    while hi - lo > 1:  # log2(n) localizations
        mid = (lo + hi) // 2
        try:
            best_mid = solve(profile, prefix(readings, mid), noise)
        except NoSolutionError as exc:
            hi, failed[mid] = mid, exc.chi2
        else:
            lo, best = mid, best_mid
    if best is None:
        raise failure
    from scipy.special import chdtri

    found: Localization = best  # the longest prefix that fits

    def quantile_of(loc: Localization, q: float) -> tuple[Candidate, float]:
        """The best candidate and the q quantile of chi2 at its degrees of freedom."""
        c = min(loc.candidates, key=lambda c: c.chi2)
        return c, float(chdtri(c.dof, 1.0 - q)) if c.dof > 0 else math.inf

    def comfortable_at(loc: Localization, q: float = SLIP_QUANTILE) -> bool:
        c, limit = quantile_of(loc, q)
        return c.chi2 <= limit

    def misfit(count: int) -> float:
        """How much more the best chi2 of the first ``count`` readings is than the
        prefix's (0 when they fit; nan when the refusal says no chi2)."""
        if count not in failed:
            try:
                solve(profile, prefix(readings, count), noise)
            except NoSolutionError as exc:
                failed[count] = exc.chi2
            else:
                return 0.0
        chi2 = failed[count]
        return (chi2 if chi2 is not None else math.nan) - min(c.chi2 for c in found.candidates)

    # the readings after the prefix: a slip's misfit is a lasting step (every reading
    # after it misfits as much), an isolated spike's is left out once the next reading
    # has come, and another object's creeps up a reading at a time
    abrupt = False
    if not comfortable_at(best) and comfortable_at(best, SLIP_STEP_QUANTILE):
        abrupt = misfit(lo + 1) > SLIP_STEP_CHI2 and (
            lo + 2 > n or misfit(lo + 2) > 2 * SLIP_STEP_CHI2
        )
    back = lo
    while not comfortable_at(best) and back > max(lo - SLIP_STRADDLE, MIN_PREFIX_READINGS + 1):
        back -= 1
        try:
            shorter = solve(profile, prefix(readings, back), noise)
        except NoSolutionError:
            continue
        if comfortable_at(shorter):
            lo, best = back, shorter
    until = float(readings.t[lo - 1])
    stop = float(readings.t[lo])
    covered = (until - float(readings.t[0])) / span if span > 0 else 0.0
    fit, comfortable = quantile_of(best, SLIP_QUANTILE)
    where = (
        f"only the readings up to t = {until:.6g} s ({100 * covered:.0f}% of "
        f"[{readings.t[0]:.6g}, {readings.t[-1]:.6g}] s) fit"
    )
    if covered < min_consistent:
        raise NoSolutionError(
            f"{failure}; {where}, less than the {100 * min_consistent:.0f}% taken for a slip"
        ) from None
    if fit.chi2 > comfortable and not abrupt:
        raise NoSolutionError(
            f"{failure}; {where}, and only barely (best chi2 {fit.chi2:.4g} above the "
            f"{SLIP_QUANTILE:g} quantile {comfortable:.4g} of {fit.dof} degrees of freedom), as "
            "readings from another object do: before a slip the readings fit well"
        ) from None
    # after a slip the fingers roll on on the same object (elsewhere on it): when the
    # readings after it are as many as a slip must leave before it, and fit nowhere,
    # no single slip explains the misfit (another object's readings can fit for a while)
    after = lo + SLIP_STRADDLE
    least = min_consistent if SLIP_AFTER_FRACTION is None else SLIP_AFTER_FRACTION
    if searched and after < n and float(readings.t[-1] - readings.t[after]) >= least * span:
        try:
            solve(profile, suffix(readings, after), noise)
        except NoSolutionError as exc:
            rest = f"{exc.chi2:.4g}" if exc.chi2 is not None else "no finite chi2"
            raise NoSolutionError(
                f"{failure}; {where}, but the readings after t = {readings.t[after]:.6g} s fit "
                f"nowhere either (best chi2 {rest} with {exc.dof} degrees of freedom): after a "
                "slip the fingers roll on on the same object, so one slip does not explain "
                "the misfit; a finger kept slipping, or the log comes from another object"
            ) from None
        except InsufficientDataError:  # too little to say: no evidence against the slip
            pass
    return dataclasses.replace(
        best,
        consistent_until=until,
        notes=(
            *best.notes,
            (
                f"the readings stop fitting from t = {stop:.6g} s on (a finger slipped or lost "
                f"contact); localized on [{readings.t[0]:.6g}, {until:.6g}] s, {lo} of {n} "
                "readings"
            ),
        ),
    )


def _too_little(
    profile: Profile,
    readings: Readings,
    loc: Localization,
    count: int,
    equivalent: float,
    max_candidates: int,
) -> InsufficientDataError:
    """The refusal, with the roll that would tell the candidates apart
    (:func:`tactloc.localize.advice.next_roll`) in its message and as ``advice``."""
    from tactloc.localize.advice import next_roll

    lengths, _ = readings.rolled(0)
    length = float(abs(lengths[-1]))
    advice = next_roll(profile, loc)
    exc = InsufficientDataError(
        f"the readings carry too little information: finger 0 rolled "
        f"{1000 * length:.3g} mm of the {1000 * profile.perimeter:.4g} mm perimeter, and "
        f"{fitting_candidates(count)} as ambiguous as {equivalent:.0f} distinct "
        f"ones (at least {max_candidates} is too many); {advice.summary()} (`advise` says "
        "more), or lift the `max_candidates` limit to list them all",
        parameters=("max_candidates", "advise"),
    )
    exc.localization = loc
    exc.advice = advice
    return exc
