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

**Effective radius.** A compliant fingertip rolls with an effective radius
:math:`r(1 + \epsilon)`. The geometry identity does not involve r; no slip does:
:math:`s_k = \sigma - r u_k - r\epsilon (u_k - u_K)`, referred to the last
reading K, so that :math:`\sigma - r u_K` is the current contact whatever
:math:`\epsilon`. With a prior :math:`\epsilon \sim N(\epsilon_0, s_\epsilon^2)`
(``radius_sigma`` = :math:`s_\epsilon > 0`), :math:`\epsilon` is fitted with the
locations: the prior is one more residual :math:`(\epsilon - \epsilon_0)/s_\epsilon`
(one more datum, one more unknown: the degrees of freedom stay K - 2) and enters
the covariance. ``radius_sigma = 0`` is the papers' exact model (no
:math:`\epsilon`). Scaling the object by :math:`1 + a` gives exactly the readings
of radii :math:`r/(1 + a)`, so a part-size error lands in :math:`\epsilon` too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.geometry.periodic import wrap_angle
from tactloc.geometry.profile import EVAL_BLOCK, Profile
from tactloc.localize.noise import NO_PRIOR, FingerPrior, Noise, pair_variance, reading_weights
from tactloc.localize.readings import Readings

__all__ = [
    "OneFingerFit",
    "TwoFingerFit",
    "fit_one_finger",
    "fit_two_finger_seeds",
    "fit_two_fingers",
    "noise_correlation",
    "outliers",
]


#: Relative tolerances of the Levenberg-Marquardt refinement: sigma_ref to ~1e-12 m.
FIT_XTOL = 1e-12
#: The same for a seed's fit on a subset of the readings, which only has to find
#: its basin (it is refined on all of them): ~1e-9 m, still 1e-4 of any sigma_s.
#: Where chi2 stays far from zero (a misfit) Levenberg-Marquardt converges only
#: linearly, and the last digits to FIT_XTOL took half of such a fit's evaluations.
SEED_XTOL = 1e-8
#: Most evaluations of one Levenberg-Marquardt run. A fit that has not converged
#: by then is wandering (readings of another shape: up to 170 evaluations); one
#: that fits converges in under 30 on the bundled shapes. It is reported as it
#: stands: its chi2 then says that it does not fit.
FIT_MAX_EVALUATIONS = 60
#: A seed's first run (``limit`` given) gets this many evaluations: fits that fit
#: converge well within it; a run cut short goes on unless it is hopeless, in runs
#: of as many, FIT_MAX_EVALUATIONS more at most, while it is not stalled far off.
SEED_EVALUATIONS = 20
#: A seed's run that ends above this multiple of its readings' acceptance limit (its
#: largest HOPELESS_TRIM of residuals left out) is hopeless: it is reported as it
#: stands, without more runs, the weights' refresh or the outliers' second run.
HOPELESS_FACTOR = 50.0
#: A seed's run that ends above FAR_FACTOR times the limit (trimmed) and whose second
#: half lowered chi2 by less than this fraction has stalled off any fit, and the fit
#: stops there (judged within the run, it saves the further run that used to tell
#: it: 4-14 evaluations of a misfit polishing its minimum to the tolerance, a fifth
#: of a refusal's time). Measured on 2800 seed fits that ran past SEED_EVALUATIONS
#: (``benchmarks/active_touch.py --fingers 2``, ``benchmarks/realism.py``): every
#: one that ended fitting was below 1.5 times the limit or still falling by 10 % a
#: run; readings of another shape stall at 10-50 times, polishing a minimum that
#: does not fit to FIT_XTOL.
STALL_FRACTION = 0.01
FAR_FACTOR = 2.0
#: A reading whose weighted residual exceeds this many times the robust scale of
#: all residuals is an outlier (a spike): Gaussian noise goes that far once in
#: 5e8 readings.
OUTLIER_SIGMAS = 6.0
#: At most this fraction of the readings is rejected; more is not spikes but a
#: misfit (another object, a slip) and is left for the chi2 test to judge.
MAX_OUTLIER_FRACTION = 0.05
#: Outliers come alone or in short runs: a run of more readings is a lasting
#: step (a slip), never rejected.
MAX_OUTLIER_RUN = 3


#: Residual correlation below this many standard errors (1/sqrt(K)) is white noise.
CORRELATION_SIGNIFICANCE = 2.0
#: The most correlation time (s) taken as sensor noise: slower structure in the
#: residuals is a misfit (another object, a slip), left to the chi2 test.
MAX_CORRELATION_TIME = 0.05
#: Lag at which the residuals must still look like AR(1) noise (rho_k ~ rho_1^k)...
AR1_CHECK_LAG = 4
#: ... within this much (a smooth misfit keeps rho_k near 1).
AR1_SLACK = 0.2


def noise_correlation(z: FloatArray, dt: float) -> tuple[float, float]:
    """(lag-1 correlation, covariance inflation) of weighted residuals ``z`` (K,) at spacing ``dt``.

    Sensor noise correlated as AR(1) (correlation time tau = -dt / ln rho) leaves
    the fit unbiased but makes its covariance too small by about
    ``(1 + rho) / (1 - rho)`` (the effective number of independent readings is
    ``K (1 - rho) / (1 + rho)``). Only correlation that looks like such noise is
    taken: significant, decaying as rho^k, and with tau at most
    :data:`MAX_CORRELATION_TIME`; otherwise (1.0 inflation) the residuals' structure
    is a misfit for the chi2 test to judge.
    """
    k = z.size
    if k < 4 * AR1_CHECK_LAG or not dt > 0:
        return 0.0, 1.0
    zc = z - z.mean()
    var = float(zc @ zc)
    if var <= 0:
        return 0.0, 1.0
    rho = float(zc[:-1] @ zc[1:]) / var
    if rho <= CORRELATION_SIGNIFICANCE / np.sqrt(k):
        return 0.0, 1.0
    rho_k = float(zc[:-AR1_CHECK_LAG] @ zc[AR1_CHECK_LAG:]) / var
    if rho > float(np.exp(-dt / MAX_CORRELATION_TIME)):
        return rho, 1.0  # slower than sensor noise: structure, not noise
    if rho_k > rho**AR1_CHECK_LAG + AR1_SLACK:
        return rho, 1.0  # not decaying like AR(1) noise: a misfit
    return rho, (1 + rho) / (1 - rho)


def outliers(z: FloatArray, budget: float | None = None, ends: bool = False) -> NDArray[np.bool_]:
    """Which weighted residuals ``z`` (K,) are isolated spikes (see :data:`OUTLIER_SIGMAS`).

    The scale is the residuals' own (1.4826 x the median absolute value, at least
    1: the stated noise), so a misstated noise does not make every reading an
    outlier. None is rejected when the outliers are more than ``budget`` (default
    :data:`MAX_OUTLIER_FRACTION` of K) or come in a run longer than
    :data:`MAX_OUTLIER_RUN`; a run that reaches the first or the last reading is
    never rejected (whether it ends, as a spike does, cannot be seen: it may be a
    slip's lasting step), unless ``ends`` (a continuation: what came before is
    known, and its last readings are left out as a live judge leaves them pending,
    for the next readings to confirm).
    """
    scale = max(1.4826 * float(np.median(np.abs(z))), 1.0)
    bad = np.abs(z) > OUTLIER_SIGMAS * scale
    for edge in () if ends else (bad, bad[::-1]):  # leave runs at either end alone
        k = int(np.argmin(edge)) if not edge.all() else edge.size
        edge[:k] = False
    n = int(np.count_nonzero(bad))
    if n == 0 or n > (MAX_OUTLIER_FRACTION * z.size if budget is None else budget):
        return np.zeros(z.shape, dtype=bool)
    edges = np.diff(np.r_[0, bad.astype(np.int8), 0])
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    if runs.max() > MAX_OUTLIER_RUN:
        return np.zeros(z.shape, dtype=bool)
    return np.asarray(bad)


