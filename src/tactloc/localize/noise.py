r"""The noise model: one place for the reading variance and everything derived from it.

A reading k of one finger gives :math:`y_k = angle_k + u_k` and the model
:math:`y_k = \psi(\sigma - r u_k) + C`. With measured
:math:`u_k + e^u_k` and :math:`angle_k + e^a_k` (independent, zero-mean,
standard deviations :math:`\sigma_u`, :math:`\sigma_a`) the contact argument
:math:`\sigma - r u_k` moves by :math:`-r e^u_k`, which changes :math:`\psi` by
:math:`-r\kappa e^u_k`, while :math:`y_k` moves by :math:`e^a_k + e^u_k`. The
residual's noise is :math:`e^a_k + (1 + r\kappa_k) e^u_k`: u enters both sides
with the same sign, so

.. math::

    \operatorname{var}_k = \sigma_a^2 + \sigma_u^2 (1 + r\kappa(s_k))^2 .

A total curvature :math:`\theta` between two readings (the searches' right-hand
side) is a difference of two such residuals, so its variance is the sum of
theirs, at most :math:`2\sigma_a^2 + 2\sigma_u^2 (1 + r|\kappa|_{max})^2`
(:func:`theta_sigma`); the two-finger equation is a difference of two fingers'
thetas: :math:`4\sigma_a^2 + 2\sigma_u^2 \sum_i (1 + r_i|\kappa|_{max})^2`
(:func:`pair_theta_sigma`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from tactloc import defaults
from tactloc._types import FloatArray
from tactloc.errors import ParameterError, check_positive
from tactloc.geometry.periodic import wrap_angle
from tactloc.geometry.profile import Profile

if TYPE_CHECKING:
    from tactloc.localize.calibration import HandCalibration
    from tactloc.series import LogSetup

__all__ = [
    "DEFAULT_NOISE_ANGLE",
    "DEFAULT_NOISE_U",
    "NOISE_FLOOR",
    "NO_PRIOR",
    "SAMPLES",
    "Factors",
    "FingerPrior",
    "Noise",
    "Priors",
    "offset_chi2",
    "pair_theta_sigma",
    "pair_variance",
    "reading_variance",
    "reading_weights",
    "resolve_noise",
    "resolve_priors",
    "theta_sigma",
    "variance_scale",
]

#: Sensor noise assumed when neither the log nor the caller gives it (rad, 1 sigma).
DEFAULT_NOISE_U = defaults.NOISE_U
DEFAULT_NOISE_ANGLE = defaults.NOISE_ANGLE

#: Smallest noise used in the weights (rad): a noise-free log still carries
#: interpolation error of the angle between its samples (about 1e-5 rad for a
#: finger accelerating at 10 rad/s^2 sampled at 250 Hz).
NOISE_FLOOR = 1e-5


@dataclass(frozen=True)
class FingerPrior:
    """One finger's calibration prior: its effective radius and its contact stream's latency.

    Radius: r_eff = r (1 + eps), eps ~ N(``mean``, ``sigma``^2); ``sigma = 0``:
    the radius is taken as stated (no eps is fitted).

    Latency: the contact sample stamped t holds u(t - tau), tau ~
    N(``latency``, ``latency_sigma``^2) seconds. The mean is applied to the
    readings before anything else (:meth:`~tactloc.localize.readings.Readings.realigned`);
    with ``latency_sigma > 0`` the fits then fit what is left of tau under
    N(0, ``latency_sigma``^2); ``latency_sigma = 0``: the mean is taken as exact.

    Gain: u is recorded as (1 + g) u_true, g ~ N(0, ``gain_sigma``^2); 0: u's
    scale is taken as exact. A gain is a radius error where the curvature is
    constant and a misfit of the angles where it varies.
    """

    sigma: float = 0.0
    mean: float = 0.0
    latency_sigma: float = 0.0
    latency: float = 0.0
    gain_sigma: float = 0.0

    @property
    def fitted(self) -> bool:
        """Whether eps is a parameter of the fit."""
        return self.sigma > 0

    @property
    def gain_fitted(self) -> bool:
        """Whether the contact angle's gain is a parameter of the fit."""
        return self.gain_sigma > 0

    @property
    def latency_fitted(self) -> bool:
        """Whether the latency is a parameter of the fit."""
        return self.latency_sigma > 0


