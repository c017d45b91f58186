"""The result model of a localization: contacts, candidates, the ranked set, the methods.

These are the typed results every layer passes on (the JSON of ``docs/results.md``
is written and read by :mod:`tactloc.io.results`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from tactloc._types import FloatArray
from tactloc.errors import NoSolutionError
from tactloc.geometry.periodic import cyclic_difference
from tactloc.localize.methods import ONE_FINGER_METHODS, TWO_FINGER_METHODS, Method
from tactloc.localize.noise import Noise
from tactloc.localize.readings import Readings

__all__ = [
    "CHI2_QUANTILE",
    "ONE_FINGER_METHODS",
    "TWO_FINGER_METHODS",
    "Candidate",
    "Contact",
    "Family",
    "Fitted",
    "LastReading",
    "Localization",
    "Method",
    "acceptance_limit",
    "fitted_of",
    "last_reading",
    "no_fit_error",
    "overlap_notes",
    "ranked",
    "reordered",
]

#: Candidates are kept while chi2 is within this quantile of chi2(dof).
CHI2_QUANTILE = 0.999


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
    #: the effective radius fitted with the location, and its 1-sigma (metres),
    #: when the radius had a prior (``radius_sigma`` > 0); None otherwise
    radius_fitted: float | None = None
    radius_sigma: float | None = None
    #: the contact stream's latency behind the finger angles fitted with the
    #: location, and its 1-sigma (seconds), when it had a prior
    #: (``latency_sigma`` > 0); None otherwise
    latency: float | None = None
    latency_sigma: float | None = None
    #: the contact angle's gain fitted with the location (u recorded as
    #: (1 + g) u) and its 1-sigma, when it had a prior (``gain_sigma`` > 0)
    u_gain: float | None = None
    u_gain_sigma: float | None = None


@dataclass(frozen=True)
class Fitted:
    """A candidate's fitted parameters at the localization's last reading, and their
    full covariance (what a continuation needs to go on from it: ``--prior``).

    ``names`` in this order, those fitted only: ``s{i}`` (finger i's contact at the
    last reading, m), ``offset`` (the model's constant: C = theta_B + pi/2 for one
    finger, D between two fingers' angle references; ``offset{i}`` per finger of a
    stationary pair; with a fitted gain, referred to the last reading's u),
    ``eps{i}`` (the radius error in the units of u), ``latency{i}`` (s, the
    contact stream's whole latency), ``gamma{i}`` (the gain's parameter g / (1 + g)).
    The covariance is inflated for correlated noise as ``sigma_s`` is.
    """

    names: tuple[str, ...]
    values: tuple[float, ...]
    covariance: tuple[tuple[float, ...], ...]

    def index(self, name: str) -> int | None:
        """Where ``name`` is, or None when it was not fitted."""
        return self.names.index(name) if name in self.names else None


@dataclass(frozen=True)
class LastReading:
    """The readings at a localization's last instant, per finger (what a continuation
    checks its first readings against: ``--prior``)."""

    #: the instant, ns (the recording's clock)
    t_ns: int
    #: contact angle and finger angle (rad, unwrapped as in the log) and their rates (rad/s)
    u: tuple[float, ...]
    angle: tuple[float, ...]
    u_rate: tuple[float, ...]
    angle_rate: tuple[float, ...]
    #: per finger, the mean noise variance of its u and angle readings relative to one
    #: sample's (what interpolating the streams at the instants leaves: 1 at samples,
    #: about 2/3 between; empty: every reading taken for a sample, as in documents
    #: written before it): further readings of the same log are sampled alike
    u_variance: tuple[float, ...] = ()
    angle_variance: tuple[float, ...] = ()


@dataclass(frozen=True)
class Family:
    """A two-finger candidate that stands for a continuum of pairs (contacts on straight
    edges or arcs the readings cannot place; :mod:`tactloc.localize.continua`).

    Attributes
    ----------
    dimension : int
        1: a one-parameter family of pairs; 2: a box (each free contact anywhere in
        its ``s_end_range``, independently).
    ends : ((s, sigma), (s, sigma)) or None
        For a one-parameter family, its two end pairs (the contacts at the last
        reading, metres); None for a box.
    """

    dimension: int
    ends: tuple[tuple[float, float], tuple[float, float]] | None = None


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
    #: the other candidates (indices in the ranked list) whose 3-sigma intervals
    #: overlap this one's for every finger: distinct minima of the fit, close
    #: enough that the readings barely tell them apart
    overlaps: tuple[int, ...] = ()
    #: instants (s after t_ref) of the readings left out of this candidate's fit
    #: as isolated spikes (:func:`tactloc.localize.fit.outliers`)
    outliers: tuple[float, ...] = ()
    #: seconds: the sensor noise's correlation time found in this candidate's
    #: residuals (its covariance is inflated for it); 0: white noise
    noise_correlation_time: float = 0.0
    #: whether the residuals look like sensor noise (white, or AR(1) within the
    #: bound); a misfit's are smooth (another object, a slip)
    noise_like: bool = True
    #: every fitted parameter at the last reading and their covariance (None: a
    #: continuum, or a document written before it)
    fitted: Fitted | None = None
    #: a two-finger continuum of pairs (None: the candidate is a point)
    family: Family | None = None

    @property
    def continuum(self) -> bool:
        """It stands for a continuum: a contact rolled only along an arc or a straight
        edge, anywhere on which the readings fit (its ``s_start_range`` is set)."""
        return any(k.s_start_range is not None for k in self.contacts)


#: Candidates whose chi2 agree to this relative precision are tied (the copies
#: of a symmetric shape fit equally well): they are ordered by where they end.
TIE_PRECISION = 1e-9


def _rank_key(c: Candidate) -> tuple[bool, float, tuple[float, ...]]:
    """Feasible first, then by chi2 (ties to :data:`TIE_PRECISION`), then by s_end."""
    chi2 = c.chi2
    if math.isfinite(chi2) and chi2 > 0:
        chi2 = round(chi2, -math.floor(math.log10(chi2 * TIE_PRECISION)))
    return (not c.feasible, chi2, tuple(k.s_end for k in c.contacts))


#: Candidates overlap when every finger's starts are within this many combined sigmas.
OVERLAP_SIGMAS = 3.0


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
    #: per finger, the relative 1-sigma prior on the effective radius (0: taken as
    #: stated), and where it came from (``log``, ``options``, ``default``)
    radius_sigma: tuple[float, ...] = ()
    radius_sigma_source: str = "none"
    #: per finger, the prior on the contact stream's latency: mean (the readings
    #: were realigned by it) and 1-sigma (0: taken as exact), seconds, and where
    #: it came from
    latency: tuple[float, ...] = ()
    latency_sigma: tuple[float, ...] = ()
    latency_source: str = "none"
    #: per finger, the 1-sigma prior on the contact angle's gain (0: u's scale exact)
    gain_sigma: tuple[float, ...] = ()
    gain_source: str = "none"
    #: per finger, the signed contact arc length rolled over the readings
    #: localized on, :math:`-r (u_K - u_0)` at the stated radius (m; positive:
    #: forward, increasing s); empty when unknown (documents written before it)
    rolled: tuple[float, ...] = ()
    #: the readings at ``t_end`` (None: unknown, documents written before it)
    last: LastReading | None = None

    @property
    def ambiguous(self) -> bool:
        """More than one feasible candidate is kept, or one stands for a continuum."""
        feasible = [c for c in self.candidates if c.feasible]
        return len(feasible) > 1 or any(c.continuum for c in feasible)

    def ambiguity(self) -> str:
        """What makes it :attr:`ambiguous`, in words: ``N feasible candidates fit the
        readings``, and how many of them are continua."""
        feasible = [c for c in self.candidates if c.feasible]
        continua = sum(c.continuum for c in feasible)
        one = len(feasible) == 1
        text = f"{len(feasible)} feasible " + (
            "candidate fits the readings" if one else "candidates fit the readings"
        )
        if continua:
            text += (
                f" ({'it is a continuum' if one else f'{continua} of them continua'}: the"
                " contacts rolled only along arcs or straight edges, anywhere on which the"
                " readings fit equally)"
            )
        return text


def acceptance_limit(dof: int, quantile: float = CHI2_QUANTILE) -> float:
    """The largest chi2 accepted with ``dof`` degrees of freedom (the ``quantile``,
    by default :data:`CHI2_QUANTILE`).

    With as many unknowns as readings (``dof <= 0``) only exact fits are accepted.
    """
    from scipy.special import chdtri  # chi2 quantiles without importing scipy.stats

    return float(chdtri(dof, 1.0 - quantile)) if dof > 0 else 1e-6


def no_fit_error(
    what: str, best: float, dof: int, noise: Noise, limit: float, noise_like: bool = False
) -> NoSolutionError:
    """The refusal when nothing fits: the best chi2 and what the noise allows.

    ``noise_like``: the best fit's residuals look like sensor noise (white or
    AR(1)), only larger than the noise assumed.
    """
    return NoSolutionError(
        f"no {what} fits the readings: the best chi2 is {best:.4g} with {dof} degrees of "
        f"freedom, and the noise (u {noise.u:g} rad, angle {noise.angle:g} rad) allows at most "
        f"{limit:.4g}; the log may come from another object, or a finger slipped",
        chi2=best,
        dof=dof,
        noise_like=noise_like,
    )


def ranked(
    readings: Readings,
    noise: Noise,
    method: str,
    cands: list[Candidate],
    fingers: int,
    free: bool,
    perimeter: float,
) -> Localization:
    """Rank (feasible first, then by chi2), mark overlapping candidates, and wrap up."""
    cands = _with_overlaps(sorted(cands, key=_rank_key), perimeter)
    notes = overlap_notes(cands)
    return Localization(
        fingers=fingers,
        object_free=free,
        t_ref_ns=readings.t_ref_ns,
        t_start=float(readings.t[0]),
        t_end=float(readings.t[-1]),
        readings=readings.count,
        method=str(Method(method).value),
        noise=noise,
        candidates=tuple(cands),
        notes=notes,
        rolled=tuple(float(readings.rolled(f)[0][-1]) for f in range(readings.u.shape[0])),
        last=last_reading(readings),
    )


def last_reading(readings: Readings) -> LastReading:
    """The readings' last instant, with du/dt and d angle/dt there (the latter from a
    straight line through the last :data:`ANGLE_RATE_READINGS` readings)."""
    k = min(ANGLE_RATE_READINGS, readings.count)
    t = readings.t[-k:]
    if k >= 2 and np.ptp(t) > 0:
        tc = t - t.mean()
        slope = (readings.angle[:, -k:] - readings.angle[:, -k:].mean(axis=1, keepdims=True)) @ tc
        angle_rate = slope / float(tc @ tc)
    else:
        angle_rate = np.zeros(readings.u.shape[0])
    return LastReading(
        t_ns=int(readings.t_ref_ns + round(float(readings.t[-1]) * 1e9)),
        u=tuple(float(x) for x in readings.u[:, -1]),
        angle=tuple(float(x) for x in readings.angle[:, -1]),
        u_rate=tuple(float(x) for x in readings.rates()[:, -1]),
        angle_rate=tuple(float(x) for x in angle_rate),
        u_variance=_mean_factor(readings.u_variance, readings.u.shape[0]),
        angle_variance=_mean_factor(readings.angle_variance, readings.u.shape[0]),
    )


def _mean_factor(factors: FloatArray | None, fingers: int) -> tuple[float, ...]:
    """Per finger, the mean of a stream's variance factors (1 when every reading is a sample)."""
    if factors is None:
        return (1.0,) * fingers
    return tuple(float(x) for x in np.mean(factors, axis=1))