@dataclass(frozen=True)
class OneFingerFit:
    """A least-squares fit of (sigma, C[, eps][, tau]).

    Attributes
    ----------
    sigma_ref : float
        s + r u at the last reading, metres (unwrapped): the current contact is
        ``sigma_ref - r u_last``.
    offset : float
        C = theta_B + pi/2, radians.
    covariance : ndarray, shape (n, n)
        Of (sigma_ref, offset[, eps][, tau]), n = 2 to 4.
    chi2 : float
        Including the priors' terms when eps or tau is fitted.
    dof : int
    residual : float
        RMS of the unweighted angle residuals, radians.
    eps : float
        Fitted relative radius error (0 when not fitted).
    u_ref : float
        u at the last reading (the reference of eps).
    outliers : tuple of int
        Readings left out as isolated spikes (:func:`outliers`); chi2, dof and
        residual are over the others.
    correlation_time : float
        Seconds: the correlation time of the noise found in the residuals, by
        which the covariance was inflated (:func:`noise_correlation`); 0: white.
    noise_like : bool
        Whether the residuals look like sensor noise (white, or AR(1) within bounds).
    prior_chi2 : float
        The priors' part of ``chi2``.
    eps_sigma : float
        1-sigma of eps (nan when not fitted).
    latency, latency_sigma : float
        Fitted contact-stream latency left after the readings' realignment,
        seconds, and its 1-sigma (0 and nan when not fitted).
    rate_ref : float
        du/dt at the last reading (the reference of the latency's path shift).
    u_gain, u_gain_sigma : float
        Fitted gain g of the contact angle (u recorded as (1 + g) u) and its
        1-sigma (0 and nan when not fitted).
    radius_error, radius_error_sigma : float
        The effective radius's relative error, (1 + eps)(1 + g) - 1, and its
        1-sigma (eps and ``eps_sigma`` without a gain; 0 and nan when neither is fitted).
    inflation : float
        The factor (>= 1) by which correlated noise inflated the covariance: a
        chi2 difference divided by it is one of independent readings.
    """

    sigma_ref: float
    offset: float
    covariance: FloatArray
    chi2: float
    dof: int
    residual: float
    eps: float = 0.0
    u_ref: float = 0.0
    outliers: tuple[int, ...] = ()
    correlation_time: float = 0.0
    noise_like: bool = True
    prior_chi2: float = 0.0
    eps_sigma: float = float("nan")
    latency: float = 0.0
    latency_sigma: float = float("nan")
    rate_ref: float = 0.0
    u_gain: float = 0.0
    u_gain_sigma: float = float("nan")
    radius_error: float = 0.0
    radius_error_sigma: float = float("nan")
    inflation: float = 1.0
    #: every fitted parameter, in the order of ``covariance`` (a warm start's ``x0``)
    parameters: FloatArray | None = None

    def s_at(self, u: FloatArray, radius: float, rate: FloatArray | None = None) -> FloatArray:
        """Contact arc lengths (unwrapped) at contact angles ``u`` (and rates ``rate``, needed
        when a latency was fitted), with the fitted radius and latency."""
        return _path(
            self.sigma_ref, radius, self.eps, self.u_ref, u, self.latency, rate, self.rate_ref
        )


def _path(
    sigma_ref: float | FloatArray,
    radius: float,
    eps: float | FloatArray,
    u_ref: float,
    u: FloatArray,
    tau: float | FloatArray = 0.0,
    rate: FloatArray | None = None,
    rate_ref: float = 0.0,
) -> FloatArray:
    """``s = sigma_ref - r u_ref - r (1 + eps) (v - v_ref)`` with ``v = u + tau du/dt``.

    v is the contact angle with the latency tau taken out; the path is referred
    to the last reading, so ``sigma_ref - r u_ref`` is the current contact
    whatever eps and tau.
    """
    v = np.asarray(u, dtype=float) - u_ref
    if rate is not None and (isinstance(tau, np.ndarray) or tau):  # (an array: fitted)
        v = v + tau * (np.asarray(rate, dtype=float) - rate_ref)
    return np.asarray(sigma_ref - radius * u_ref - radius * (1.0 + eps) * v)


def _inverse(jm: FloatArray) -> FloatArray:
    n = jm.shape[1]
    try:
        return np.asarray(np.linalg.inv(jm.T @ jm))
    except np.linalg.LinAlgError:
        return np.full((n, n), np.inf)


def _gain_and_radius(
    x: FloatArray, cov: FloatArray, i_eps: int | None, i_g: int | None
) -> tuple[float, float, float, float]:
    """(u gain g, its sigma, the physical radius error, its sigma) from the fitted
    eps (the radius in the sensor's units of u) and gamma = g / (1 + g).

    u recorded as (1 + g) u_true rolls the path by r (1 + eps) per recorded radian,
    so the effective radius is r (1 + eps) (1 + g).
    """
    e = float(x[i_eps]) if i_eps is not None else 0.0
    if i_g is None:
        return 0.0, float("nan"), e, _sd(cov, i_eps)
    gamma = float(x[i_g])
    g = gamma / (1.0 - gamma)
    dg = 1.0 / (1.0 - gamma) ** 2  # dg/dgamma
    g_sd = _sd(cov, i_g) * dg
    if i_eps is None:
        return g, g_sd, g, g_sd
    # eps_phys = (1 + e)(1 + g) - 1: gradient in (e, gamma)
    grad = np.array([1.0 + g, (1.0 + e) * dg])
    sub = cov[np.ix_([i_eps, i_g], [i_eps, i_g])]
    var = float(grad @ sub @ grad) if np.all(np.isfinite(sub)) else float("inf")
    return g, g_sd, (1.0 + e) * (1.0 + g) - 1.0, float(np.sqrt(max(var, 0.0)))


def _sd(cov: FloatArray, slot: int | None) -> float:
    """1-sigma of parameter ``slot`` (nan when it was not fitted)."""
    if slot is None:
        return float("nan")
    return float(np.sqrt(max(float(cov[slot, slot]), 0.0)))


#: The share of the largest residuals left out when judging a fit hopeless (spikes
#: are refitted without, not judged).
HOPELESS_TRIM = 0.02


def _stalled(history: list[float]) -> bool:
    """Whether the least chi2 of a run's evaluations ``history`` fell by less than
    :data:`STALL_FRACTION` over the run's second half."""
    half = len(history) // 2
    if half == 0:
        return False
    before, after = min(history[: len(history) - half]), min(history)
    return bool(math.isfinite(before) and after > (1.0 - STALL_FRACTION) * before)


def _trimmed(z: FloatArray) -> float:
    """The sum of squares of the weighted residuals ``z``, their largest HOPELESS_TRIM
    left out."""
    sq = np.sort(np.asarray(z, dtype=float) ** 2)
    return float(np.sum(sq[: max(1, int(np.ceil((1.0 - HOPELESS_TRIM) * sq.size)))]))


def _beyond(z: FloatArray, level: float) -> bool:
    """Whether :func:`_trimmed` of ``z`` exceeds ``level``."""
    return _trimmed(z) > level


#: Weights (they follow kappa at the solution) that changed by less than this fraction
#: in a fit are not refitted: the solution would move by about this fraction of its
#: sigma.
WEIGHT_REFRESH_TOLERANCE = 1e-3


