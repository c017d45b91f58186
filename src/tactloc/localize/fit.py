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

from dataclasses import dataclass

import numpy as np

from tactloc._types import FloatArray
from tactloc.geometry.periodic import wrap_angle
from tactloc.geometry.profile import Profile
from tactloc.localize.noise import Noise, pair_variance, reading_weights
from tactloc.localize.readings import Readings

__all__ = [
    "OneFingerFit",
    "TwoFingerFit",
    "fit_one_finger",
    "fit_two_fingers",
]


#: Relative tolerances of the Levenberg-Marquardt refinement: sigma_ref to ~1e-12 m.
FIT_XTOL = 1e-12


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


def fit_one_finger(
    profile: Profile, readings: Readings, noise: Noise, sigma0: float, finger: int = 0
) -> OneFingerFit:
    """Refine sigma = s + r u from ``sigma0`` by Levenberg-Marquardt over all readings."""
    from scipy.optimize import least_squares

    r = readings.radii[finger]
    u = readings.u[finger]
    y = readings.angle[finger] + u

    def weights(sig: float) -> FloatArray:
        return reading_weights(noise, r, profile.curvature(sig - r * u))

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


@dataclass(frozen=True)
class TwoFingerFit:
    """A least-squares fit of (sigma_0, sigma_1[, D]) for two fingers on a free object.

    With y_k = (angle_0 + u_0)_k - (angle_1 + u_1)_k the geometry gives
    y_k = psi(sigma_0 - r_0 u_0k) - psi(sigma_1 - r_1 u_1k) + D: the object's
    rotation cancels. D is the offset between the fingers' angle references,
    0 when the angles are calibrated (then it is not fitted).

    Attributes
    ----------
    sigma_ref : (float, float)
        s + r_0 u_0 and sigma + r_1 u_1, metres (unwrapped).
    offset : float
        D, radians.
    covariance : ndarray, shape (2, 2)
        Of (sigma_ref[0], sigma_ref[1]) (D profiled out).
    chi2, dof, residual : as for :class:`OneFingerFit`.
    """

    sigma_ref: tuple[float, float]
    offset: float
    covariance: FloatArray
    chi2: float
    dof: int
    residual: float


def fit_two_fingers(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    start: tuple[float, float],
    calibrated: bool = False,
) -> TwoFingerFit:
    """Refine (sigma_0, sigma_1) from ``start`` by Levenberg-Marquardt over all readings."""
    from scipy.optimize import least_squares

    r0, r1 = readings.radii[0], readings.radii[1]
    u0, u1 = readings.u[0], readings.u[1]
    y = (readings.angle[0] + u0) - (readings.angle[1] + u1)

    def weights(x: FloatArray) -> FloatArray:
        k0 = profile.curvature(x[0] - r0 * u0)
        k1 = profile.curvature(x[1] - r1 * u1)
        return np.asarray(1.0 / np.sqrt(pair_variance(noise, (r0, r1), k0, k1)))

    def model(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        e0 = profile.evaluate(x[0] - r0 * u0)
        e1 = profile.evaluate(x[1] - r1 * u1)
        return e0.psi - e1.psi, e0.kappa, e1.kappa

    base = np.array(start, dtype=float)
    m0 = model(base)[0]
    d0 = 0.0 if calibrated else float(np.angle(np.mean(np.exp(1j * (y - m0)))))
    x = np.r_[base, d0] if not calibrated else base
    cache: dict[tuple[float, ...], tuple[FloatArray, FloatArray, FloatArray]] = {}

    def at(p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        key = (float(p[0]), float(p[1]))
        if key not in cache:
            cache.clear()
            cache[key] = model(p)
        return cache[key]

    for _ in range(2):  # weights depend weakly on the solution: refresh once
        w = weights(x)

        def res(p: FloatArray, w: FloatArray = w) -> FloatArray:
            d = 0.0 if calibrated else p[2]
            return w * wrap_angle(y - at(p)[0] - d)

        def jac(p: FloatArray, w: FloatArray = w) -> FloatArray:
            _, k0, k1 = at(p)
            cols = [-w * k0, w * k1] + ([] if calibrated else [-w])
            return np.column_stack(cols)

        sol = least_squares(
            res, x, jac=jac, method="lm", xtol=FIT_XTOL, ftol=FIT_XTOL, gtol=FIT_XTOL
        )
        x = sol.x
    w = weights(x)
    d = 0.0 if calibrated else float(x[2])
    m, k0, k1 = model(x)
    raw = wrap_angle(y - m - d)
    cols = [-w * k0, w * k1] + ([] if calibrated else [-w])
    jm = np.column_stack(cols)
    try:
        cov = np.linalg.inv(jm.T @ jm)[:2, :2]
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
    return TwoFingerFit(
        sigma_ref=(float(x[0]), float(x[1])),
        offset=float(wrap_angle(np.array([d]))[0]),
        covariance=cov,
        chi2=float(np.sum((w * raw) ** 2)),
        dof=int(u0.size - (2 if calibrated else 3)),
        residual=float(np.sqrt(np.mean(raw**2))),
    )