NO_PRIOR = FingerPrior()


@dataclass(frozen=True)
class Noise:
    """1-sigma sensor noise, radians, and where it came from (``log``, ``options``, ``default``)."""

    u: float
    angle: float
    source: str = "default"

    def with_outline(self, psi_sigma: float) -> Noise:
        """The noise with an outline's own tangent-angle uncertainty (a fitted shape's
        ``psi_sigma``, rad) added: psi enters every angle reading at two contacts (the
        readings' start and now), so in quadrature twice."""
        if psi_sigma <= 0:
            return self
        return dataclasses.replace(self, angle=math.hypot(self.angle, math.sqrt(2.0) * psi_sigma))

    @property
    def floored(self) -> tuple[float, float]:
        """(sigma_u, sigma_a) as used in weights: at least :data:`NOISE_FLOOR`."""
        return max(self.u, NOISE_FLOOR), max(self.angle, NOISE_FLOOR)


def resolve_noise(
    noise_u: float | None,
    noise_angle: float | None,
    log_u: float | None,
    log_angle: float | None,
) -> Noise:
    """The noise to localize with: the caller's values, else the log's, else the defaults.

    Raises
    ------
    ParameterError
        When a given value is negative, infinite or not a number (a ``ValueError``).
    """
    for name, value in (("noise_u", noise_u), ("noise_angle", noise_angle)):
        if value is not None:
            check_positive(name, value, allow_zero=True)
    if noise_u is not None or noise_angle is not None:
        source = "options"
    elif log_u is not None or log_angle is not None:
        source = "log"
    else:
        source = "default"

    def pick(given: float | None, logged: float | None, default: float) -> float:
        return given if given is not None else (logged if logged is not None else default)

    return Noise(
        u=pick(noise_u, log_u, DEFAULT_NOISE_U),
        angle=pick(noise_angle, log_angle, DEFAULT_NOISE_ANGLE),
        source=source,
    )


@dataclass(frozen=True)
class Priors:
    """Each finger's calibration prior and where its parts came from.

    ``radius_source`` and ``latency_source``: ``options`` (the caller),
    ``log`` (the log's metadata), ``default``.
    """

    fingers: tuple[FingerPrior, ...]
    radius_source: str = "default"
    latency_source: str = "default"
    gain_source: str = "default"

    @property
    def latency(self) -> tuple[float, ...]:
        """The latency (s) of each finger's contact stream the readings are realigned by."""
        return tuple(p.latency for p in self.fingers)


def _check_width(name: str, value: float | None, below: float, valid: str) -> None:
    """A prior's width given by the caller: finite, >= 0 and below ``below``."""
    if value is None:
        return
    check_positive(name, value, allow_zero=True)
    if value >= below:
        raise ParameterError(f"`{name}` = {value!r} must be {valid}", parameters=(name,))