def _refreshed(
    old: FloatArray, new: FloatArray, z: FloatArray, limit: float | None
) -> tuple[FloatArray, bool]:
    """The new weights, and whether refitting with them is pointless: they are within
    WEIGHT_REFRESH_TOLERANCE of the old, or (a seed's fit, ``limit`` given) even their
    largest drop leaves chi2 (its weighted residuals ``z`` now) above FAR_FACTOR times
    the limit: the refit ends in the same basin, which does not fit."""
    ratio = np.where(old > 0, new / np.where(old > 0, old, 1.0), 1.0)
    if bool(np.all(np.abs(ratio - 1.0) <= WEIGHT_REFRESH_TOLERANCE)):
        return new, True
    floor = float(np.min(ratio[old > 0], initial=1.0)) ** 2 * _trimmed(z)
    return new, limit is not None and floor > FAR_FACTOR * limit


def conditional_start(
    parameters: FloatArray, covariance: FloatArray, j: int, value: float
) -> FloatArray:
    """Where a fit's other parameters go, to first order, with parameter ``j`` held at
    ``value``: ``x + C[:, j] / C[j, j] (value - x_j)`` (the minimum of the quadratic model
    of chi2 on that line; a held fit's start, :func:`tactloc.localize.pipeline.profiled`).
    """
    x = np.array(parameters, dtype=float)
    cov = np.asarray(covariance, dtype=float)
    delta = value - float(x[j])
    if cov.shape == (x.size, x.size) and np.all(np.isfinite(cov[:, j])) and cov[j, j] > 0:
        x = x + cov[:, j] / cov[j, j] * delta
    x[j] = value
    return x


def _lm(
    res: Callable[[FloatArray], FloatArray],
    jac: Callable[[FloatArray], FloatArray],
    x: FloatArray,
    budget: int,
    tol: float = FIT_XTOL,
) -> tuple[FloatArray, FloatArray, bool]:
    """MINPACK's Levenberg-Marquardt (``lmder``, through :func:`scipy.optimize.leastsq`)
    from ``x`` with at most ``budget`` evaluations: (solution, residuals there, whether it
    converged rather than ran out of evaluations).

    ``leastsq`` rather than ``least_squares(method="lm")``: the same routine, with
    the variables scaled by the Jacobian's column norms as ``least_squares`` does by
    default since SciPy 1.16 (``x_scale="jac"``), called without the layer that
    copies and checks every iterate (a fifth of a fit's time).
    """
    from scipy.optimize import leastsq

    sol, _, info, _, ier = leastsq(
        res, x, Dfun=jac, full_output=True, ftol=tol, xtol=tol, gtol=tol,
        maxfev=budget,
    )  # fmt: skip
    return np.atleast_1d(np.asarray(sol, dtype=float)), np.asarray(info["fvec"]), ier != 5