#: Readings through which a localization's last angle rate is fitted (a tenth of a
#: second at 100 Hz: the rate at the end, not the log's average).
ANGLE_RATE_READINGS = 10


#: What every note on overlapping candidates says (:func:`overlap_notes`).
OVERLAP_NOTE = "are distinct minima of the fit whose"


def overlap_notes(cands: list[Candidate] | tuple[Candidate, ...]) -> tuple[str, ...]:
    """The note naming the ranks (1-based) of overlapping candidates, if any."""
    pairs = sorted({(i, j) for i, c in enumerate(cands) for j in c.overlaps if i < j})
    if not pairs:
        return ()
    return (
        (
            f"{len(pairs)} pairs of candidates {OVERLAP_NOTE} "
            if len(pairs) > 1
            else f"2 candidates {OVERLAP_NOTE} "
        )
        + f"{OVERLAP_SIGMAS:g}-sigma intervals overlap (ranks "
        + ", ".join(f"{i + 1} and {j + 1}" for i, j in pairs[:10])
        + (", ..." if len(pairs) > 10 else "")
        + "): listed separately; the readings barely tell them apart",
    )


def reordered(loc: Localization, order: list[Candidate]) -> Localization:
    """``loc`` with its candidates in ``order`` (the same ones), overlaps and their note
    renumbered."""
    old = {id(c): i for i, c in enumerate(loc.candidates)}
    new_of_old = {old[id(c)]: j for j, c in enumerate(order)}
    cands = tuple(
        dataclasses.replace(c, overlaps=tuple(sorted(new_of_old[o] for o in c.overlaps)))
        for c in order
    )
    notes = tuple(n for n in loc.notes if OVERLAP_NOTE not in n)
    return dataclasses.replace(loc, candidates=cands, notes=(*overlap_notes(cands), *notes))