def resolve_priors(
    radius_sigma: float | None,
    latency_sigma: float | None,
    setup: LogSetup,
    calibration: HandCalibration | None = None,
    gain_sigma: float | None = None,
) -> Priors:
    """Each finger's prior: the caller's values, else a calibration's, else the log's, else
    the defaults.

    A ``calibration`` (:class:`~tactloc.localize.calibration.HandCalibration`)
    gives each finger's radius prior (centred on its effective radius) and,
    where it knows it, the latency prior; ``radius_sigma`` and
    ``latency_sigma`` still override the widths.

    The radius prior's width comes from ``radius_sigma``, the log's
    ``finger{i}_radius_sigma`` or :data:`tactloc.defaults.RADIUS_SIGMA`; the
    latency's mean from the log's ``finger{i}_contact_latency`` (else 0) and
    its width from ``latency_sigma``, the log's ``finger{i}_contact_latency_sigma``
    or :data:`tactloc.defaults.LATENCY_SIGMA`.

    Raises
    ------
    ParameterError
        When ``radius_sigma`` is negative, not finite, or 1 or more,
        ``latency_sigma`` negative, not finite or 1 s or more, or ``gain_sigma``
        negative, not finite or 0.5 or more.
    """
    n = setup.fingers
    _check_width("radius_sigma", radius_sigma, 1.0, "a relative 1-sigma below 1 (e.g. 0.03)")
    _check_width("latency_sigma", latency_sigma, 1.0, "a 1-sigma in seconds below 1 (e.g. 0.01)")
    _check_width("gain_sigma", gain_sigma, 0.5, "a relative 1-sigma below 0.5 (e.g. 0.01)")
    if radius_sigma is not None:
        sigmas, rsource = (radius_sigma,) * n, "options"
    elif setup.radius_sigma is not None:
        sigmas, rsource = setup.radius_sigma, "log"
    else:
        sigmas, rsource = (defaults.RADIUS_SIGMA,) * n, "default"
    if latency_sigma is not None:
        lsig, lsource = (latency_sigma,) * n, "options"
    elif setup.contact_latency_sigma is not None:
        lsig, lsource = setup.contact_latency_sigma, "log"
    elif setup.contact_latency is not None:
        lsig, lsource = (0.0,) * n, "log"  # a stated latency without a sigma is exact
    else:
        lsig, lsource = (defaults.LATENCY_SIGMA,) * n, "default"
    if gain_sigma is not None:
        gsig, gsource = float(gain_sigma), "options"
    elif setup.fingers == 1 or not setup.object_free:
        gsig, gsource = defaults.GAIN_SIGMA, "default"
    else:
        # two fingers on a free object: a gain fitted by default made things worse (each
        # finger's gain trades with the other's position; docs/results.md, "Gain")
        gsig, gsource = 0.0, "default"
    means = setup.contact_latency or (0.0,) * n
    fingers = [
        FingerPrior(float(sigmas[i]), 0.0, float(lsig[i]), float(means[i]), gsig) for i in range(n)
    ]
    if calibration is not None:
        if len(calibration.fingers) != n:
            raise ParameterError(
                f"{calibration.source}: the calibration has {len(calibration.fingers)} fingers, "
                f"the log {n}; use a calibration of this hand",
                parameters=("calibration",),
            )
        for i, cal in enumerate(calibration.fingers):
            p = dataclasses.replace(cal.prior(setup.radii[i]), gain_sigma=gsig)
            if radius_sigma is not None:
                p = dataclasses.replace(p, sigma=radius_sigma)
            if cal.latency is None:
                p = dataclasses.replace(
                    p, latency=fingers[i].latency, latency_sigma=fingers[i].latency_sigma
                )
            elif latency_sigma is not None:
                p = dataclasses.replace(p, latency_sigma=latency_sigma)
            fingers[i] = p
        if radius_sigma is None:
            rsource = "calibration"
        if latency_sigma is None and calibration.has_latency:
            lsource = "calibration"
    return Priors(tuple(fingers), rsource, lsource, gsource)


#: Variance factors (u's, the angle's) of a finger's readings: arrays broadcastable to
#: the curvatures (one per instant), or 1.0 where every reading is a sample
#: (:meth:`tactloc.localize.readings.Readings.variance_factors`).
Factors = tuple[FloatArray | float, FloatArray | float]
#: Every reading a sample.
SAMPLES: Factors = (1.0, 1.0)


def reading_variance(
    noise: Noise, radius: float, kappa: ArrayLike, factors: Factors = SAMPLES
) -> FloatArray:
    """Variance of one reading's residual (rad^2):
    ``q_a sigma_a^2 + q_u sigma_u^2 (1 + r kappa)^2``.

    ``kappa`` is the curvature at the contact (1/m), any shape; the result has its
    shape. ``factors`` (q_u, q_a): each stream's variance relative to one sample's
    at the instants (interpolated readings are less noisy,
    :func:`~tactloc.localize.readings.interpolation_variance`).
    """
    su, sa = noise.floored
    qu, qa = factors
    floor = NOISE_FLOOR**2  # what interpolation leaves of a noise-free stream: not scaled
    vu = np.maximum(np.multiply(qu, su**2), floor)
    va = np.maximum(np.multiply(qa, sa**2), floor)
    return np.asarray(va + vu * (1.0 + radius * np.asarray(kappa, dtype=float)) ** 2)


def variance_scale(noise: Noise, other: Noise) -> float:
    """The most a reading's variance (:func:`reading_variance`, and the pairs' alike)
    grows from ``noise`` to ``other``, at least 1: each term scales with its stream's
    floored sigma squared. So chi2 under ``other`` is at least chi2 under ``noise``
    divided by it, at any parameters (the priors' term, unscaled, included)."""
    (su, sa), (ou, oa) = noise.floored, other.floored
    return max(1.0, (ou / su) ** 2, (oa / sa) ** 2)