def _solve(
    res: Callable[[FloatArray], FloatArray],
    jac: Callable[[FloatArray], FloatArray],
    x: FloatArray,
    pin: float | tuple[int, float] | None,
    limit: float | None = None,
    tol: float = FIT_XTOL,
) -> FloatArray:
    """Levenberg-Marquardt from ``x``; with ``pin`` one parameter held where ``x`` has it.

    ``pin`` is a value for parameter 0 or a pair (index, value); ``x`` must hold
    the value already. With ``limit`` (the readings' acceptance limit of chi2: a
    seed's fit) a run first gets :data:`SEED_EVALUATIONS`; one that has not
    converged by then goes on, in runs of as many, only while it is neither
    hopeless (:data:`HOPELESS_FACTOR`) nor stalled far off (:data:`STALL_FRACTION`).
    """
    if pin is None:
        if limit is None:
            return _lm(res, jac, x, FIT_MAX_EVALUATIONS, tol)[0]
        history: list[float] = []  # chi2 at every evaluation of the current run

        def tracked(p: FloatArray) -> FloatArray:
            z = res(p)
            ss = float(z @ z)
            history.append(ss if math.isfinite(ss) else math.inf)
            return z

        for _ in range(1 + FIT_MAX_EVALUATIONS // SEED_EVALUATIONS):
            history.clear()
            x, fun, converged = _lm(tracked, jac, x, SEED_EVALUATIONS, tol)
            level = _trimmed(fun)
            if converged or level > HOPELESS_FACTOR * limit:
                break
            if level > FAR_FACTOR * limit and _stalled(history):
                break
        return x
    i = 0 if not isinstance(pin, tuple) else pin[0]
    free = np.arange(x.size) != i
    base = x.copy()

    def whole(q: FloatArray) -> FloatArray:
        p: FloatArray = base.copy()
        p[free] = q
        return p

    q = _lm(
        lambda q: res(whole(q)), lambda q: jac(whole(q))[:, free], x[free], FIT_MAX_EVALUATIONS, tol
    )
    return whole(q[0])


def fit_one_finger(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    sigma0: float,
    finger: int = 0,
    prior: FingerPrior = NO_PRIOR,
    pin: float | None = None,
    drop: tuple[int, ...] | None = None,
    limit: float | None = None,
    x0: FloatArray | None = None,
) -> OneFingerFit:
    """Refine sigma = s + r u from ``sigma0`` by Levenberg-Marquardt over all readings.

    With ``prior.fitted`` the relative radius error eps is fitted too, with
    ``prior.latency_fitted`` the latency left after realignment (module docstring).
    ``pin`` fixes sigma (the current contact plus r u at the last reading) at
    that value and fits the rest: a point of the profile likelihood
    (:func:`tactloc.localize.pipeline.profiled`). ``drop`` leaves these readings
    out as outliers instead of finding them (so that chi2 stays comparable with
    the fit they came from). ``limit``: the readings' acceptance limit of chi2,
    given for a seed's fit: its runs are budgeted (:func:`_solve`), and a run
    that ends hopeless (:data:`HOPELESS_FACTOR`) is returned as it stands,
    without the weights' refresh and the outliers' second run. ``x0``: every
    parameter's start, in the order of the fit's ``parameters`` (a warm start,
    e.g. :func:`conditional_start`; ``pin`` still holds sigma), in place of
    ``sigma0`` and the priors' means.
    """
    r = readings.radii[finger]
    u = readings.u[finger]
    ur = float(u[-1])
    du = u - ur
    fit_eps, fit_tau, fit_g = prior.fitted, prior.latency_fitted, prior.gain_fitted
    rate = readings.rates()[finger] if fit_tau else np.zeros_like(u)
    drate = rate - rate[-1]
    # parameter layout: sigma, C, [eps], [tau], [gamma]
    i_eps = 2 if fit_eps else None
    i_tau = (2 + fit_eps) if fit_tau else None
    i_g = (2 + fit_eps + fit_tau) if fit_g else None
    sigmas = np.array(
        [prior.sigma] * fit_eps + [prior.latency_sigma] * fit_tau + [prior.gain_sigma] * fit_g
    )
    means = np.array([prior.mean] * fit_eps + [0.0] * (fit_tau + fit_g))

    def unpack(p: FloatArray) -> tuple[float, float]:
        return (
            float(p[i_eps]) if i_eps is not None else 0.0,
            float(p[i_tau]) if i_tau is not None else 0.0,
        )

    def path(p: FloatArray) -> FloatArray:
        e, tau = unpack(p)
        return _path(p[0], r, e, ur, u, tau, rate, rate[-1])

    factors = readings.variance_factors(finger)

    def weights(p: FloatArray) -> FloatArray:
        return reading_weights(noise, r, profile.curvature(path(p)), factors)

    y = readings.angle[finger] + u
    if x0 is not None and np.size(x0) == 2 + sigmas.size:
        x = np.array(x0, dtype=float)
        if pin is not None:
            x[0] = pin
    else:
        psi0 = profile.tangent_angle(sigma0 - r * u)
        c0 = float(np.angle(np.mean(np.exp(1j * (y - psi0)))))
        x = np.r_[sigma0 if pin is None else pin, c0, means]
    cache: dict[tuple[float, ...], tuple[FloatArray, FloatArray]] = {}

    def at(p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """psi and kappa at the contacts for these parameters (residual and Jacobian share it)."""
        key = (float(p[0]), *unpack(p))
        if key not in cache:
            cache.clear()
            cache[key] = profile.psi_kappa(path(p))
        return cache[key]

    def prior_res(p: FloatArray) -> FloatArray:
        return np.asarray((p[2:] - means) / sigmas)

    def model_y(p: FloatArray) -> FloatArray:
        gamma = float(p[i_g]) if i_g is not None else 0.0
        return np.asarray(y + unpack(p)[1] * rate - gamma * du)

    # the Jacobian's rows of the priors are constant: filled once, copied per call
    m = u.size
    jac_template = np.zeros((m + sigmas.size, 2 + sigmas.size))
    jac_template[m:, 2:] = np.diag(1.0 / sigmas) if sigmas.size else 0.0

    def columns(w: FloatArray, k: FloatArray, p: FloatArray) -> FloatArray:
        e, tau = unpack(p)
        jm: FloatArray = jac_template.copy()
        jm[:m, 0] = -w * k
        jm[:m, 1] = -w
        if i_eps is not None:
            jm[:m, i_eps] = w * k * r * (du + tau * drate)
        if i_tau is not None:
            jm[:m, i_tau] = w * (rate + k * r * (1.0 + e) * drate)
        if i_g is not None:
            jm[:m, i_g] = -w * du
        return jm

    keep = np.ones(u.size)
    if drop is not None:
        keep[list(drop)] = 0.0
    # a second time without the outliers the first one found (unless they are given)
    hopeless = False
    for attempt in range(1 if drop is not None else 2):
        w = weights(x) * keep
        for _ in range(2):  # weights depend (weakly) on kappa at the solution: refresh once

            def res(p: FloatArray, w: FloatArray = w) -> FloatArray:
                return np.concatenate((w * wrap_angle(model_y(p) - p[1] - at(p)[0]), prior_res(p)))

            def jac(p: FloatArray, w: FloatArray = w) -> FloatArray:
                return columns(w, at(p)[1], p)

            x = _solve(res, jac, x, pin, limit)
            if limit is not None and _beyond(res(x)[: u.size], HOPELESS_FACTOR * limit):
                hopeless = True
                break
            w, settled = _refreshed(w, weights(x) * keep, res(x)[: u.size], limit)
            if settled:
                break
        w = weights(x) * keep
        psi_x, kappa_x = profile.psi_kappa(path(x))
        raw = wrap_angle(model_y(x) - x[1] - psi_x)
        found = attempt == 0 and drop is None and not hopeless
        bad = outliers(w * raw) if found else np.zeros(u.size, dtype=bool)
        if not bad.any():
            break
        keep = (~bad).astype(float)
    inl, rho, inflation, dt = _residual_stats(w * raw, keep, readings.t)
    cov = _inverse(columns(w / np.sqrt(inflation), kappa_x, x))
    e, tau = unpack(x)
    gain, gain_sd, rad, rad_sd = _gain_and_radius(x, cov, i_eps, i_g)
    return OneFingerFit(
        sigma_ref=float(x[0]),
        offset=float(wrap_angle(np.array([x[1]]))[0]),
        covariance=cov,
        chi2=float(np.sum((w * raw) ** 2) + np.sum(prior_res(x) ** 2)),
        prior_chi2=float(np.sum(prior_res(x) ** 2)),
        dof=int(np.count_nonzero(inl) - 2),
        residual=float(np.sqrt(np.mean(raw[inl] ** 2))),
        eps=e,
        u_ref=ur,
        outliers=tuple(int(k) for k in np.flatnonzero(~inl)),
        correlation_time=_tau(rho, inflation, dt),
        noise_like=_noise_like((w * raw)[inl], rho, inflation),
        eps_sigma=_sd(cov, i_eps),
        latency=tau,
        latency_sigma=_sd(cov, i_tau),
        rate_ref=float(rate[-1]),
        u_gain=gain,
        u_gain_sigma=gain_sd,
        radius_error=rad,
        radius_error_sigma=rad_sd,
        inflation=float(inflation),
        parameters=np.asarray(x, dtype=float).copy(),
    )


def _residual_stats(
    z: FloatArray, keep: FloatArray, t: FloatArray
) -> tuple[NDArray[np.bool_], float, float, float]:
    """Readings kept, the residuals' lag-1 correlation and covariance inflation, the spacing."""
    inl = keep > 0
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    rho, inflation = noise_correlation(z[inl], dt)
    return inl, rho, inflation, dt


def _noise_like(z: FloatArray, rho: float, inflation: float) -> bool:
    """Whether residuals look like sensor noise: white, or AR(1) within the bound."""
    return inflation > 1 or rho <= CORRELATION_SIGNIFICANCE / np.sqrt(max(z.size, 1))


def _tau(rho: float, inflation: float, dt: float) -> float:
    """The noise correlation time (s) behind an inflation, 0 when none was applied."""
    return float(-dt / np.log(rho)) if inflation > 1 and 0 < rho < 1 else 0.0


@dataclass(frozen=True)
class TwoFingerFit:
    """A least-squares fit of (sigma_0, sigma_1[, D][, eps_i][, tau_i]) for two fingers on a
    free object.

    With y_k = (angle_0 + u_0)_k - (angle_1 + u_1)_k the geometry gives
    y_k = psi(s_0k) - psi(s_1k) + D: the object's rotation cancels. D is the
    offset between the fingers' angle references, 0 when the angles are
    calibrated (then it is not fitted). Each finger's path is as for one finger
    (:class:`OneFingerFit`), with eps_i and the latency tau_i fitted under its prior.

    Attributes
    ----------
    sigma_ref : (float, float)
        s + r_0 u_0 and sigma + r_1 u_1 at the last reading, metres (unwrapped).
    offset : float
        D, radians.
    covariance : ndarray, shape (2, 2)
        Of (sigma_ref[0], sigma_ref[1]) (D, eps and tau profiled out).
    chi2, dof, residual : as for :class:`OneFingerFit`.
    eps, eps_sigma : (float, float)
        Fitted relative radius errors and their 1-sigma (0 and nan when not fitted).
    u_ref : (float, float)
        u of each finger at the last reading.
    outliers : tuple of int
        Readings left out as isolated spikes, as for :class:`OneFingerFit`.
    correlation_time, noise_like, prior_chi2 : as for :class:`OneFingerFit`.
    latency, latency_sigma : (float, float)
        Fitted latency of each finger's contact stream left after realignment,
        seconds, and its 1-sigma (0 and nan when not fitted).
    rate_ref : (float, float)
        du/dt of each finger at the last reading.
    u_gain, u_gain_sigma, radius_error, radius_error_sigma : (float, float)
        Per finger, as for :class:`OneFingerFit`.
    inflation : float
        As for :class:`OneFingerFit`.
    parameters : ndarray, shape (n,)
        Every fitted parameter, in the layout (sigma_0, sigma_1, [D], [eps_i], [tau_i],
        [gamma_i]); ``parameter_covariance`` (n, n) their covariance.
    names : tuple of str
        The layout's names (``s0``, ``s1``, ``offset``, ``eps{i}``, ``latency{i}``, ``gamma{i}``).
    """

    sigma_ref: tuple[float, float]
    offset: float
    covariance: FloatArray
    chi2: float
    dof: int
    residual: float
    eps: tuple[float, float] = (0.0, 0.0)
    eps_sigma: tuple[float, float] = (float("nan"), float("nan"))
    u_ref: tuple[float, float] = (0.0, 0.0)
    outliers: tuple[int, ...] = ()
    correlation_time: float = 0.0
    noise_like: bool = True
    prior_chi2: float = 0.0
    latency: tuple[float, float] = (0.0, 0.0)
    latency_sigma: tuple[float, float] = (float("nan"), float("nan"))
    rate_ref: tuple[float, float] = (0.0, 0.0)
    u_gain: tuple[float, float] = (0.0, 0.0)
    u_gain_sigma: tuple[float, float] = (float("nan"), float("nan"))
    radius_error: tuple[float, float] = (0.0, 0.0)
    radius_error_sigma: tuple[float, float] = (float("nan"), float("nan"))
    inflation: float = 1.0
    parameters: FloatArray | None = None
    parameter_covariance: FloatArray | None = None
    names: tuple[str, ...] = ()

    def s_at(
        self, finger: int, u: FloatArray, radius: float, rate: FloatArray | None = None
    ) -> FloatArray:
        """Finger ``finger``'s contact arc lengths (unwrapped) at contact angles ``u`` (and
        rates ``rate``, needed when a latency was fitted)."""
        i = finger
        return _path(
            self.sigma_ref[i], radius, self.eps[i], self.u_ref[i], u,
            self.latency[i], rate, self.rate_ref[i],
        )  # fmt: skip


class _PairModel:
    r"""The model of :func:`fit_two_fingers`, batched over parameter vectors.

    Parameters ``P`` have shape (K, n_par), in the fit's layout: sigma_0,
    sigma_1, [D], the radius error eps of each finger with a fitted radius,
    the latency tau of each with a fitted latency, the u gain of each with a
    fitted gain. The residual of reading k is

    .. math::

        w_k\,\mathrm{wrap}\big(y_k + \tau_0 \dot u_{0k} - \tau_1 \dot u_{1k}
        - \psi(s_{0k}) + \psi(s_{1k}) - D\big),

    :math:`y = (angle_0 + u_0) - (angle_1 + u_1)` less the fitted gains' terms,
    followed by one residual per fitted calibration parameter (its prior).
    """

    def __init__(
        self,
        profile: Profile,
        readings: Readings,
        noise: Noise,
        calibrated: bool,
        priors: tuple[FingerPrior, FingerPrior],
    ) -> None:
        self.profile = profile
        self.noise = noise
        self.calibrated = calibrated
        self.r = readings.radii[:2]
        u = self.u = readings.u[:2]
        self.ur = (float(u[0, -1]), float(u[1, -1]))
        self.du = u - u[:, -1:]
        self.y = (readings.angle[0] + u[0]) - (readings.angle[1] + u[1])
        nd = self.nd = 0 if calibrated else 1
        any_tau = any(p.latency_fitted for p in priors)
        self.rate = readings.rates()[:2] if any_tau else np.zeros_like(u)
        self.drate = self.rate - self.rate[:, -1:]
        fingers = range(2)
        self.eps_slot = {
            i: 2 + nd + k for k, i in enumerate(i for i in fingers if priors[i].fitted)
        }
        first = 2 + nd + len(self.eps_slot)
        self.tau_slot = {
            i: first + k for k, i in enumerate(i for i in fingers if priors[i].latency_fitted)
        }
        first += len(self.tau_slot)
        self.g_slot = {
            i: first + k for k, i in enumerate(i for i in fingers if priors[i].gain_fitted)
        }
        self.sigmas = np.array(
            [priors[i].sigma for i in self.eps_slot]
            + [priors[i].latency_sigma for i in self.tau_slot]
            + [priors[i].gain_sigma for i in self.g_slot]
        )
        self.means = np.array(
            [priors[i].mean for i in self.eps_slot]
            + [0.0] * (len(self.tau_slot) + len(self.g_slot))
        )
        self.n = u.shape[1]
        self.n_par = 2 + nd + self.sigmas.size
        self.factors = (readings.variance_factors(0), readings.variance_factors(1))
        # the Jacobian's rows of the priors are constant: filled once, copied per call
        self.jac_template = np.zeros((self.n + self.sigmas.size, self.n_par))
        if self.sigmas.size:
            self.jac_template[self.n :, 2 + nd :] = np.diag(1.0 / self.sigmas)

    def eps_tau(self, P: FloatArray) -> tuple[list[FloatArray | float], list[FloatArray | float]]:
        """Each finger's eps and tau: shape (K, 1) each for ``P`` (K, n_par), scalars for
        ``P`` (n_par,); the float 0 where not fitted."""
        e: list[FloatArray | float] = [0.0, 0.0]
        tau: list[FloatArray | float] = [0.0, 0.0]
        for i, j in self.eps_slot.items():
            e[i] = _column(P, j)
        for i, j in self.tau_slot.items():
            tau[i] = _column(P, j)
        return e, tau

    def paths(self, P: FloatArray) -> FloatArray:
        """Both fingers' contact arc lengths at every reading, shape (K, 2n) (finger 0's
        first; (2n,) for ``P`` (n_par,)): :func:`_path`'s, with its differences taken
        once."""
        e, tau = self.eps_tau(P)
        n = self.n
        out = np.empty((*P.shape[:-1], 2 * n))
        for i in (0, 1):
            part = out[..., i * n : (i + 1) * n]
            v = self.du[i] + tau[i] * self.drate[i] if i in self.tau_slot else self.du[i]
            np.multiply(self.r[i] * (1.0 + e[i]), v, out=part)
            np.subtract(_column(P, i) - self.r[i] * self.ur[i], part, out=part)
        return out

    def weights(self, P: FloatArray) -> FloatArray:
        """1 / the readings' sigma at the paths of ``P``, shape (K, n) ((n,) for ``P``
        (n_par,))."""
        k = self.profile.curvature(self.paths(P).ravel()).reshape(*P.shape[:-1], -1)
        n = self.n
        var = pair_variance(
            self.noise, (self.r[0], self.r[1]), k[..., :n], k[..., n:], self.factors
        )
        return np.asarray(1.0 / np.sqrt(var))

    def model(self, P: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """psi(s_0) - psi(s_1), kappa(s_0), kappa(s_1), shape (K, n) each ((n,) for ``P``
        (n_par,))."""
        psi, kap = self.profile.psi_kappa(self.paths(P).ravel())  # one call: its fixed cost once
        shape = (*P.shape[:-1], 2 * self.n)
        psi, kap = psi.reshape(shape), kap.reshape(shape)
        n = self.n
        return psi[..., :n] - psi[..., n:], kap[..., :n], kap[..., n:]

    def model_y(self, P: FloatArray) -> FloatArray:
        """The readings' side of the residual, shape (K, n) ((n,) for ``P`` (n_par,))."""
        _, tau = self.eps_tau(P)
        out = self.y + tau[0] * self.rate[0] - tau[1] * self.rate[1]
        for i, j in self.g_slot.items():  # absolute u: calibrated angles keep the constant
            out = out - _SIGN[i] * _column(P, j) * self.u[i]
        return np.asarray(out)

    def offset(self, P: FloatArray) -> FloatArray | float:
        """D, shape (K, 1) (a scalar for ``P`` (n_par,); 0 with calibrated angles)."""
        return 0.0 if self.calibrated else _column(P, 2)

    def prior_res(self, P: FloatArray) -> FloatArray:
        """The priors' residuals, shape (K, m) ((m,) for ``P`` (n_par,))."""
        return np.asarray((P[..., 2 + self.nd :] - self.means) / self.sigmas)

    def raw(self, P: FloatArray, m: FloatArray) -> FloatArray:
        """The readings' unweighted residuals (rad), shape of ``m`` (of :meth:`model`)."""
        return wrap_angle(self.model_y(P) - m - self.offset(P))

    def residual(self, P: FloatArray, W: FloatArray, m: FloatArray) -> FloatArray:
        """Every weighted residual, shape (K, n + m) ((n + m,) for ``P`` (n_par,)), from
        ``m`` of :meth:`model`."""
        return np.concatenate((W * self.raw(P, m), self.prior_res(P)), axis=-1)

    def columns(self, W: FloatArray, k0: FloatArray, k1: FloatArray, P: FloatArray) -> FloatArray:
        """The Jacobian of :meth:`residual`, shape (K, n + m, n_par) ((n + m, n_par) for
        ``P`` (n_par,))."""
        e, tau = self.eps_tau(P)
        k = (k0, k1)
        n, r = self.n, self.r
        template = self.jac_template
        jm: FloatArray = (
            template.copy() if P.ndim == 1 else np.repeat(template[None], P.shape[0], axis=0)
        )
        jm[..., :n, 0] = -W * k0
        jm[..., :n, 1] = W * k1
        if not self.calibrated:
            jm[..., :n, 2] = -W
        for i, j in self.eps_slot.items():
            jm[..., :n, j] = _SIGN[i] * W * k[i] * r[i] * (self.du[i] + tau[i] * self.drate[i])
        for i, j in self.tau_slot.items():
            jm[..., :n, j] = (
                _SIGN[i] * W * (self.rate[i] + k[i] * r[i] * (1.0 + e[i]) * self.drate[i])
            )
        for i, j in self.g_slot.items():
            jm[..., :n, j] = -_SIGN[i] * W * self.u[i]
        return jm

    def starts(self, starts: FloatArray, pin: tuple[int, float] | None = None) -> FloatArray:
        """Every parameter's start, shape (K, n_par), from ``starts`` (K, 2) (sigma_0,
        sigma_1): D from the circular mean of the residuals, the calibration at its
        prior means."""
        base = np.array(starts, dtype=float).reshape(-1, 2)
        if pin is not None:
            base[:, pin[0]] = pin[1]
        k = base.shape[0]
        x = np.concatenate(
            (base, np.zeros((k, self.nd)), np.broadcast_to(self.means, (k, self.means.size))),
            axis=1,
        )
        if not self.calibrated:
            x[:, 2] = np.angle(np.mean(np.exp(1j * (self.model_y(x) - self.model(x)[0])), axis=1))
        return x


#: Signs of the two fingers' terms in the residual (finger 0's minus finger 1's).
_SIGN = (1.0, -1.0)


def _column(P: FloatArray, j: int) -> FloatArray | float:
    """Parameter ``j`` of ``P``: shape (K, 1) for ``P`` (K, n_par), so that it
    broadcasts over readings; a scalar for ``P`` (n_par,) (a scalar's arithmetic is
    several times an array's speed, and a single fit is mostly such arithmetic)."""
    return P[:, j : j + 1] if P.ndim == 2 else P[j]


def fit_two_fingers(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    start: tuple[float, float],
    calibrated: bool = False,
    priors: tuple[FingerPrior, FingerPrior] = (NO_PRIOR, NO_PRIOR),
    pin: tuple[int, float] | None = None,
    drop: tuple[int, ...] | None = None,
    limit: float | None = None,
    x0: FloatArray | None = None,
    tol: float = FIT_XTOL,
) -> TwoFingerFit:
    """Refine (sigma_0, sigma_1) from ``start`` by Levenberg-Marquardt over all readings.

    With a fitted prior for a finger its relative radius error (and latency) is
    fitted too. ``pin = (i, value)`` fixes sigma_i at ``value`` and fits the
    rest (a point of the profile likelihood; ``drop``, ``limit`` and ``x0`` as
    in :func:`fit_one_finger`). ``tol``: Levenberg-Marquardt's relative
    tolerances (:data:`SEED_XTOL` for a seed's fit that is refined afterwards).
    """
    pm = _PairModel(profile, readings, noise, calibrated, priors)
    return _pair_fit(pm, readings, start, pin, drop, limit, x0, tol)


def _pair_fit(
    pm: _PairModel,
    readings: Readings,
    start: tuple[float, float],
    pin: tuple[int, float] | None,
    drop: tuple[int, ...] | None,
    limit: float | None,
    x0: FloatArray | None,
    tol: float,
) -> TwoFingerFit:
    """:func:`fit_two_fingers` on the model ``pm`` of its readings (the batched seed fits
    build one for all their seeds; the fits they report as they stand are
    :func:`_pair_fits_standing`'s)."""
    u = pm.u
    nd = pm.nd
    calibrated = pm.calibrated
    if x0 is not None and np.size(x0) == pm.n_par:
        x = np.array(x0, dtype=float)
        if pin is not None:
            x[pin[0]] = pin[1]
    else:
        x = pm.starts(np.array([start], dtype=float), pin)[0]
    cache: dict[tuple[float, ...], tuple[FloatArray, FloatArray, FloatArray]] = {}

    def at(p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        key = (float(p[0]), float(p[1]), *(float(v) for v in p[2 + nd :]))
        if key not in cache:
            cache.clear()
            cache[key] = pm.model(p)
        return cache[key]

    weights, prior_res, model_y, columns, model = (
        pm.weights,
        pm.prior_res,
        pm.model_y,
        pm.columns,
        pm.model,
    )

    def d_of(p: FloatArray) -> float:
        return 0.0 if calibrated else float(p[2])

    keep = np.ones(u.shape[1])
    if drop is not None:
        keep[list(drop)] = 0.0
    # a second time without the outliers the first one found (unless they are given)
    hopeless = False
    for attempt in range(1 if drop is not None else 2):
        w = weights(x) * keep
        for _ in range(2):  # weights depend weakly on the solution: refresh once

            def res(p: FloatArray, w: FloatArray = w) -> FloatArray:
                return np.concatenate(
                    (w * wrap_angle(model_y(p) - at(p)[0] - d_of(p)), prior_res(p))
                )

            def jac(p: FloatArray, w: FloatArray = w) -> FloatArray:
                _, k0, k1 = at(p)
                return columns(w, k0, k1, p)

            x = _solve(res, jac, x, pin, limit, tol)
            if limit is not None and _beyond(res(x)[: u.shape[1]], HOPELESS_FACTOR * limit):
                hopeless = True
                break
            w, settled = _refreshed(w, weights(x) * keep, res(x)[: u.shape[1]], limit)
            if settled:
                break
        w = weights(x) * keep
        d = d_of(x)
        m, k0, k1 = model(x)
        raw = wrap_angle(model_y(x) - m - d)
        found = attempt == 0 and drop is None and not hopeless
        bad = outliers(w * raw) if found else np.zeros(u.shape[1], dtype=bool)
        if not bad.any():
            break
        keep = (~bad).astype(float)
    return _pair_result(pm, readings.t, x, w, raw, keep, k0, k1)


def _pair_result(
    pm: _PairModel,
    t: FloatArray,
    x: FloatArray,
    w: FloatArray,
    raw: FloatArray,
    keep: FloatArray,
    k0: FloatArray,
    k1: FloatArray,
) -> TwoFingerFit:
    """The fit at parameters ``x`` (n_par,) of the model ``pm`` (readings at times ``t``):
    its weights ``w``, unweighted residuals ``raw`` and curvatures ``k0``, ``k1`` there
    (each (n,)), and which readings it keeps (``keep``, 1 or 0)."""
    inl, rho, inflation, dt = _residual_stats(w * raw, keep, t)
    full = _inverse(pm.columns(w / np.sqrt(inflation), k0, k1, x))
    e, tau = pm.eps_tau(x)
    eps_slot, tau_slot, g_slot = pm.eps_slot, pm.tau_slot, pm.g_slot
    rate = pm.rate
    d = 0.0 if pm.calibrated else float(x[2])
    prior = pm.prior_res(x)
    gr = [_gain_and_radius(x, full, eps_slot.get(i), g_slot.get(i)) for i in range(2)]
    return TwoFingerFit(
        sigma_ref=(float(x[0]), float(x[1])),
        offset=float(wrap_angle(np.array([d]))[0]),
        covariance=full[:2, :2],
        chi2=float(np.sum((w * raw) ** 2) + np.sum(prior**2)),
        prior_chi2=float(np.sum(prior**2)),
        dof=int(np.count_nonzero(inl) - (2 if pm.calibrated else 3)),
        residual=float(np.sqrt(np.mean(raw[inl] ** 2))),
        eps=(float(e[0]), float(e[1])),
        eps_sigma=(_sd(full, eps_slot.get(0)), _sd(full, eps_slot.get(1))),
        u_ref=pm.ur,
        outliers=tuple(int(k) for k in np.flatnonzero(~inl)),
        correlation_time=_tau(rho, inflation, dt),
        noise_like=_noise_like((w * raw)[inl], rho, inflation),
        latency=(float(tau[0]), float(tau[1])),
        latency_sigma=(_sd(full, tau_slot.get(0)), _sd(full, tau_slot.get(1))),
        rate_ref=(float(rate[0, -1]), float(rate[1, -1])),
        u_gain=(gr[0][0], gr[1][0]),
        u_gain_sigma=(gr[0][1], gr[1][1]),
        radius_error=(gr[0][2], gr[1][2]),
        radius_error_sigma=(gr[0][3], gr[1][3]),
        inflation=float(inflation),
        parameters=np.asarray(x, dtype=float).copy(),
        parameter_covariance=full,
        names=(
            "s0",
            "s1",
            *(() if pm.calibrated else ("offset",)),
            *(f"eps{i}" for i in eps_slot),
            *(f"latency{i}" for i in tau_slot),
            *(f"gamma{i}" for i in g_slot),
        ),
    )


def _pair_fits_standing(
    pm: _PairModel, readings: Readings, x: FloatArray, drops: list[tuple[int, ...] | None]
) -> list[TwoFingerFit]:
    """The fits at parameters ``x`` (K, n_par) as they stand (no iterations, weights'
    refresh or outliers' search), each without the readings of its ``drops`` entry, on
    one evaluation of the curve for them all (a seed's own pays the evaluation's fixed
    cost, most of it on a few hundred readings): how :func:`fit_two_finger_seeds`
    reports the seeds it fitted in its batch. K 2n points at most EVAL_BLOCK."""
    keep = np.ones((x.shape[0], pm.n))
    for k, drop in enumerate(drops):
        if drop is not None:
            keep[k, list(drop)] = 0.0
    w = pm.weights(x) * keep
    m, k0, k1 = pm.model(x)
    raw = pm.raw(x, m)
    return [
        _pair_result(pm, readings.t, x[k], w[k], raw[k], keep[k], k0[k], k1[k])
        for k in range(x.shape[0])
    ]


#: Levenberg-Marquardt damping of the batched seed fits at the start, relative to the
#: diagonal of J^T J (Marquardt's scaling, as MINPACK's): a Gauss-Newton step, as
#: MINPACK's first is when it is within its (wide) trust region. A valley of two
#: correlated contacts has eigenvalues of J^T J a millionth of its diagonal: a damping
#: of 1e-3 there turned the first steps towards steepest descent, and a seed near the
#: truth on the cam ended in the next minimum (8 mm off) rather than in MINPACK's; as a
#: floor, it left 20 steps short of convergence (linear). The damping then follows
#: Nielsen's rule (by how well the linear model predicted the step's gain: no
#: oscillation between a failed and a kept step, as fixed factors have), never below
#: SEED_MIN_DAMPING. (No step bound: one of 3 % of the perimeter left seeds of another
#: shape's readings at 50-100 times the limit where MINPACK's reached 1.8.)
SEED_DAMPING = 1e-9
SEED_MIN_DAMPING = 1e-12
#: A failed step's damping is at least this (Marquardt's usual start): doubling up
#: from a Gauss-Newton step's took a misfit's seeds six failed steps of their twenty.
SEED_FALLBACK_DAMPING = 1e-3
#: A batched seed fit whose damping passes this has no step left that lowers chi2:
#: it is at its minimum to rounding.
SEED_STUCK = 1e12


def fit_two_finger_seeds(
    profile: Profile,
    readings: Readings,
    noise: Noise,
    starts: FloatArray,
    calibrated: bool,
    priors: tuple[FingerPrior, FingerPrior],
    limit: float,
    tol: float = SEED_XTOL,
) -> list[TwoFingerFit]:
    """:func:`fit_two_fingers` from each of ``starts`` (S, 2), metres, with a seed's
    ``limit`` (its readings' acceptance limit of chi2), batched: every
    Levenberg-Marquardt step is taken for all seeds at once, on one evaluation of the
    curve (a seed's own fit pays an evaluation's fixed cost, which on a few hundred
    readings is most of it, at every step).

    The fits go as :func:`fit_two_fingers`' do, seed by seed: runs of
    :data:`SEED_EVALUATIONS` steps (:func:`_batched_solve`, as :func:`_solve`); a
    seed that ends hopeless (:data:`HOPELESS_FACTOR` times ``limit``) stands as it
    is; the others have their weights refreshed and are refitted with the new weights
    unless those are settled (:func:`_refreshed`), then refitted once more without
    their isolated spikes (:func:`outliers`) if they have any. Seeds whose runs go on
    when fewer than :data:`BATCH_MIN_SEEDS` do are finished by :func:`fit_two_fingers`
    (MINPACK) from where they got to.

    Returns
    -------
    list of TwoFingerFit
        One per start, in order.
    """
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    pm = _PairModel(profile, readings, noise, calibrated, priors)

    def fit(p: FloatArray, x0: FloatArray | None = None) -> TwoFingerFit:
        return _pair_fit(pm, readings, (float(p[0]), float(p[1])), None, None, limit, x0, tol)

    if starts.shape[0] < BATCH_MIN_SEEDS:
        return [fit(p) for p in starts]
    x = pm.starts(starts)
    k_all, n = x.shape[0], pm.n
    group = max(1, EVAL_BLOCK // (2 * n))  # seeds per evaluation (the fast path's block)
    keep = np.ones((k_all, n))
    drop: list[tuple[int, ...] | None] = [None] * k_all
    handed = np.zeros(k_all, dtype=bool)  # to fit_two_fingers, from where they got to
    todo = np.arange(k_all)  # the seeds of this attempt
    for attempt in range(2):
        w = pm.weights(x[todo]) * keep[todo]
        moving = np.arange(todo.size)  # (into todo) fitted with the weights w
        hopeless = np.zeros(todo.size, dtype=bool)  # stands as it is
        for _ in range(2):  # weights depend weakly on the solution: refresh once
            idx = todo[moving]
            for g in range(0, idx.size, group):
                part = slice(g, g + group)
                x[idx[part]], lost, alone = _batched_solve(
                    pm, x[idx[part]], w[moving[part]], limit, tol
                )
                hopeless[moving[part][lost]] = True
                handed[idx[part][alone]] = True
            moving = moving[~hopeless[moving] & ~handed[todo[moving]]]
            if moving.size == 0:
                break
            fresh = pm.weights(x[todo[moving]]) * keep[todo[moving]]
            z = pm.residual(x[todo[moving]], fresh, pm.model(x[todo[moving]])[0])[:, :n]
            settled = np.array(
                [_refreshed(w[m], fresh[k], z[k], limit)[1] for k, m in enumerate(moving)],
                dtype=bool,
            )
            w[moving] = fresh
            moving = moving[~settled]
            if moving.size == 0:
                break
        if attempt == 1:
            break
        # isolated spikes: refitted once without them (not the hopeless seeds')
        fitted = todo[~hopeless & ~handed[todo]]
        if fitted.size == 0:
            break
        wf = pm.weights(x[fitted])
        raw = pm.raw(x[fitted], pm.model(x[fitted])[0])
        again = []
        for k, i in enumerate(fitted):
            bad = outliers(wf[k] * raw[k])
            if bad.any():
                keep[i] = (~bad).astype(float)
                drop[i] = tuple(int(j) for j in np.flatnonzero(bad))
                again.append(i)
        todo = np.array(again, dtype=int)
        if todo.size == 0:
            break
    out: list[TwoFingerFit | None] = [fit(p, x0=p) if handed[i] else None for i, p in enumerate(x)]
    standing = np.flatnonzero(~handed)
    for g in range(0, standing.size, group):
        idx = standing[g : g + group]
        fits = _pair_fits_standing(pm, readings, x[idx], [drop[int(i)] for i in idx])
        for i, f in zip(idx, fits, strict=True):
            out[int(i)] = f
    return [f for f in out if f is not None]


def _batched_solve(
    pm: _PairModel, x: FloatArray, w: FloatArray, limit: float, tol: float
) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`_solve`'s runs for a seed (``limit`` given), for every seed at once: runs of
    :data:`SEED_EVALUATIONS` steps (:func:`_batched_lm`), FIT_MAX_EVALUATIONS more at
    most, a seed going on while it has neither converged nor become hopeless nor stalled
    far off. The parameters after; which seeds ended hopeless; which are to go on one by
    one (:func:`fit_two_fingers`, from where they got to): those still going when fewer
    than BATCH_MIN_SEEDS are."""
    x = np.array(x, dtype=float)
    going = np.arange(x.shape[0])
    level = np.zeros(x.shape[0])
    alone = np.zeros(x.shape[0], dtype=bool)
    for _ in range(1 + FIT_MAX_EVALUATIONS // SEED_EVALUATIONS):
        x[going], converged, level[going], stalled = _batched_lm(pm, x[going], w[going], tol)
        lv = level[going]
        done = converged | (lv > HOPELESS_FACTOR * limit) | ((lv > FAR_FACTOR * limit) & stalled)
        going = going[~done]
        if going.size < BATCH_MIN_SEEDS:
            alone[going] = True
            break
    return x, (level > HOPELESS_FACTOR * limit) & ~alone, alone


#: Fewer seeds than this are fitted one by one (MINPACK): a batched step of one seed
#: costs about 1.5 times one of MINPACK's evaluations, and takes more of them to the
#: tolerance of a final fit (the speed run's two-finger logs, 499 readings).
BATCH_MIN_SEEDS = 3


def _batched_lm(
    pm: _PairModel, x: FloatArray, w: FloatArray, tol: float
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray, NDArray[np.bool_]]:
    """At most :data:`SEED_EVALUATIONS` Levenberg-Marquardt steps of every seed at once
    (parameters ``x`` (S, n_par), weights ``w`` (S, n)), one run of :func:`_lm` each:
    the parameters after, whether each converged, the readings' chi2 at the end with
    the largest HOPELESS_TRIM of residuals left out (:func:`_trimmed`), and whether
    each stalled (:func:`_stalled` of the run)."""
    x = np.array(x, dtype=float)
    n = pm.n

    def evaluate(p: FloatArray, wp: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        m, k0, k1 = pm.model(p)
        z = pm.residual(p, wp, m)
        chi2 = np.einsum("kn,kn->k", z, z)  # (NaN where a path left the model: no warning)
        return z, pm.columns(wp, k0, k1, p), np.where(np.isfinite(chi2), chi2, np.inf)

    z, jm, chi2 = evaluate(x, w)
    k_all = x.shape[0]
    damping = np.full(k_all, SEED_DAMPING)
    growth = np.full(k_all, 2.0)  # the damping's factor after a failed step
    norms = np.zeros_like(x)
    history = np.full((k_all, SEED_EVALUATIONS + 1), np.inf)
    history[:, 0] = chi2
    converged = ~np.isfinite(chi2)  # (nothing to do from a start off the curve's model)
    active = np.flatnonzero(~converged)
    eye = np.eye(pm.n_par)
    for it in range(SEED_EVALUATIONS):
        if active.size == 0:
            break
        ja, za = jm[active], z[active]
        jt = ja.transpose(0, 2, 1)
        a = jt @ ja  # (batched BLAS: einsum's loops take several times as long)
        grad = (jt @ za[:, :, None])[:, :, 0]
        # MINPACK's scaling: the largest squared column norm so far, 1 where it is 0 (a
        # parameter the readings do not move yet, as a contact on a straight edge)
        norms[active] = np.maximum(norms[active], np.diagonal(a, axis1=1, axis2=2))
        diag = np.where(norms[active] > 0, norms[active], 1.0)
        lhs = a + (damping[active, None] * diag)[:, :, None] * eye
        try:
            step = -np.linalg.solve(lhs, grad[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            step = -np.einsum("kpq,kq->kp", np.linalg.pinv(lhs), grad)
        step[~np.all(np.isfinite(step), axis=1)] = 0.0
        tz, tj, tchi2 = evaluate(x[active] + step, w[active])
        before = chi2[active]
        better = tchi2 < before
        took = active[better]
        x[took] += step[better]
        z[took], jm[took], chi2[took] = tz[better], tj[better], tchi2[better]
        # Nielsen's damping: by the ratio of the actual to the linear model's reduction
        # (no oscillation between a failed and a kept step, as fixed factors have)
        predicted = -np.einsum("kp,kp->k", step, 2.0 * grad + (a @ step[:, :, None])[:, :, 0])
        # (np.errstate costs a step's tenth: divide only where it is defined)
        rho = np.divide(
            before - tchi2, predicted, out=np.zeros_like(predicted), where=predicted > 0
        )
        shrink = np.maximum(1.0 / 3.0, 1.0 - (2.0 * np.clip(rho, 0.0, 1.0) - 1.0) ** 3)
        damping[active] = np.where(
            better,
            np.maximum(damping[active] * shrink, SEED_MIN_DAMPING),
            np.maximum(damping[active] * growth[active], SEED_FALLBACK_DAMPING),
        )
        growth[active] = np.where(better, 2.0, 2.0 * growth[active])
        history[active, it + 1] = chi2[active]
        # MINPACK's tests: the scaled step within xtol of the scaled parameters, or chi2
        # lowered by less than ftol (both ``tol``)
        scale = np.sqrt(diag)
        small = np.linalg.norm(scale * step, axis=1) <= tol * np.linalg.norm(
            scale * x[active], axis=1
        )
        small |= before - tchi2 <= tol * before
        done = np.where(better, small, damping[active] > SEED_STUCK)
        converged[active[done]] = True
        active = active[~done]
    kept = max(1, int(np.ceil((1.0 - HOPELESS_TRIM) * n)))  # as _trimmed
    level = np.sum(np.sort(z[:, :n] ** 2, axis=1)[:, :kept], axis=1)
    # (a seed not converged took every step: chi2 over the second half, as _stalled)
    mid = history[:, SEED_EVALUATIONS - SEED_EVALUATIONS // 2]
    stalled = ~converged & (chi2 > (1.0 - STALL_FRACTION) * mid)
    return x, converged, level, stalled
