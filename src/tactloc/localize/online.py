"""The online localizer: samples in, candidates out, after every update.

:class:`Localizer` takes the samples of a hand as they arrive (any finger, any
stream, any batch size) and keeps the candidates current:

1. **insufficient** - until the readings carry enough information, it runs the
   complete search (:func:`~tactloc.localize.run.localize_readings`, the very
   one ``tactloc localize`` runs) each time the fingers have rolled
   :data:`ATTEMPT_GROWTH` times farther than at the last attempt, and stays
   here while the search's own too-little-information rule
   (:func:`~tactloc.localize.run.too_ambiguous`) holds.
2. **unique** / **ambiguous** - after that first solve each candidate is
   *followed* (:mod:`tactloc.localize.tracking`): new readings update its fit
   in O(new readings), a candidate that stops fitting (the localization's own
   0.999 acceptance test over every reading so far, confirmed by a refit) is
   dropped. No search runs again. Continua (arcs, straight edges) cannot be
   followed as points: while one is a candidate, the complete search runs on
   at each :data:`ATTEMPT_GROWTH` of the roll instead.
3. **lost** - nothing fits any more (a slip, lost contact, another object), with
   the instant (:attr:`Localizer.lost_at`) and the reason. Final: a new
   localizer starts over.

:meth:`Localizer.finish` ends the input: the survivors are refined once more by
the localization pipeline itself, seeded where the followers are
(``localize_readings(seeds=...)``), so the final candidates are those of
``tactloc localize`` on the whole log.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections.abc import Iterable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Literal

import numpy as np

from tactloc._types import FloatArray, IntArray
from tactloc.errors import (
    InsufficientDataError,
    LogError,
    NoSolutionError,
    ParameterError,
    ResultError,
)
from tactloc.geometry.profile import DEFAULT_RESOLUTION, Profile
from tactloc.localize.calibration import HandCalibration
from tactloc.localize.free_object import object_omega
from tactloc.localize.noise import FingerPrior, Noise, Priors, resolve_noise, resolve_priors
from tactloc.localize.readings import (
    DESPIKE_WINDOW,
    RATE_MIN_READINGS,
    RATE_WINDOW,
    Readings,
    interpolation_variance,
    readings_at,
    running_median,
    stream_rate,
)
from tactloc.localize.result import (
    Candidate,
    Contact,
    LastReading,
    Localization,
    acceptance_limit,
    ranked,
)
from tactloc.localize.run import (
    DISTINCT_FRACTION,
    MAX_CANDIDATES,
    MIN_CONSISTENT,
    fitting_candidates,
    localize_readings,
    too_ambiguous,
    with_priors,
)
from tactloc.localize.tracking import Follower, Model, Stream, update_all
from tactloc.series import FingerSeries, LogSetup, TactileLog, TimeSeries

__all__ = [
    "ATTEMPT_GROWTH",
    "MIN_ATTEMPT_READINGS",
    "VERIFY_GROWTH",
    "Localizer",
    "Sample",
    "State",
    "samples_of",
]

State = Literal["insufficient", "unique", "ambiguous", "lost"]

#: Before the first solve (and while a continuum is a candidate), the complete
#: search runs again once the fingers have rolled this many times farther than
#: at the last attempt: a handful of searches over a roll, each on more
#: information than the last (the information grows with the roll, not with
#: the number of samples).
ATTEMPT_GROWTH = 1.5
#: After the first solve the complete search runs again (and its candidates
#: replace the followed ones) each time the roll has grown this many times since
#: the last search, and whenever a followed candidate drops out: a minimum that
#: did not fit before may fit now. A few searches over a roll.
VERIFY_GROWTH = 2.0
#: A continuation (``prior``) may start at most this many seconds after the prior
#: localization's last reading (``max_gap``).
MAX_GAP = 1.0
#: Across the gap each finger's u and angle may change by anything between rolling on
#: at their rates at the prior's end and at the continuation's start, plus the larger
#: of those rates times the gap times (this - 1)...
CONTINUITY_SLACK = 1.5
#: ... plus this many sigmas of the reading noise; judged on each of a stream's first
#: this many samples, most of which must agree (a spike on the first is not a reset).
CONTINUITY_SIGMAS = 6.0
CONTINUITY_SAMPLES = 3
#: A follower whose chi2 (linearized) exceeds the acceptance limit is refitted
#: before it is dropped, unless it exceeds it this many times over: the
#: linearization errs by a fraction of a sigma, not by the limit itself.
DROP_FACTOR = 2.0
#: A search's candidate continues an earlier one when every finger's start lies
#: within this many sigmas of it (:meth:`Localizer.digest`).
SAME_CANDIDATE_SIGMAS = 3.0
#: Gauss-Newton iterations of that confirming refit, one per update (so that no update
#: waits for all of them): the follower is kept, unconfirmed, while they run.
CONFIRM_ITERATIONS = 3
#: No search is attempted on fewer finger-0 contact samples than this.
MIN_ATTEMPT_READINGS = 10
#: A continuation realigns its contact streams again, by its best candidate's fitted
#: latency, when the fit left more than this (s) of it to the linear term
#: tau (du/dt - R): that term is a first-order Taylor step on a rate smoothed over
#: RATE_WINDOW (0.2 s), good where the fingers turn steadily, but where a commanded
#: speed steps (a plan taking over) the smoothed rate is wrong for a tenth of a
#: second either side and tau times that error is several sigmas of u (a 20 ms lag
#: on the kidney's first replan: chi2 433 against a limit of 396, 45 of it in the
#: ten readings after the step). Realigned, what is left of tau is at most half of
#: REALIGN_QUANTUM, and that error a tenth of a sigma.
REALIGN_LATENCY = 2e-3
#: Realignments of a continuation at most (each one refits its followers from the
#: prior; each leaves a tenth or less of what the one before left: -2 ms and 26 ms
#: fitted before, 20 and 3.5 ms left, then 0.8 and 3.4, then 0.04 and 0.13 ms).
REALIGN_PASSES = 3
#: A continuation's streams are realigned by whole multiples of this (s): at its end,
#: to the multiple nearest its best candidate's fitted latency (at most
#: REALIGN_FINAL_PASSES times), so that the answer is the same however the samples
#: came (at once, or one by one and realigned at other instants): realigned by
#: latencies 0.07 ms apart, the readings interpolate u at other instants and the
#: answers differed by 1.5e-3 sigma.
REALIGN_QUANTUM = 1e-3
REALIGN_FINAL_PASSES = 6


@dataclass(frozen=True)
class Sample:
    """One sample of one stream of one finger, as a hand's driver delivers it.

    Attributes
    ----------
    t_ns : int
        Timestamp, nanoseconds (any epoch; the same for every stream).
    finger : int
        0 or 1.
    u : float or None
        Contact location on the fingertip, rad (``/finger{i}/contact``); wrapped
        or not (unwrapped here, as the log reader does).
    angle : float or None
        Finger orientation, rad (``/finger{i}/angle``). A sample carries ``u`` or
        ``angle`` (or both, when both were read at ``t_ns``).
    in_contact : bool
        False: the finger has lost contact (``u`` is then ignored).
    """

    t_ns: int
    finger: int
    u: float | None = None
    angle: float | None = None
    in_contact: bool = True


def samples_of(log: TactileLog) -> list[Sample]:
    """Every sample of a log's finger streams in time order (contact, then angle, at a tie),
    with a not-in-contact sample at the start of each loss of contact: a recording
    replayed as a hand would deliver it."""
    items: list[tuple[int, int, int, Sample]] = []
    for i, f in enumerate(log.fingers):
        for t, v in zip(f.u.t_ns.tolist(), f.u.value.tolist(), strict=True):
            items.append((t, 0, i, Sample(t, i, u=v)))
        for t, v in zip(f.angle.t_ns.tolist(), f.angle.value.tolist(), strict=True):
            items.append((t, 1, i, Sample(t, i, angle=v)))
        for a, _ in f.lost:
            items.append((a + 1, 0, i, Sample(a + 1, i, in_contact=False)))
    items.sort(key=lambda x: (x[0], x[1], x[2]))
    return [x[3] for x in items]


class _Series:
    """One growing stream: int64 times and unwrapped float values (capacity doubles)."""

    def __init__(self) -> None:
        self.t = np.empty(64, dtype=np.int64)
        self.v = np.empty(64)
        self.med = np.full(64, np.nan)  # the median-filtered values, once computed
        self.rate = np.full(64, np.nan)  # du/dt at each sample, once computed
        self.n = 0
        self.raw = 0.0  # the last value as given (for unwrapping)
        self.low, self.high = math.inf, -math.inf  # of the values so far

    def add(self, t: int, value: float) -> bool:
        """Append; False (and nothing added) when ``t`` is not after the last time."""
        if self.n and t <= self.t[self.n - 1]:
            return False
        if self.n == self.t.shape[0]:
            self.t = np.concatenate([self.t, np.empty_like(self.t)])
            self.v = np.concatenate([self.v, np.empty_like(self.v)])
            self.med = np.concatenate([self.med, np.full(self.med.shape, np.nan)])
            self.rate = np.concatenate([self.rate, np.full(self.rate.shape, np.nan)])
        unwrapped = value if not self.n else self.v[self.n - 1] + _wrap(value - self.raw)
        self.t[self.n], self.v[self.n] = t, unwrapped
        self.low, self.high = min(self.low, unwrapped), max(self.high, unwrapped)
        self.raw = value
        self.n += 1
        return True

    @property
    def times(self) -> IntArray:
        return self.t[: self.n]

    @property
    def values(self) -> FloatArray:
        return self.v[: self.n]

    def series(self) -> TimeSeries:
        return TimeSeries(self.times.copy(), self.values.copy())

    def rates(self, first: int, last: int, half: int, ref: int) -> tuple[FloatArray, FloatArray]:
        """du/dt (rad/s) at samples ``first`` .. ``last`` (inclusive) and their times (s after
        ``ref``), as :func:`~tactloc.localize.readings.stream_rate` has it inside a
        stream: the straight-line slope over ``2 half + 1`` samples of the values
        median-filtered over :data:`~tactloc.localize.readings.DESPIKE_WINDOW`, divided by
        that of the times. Needs ``half + 2`` samples either side."""
        m = DESPIKE_WINDOW // 2
        lo, hi = first - half - m, last + half + m + 1
        v = self.v[lo:hi]
        idx = np.arange(v.size - 2 * m)[:, None] + np.arange(DESPIKE_WINDOW)
        med = np.sort(v[idx], axis=1)[:, m]  # the median of 5 (samples lo + m ..)
        t = (self.t[lo + m : hi - m] - ref) / 1e9
        j = np.arange(-half, half + 1, dtype=float)
        kern = (j / float(j @ j))[::-1]  # np.convolve flips its kernel
        du = np.convolve(med, kern, mode="valid")
        dk = np.convolve(t, kern, mode="valid")
        times = (self.t[first : last + 1] - ref) / 1e9
        return np.asarray(du / dk), times

    def rate_at(self, j: int, half: int) -> float:
        """:meth:`rates` at sample ``j`` alone, in floats, cached (each sample's rate, and
        each median, is computed once: an update needs the one or two around its reading).
        Needs ``half + 2`` samples either side of ``j``."""
        r = float(self.rate[j])
        if r == r:  # (not NaN: computed)
            return r
        m = DESPIKE_WINDOW // 2
        num = 0.0
        for k in range(-half, half + 1):
            med = float(self.med[j + k])
            if med != med:
                med = sorted(self.v[j + k - m : j + k + m + 1].tolist())[m]
                self.med[j + k] = med
            num += k * med
        base = int(self.t[j])
        den = sum(k * (int(self.t[j + k]) - base) for k in range(-half, half + 1)) / 1e9
        r = num / den
        self.rate[j] = r
        return r

    def at(self, when: int) -> tuple[float, float]:
        """The value at ``when`` (ns; linear interpolation, the end values outside) and its
        variance factor (:func:`~tactloc.localize.readings.interpolation_variance`): one
        instant in floats, as :func:`_interp` has it for many."""
        n = self.n
        j = int(self.t[:n].searchsorted(when))  # the first sample at or after it
        if j < n and int(self.t[j]) == when:
            return float(self.v[j]), 1.0
        if j == 0 or j >= n:
            return float(self.v[min(j, n - 1)]), 1.0
        t0, t1 = int(self.t[j - 1]), int(self.t[j])
        w = (when - t0) / (t1 - t0)
        v0 = float(self.v[j - 1])
        return v0 + w * (float(self.v[j]) - v0), 1.0 - 2.0 * w * (1.0 - w)


def _wrap(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


class Localizer:
    """Localize while the fingers roll: :meth:`update` with samples, read :attr:`state`
    and :attr:`candidates` after each (module docstring).

    Parameters
    ----------
    shape : Profile or Shape
        The object: a :class:`~tactloc.geometry.profile.Profile`, or anything
        with a ``curve`` (a loaded :class:`tactloc.io.shape_file.Shape`), whose
        profile is then computed at ``resolution``.
    setup : LogSetup
        The fingers (radii), whether the object is free, and what the log's
        ``tactloc`` metadata would state (noise, latency, radius sigma);
        :meth:`LogSetup.of` builds one.
    resolution : int
        Grid samples over the perimeter when ``shape`` is not a profile.
    noise_u, noise_angle, radius_sigma, latency_sigma, gain_sigma, calibration,
    calibrated, method, max_candidates, min_consistent
        As for :func:`tactloc.api.localize` (``calibration`` a loaded
        :class:`~tactloc.localize.calibration.HandCalibration`).
    background : bool
        Run the complete searches in a worker process, so that :meth:`update`
        never waits for one (a two-finger search takes about 0.1 s): a later
        update adopts the result, and followers that dropped to one stay
        ``ambiguous`` until it confirms them. Default: in the update that needs
        one (deterministic).

    Raises
    ------
    LogError
        One finger on a free object (it cannot be localized).
    ParameterError
        A prior's width out of range, or a calibration of another hand.
    """

    #: the current search's (or the prior's) localization, its candidates' identities,
    #: the followed candidates with their origin, and id(follower) -> identity
    _loc: Localization | None
    _loc_keys: tuple[int, ...]
    _followers: list[tuple[Follower, Candidate]]
    _keys: dict[int, int]

    def __init__(
        self,
        shape: object,
        setup: LogSetup,
        *,
        resolution: int = DEFAULT_RESOLUTION,
        noise_u: float | None = None,
        noise_angle: float | None = None,
        radius_sigma: float | None = None,
        latency_sigma: float | None = None,
        gain_sigma: float | None = None,
        calibration: HandCalibration | None = None,
        calibrated: bool | None = None,
        method: str = "search",
        max_candidates: int | None = MAX_CANDIDATES,
        min_consistent: float = MIN_CONSISTENT,
        background: bool = False,
        prior: Localization | None = None,
        max_gap: float = MAX_GAP,
        prior_source: str = "the prior localization",
    ) -> None:
        if setup.fingers == 1 and setup.object_free:
            raise LogError(
                "the setup: one finger on a free object cannot be localized: the object's "
                "unknown rotation hides the finger's turning; roll two fingers"
            )
        if isinstance(shape, Profile):
            self.profile = shape
        elif hasattr(shape, "curve"):
            self.profile = Profile(shape.curve, resolution)
        else:
            raise ParameterError(
                f"`shape` must be a Profile or a loaded Shape, not {type(shape).__name__}"
            )
        self.setup = setup
        self.noise = resolve_noise(noise_u, noise_angle, setup.noise_u, setup.noise_angle)
        # a fitted shape's own uncertainty, as in tactloc.api.localize
        self.noise = self.noise.with_outline(float(getattr(shape, "psi_sigma", 0.0) or 0.0))
        self.priors: Priors = resolve_priors(
            radius_sigma,
            latency_sigma,
            setup,
            calibration,
            gain_sigma,
        )
        self.calibrated = setup.angles_calibrated if calibrated is None else bool(calibrated)
        #: a localization this input continues (``--prior``): followed from, never searched
        self.prior = prior
        self.max_gap = max_gap
        self.prior_source = prior_source
        if prior is not None:
            self._check_prior(prior)
            if noise_u is None and noise_angle is None and setup.noise_u is None:
                self.noise = prior.noise  # the earlier log's noise, estimated when unstated
        self.method = method
        self.max_candidates = max_candidates
        self.min_consistent = min_consistent
        self._lag_ns = [round(p.latency * 1e9) for p in self.priors.fingers]
        #: whether the fits use du/dt (a latency is fitted): readings then wait for it
        self._rated = any(p.latency_fitted for p in self.priors.fingers)
        #: the prior's last reading, its contact angles referred to this input's
        #: realignment (:meth:`_realign`)
        self._last: LastReading | None = None
        #: the latencies (s) the last reading's contact angles are realigned by
        self._last_lags = [0.0] * setup.fingers
        if prior is not None:
            self._rated = any("latency" in n for n in self._prior_names())
            self._last = prior.last
            self._last_lags = list(prior.latency) or self._last_lags
        self._reset()
        if prior is not None:
            # realigned from the start by what the prior fitted (its best candidate)
            # (a finger whose latency is not fitted keeps the stated one, exactly)
            fitted = {k.finger: k.latency for k in prior.candidates[0].contacts}
            self._realign(
                [
                    lag if (x := fitted.get(i)) is None else _quantized(x)
                    for i, lag in enumerate(self._lag_ns)
                ]
            )
        #: the realignment a continuation starts from (ns; its end refits from it again)
        self._initial_lags = list(self._lag_ns)
        self.state: State = "insufficient"
        #: instant (s after :attr:`t_ref_ns`) from which nothing fits, when ``lost``
        self.lost_at: float | None = None
        #: why the state is what it is, when it is ``insufficient`` after an attempt or ``lost``
        self.reason: str | None = None
        #: what the user should know (contact lost before the first solve, samples dropped)
        self.notes: list[str] = []
        self.t_ref_ns: int | None = None
        self._ref_fixed = False  # t_ref_ns may still move earlier (until a search uses it)
        self.updates = 0
        self.searches = 0
        self.final = False
        self._next_key = 0
        self._pending: Future[_Outcome | None] | None = None
        self._executor = _worker(self) if background and prior is None else None
        if self._executor is not None:
            self._executor.submit(int)  # start the worker now, not when a search is due
        if prior is not None:
            self._loc = prior
            self._loc_keys = tuple(range(1, len(prior.candidates) + 1))
            self._next_key = len(prior.candidates)
            self.state = _state_of(prior)

    # -- input -------------------------------------------------------------------------------
    def _reset(self) -> None:
        f = self.setup.fingers
        self._u = [_Series() for _ in range(f)]
        self._angle = [_Series() for _ in range(f)]
        self._next_attempt = 0.0
        self._loc = None
        self._followers = []
        self._keys = {}
        self._loc_keys = ()
        self._stream: Stream | None = None
        self._read = 0  # finger-0 contact samples made into readings
        self._cached: tuple[int, Localization] | None = None
        self._dropped_samples = 0
        self._anchoring: Follower | None = None  # the follower being re-anchored, a step an update
        self._confirming: dict[Follower, int] = {}  # follower: confirming steps taken so far
        self._verify = False  # a follower dropped: the complete search is to confirm the rest
        self._unconfirmed = False  # ... and has not yet
        self._halves: list[int | None] = [None] * f

    def update(self, samples: Iterable[Sample]) -> State:
        """Take new samples (any finger, any stream, any number); returns the new :attr:`state`.

        Samples of a stream older than its last one are dropped (counted in
        :attr:`notes` at :meth:`finish`). Once ``lost`` or finished, samples are
        ignored.

        Raises
        ------
        ParameterError
            A sample of a finger the setup does not have, or with neither ``u``
            nor ``angle`` while in contact.
        LogError
            With a ``prior``, at the first readings: they do not continue it (a
            gap longer than ``max_gap``, or u or an angle that jumped across it).
        """
        if self.final or self.state == "lost":
            return self.state
        self.updates += 1
        lost_at: int | None = None
        lost_finger = 0
        for smp in samples:
            i = smp.finger
            if not 0 <= i < self.setup.fingers:
                raise ParameterError(
                    f"a sample of finger {i!r}: the setup has {self.setup.fingers} finger(s)"
                )
            if not smp.in_contact:
                lost_at, lost_finger = smp.t_ns, i
                if self.state == "insufficient":
                    self._restart(smp)
                    lost_at = None
                    continue
                break
            if smp.u is None and smp.angle is None:
                raise ParameterError(
                    f"a sample of finger {i} at {smp.t_ns} ns carries neither `u` nor `angle`"
                )
            if self.t_ref_ns is None or (not self._ref_fixed and smp.t_ns < self.t_ref_ns):
                # the smallest timestamp on the finger streams, as a log's (fixed once the
                # first search has used it: streams may deliver their first samples late)
                self.t_ref_ns = int(smp.t_ns)
            if smp.u is not None and not self._u[i].add(int(smp.t_ns) - self._lag_ns[i], smp.u):
                self._dropped_samples += 1
            if smp.angle is not None and not self._angle[i].add(int(smp.t_ns), smp.angle):
                self._dropped_samples += 1
        if lost_at is not None:
            t = (lost_at - self._ref()) / 1e9
            self._lose(t, f"finger {lost_finger} lost contact at t = {t:.6g} s")
            return self.state
        self._collect()
        if self._followers and self._stream is not None:
            self._follow()
        if self.lost:
            return self.state
        if self._verify and self._pending is None:
            self._verify = False
            self._attempt(force=True)
        else:
            self._attempt()
        return self.state

    @property
    def lost(self) -> bool:
        """Whether the state is ``lost`` (final until a new localizer starts over)."""
        return self.state == "lost"

    def _ref(self) -> int:
        return self.t_ref_ns if self.t_ref_ns is not None else 0

    def _restart(self, smp: Sample) -> None:
        """Contact lost before the first solve: start over after it (rolling relates readings
        only within one in-contact span)."""
        if self._u[0].n or any(s.n for s in self._u):
            t = (smp.t_ns - self._ref()) / 1e9
            self.notes.append(
                f"finger {smp.finger} lost contact at t = {t:.6g} s before the candidates were "
                "found; the readings before it were set aside"
            )
        self._reset()
        self._pending = None  # a search still running was on the readings set aside

    def _lose(self, t: float, reason: str) -> None:
        self.state = "lost"
        self.lost_at = t
        self.reason = reason
        self._followers = []

    # -- searching ---------------------------------------------------------------------------
    def _rolled(self) -> float:
        """Contact arc length rolled so far, summed over the fingers (m)."""
        return sum(
            r * (s.high - s.low) if s.n > 1 else 0.0
            for r, s in zip(self.setup.radii, self._u, strict=True)
        )

    def log(self) -> TactileLog:
        """The samples so far (since the last loss of contact before the first solve) as a
        log, contact streams realigned by the latency priors' means."""
        self._ref_fixed = True
        fingers = tuple(
            FingerSeries(u=self._u[i].series(), angle=self._angle[i].series())
            for i in range(self.setup.fingers)
        )
        return TactileLog(self.setup, fingers, source="<online>", reference_ns=self.t_ref_ns)

    def _ready(self) -> bool:
        return all(s.n >= 2 for s in (*self._u, *self._angle)) and (
            self._u[0].n >= MIN_ATTEMPT_READINGS
        )

    def _readings(self) -> Readings:
        return readings_at(self.log())

    def readings(self) -> Readings:
        """The readings of the input so far, as ``localize`` forms them from a whole log
        (:func:`~tactloc.localize.readings.readings_at`).

        Raises
        ------
        LogError
            When the streams do not overlap yet.
        """
        return self._readings()

    # -- a continuation (``prior``) -----------------------------------------------------------
    def _prior_names(self) -> tuple[str, ...]:
        assert self.prior is not None
        fitted = self.prior.candidates[0].fitted
        return fitted.names if fitted is not None else ()

    def _check_prior(self, prior: Localization) -> None:
        """What a prior localization must be for this input to continue it."""
        src, setup = self.prior_source, self.setup

        def refuse(what: str) -> ResultError:
            return ResultError(f"{src}: {what}; localize without `prior`", parameters=("prior",))

        if prior.fingers != setup.fingers or prior.object_free != setup.object_free:
            raise refuse(
                f"it localized {prior.fingers} finger(s) on a "
                f"{'free' if prior.object_free else 'stationary'} object, this log has "
                f"{setup.fingers} on a {'free' if setup.object_free else 'stationary'} one"
            )
        radii = [k.radius for k in prior.candidates[0].contacts]
        if any(abs(a - b) > 1e-9 * b for a, b in zip(radii, setup.radii, strict=True)):
            raise refuse(f"its fingers' radii {radii} m are not this log's {list(setup.radii)}")
        if prior.consistent_until is not None:
            raise refuse(
                f"its readings stopped fitting at t = {prior.consistent_until:.6g} s (a slip): "
                "where the fingers were at its end is not known"
            )
        if prior.last is None or any(c.fitted is None for c in prior.candidates):
            raise refuse(
                "it lacks the last reading or the fitted parameters a continuation starts "
                "from (written by an earlier tactloc, or a continuum among its candidates)"
            )
        if len({c.fitted.names for c in prior.candidates if c.fitted is not None}) != 1:
            raise refuse("its candidates were fitted with different parameters")

    def _realign(self, lags_ns: list[int]) -> None:
        """A continuation's contact streams realigned by ``lags_ns`` (per finger): the
        samples held move, the latency priors' means follow (the fits' latency is what is
        left after them, and the results add them back), and the prior's last reading is
        referred to the new realignment (u at t_K + L' = u at t_K + L + (L' - L) du/dt)."""
        assert self._last is not None
        for i, lag in enumerate(lags_ns):
            self._u[i].t[: self._u[i].n] -= lag - self._lag_ns[i]
            self._lag_ns[i] = lag
        lags = [lag / 1e9 for lag in self._lag_ns]
        last = self._last
        self._last = dataclasses.replace(
            last,
            u=tuple(
                u + (new - old) * rate
                for u, rate, new, old in zip(
                    last.u, last.u_rate, lags, self._last_lags, strict=True
                )
            ),
        )
        self._last_lags = lags
        self.priors = dataclasses.replace(
            self.priors,
            fingers=tuple(
                dataclasses.replace(p, latency=lag)
                for p, lag in zip(self.priors.fingers, lags, strict=True)
            ),
        )

    def _realignment(self, followers: list[Follower], final: bool = False) -> list[int] | None:
        """The realignment (ns, per finger: the multiple of :data:`REALIGN_QUANTUM`
        nearest the best of ``followers``' fitted latency) the streams are to move to,
        when it is not the current one and the fit left more than
        :data:`REALIGN_LATENCY` of the latency to the linear term (or any, ``final``);
        else None."""
        if not followers or not self._rated:
            return None
        best = min(followers, key=lambda f: f.chi2)
        left = [best.calibration(i)[2] for i in range(self.setup.fingers)]
        if not final and max(abs(x or 0.0) for x in left) <= REALIGN_LATENCY:
            return None
        lags = [
            lag if x is None else _quantized(lag / 1e9 + x)  # (not fitted: as stated)
            for lag, x in zip(self._lag_ns, left, strict=True)
        ]
        return lags if lags != self._lag_ns else None

    def _continue(self) -> None:
        """The first readings of a continuation: check it continues the prior (gap, the
        encoders' continuity), then follow the prior's candidates from there."""
        assert self.prior is not None
        assert self._last is not None
        last = self._last
        # the gap on the recorded clock (the contact streams are held realigned)
        t_first = min(
            *(int(s.times[0]) + lag for s, lag in zip(self._u, self._lag_ns, strict=True)),
            *(int(s.times[0]) for s in self._angle),
        )
        gap = (t_first - last.t_ns) / 1e9
        src = self.prior_source
        if not 0.0 <= gap <= self.max_gap:
            raise LogError(
                f"this log starts {gap:.6g} s after {src} ended (at most `max_gap` = "
                f"{self.max_gap:g} s, and not before it): it does not continue it",
                parameters=("max_gap",),
            )
        su, sa = self.noise.floored
        for i in range(self.setup.fingers):
            for name, series, value, rate, sd in (
                ("contact angle u", self._u[i], last.u[i], last.u_rate[i], su),
                ("finger angle", self._angle[i], last.angle[i], last.angle_rate[i], sa),
            ):
                # the same angle on the earlier log's scale: the turn count nearest the roll
                first = float(series.values[0])
                span = (int(series.times[0]) - last.t_ns) / 1e9
                turns = round((value + rate * span - first) / (2.0 * math.pi))
                series.v[: series.n] += 2.0 * math.pi * turns
                later = _early_rate(series)
                # each of the first samples against the earlier end rolled on by its own gap
                # (a contact stream realigned by another latency than the earlier log's
                # may start a little before that reading); most of them must agree, so
                # that one wild first sample is not taken for a reset encoder
                checked = min(CONTINUITY_SAMPLES, series.n)
                judged = []
                for k in range(checked):
                    gap_k = (int(series.times[k]) - last.t_ns) / 1e9
                    change = float(series.values[k]) - value
                    # between rolling on at the earlier end's rate and at the later start's
                    # (the speed may change in the gap: a plan taking over, reversing it)
                    lo, hi = sorted((rate * gap_k, later * gap_k))
                    allowed = (CONTINUITY_SLACK - 1.0) * max(abs(rate), abs(later)) * abs(gap_k)
                    allowed += CONTINUITY_SIGMAS * math.sqrt(2.0) * sd
                    off = max(lo - change, change - hi, 0.0)
                    judged.append((off <= allowed, change, gap_k, lo, hi, allowed))
                if 2 * sum(j[0] for j in judged) < checked:
                    _, change, gap_k, lo, hi, allowed = judged[0]
                    raise LogError(
                        f"finger {i}'s {name} changed by {change:+.4g} rad across the gap of "
                        f"{gap_k:.4g} s, where its rates ({rate:+.4g} rad/s at the end of {src}, "
                        f"{later:+.4g} after) allow {lo:+.4g} to {hi:+.4g} +- {allowed:.2g}: "
                        f"the encoders were reset, or this log does not continue {src}"
                    )
        readings = self._readings()
        made = self._from_prior(
            readings, list(zip(self._loc_keys, self.prior.candidates, strict=True))
        )
        made, readings = self._settled(made, readings, REALIGN_PASSES)
        followers = []
        for k, f, c in made:
            if f.fits():
                followers.append((f, c))
                self._keys[id(f)] = k
        t0 = self._u[0].times
        self._read = int(
            np.searchsorted(t0, self._ref() + round(float(readings.t[-1]) * 1e9), "right")
        )
        self._followers = followers
        self._cached = None
        if not followers:
            self._lose(
                float(readings.t[0]),
                f"none of the {len(self.prior.candidates)} candidates of {src} fits this log's "
                f"readings with its own{_misfit(made)}: a finger slipped or lost contact between "
                "the logs, they are not of one roll, or the sensors depart from the model more "
                "than its priors allow (a contact stream's lag, spikes, correlated noise)",
            )
            return
        self.state = "unique" if len(followers) == 1 else "ambiguous"

    def _settled(
        self,
        made: list[tuple[int, Follower, Candidate]],
        readings: Readings,
        passes: int,
        final: bool = False,
    ) -> tuple[list[tuple[int, Follower, Candidate]], Readings]:
        """The followers ``made`` (on ``readings``) after realigning the contact streams by
        their fitted latency (:meth:`_realignment`) at most ``passes`` times; a
        realignment that fits worse than the one before (its best follower's
        :attr:`~tactloc.localize.tracking.Follower.excess` higher) is taken back and
        ends it: a latency fitted within its noise (a few ms) is no reason to move the
        readings, and moved, a spike interpolated into two readings may hide below the
        spike threshold in one of them."""
        score = min((f.excess for _, f, _ in made), default=math.inf)
        for _ in range(passes):
            lags = self._realignment([f for _, f, _ in made], final)
            if lags is None:
                break
            before = (list(self._lag_ns), self._stream)
            self._realign(lags)
            trial_readings = self._readings()
            trial = self._from_prior(trial_readings, [(k, c) for k, _, c in made])
            new = min((f.excess for _, f, _ in trial), default=math.inf)
            if new > score:
                self._realign(before[0])
                self._stream = before[1]
                break
            made, readings, score = trial, trial_readings, new
        return made, readings

    def _from_prior(
        self, readings: Readings, which: list[tuple[int, Candidate]]
    ) -> list[tuple[int, Follower, Candidate]]:
        """Followers of the prior's candidates ``which`` (identity, candidate) on ``readings``
        (the continuation's, from its first instant), each fitted on all of them; the
        stream they follow becomes the localizer's."""
        assert self._last is not None
        names = self._prior_names()
        pr = tuple(
            FingerPrior(
                sigma=1.0 if f"eps{i}" in names else 0.0,
                latency_sigma=1.0 if f"latency{i}" in names else 0.0,
                latency=self.priors.fingers[i].latency,
                gain_sigma=1.0 if f"gamma{i}" in names else 0.0,
            )
            for i in range(self.setup.fingers)
        )
        calibrated = not any(n.startswith("offset") for n in names)
        model = Model.of(readings.radii, self.setup.object_free, calibrated, pr, self.noise)
        stream = Stream.of(readings, max(256, 2 * readings.count))
        self._stream = stream
        return [
            (k, Follower.continued(self.profile, model, c, self._last, stream), c) for k, c in which
        ]

    def _attempt(self, force: bool = False) -> None:
        """The complete search, when the roll has grown enough since the last one (by
        :data:`ATTEMPT_GROWTH` before the first solve, :data:`VERIFY_GROWTH` after), or
        when ``force``d (a follower dropped); its candidates replace the followed ones.

        In the background (``background=True``) the search runs on a worker thread
        on a snapshot of the readings, and a later update adopts its result."""
        if self.prior is not None:
            if self._stream is None and self._ready():
                self._continue()
            return  # a continuation is followed from its prior, never searched
        if self._pending is not None or not self._ready():
            return
        rolled = self._rolled()
        if not force and rolled < self._next_attempt:
            return
        unit = DISTINCT_FRACTION * self.profile.perimeter
        growth = VERIFY_GROWTH if self._followers else ATTEMPT_GROWTH
        self._next_attempt = max(rolled * growth, rolled + unit)
        log = self.log()
        if self._executor is not None:
            self.searches += 1
            self._pending = self._executor.submit(_search_in_worker, log)
            return
        outcome = _search(self._settings(), log)
        if outcome is not None:
            self.searches += 1
            self._adopt(outcome)

    def _collect(self, wait: bool = False) -> None:
        """Adopt the background search's result when it is done (``wait``: wait for it)."""
        if self._pending is None:
            return
        future = self._pending
        if not wait and not future.done():
            return
        self._pending = None
        outcome = future.result()
        if outcome is not None:
            self._adopt(outcome)

    def _settings(self) -> _Settings:
        return _Settings(
            self.profile, self.noise, self.setup.object_free, self.method, self.calibrated,
            self.min_consistent, self.priors.fingers, self.max_candidates,
        )  # fmt: skip

    def _adopt(self, outcome: _Outcome) -> None:
        """Make a search's outcome the current state: its candidates followed from here on
        (the readings since its snapshot are taken by the next :meth:`_follow`)."""
        readings = outcome.readings
        if isinstance(outcome.result, NoSolutionError):
            self._lose(float(readings.t[-1]), str(outcome.result))
            return
        loc = outcome.result
        self._identify(loc, outcome.followers)
        self._followers = []
        self._stream = None
        self._unconfirmed = False
        self._cached = None
        self._loc = loc
        if loc.consistent_until is not None:
            self._lose(loc.consistent_until, loc.notes[-1])
            return
        if outcome.many is not None:
            self.state = "insufficient"
            self.reason = (
                f"{fitting_candidates(outcome.many[0])} as ambiguous as "
                f"{outcome.many[1]:.0f} distinct ones (at least {self.max_candidates} is too "
                "many): roll farther"
            )
            return
        self.reason = None
        if outcome.followers is not None and outcome.stream is not None:
            self._stream = outcome.stream
            self._followers = outcome.followers
            t0 = self._u[0].times
            last = self._ref() + round(float(readings.t[-1]) * 1e9)
            self._read = int(np.searchsorted(t0, last, "right"))
        self.state = _state_of(loc)

    def _identify(
        self, loc: Localization, followers: list[tuple[Follower, Candidate]] | None
    ) -> None:
        """Give a search's candidates identities: the one of the candidate they continue
        (every start within :data:`SAME_CANDIDATE_SIGMAS` sigma, at least a distinct
        unit, of the same fingers' starts), else a new one."""
        old = [(k, c.contacts) for k, c in self._identities()]
        unit = DISTINCT_FRACTION * self.profile.perimeter
        keys = []
        for c in loc.candidates:
            match = None
            for k, contacts in old:
                near = all(
                    abs(_cyclic(a.s_start - b.s_start, self.profile.perimeter))
                    <= max(SAME_CANDIDATE_SIGMAS * max(a.sigma_s, b.sigma_s), unit)
                    for a, b in zip(c.contacts, contacts, strict=True)
                )
                if near and k not in keys:
                    match = k
                    break
            if match is None:
                self._next_key += 1
                match = self._next_key
            keys.append(match)
        self._loc_keys = tuple(keys)
        self._keys = {}
        for (f, _), k in zip(followers or [], keys, strict=False):
            self._keys[id(f)] = k

    def _identities(self) -> list[tuple[int, Candidate]]:
        """(identity, candidate) of the current candidates, as last reported."""
        if self._followers:
            return [(self._keys.get(id(f), -1), c) for f, c in self._followers]
        if self._loc is not None:
            return list(zip(self._loc_keys, self._loc.candidates, strict=False))
        return []

    def digest(self) -> tuple[State, tuple[int, ...], tuple[float, ...]]:
        """What changes when the candidate set does, cheaply (no candidates built): the
        state, the candidates' identities in rank order, and each one's largest sigma_s
        (m). An identity stays with a candidate across updates and searches."""
        if self.state == "lost":
            return self.state, (), ()
        if self._followers and self._stream is not None:
            stream = self._stream
            order = sorted(self._followers, key=lambda fc: (not fc[1].feasible, fc[0].chi2))
            sig = tuple(float(np.sqrt(np.max(np.diag(f.end_covariance(stream))))) for f, _ in order)
            return self.state, tuple(self._keys.get(id(f), -1) for f, _ in order), sig
        if self._loc is None:
            return self.state, (), ()
        sig = tuple(max(k.sigma_s for k in c.contacts) for c in self._loc.candidates)
        return self.state, self._loc_keys, sig

    def _rate_half(self, i: int) -> int:
        """Half the rate window, in samples, of finger i's contact stream (as the whole
        log's :func:`~tactloc.localize.readings.stream_rate` has it)."""
        half = self._halves[i]
        if half is None:
            t = self._u[i].times
            dt = float(np.median(np.diff(t))) / 1e9
            n = round(RATE_WINDOW / dt) if dt > 0 else RATE_MIN_READINGS
            half = self._halves[i] = max(n | 1, RATE_MIN_READINGS) // 2
        return half

    def _horizon(self) -> int:
        """The latest instant (ns) every stream covers; when latencies are fitted, the
        contact rates must be known there too (:data:`RATE_WINDOW` / 2 later)."""
        ends = [int(s.times[-1]) for s in self._angle]
        for i, s in enumerate(self._u):
            if self._rated:
                k = s.n - 1 - self._rate_half(i) - DESPIKE_WINDOW // 2
                ends.append(int(s.times[k]) if k >= 0 else -(2**62))
            else:
                ends.append(int(s.times[-1]))
        return min(ends)

    def _new_readings(self) -> int:
        """Make the finger-0 contact samples that every stream now covers into readings;
        returns how many."""
        assert self._stream is not None
        t0 = self._u[0].times
        end = int(np.searchsorted(t0, self._horizon(), "right"))
        if end <= self._read:
            return 0
        ref = self._ref()
        at_ns = t0[self._read : end]
        self._read = end
        if at_ns.size == 1 and self._new_reading(int(at_ns[0]), ref):
            return 1
        t = (at_ns - ref) / 1e9
        f = self.setup.fingers
        u, angle, rate = np.empty((f, t.size)), np.empty((f, t.size)), np.zeros((f, t.size))
        qu, qa = np.empty((f, t.size)), np.empty((f, t.size))
        for i in range(f):
            u[i], qu[i] = _interp(self._u[i], at_ns, ref)
            angle[i], qa[i] = _interp(self._angle[i], at_ns, ref)
            if self._rated:
                times = self._u[i].times
                edge = self._rate_half(i) + DESPIKE_WINDOW // 2  # samples the window needs
                a = max(int(np.searchsorted(times, int(at_ns[0]), "right")) - 1, edge)
                b = min(int(np.searchsorted(times, int(at_ns[-1]), "left")), self._u[i].n - 1)
                if a <= b <= self._u[i].n - 1 - edge:
                    r, tr = self._u[i].rates(a, b, self._rate_half(i), ref)
                else:  # too few samples yet for the window inside: the stream's ends' rule
                    tr = (times - ref) / 1e9
                    r = stream_rate(tr, self._u[i].values)
                rate[i] = np.interp(t, tr, r)
        self._stream.append(t, u, angle, rate, qu, qa)
        return int(t.size)

    def _new_reading(self, at: int, ref: int) -> bool:
        """:meth:`_new_readings` for one instant ``at`` (ns), in floats (an update's usual
        case): False, and nothing appended, when a contact stream's rate window does not
        fit inside it yet (the whole stream's rule is then needed)."""
        assert self._stream is not None
        f = self.setup.fingers
        u, angle, rate, qu, qa = ([0.0] * f for _ in range(5))
        for i in range(f):
            u[i], qu[i] = self._u[i].at(at)
            angle[i], qa[i] = self._angle[i].at(at)
            if self._rated:
                series, half = self._u[i], self._rate_half(i)
                times = series.times
                edge = half + DESPIKE_WINDOW // 2
                a = max(int(times.searchsorted(at, "right")) - 1, edge)
                b = min(int(times.searchsorted(at, "left")), series.n - 1)
                if not a <= b <= series.n - 1 - edge or b - a > 1:
                    return False
                ra = series.rate_at(a, half)
                ta = int(times[a])
                if b == a or at <= ta:
                    rate[i] = ra
                else:
                    tb = int(times[b])
                    rb = series.rate_at(b, half)
                    rate[i] = rb if at >= tb else ra + (at - ta) / (tb - ta) * (rb - ra)
        col = np.array([u, angle, rate, qu, qa])[:, :, None]  # (5, F, 1)
        self._stream.append(np.array([(at - ref) / 1e9]), col[0], col[1], col[2], col[3], col[4])
        return True

    def _follow(self) -> None:
        assert self._stream is not None
        stream = self._stream
        start = stream.count
        if not self._new_readings():
            return
        self._cached = None
        update_all([f for f, _ in self._followers], self.profile, stream, start)
        kept = []
        anchoring = self._anchoring
        if anchoring is not None and all(f is not anchoring for f, _ in self._followers):
            anchoring = None  # dropped, or replaced by a search's followers
        if anchoring is None:
            due = [f for f, _ in self._followers if f.due(stream.count)]
            anchoring = due[0] if due else None
        if anchoring is not None:
            # one re-anchoring at a time, one step of it per update: the followers take
            # turns, and no update waits for a whole refit
            self._anchoring = None if anchoring.refit(self.profile, stream, 1) else anchoring
        confirming: dict[Follower, int] = {}
        for f, c in self._followers:
            if not f.fits() and f.excess <= DROP_FACTOR:
                # near the limit: confirm on the nonlinear fit (a few steps, one per
                # update: the linearization errs by a fraction of a sigma); the
                # re-anchoring's step of this update counts as one
                steps = self._confirming.get(f, 0) + 1
                settled = False if f is anchoring else f.refit(self.profile, stream, 1)
                if not f.fits() and not settled and steps < CONFIRM_ITERATIONS:
                    confirming[f] = steps
                    kept.append((f, c))  # not dropped before its confirmation ends
                    continue
            if f.fits():
                kept.append((f, c))
        self._confirming = confirming
        if len(kept) < len(self._followers):
            # the picture changed: a minimum the first search did not list may fit now
            # (two fingers: minima migrate along the valley as information grows), so
            # the complete search confirms the survivors before they are reported
            self._verify = True
        self._followers = kept
        self._unconfirmed = self._unconfirmed or self._verify
        if kept:
            # one left by elimination is unique only once the search has confirmed it
            alone = len(kept) == 1 and not self._unconfirmed
            self.state = "unique" if alone else "ambiguous"

    # -- output ------------------------------------------------------------------------------
    @property
    def localization(self) -> Localization | None:
        """The current localization (None before the first search); ``candidates`` as
        ``localize`` gives them, current after every update."""
        if self._loc is None:
            return None
        if not self._followers or self._stream is None:
            return self._loc
        stamp = self._stream.count
        if self._cached is None or self._cached[0] != stamp:
            self._cached = (stamp, self._current())
        return self._cached[1]

    @property
    def candidates(self) -> tuple[Candidate, ...]:
        """The current candidates, best first (empty before the first search or once lost)."""
        loc = self.localization
        if loc is None or self.state == "lost":
            return ()
        return loc.candidates

    @property
    def t(self) -> float | None:
        """The last instant the candidates account for, s after :attr:`t_ref_ns`."""
        if self._stream is not None and self._followers:
            return float(self._stream.t[self._stream.count - 1])
        return self._loc.t_end if self._loc is not None else None

    def _current(self) -> Localization:
        assert self._stream is not None
        assert self._loc is not None
        stream = self._stream
        cands = [self._candidate(f, c) for f, c in self._followers]
        t, u, angle, rate = stream.view()
        qu, qa = stream.factors()
        readings = Readings(
            self._ref(), t, u, angle, self.setup.radii, False, rate=rate, u_variance=qu,
            angle_variance=qa,
        )  # fmt: skip
        loc = ranked(
            readings,
            self._loc.noise,
            self._loc.method,
            cands,
            self.setup.fingers,
            self.setup.object_free,
            self.profile.perimeter,
        )
        loc = with_priors(loc, self.priors.fingers, self.setup.fingers)
        return dataclasses.replace(
            loc,
            radius_sigma_source=self.priors.radius_source,
            latency_source=self.priors.latency_source if loc.latency_sigma else "none",
            gain_source=self.priors.gain_source if loc.gain_sigma else "none",
            # the notes of the search the candidates come from (a prior's are its log's)
            notes=(*(() if self.prior is not None else self._loc.notes), *loc.notes),
        )

    def _candidate(self, f: Follower, origin: Candidate) -> Candidate:
        assert self._stream is not None
        stream = self._stream
        end = f.current(stream)
        start = f.x[: self.setup.fingers]
        cov = f.end_covariance(stream)
        ends = self.profile.point(np.r_[start, end])
        contacts = []
        nf = self.setup.fingers
        for i, r in enumerate(self.setup.radii):
            rad, rad_sd, lat, lat_sd, gain, gain_sd = f.calibration(i)
            contacts.append(
                Contact(
                    finger=i,
                    radius=r,
                    s_start=float(self.profile.wrap(start[i])),
                    s_end=float(self.profile.wrap(end[i])),
                    sigma_s=math.sqrt(max(float(cov[i, i]), 0.0) + (r * self._loc_noise().u) ** 2),
                    point_start=(float(ends[i, 0]), float(ends[i, 1])),
                    point_end=(float(ends[nf + i, 0]), float(ends[nf + i, 1])),
                    radius_fitted=r * (1.0 + rad) if rad is not None else None,
                    radius_sigma=r * rad_sd if rad_sd is not None else None,
                    latency=lat,
                    latency_sigma=lat_sd,
                    u_gain=gain,
                    u_gain_sigma=gain_sd,
                )
            )
        omega, se = origin.object_angular_velocity, origin.object_angular_velocity_stderr
        if self.setup.object_free:
            t, u, angle, rate = stream.view()
            tail = max(0, int(np.searchsorted(t, t[-1] - 1.0)) - 1)
            t, u, angle, rate = stream.view(tail)
            qu, qa = stream.factors(tail)
            sub = Readings(
                0, t, u, angle, self.setup.radii, False, rate=rate, u_variance=qu,
                angle_variance=qa,
            )  # fmt: skip
            omega, se = object_omega(self.profile, sub, f.paths(f.x, u, rate)[0], 0)
        dt = float(np.median(np.diff(stream.t[: stream.count]))) if stream.count > 1 else 0.0
        rho = (f.inflation - 1.0) / (f.inflation + 1.0)
        return dataclasses.replace(
            origin,
            residual=f.residual,
            chi2=f.chi2,
            dof=f.dof,
            contacts=tuple(contacts),
            covariance=(
                ((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1])))
                if nf == 2
                else None
            ),
            object_angular_velocity=omega,
            object_angular_velocity_stderr=se,
            outliers=tuple(float(stream.t[k]) for k in f.dropped),
            noise_correlation_time=float(-dt / math.log(rho)) if 0 < rho < 1 else 0.0,
            overlaps=(),
            fitted=f.fitted(stream),
        )

    def _loc_noise(self) -> Noise:
        return self._loc.noise if self._loc is not None else self.noise

    # -- the end -----------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the background worker (if any) without finishing: :meth:`finish` does it
        too. A localizer is also a context manager that closes on exit."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None
            self._pending = None

    def __enter__(self) -> Localizer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def finish(self) -> Localization | None:
        """End of input: the final localization, as ``tactloc localize`` gives it on the
        whole log (None when there was never enough to search, or when ``lost`` before any
        candidate was found).

        Followed candidates are refined once more by the pipeline itself, seeded
        where they are (no search); before the first solve, the complete search
        runs on everything received. Sets :attr:`state` for the last time; a
        refusal (too little information, no fit) leaves the state and
        :attr:`reason` saying so instead of raising.
        """
        if self.final:
            return self.localization
        self._collect(wait=True)
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None  # what is left runs here
        self.final = True
        if self._dropped_samples:
            self.notes.append(
                f"{self._dropped_samples} samples were not after their stream's last one and "
                "were dropped"
            )
        if self.state == "lost":
            return self._loc
        if self.prior is not None:
            self._finish_continuation()
            return self._loc
        if self._followers and self._stream is not None:
            self._new_readings()
            stream = self._stream
            seeds = np.array(
                [f.current(stream) + np.array(self.setup.radii) * stream.u[:, stream.count - 1]
                 for f, _ in self._followers]
            )  # fmt: skip
            self._consolidate(seeds)
            return self._loc
        self._attempt(force=True)
        if self.state == "insufficient" and self.reason is None:
            counts = ", ".join(
                f"finger {i}: {u.n} contact and {a.n} angle"
                for i, (u, a) in enumerate(zip(self._u, self._angle, strict=True))
            )
            self.reason = (
                f"the input ended before a localization could be tried: {counts} samples "
                f"since the last loss of contact (a search needs at least "
                f"{MIN_ATTEMPT_READINGS} finger-0 contact samples and two of every stream, "
                "overlapping in time)"
            )
        return self._loc

    def _finish_continuation(self) -> None:
        """A continuation's end: every follower refitted on all its readings (the
        whole input's, as ``localize`` forms them) with the prior's information."""
        if self._stream is None:
            if not self._ready():
                return  # no readings: the prior's candidates stand
            self._continue()
            if self.lost:
                return
        # refitted from the prior on every reading, realigned from where the continuation
        # started: the same computation whether the samples came at once or one by one
        # (the realignments on the way depend on when they were judged)
        self._realign(self._initial_lags)
        readings = self._readings()
        made = self._from_prior(
            readings, [(self._keys.get(id(f), -1), c) for f, c in self._followers]
        )
        made, readings = self._settled(made, readings, REALIGN_FINAL_PASSES, final=True)
        # a spike on the last readings (left out by every follower) ends them before it:
        # the contacts are reported where the last reading that counts has them, not
        # where a wild u would put them (its u is what the fits roll the contact by)
        stream = self._stream
        assert stream is not None  # (set by _from_prior)
        end = stream.count
        while made and end > 1 and all(end - 1 in f.dropped for _, f, _ in made):
            end -= 1
        note: tuple[str, ...] = ()
        if end < stream.count:
            text = (
                f"the last {stream.count - end} reading(s) (from t = {float(stream.t[end]):.6g} "
                "s) look like spikes and were left out: the contacts are given at the one "
                "before; the next readings will tell a spike from a slip"
            )
            note = (text,)
            stream.count = end
            for _, f, _ in made:
                f.dropped = [k for k in f.dropped if k < end]
                f.refit(self.profile, stream)
        kept = []
        for k, f, c in made:
            if f.fits():
                kept.append((f, c))
                self._keys[id(f)] = k
        if not kept:
            self._lose(
                float(readings.t[-1]),
                f"none of the candidates of {self.prior_source} fits all of this log's "
                f"readings with its own{_misfit(made)}: a finger slipped or lost contact, they "
                "are not of one roll, or the sensors depart from the model more than its "
                "priors allow (a contact stream's lag, spikes, correlated noise)",
            )
            return
        self._followers = kept
        self._cached = None
        self._loc = self._current()
        self._loc = dataclasses.replace(self._loc, notes=(*self._loc.notes, *note))
        self._loc_keys = tuple(self._keys.get(id(f), -1) for f, _ in kept)
        self._followers = []
        self.state = _state_of(self._loc)

    def _consolidate(self, seeds: FloatArray) -> None:
        # the readings localize uses: seeds are s + r u at the stream's last reading, which
        # is the log's last finger-0 contact sample every stream covers - the same instant
        readings = self._readings()
        try:
            loc = localize_readings(
                self.profile,
                readings,
                self.noise,
                object_free=self.setup.object_free,
                method=self.method,
                calibrated=self.calibrated,
                max_candidates=self.max_candidates,
                min_consistent=self.min_consistent,
                priors=self.priors.fingers,
                seeds=seeds,
            )
        except InsufficientDataError as exc:
            self.state = "insufficient"
            self.reason = str(exc)
            if isinstance(exc.localization, Localization):
                self._loc = exc.localization
            self._followers = []
            return
        except NoSolutionError as exc:
            self._lose(float(readings.t[-1]), str(exc))
            return
        self._identify(loc, None)
        self._followers = []
        self._loc = dataclasses.replace(
            loc,
            radius_sigma_source=self.priors.radius_source,
            latency_source=self.priors.latency_source if loc.latency_sigma else "none",
            gain_source=self.priors.gain_source if loc.gain_sigma else "none",
        )
        self._cached = None
        if loc.consistent_until is not None:
            self._lose(loc.consistent_until, loc.notes[-1])
            return
        self.state = _state_of(loc)


