r"""A hand's calibration from many logs: each finger's effective radius and latency.

One log determines a finger's effective radius (and, where its speeds change,
its contact latency) only as well as its rolling allows, and trades it against
the position. Many logs of the same hand on a known part determine them far
better: each log's fit gives a Gaussian posterior for the finger's relative
radius error eps (and latency tau) under the prior it was localized with;
dividing that prior out leaves what the log's readings say (the likelihood,
to first order),

.. math::

    P_d = P - P_0,\qquad m_d = (m P - m_0 P_0) / P_d,

with precisions P = 1/sigma^2, and the logs combine by inverse variance. When
the logs disagree beyond their sigmas (a radius that changes with the grip
force), the combined sigma is scaled by the Birge ratio
:math:`\sqrt{\chi^2/(n-1)}`, so that it stands for a new log's value, and the
ratio is reported as ``scatter``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from tactloc.localize.noise import FingerPrior

__all__ = [
    "MIN_INFORMATION",
    "Estimate",
    "FingerCalibration",
    "HandCalibration",
    "combine",
    "likelihood",
]

#: A log informs a quantity when its readings add at least this fraction of the
#: prior's precision (below, the posterior is the prior: nothing was learnt).
MIN_INFORMATION = 0.05


@dataclass(frozen=True)
class Estimate:
    """One log's posterior of one quantity, and the prior it was fitted under."""

    value: float
    sigma: float
    prior_mean: float
    prior_sigma: float


def likelihood(e: Estimate) -> tuple[float, float] | None:
    """(mean, sigma) of what the readings alone say; None when they add too little.

    Without a prior (``prior_sigma`` 0 or infinite) the posterior is the likelihood.
    """
    if not (math.isfinite(e.value) and math.isfinite(e.sigma) and e.sigma > 0):
        return None
    p = 1.0 / e.sigma**2
    p0 = 1.0 / e.prior_sigma**2 if 0 < e.prior_sigma < math.inf else 0.0
    pd = p - p0
    if pd <= MIN_INFORMATION * max(p0, 1e-300) or pd <= 0:
        return None
    return (e.value * p - e.prior_mean * p0) / pd, 1.0 / math.sqrt(pd)


def combine(estimates: Sequence[Estimate]) -> tuple[float, float, float, int] | None:
    """(mean, sigma, scatter, logs used) of a quantity over many logs; None when none informs it.

    ``scatter`` is the Birge ratio sqrt(chi2 / (n - 1)) of the logs' values
    about the mean (1 with one log); the sigma is scaled by it when above 1.
    """
    parts = [x for x in (likelihood(e) for e in estimates) if x is not None]
    if not parts:
        return None
    w = [1.0 / s**2 for _, s in parts]
    total = sum(w)
    mean = sum(wi * m for wi, (m, _) in zip(w, parts, strict=True)) / total
    sigma = 1.0 / math.sqrt(total)
    n = len(parts)
    chi2 = sum(wi * (m - mean) ** 2 for wi, (m, _) in zip(w, parts, strict=True))
    scatter = math.sqrt(chi2 / (n - 1)) if n > 1 else 1.0
    return mean, sigma * max(scatter, 1.0), scatter, n


@dataclass(frozen=True)
class FingerCalibration:
    """One finger of a hand's calibration.

    Attributes
    ----------
    radius : float
        The nominal radius the logs state, metres.
    radius_error, radius_error_sigma : float
        Relative error eps of the effective radius r (1 + eps), and its 1-sigma.
    latency, latency_sigma : float or None
        The contact stream's latency behind the angles and its 1-sigma,
        seconds; None when no log's speeds changed enough to tell.
    logs : int
        Logs that informed the radius.
    scatter : float
        Birge ratio of the logs' radius errors (1: consistent with their sigmas).
    """

    radius: float
    radius_error: float
    radius_error_sigma: float
    latency: float | None = None
    latency_sigma: float | None = None
    logs: int = 0
    scatter: float = 1.0

    @property
    def radius_effective(self) -> float:
        """The effective radius, metres."""
        return self.radius * (1.0 + self.radius_error)

    def prior(self, stated_radius: float) -> FingerPrior:
        """The prior for a log that states ``stated_radius`` (m): centred on the effective
        radius, with the calibration's sigma, and the latency when known."""
        mean = self.radius_effective / stated_radius - 1.0
        sigma = self.radius_error_sigma * self.radius / stated_radius
        return FingerPrior(
            sigma=sigma,
            mean=mean,
            latency_sigma=self.latency_sigma or 0.0,
            latency=self.latency or 0.0,
        )


@dataclass(frozen=True)
class HandCalibration:
    """A hand's calibration (``docs/calibration.md``).

    Attributes
    ----------
    fingers : tuple of FingerCalibration
    shape : str or None
        The part it was measured on.
    logs : tuple of str
        The logs that went into it.
    skipped : tuple of (str, str)
        Logs left out and why (no fit, ambiguous).
    source : str
        Where it was read from.
    """

    fingers: tuple[FingerCalibration, ...]
    shape: str | None = None
    logs: tuple[str, ...] = ()
    skipped: tuple[tuple[str, str], ...] = ()
    source: str = "<memory>"

    @property
    def has_latency(self) -> bool:
        """Whether any finger's latency is known."""
        return any(f.latency is not None for f in self.fingers)