def reading_weights(
    noise: Noise, radius: float, kappa: ArrayLike, factors: Factors = SAMPLES
) -> FloatArray:
    """``1 / sqrt(var)`` of :func:`reading_variance` (1/rad), the least-squares weights."""
    return np.asarray(1.0 / np.sqrt(reading_variance(noise, radius, kappa, factors)))


def pair_variance(
    noise: Noise,
    radii: tuple[float, float],
    kappa0: ArrayLike,
    kappa1: ArrayLike,
    factors: tuple[Factors, Factors] = (SAMPLES, SAMPLES),
) -> FloatArray:
    """Variance of a two-finger reading (finger 0's minus finger 1's), rad^2: the sum of
    the two fingers' :func:`reading_variance` (``factors`` per finger)."""
    return np.asarray(
        reading_variance(noise, radii[0], kappa0, factors[0])
        + reading_variance(noise, radii[1], kappa1, factors[1])
    )


def _kmax(profile: Profile) -> float:
    return float(np.max(np.abs(profile.kappa)))


def theta_sigma(profile: Profile, noise: Noise, radius: float) -> float:
    """Bound on the 1-sigma noise (rad) of one finger's total curvature between two readings.

    ``sqrt(2 sigma_a^2 + 2 sigma_u^2 (1 + r |kappa|_max)^2)`` (module docstring);
    exact where both readings are at the largest curvature.
    """
    return math.sqrt(2 * noise.angle**2 + 2 * noise.u**2 * (1 + radius * _kmax(profile)) ** 2)


def pair_theta_sigma(profile: Profile, noise: Noise, radii: tuple[float, float]) -> float:
    """The same for the two-finger equation (finger 0's theta minus finger 1's), rad."""
    k = _kmax(profile)
    return math.sqrt(4 * noise.angle**2 + 2 * noise.u**2 * sum((1 + r * k) ** 2 for r in radii))


def calibrated_chi2(
    w: FloatArray,
    res: FloatArray,
    fit_offset: bool,
    columns: list[FloatArray],
    sigmas: list[float],
) -> FloatArray:
    """:func:`offset_chi2` with linear calibration terms fitted too.

    The model's residual is ``res - sum_j c_j columns[j]`` (each column (K,) or
    (S, K): a gain's ``u - u_K``, a latency's ``du/dt``), each coefficient with
    the prior N(0, ``sigmas[j]``^2) whose term is included: per row, the weighted
    least squares of the offset and the coefficients in closed form,
    ``chi2 = z'Wz - b'M^-1 b``. Where a fit's path also depends on a term (the
    latency moves the contacts), this is its first order; what it is for is
    telling whether two fits share a basin and screening seeds, where leaving a
    fitted term out entirely makes every point between two fits look like a
    ridge or a valley it is not.
    """
    if not columns:
        return offset_chi2(w, res, fit_offset)
    if fit_offset:
        res = res - np.angle(np.sum(w**2 * np.exp(1j * res), axis=1))[:, None]
    z = wrap_angle(res)
    ww = w**2
    cols = [np.broadcast_to(np.asarray(c, dtype=float), z.shape) for c in columns]
    if fit_offset:
        cols = [np.ones_like(z), *cols]
    prec = ([0.0] if fit_offset else []) + [1.0 / s**2 for s in sigmas]
    a = np.stack(cols, axis=-1)  # (S, K, m)
    m = np.einsum("sk,ska,skb->sab", ww, a, a) + np.diag(prec)[None]
    b = np.einsum("sk,ska,sk->sa", ww, a, z)
    x = np.linalg.solve(m, b[..., None])[..., 0]
    return np.asarray(np.sum(ww * z**2, axis=1) - np.sum(b * x, axis=1))


def offset_chi2(w: FloatArray, res: FloatArray, fit_offset: bool) -> FloatArray:
    """Per row of residual angles ``res`` (S, K) with weights ``w``: chi2 after the best offset.

    The offset minimizing the weighted sum of wrapped squares is, to first order,
    the weighted circular mean; without ``fit_offset`` it is 0. Returns shape (S,).
    """
    if fit_offset:
        res = res - np.angle(np.sum(w**2 * np.exp(1j * res), axis=1))[:, None]
    return np.asarray(np.sum((w * wrap_angle(res)) ** 2, axis=1))