@dataclass(frozen=True)
class _Settings:
    """What a complete search needs besides the readings (sent to the worker once)."""

    profile: Profile
    noise: Noise
    object_free: bool
    method: str
    calibrated: bool
    min_consistent: float
    priors: tuple[FingerPrior, ...]
    max_candidates: int | None


@dataclass(frozen=True)
class _Outcome:
    """A complete search's result, judged, and its candidates' followers started."""

    readings: Readings
    result: Localization | NoSolutionError
    #: (point candidates, the distinct locations they stand for) when too many
    many: tuple[int, float] | None = None
    followers: list[tuple[Follower, Candidate]] | None = None
    stream: Stream | None = None


def _search(settings: _Settings, log: TactileLog) -> _Outcome | None:
    """The complete search on the readings of ``log`` (None: its streams do not overlap
    yet), the too-little-information rule applied, and followers started on its
    candidates (none for a continuum); a no-fit comes back as the error. Runs in the
    worker process in the background."""
    try:
        readings = readings_at(log)
    except LogError:
        return None
    try:
        loc = localize_readings(
            settings.profile,
            readings,
            settings.noise,
            object_free=settings.object_free,
            method=settings.method,
            calibrated=settings.calibrated,
            max_candidates=None,
            min_consistent=settings.min_consistent,
            priors=settings.priors,
        )
    except NoSolutionError as exc:
        return _Outcome(readings, exc)
    if loc.consistent_until is not None:
        return _Outcome(readings, loc)
    if settings.max_candidates is not None:
        many = too_ambiguous(loc, settings.profile.perimeter, settings.max_candidates)
        if many is not None:
            return _Outcome(readings, loc, many)
    if any(k.s_start_range is not None for c in loc.candidates for k in c.contacts):
        return _Outcome(readings, loc)
    model = Model.of(
        readings.radii, settings.object_free, settings.calibrated, settings.priors, loc.noise
    )
    stream = Stream.of(readings, max(256, 2 * readings.count))
    followers = [(Follower.start(settings.profile, model, c, stream), c) for c in loc.candidates]
    return _Outcome(readings, loc, None, followers, stream)


