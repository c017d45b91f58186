"""The result model of a localization: contacts, candidates, the ranked set, the methods.

These are the typed results every layer passes on (the JSON of ``docs/results.md``
is written and read by :mod:`tactloc.io.results`).
"""

from __future__ import annotations

from dataclasses import dataclass

from tactloc.errors import NoSolutionError
from tactloc.localize.methods import ONE_FINGER_METHODS, TWO_FINGER_METHODS, Method
from tactloc.localize.noise import Noise
from tactloc.localize.readings import Readings

__all__ = [
    "CHI2_QUANTILE",
    "ONE_FINGER_METHODS",
    "TWO_FINGER_METHODS",
    "Candidate",
    "Contact",
    "Localization",
    "Method",
    "acceptance_limit",
    "no_fit_error",
    "ranked",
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


def acceptance_limit(dof: int) -> float:
    """The largest chi2 accepted with ``dof`` degrees of freedom (the :data:`CHI2_QUANTILE`).

    With as many unknowns as readings (``dof <= 0``) only exact fits are accepted.
    """
    from scipy.special import chdtri  # chi2 quantiles without importing scipy.stats

    return float(chdtri(dof, 1.0 - CHI2_QUANTILE)) if dof > 0 else 1e-6


def no_fit_error(what: str, best: float, dof: int, noise: Noise, limit: float) -> NoSolutionError:
    """The refusal when nothing fits: the best chi2 and what the noise allows."""
    return NoSolutionError(
        f"no {what} fits the readings: the best chi2 is {best:.4g} with {dof} degrees of "
        f"freedom, and the noise (u {noise.u:g} rad, angle {noise.angle:g} rad) allows at most "
        f"{limit:.4g}; the log may come from another object, or a finger slipped"
    )


def ranked(
    readings: Readings,
    noise: Noise,
    method: str,
    cands: list[Candidate],
    fingers: int,
    free: bool,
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
        method=str(Method(method).value),
        noise=noise,
        candidates=tuple(cands),
    )