def _with_overlaps(cands: list[Candidate], perimeter: float) -> list[Candidate]:
    """``cands`` with :attr:`Candidate.overlaps` filled in (continua overlap nothing)."""
    sig = [[k.sigma_s for k in c.contacts] for c in cands]
    out: list[list[int]] = [[] for _ in cands]
    for i, a in enumerate(cands):  # dozens of candidates at most
        for j in range(i + 1, len(cands)):
            b = cands[j]
            if len(a.contacts) != len(b.contacts) or not all(
                math.isfinite(x) for x in (*sig[i], *sig[j])
            ):
                continue
            if all(
                abs(float(cyclic_difference(ka.s_start, kb.s_start, perimeter)))
                <= OVERLAP_SIGMAS * (sa + sb)
                for ka, kb, sa, sb in zip(a.contacts, b.contacts, sig[i], sig[j], strict=True)
            ):
                out[i].append(j)
                out[j].append(i)
    return [
        dataclasses.replace(c, overlaps=tuple(o)) if o else c
        for c, o in zip(cands, out, strict=True)
    ]


def fitted_of(
    names: list[str], values: FloatArray, covariance: FloatArray, gradient: FloatArray | None = None
) -> Fitted:
    """A :class:`Fitted` from a fit's parameters, their covariance and (when the published
    parameters are not the fit's own) the gradient (published, fitted) of the change."""
    cov = np.asarray(covariance, dtype=float)
    if gradient is not None:
        with np.errstate(invalid="ignore", over="ignore"):  # a continuum's is unbounded
            cov = gradient @ cov @ gradient.T
    return Fitted(
        tuple(names),
        tuple(float(v) for v in values),
        tuple(tuple(float(x) for x in row) for row in cov),
    )