_WORKER_SETTINGS: list[_Settings] = []

#: The background worker's niceness (added to the caller's): its searches are
#: background work, and where they share a core with the caller's updates, the
#: updates (a millisecond's work, due every 10 ms) should not wait behind them.
WORKER_NICENESS = 10


def _init_worker(settings: _Settings) -> None:
    _WORKER_SETTINGS[:] = [settings]
    if hasattr(os, "nice"):
        with contextlib.suppress(OSError):  # (not allowed: it runs at the caller's)
            os.nice(WORKER_NICENESS)


def _search_in_worker(log: TactileLog) -> _Outcome | None:
    return _search(_WORKER_SETTINGS[0], log)


def _worker(loc: Localizer) -> ProcessPoolExecutor:
    """One worker process for the background searches, given the settings once: a
    process, not a thread, because a search holds the interpreter for tens of
    milliseconds at a time and a thread's updates would wait for it."""
    import multiprocessing

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    return ProcessPoolExecutor(
        1,
        mp_context=multiprocessing.get_context(method),
        initializer=_init_worker,
        initargs=(loc._settings(),),
    )


#: How the online test is named in messages.
CHI2_TEST = "0.999"


def _state_of(loc: Localization) -> State:
    feasible = [c for c in loc.candidates if c.feasible] or list(loc.candidates)
    continuum = any(k.s_start_range is not None for c in feasible for k in c.contacts)
    return "unique" if len(feasible) == 1 and not continuum else "ambiguous"


