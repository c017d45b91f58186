r"""Least squares over all readings, with covariance.

One finger on a stationary object. No slip makes :math:`\sigma = s + r u`
constant, and the geometry gives, at every reading k,

.. math::

    angle_k + u_k = C + \psi(\sigma - r\,u_k),\qquad C = \theta_B + \pi/2,

with the two unknowns :math:`(\sigma, C)`. The residuals are independent (each
reading has its own noise), with variance
:math:`\sigma_a^2 + \sigma_u^2 (1 + r\kappa(s_k))^2` (u enters both sides), so
the weighted sum of squares is a chi-square with K - 2 degrees of freedom, and
:math:`(J^T J)^{-1}` of the weighted residuals is the covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc.geometry.profile import Profile
from tactloc.localize.readings import Readings

__all__ = ["NOISE_FLOOR", "Noise", "OneFingerFit", "fit_one_finger", "wrap_angle"]

FloatArray = NDArray[np.float64]

#: Smallest noise used in the weights (rad): a noise-free log still carries
#: interpolation error of the angle between its samples (about 1e-5 rad for a
#: finger accelerating at 10 rad/s^2 sampled at 250 Hz).
NOISE_FLOOR = 1e-5
#: Relative tolerances of the Levenberg-Marquardt refinement: sigma_ref to ~1e-12 m.
FIT_XTOL = 1e-12


@dataclass(frozen=True)
class Noise:
    """1-sigma sensor noise, radians, and where it came from (``log``, ``options``, ``default``)."""

    u: float
    angle: float
    source: str = "default"


@dataclass(frozen=True)
class OneFingerFit:
    """A least-squares fit of (sigma, C).

    Attributes
    ----------
    sigma_ref : float
        s + r u, metres (unwrapped).
    offset : float
        C = theta_B + pi/2, radians.
    covariance : ndarray, shape (2, 2)
        Of (sigma_ref, offset).
    chi2 : float
    dof : int
    residual : float
        RMS of the unweighted angle residuals, radians.
    """

    sigma_ref: float
    offset: float
    covariance: FloatArray
    chi2: float
    dof: int
    residual: float

    def s_at(self, u: FloatArray, radius: float) -> FloatArray:
        """Contact arc lengths (unwrapped) at contact angles ``u``."""
        return np.asarray(self.sigma_ref - radius * np.asarray(u), dtype=float)


def wrap_angle(x: FloatArray) -> FloatArray:
    """Angles wrapped to [-pi, pi)."""
    return np.asarray(np.mod(np.asarray(x) + math.pi, 2 * math.pi) - math.pi, dtype=float)


def fit_one_finger(
    profile: Profile, readings: Readings, noise: Noise, sigma0: float, finger: int = 0
) -> OneFingerFit:
    """Refine sigma = s + r u from ``sigma0`` by Levenberg-Marquardt over all readings."""
    from scipy.optimize import least_squares

    r = readings.radii[finger]
    u = readings.u[finger]
    y = readings.angle[finger] + u
    su = max(noise.u, NOISE_FLOOR)
    sa = max(noise.angle, NOISE_FLOOR)

    def weights(sig: float) -> FloatArray:
        k = profile.curvature(sig - r * u)
        return np.asarray(1.0 / np.sqrt(sa**2 + su**2 * (1.0 + r * k) ** 2), dtype=float)

    psi0 = profile.tangent_angle(sigma0 - r * u)
    c0 = float(np.angle(np.mean(np.exp(1j * (y - psi0)))))
    x = np.array([sigma0, c0])
    cache: dict[float, tuple[FloatArray, FloatArray]] = {}

    def at(sig: float) -> tuple[FloatArray, FloatArray]:
        """psi and kappa at the contacts for this sigma (residual and Jacobian share it)."""
        if sig not in cache:
            cache.clear()
            ev = profile.evaluate(sig - r * u)
            cache[sig] = (ev.psi, ev.kappa)
        return cache[sig]

    for _ in range(2):  # weights depend (weakly) on kappa at the solution: refresh once
        w = weights(float(x[0]))

        def res(p: FloatArray, w: FloatArray = w) -> FloatArray:
            return w * wrap_angle(y - p[1] - at(float(p[0]))[0])

        def jac(p: FloatArray, w: FloatArray = w) -> FloatArray:
            return np.column_stack([-w * at(float(p[0]))[1], -w])

        sol = least_squares(
            res, x, jac=jac, method="lm", xtol=FIT_XTOL, ftol=FIT_XTOL, gtol=FIT_XTOL
        )
        x = sol.x
    w = weights(float(x[0]))
    raw = wrap_angle(y - x[1] - profile.tangent_angle(x[0] - r * u))
    jm = np.column_stack([w * profile.curvature(x[0] - r * u), -w])
    try:
        cov = np.linalg.inv(jm.T @ jm)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
    return OneFingerFit(
        sigma_ref=float(x[0]),
        offset=float(wrap_angle(np.array([x[1]]))[0]),
        covariance=cov,
        chi2=float(np.sum((w * raw) ** 2)),
        dof=int(u.size - 2),
        residual=float(np.sqrt(np.mean(raw**2))),
    )