def _misfit(made: list[tuple[int, Follower, Candidate]]) -> str:
    """How far the best of a continuation's followers misses, for a refusal: what its own
    readings add to chi2 against their limit (empty without followers)."""
    if not made:
        return ""
    best = min((f for _, f, _ in made), key=lambda f: f.excess)
    added = best.chi2 - best.chi2_base
    limit = acceptance_limit(max(best.rows, 1))
    return f" (the best: its {best.rows} readings add chi2 {added:.4g}, at most {limit:.4g} fits)"


def _quantized(latency: float) -> int:
    """A latency (s) as a realignment: ns, a multiple of :data:`REALIGN_QUANTUM`."""
    q = round(REALIGN_QUANTUM * 1e9)
    return q * round(latency * 1e9 / q)


def _early_rate(series: _Series) -> float:
    """A stream's rate over its first :data:`RATE_WINDOW` (rad/s; 0 with too few
    samples): the straight line's slope through its values there, median-filtered over
    :data:`DESPIKE_WINDOW` samples first (a spike does not tilt it)."""
    t = (series.times - series.times[0]) / 1e9
    sel = t <= RATE_WINDOW
    if np.count_nonzero(sel) < 2:
        return 0.0
    x, y = t[sel], series.values[sel]
    if y.size >= DESPIKE_WINDOW:
        y = running_median(y, DESPIKE_WINDOW)
    xc = x - x.mean()
    den = float(xc @ xc)
    return float(xc @ (y - y.mean())) / den if den > 0 else 0.0


def _cyclic(d: float, period: float) -> float:
    return (d + period / 2) % period - period / 2


def _interp(series: _Series, at_ns: IntArray, ref: int) -> tuple[FloatArray, FloatArray]:
    """A stream's values at ``at_ns`` (linear interpolation; the few samples around only)
    and their variance factors (:func:`~tactloc.localize.readings.interpolation_variance`)."""
    times = series.times
    lo = max(int(times.searchsorted(int(at_ns[0]))) - 1, 0)
    hi = min(int(times.searchsorted(int(at_ns[-1]), "right")) + 1, series.n)
    t, ts = (at_ns - ref) / 1e9, (times[lo:hi] - ref) / 1e9
    return np.asarray(np.interp(t, ts, series.values[lo:hi])), interpolation_variance(t, ts)
