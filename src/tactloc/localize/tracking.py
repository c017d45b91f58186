r"""Following candidates reading by reading: the fits of :mod:`tactloc.localize.fit`, updated
in O(new readings) instead of refitted over all of them.

A candidate's fit minimizes a sum of squared weighted residuals plus its
priors' terms. With the parameters referred to a fixed *anchor* (finger i's
contact angle :math:`U_i` and rate :math:`R_i` at the first reading followed)
instead of to the last reading, the model does not change as readings arrive:

.. math::

    v_{ik} = u_{ik} - U_i + \tau_i (\dot u_{ik} - R_i), \qquad
    s_{ik} = A_i - r_i (1 + \epsilon_i)\, v_{ik},

and each *block* b of fingers (one finger; two fingers on a free object; each
finger of a stationary pair apart) gives one residual per reading,

.. math::

    \rho_{bk} = \operatorname{wrap}\Big(\sum_{i \in b} \varsigma_i\big(angle_{ik} + u_{ik}
    + \tau_i \dot u_{ik} - \gamma_i (u_{ik} - G_i) - \psi(s_{ik})\big) - C_b\Big)

with signs :math:`\varsigma = (+1, -1)` for a pair, the block's offset
:math:`C_b` (the object's orientation for one finger, the fingers' angle
reference D for two; none when the angles are calibrated, and then
:math:`G_i = 0`, else :math:`G_i = U_i`), and variance
:math:`\sum_{i \in b} \sigma_a^2 + \sigma_u^2 (1 + r_i \kappa(s_{ik}))^2`
(:mod:`tactloc.localize.noise`). This is the fits' model with their parameters
shifted by constants, so it has the same minima and chi2.

New readings enter as in recursive least squares (a Kalman filter for
constant parameters): with J the new rows' Jacobian at the current estimate
x, z their weighted residuals, and H the information matrix so far,

.. math::

    H' = H + J^T J,\quad \Delta = -H'^{-1} J^T z,\quad
    \chi^2{}' = \chi^2 + z^T z + (J^T z)^T \Delta,

exact for a linear model. The model is not linear, so a follower is
*re-anchored* now and then (:meth:`Follower.refit`: Gauss-Newton over every
reading so far) - when its readings have grown by :data:`REFIT_GROWTH` since
the last time, and before it is dropped - which keeps the estimate on the
nonlinear minimum. A reading whose normalized innovation is beyond
:data:`~tactloc.localize.fit.OUTLIER_SIGMAS` is left out as a spike, unless it
belongs to a run longer than :data:`~tactloc.localize.fit.MAX_OUTLIER_RUN`
(a lasting step is a slip: it is kept, and the chi2 test judges it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tactloc._types import FloatArray
from tactloc.geometry.periodic import wrap_angle
from tactloc.geometry.profile import Profile
from tactloc.localize.fit import (
    MAX_OUTLIER_FRACTION,
    MAX_OUTLIER_RUN,
    OUTLIER_SIGMAS,
    noise_correlation,
    outliers,
)
from tactloc.localize.noise import (
    NO_PRIOR,
    NOISE_FLOOR,
    SAMPLES,
    FingerPrior,
    Noise,
    reading_variance,
)
from tactloc.localize.readings import Readings
from tactloc.localize.result import Candidate, Fitted, LastReading, acceptance_limit, fitted_of

__all__ = [
    "REFIT_GROWTH",
    "Follower",
    "Model",
    "Stream",
    "update_all",
]

#: A follower is re-anchored (refitted over all its readings) when they have
#: grown by this factor since the last time: a handful of O(K) refits over a
#: log, each keeping the linearization's error second order in the step since.
REFIT_GROWTH = 1.5
#: Gauss-Newton iterations of a re-anchoring: it starts at the estimate, which
#: is within a fraction of a sigma of the minimum, so the steps shrink
#: quadratically; it stops early when a step moves no parameter by more than
#: :data:`REFIT_TOLERANCE` of its sigma (Gauss-Newton converging quadratically,
#: what is left after it is of order its square).
REFIT_ITERATIONS = 12
REFIT_TOLERANCE = 1e-4
#: A Gauss-Newton step whose predicted chi2 decrease (the Newton decrement g^T H^-1 g,
#: the squared length of the step in sigmas) is below this is not taken: the fit
#: is at its minimum to 1e-3 sigma.
REFIT_DECREMENT = 1e-6
#: Levenberg-Marquardt's damping of the refit: where it starts (and its floor: a
#: near Gauss-Newton step), and how many tenfold increases a step that raises chi2
#: gets before the refit stops.
REFIT_DAMPING = 1e-4
REFIT_DAMPINGS = 6
#: A re-anchoring spread over updates (a step each) ends once a step moves no
#: parameter by more than this fraction of its sigma: each update's readings move
#: the minimum by about that much, so chasing it further only costs updates (it
#: took 15-30 steps, 1e-3 to 1e-2 sigma each, on the bundled kidney log), and the
#: recursive steps keep the estimate within a fraction of a sigma of it anyway.
ANCHOR_TOLERANCE = 1e-2


@dataclass(frozen=True)
class Model:
    """What is fixed while candidates are followed: the fingers, their priors, the blocks.

    Attributes
    ----------
    radii : tuple of float
        Stated disk radius of each finger, metres.
    blocks : tuple of tuple of (int, float)
        Per residual block, its fingers and their signs (``((0, 1.0),)``;
        ``((0, 1.0), (1, -1.0))`` for two fingers on a free object).
    offsets : tuple of bool
        Per block, whether it has an offset (False: two fingers with calibrated angles).
    priors : tuple of FingerPrior
        Per finger, which calibration is fitted and its prior.
    noise : Noise
    """

    radii: tuple[float, ...]
    blocks: tuple[tuple[tuple[int, float], ...], ...]
    offsets: tuple[bool, ...]
    priors: tuple[FingerPrior, ...]
    noise: Noise

    @classmethod
    def of(
        cls,
        radii: tuple[float, ...],
        object_free: bool,
        calibrated: bool,
        priors: tuple[FingerPrior, ...],
        noise: Noise,
    ) -> Model:
        """The model of one finger, two on a free object, or two on a stationary one."""
        pr = tuple(priors[i] if i < len(priors) else NO_PRIOR for i in range(len(radii)))
        if len(radii) == 1:
            return cls(radii, (((0, 1.0),),), (True,), pr, noise)
        if object_free:
            return cls(radii, (((0, 1.0), (1, -1.0)),), (not calibrated,), pr, noise)
        return cls(radii, (((0, 1.0),), ((1, 1.0),)), (True, True), pr, noise)

    @property
    def fingers(self) -> int:
        return len(self.radii)

    def layout(self) -> _Layout:
        """Where each parameter sits in the vector."""
        f = self.fingers
        n = f
        offset = []
        for has in self.offsets:
            offset.append(n if has else None)
            n += has
        eps: dict[int, int] = {}
        tau: dict[int, int] = {}
        gain: dict[int, int] = {}
        for slot, want in ((eps, "fitted"), (tau, "latency_fitted"), (gain, "gain_fitted")):
            for i, p in enumerate(self.priors):
                if getattr(p, want):
                    slot[i] = n
                    n += 1
        return _Layout(n, tuple(offset), eps, tau, gain, f + sum(self.offsets))


@dataclass(frozen=True)
class _Layout:
    size: int
    offset: tuple[int | None, ...]
    eps: dict[int, int]
    tau: dict[int, int]
    gain: dict[int, int]
    #: parameters the readings alone determine (contacts and offsets): dof = rows - this
    structural: int


@dataclass
class Stream:
    """The readings followed so far (appended to in place; capacity doubles).

    ``t`` (K,), seconds after the reference; ``u``, ``angle``, ``rate`` (F, K);
    ``qu``, ``qa`` (F, K): each reading's noise variance relative to one sample's
    (interpolated between two samples: less, :mod:`tactloc.localize.readings`).
    """

    t: FloatArray
    u: FloatArray
    angle: FloatArray
    rate: FloatArray
    qu: FloatArray
    qa: FloatArray
    count: int = 0

    @classmethod
    def empty(cls, fingers: int, capacity: int = 256) -> Stream:
        def block() -> FloatArray:
            return np.empty((fingers, capacity))

        return cls(np.empty(capacity), block(), block(), block(), block(), block())

    @classmethod
    def of(cls, readings: Readings, capacity: int = 256) -> Stream:
        """A stream holding ``readings`` (room for ``capacity`` in all)."""
        out = cls.empty(len(readings.radii), max(capacity, readings.count))
        out.append(
            readings.t, readings.u, readings.angle, readings.rates(), readings.u_variance,
            readings.angle_variance,
        )  # fmt: skip
        return out

    def append(
        self,
        t: FloatArray,
        u: FloatArray,
        angle: FloatArray,
        rate: FloatArray,
        qu: FloatArray | None = None,
        qa: FloatArray | None = None,
    ) -> None:
        """Add readings at instants ``t`` (n,), values (F, n); variance factors (F, n)
        (default 1: samples)."""
        n = t.shape[0]
        if self.count + n > self.t.shape[0]:
            cap = max(2 * self.t.shape[0], self.count + n)
            for name in ("t", "u", "angle", "rate", "qu", "qa"):
                old = getattr(self, name)
                new = np.empty((*old.shape[:-1], cap))
                new[..., : self.count] = old[..., : self.count]
                setattr(self, name, new)
        k = slice(self.count, self.count + n)
        self.t[k], self.u[:, k], self.angle[:, k], self.rate[:, k] = t, u, angle, rate
        self.qu[:, k] = 1.0 if qu is None else qu
        self.qa[:, k] = 1.0 if qa is None else qa
        self.count += n

    def view(self, start: int = 0) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(t, u, angle, rate) of readings ``start`` onwards (views, not copies)."""
        k = slice(start, self.count)
        return self.t[k], self.u[:, k], self.angle[:, k], self.rate[:, k]

    def factors(self, start: int = 0) -> tuple[FloatArray, FloatArray]:
        """(qu, qa) of readings ``start`` onwards (views), as :meth:`view`."""
        k = slice(start, self.count)
        return self.qu[:, k], self.qa[:, k]


class Follower:
    """One candidate, followed reading by reading (see the module docstring).

    Created by :meth:`start` from a candidate of a localization and the readings
    it was found on; :meth:`update` takes the readings that arrived since;
    :attr:`chi2`, :attr:`dof` and :meth:`contacts` are current after each.
    """

    def __init__(self, model: Model, x: FloatArray, anchor: tuple[FloatArray, FloatArray]):
        self.model = model
        self.lay = model.layout()
        self.x = np.asarray(x, dtype=float)
        self.anchor_u, self.anchor_rate = anchor
        self.info = np.zeros((self.lay.size, self.lay.size))
        self.chi2 = 0.0
        self.rows = 0
        self.dropped: list[int] = []  # readings left out as spikes (indices in the stream)
        self.pending: list[int] = []  # a run of suspected spikes, not yet judged
        self.anchored_at = 0  # readings at the last re-anchoring
        self._covariance: FloatArray | None = None  # inverse of info, when computed
        #: (info, inflation, prior_scale, the inflated covariance) last computed
        self._inflated: tuple[FloatArray, float, float, FloatArray] | None = None
        self._gate = np.full((self.lay.size, self.lay.size), np.inf)  # a recent covariance
        self._gate_cache: tuple[FloatArray, list[list[float]]] | None = None  # (_gate_rows)
        self.inflation = 1.0
        self._raw_ss = 0.0  # sum of the squared residuals in radians (the RMS reported)
        #: a continuation's general prior (its mean and information), in place of the
        #: calibration priors; and what the earlier readings add to chi2 and the dof
        self.prior_mean: FloatArray | None = None
        self.prior_info: FloatArray | None = None
        #: the weight of that prior in the fit: the earlier readings' noise correlation
        #: inflation (phi), so that the new readings, correlated alike, count by their
        #: own information J^T J / phi against it (``||z||^2 + phi d^T P d``, the
        #: minimum of ``||z||^2 / phi + d^T P d``); chi2 is judged unweighted (a refit sets
        #: it so; between refits the recursive steps add the weighted objective's change,
        #: which differs by (phi - 1) times the prior term's, a fraction of a unit a step)
        self.prior_scale = 1.0
        self.chi2_base = 0.0
        self.dof_base = -self.lay.structural

    # -- the model -------------------------------------------------------------------------
    def _gauge(self, i: int) -> float:
        """G_i: the gain's reference (the anchor, unless the angles are absolute)."""
        for b, block in enumerate(self.model.blocks):
            if any(f == i for f, _ in block):
                return float(self.anchor_u[i]) if self.model.offsets[b] else 0.0
        return 0.0

    def paths(self, x: FloatArray, u: FloatArray, rate: FloatArray) -> FloatArray:
        """Contact arc lengths (..., F, n), unwrapped, for parameters ``x`` (..., size):
        one follower's, or several stacked (same model and anchor)."""
        lay = self.lay
        out = np.empty((*x.shape[:-1], *u.shape))
        for i, r in enumerate(self.model.radii):
            e = x[..., lay.eps[i], None] if i in lay.eps else 0.0
            tau = x[..., lay.tau[i], None] if i in lay.tau else 0.0
            v = u[i] - self.anchor_u[i] + tau * (rate[i] - self.anchor_rate[i])
            out[..., i, :] = x[..., i, None] - r * (1.0 + e) * v
        return out

    def rows_at(
        self,
        x: FloatArray,
        u: FloatArray,
        angle: FloatArray,
        rate: FloatArray,
        psi: FloatArray,
        kappa: FloatArray,
        weigh: FloatArray | None = None,
        factors: tuple[FloatArray, FloatArray] | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Weighted residuals (..., B*n), their Jacobian (..., B*n, size) and the residuals
        in radians (..., B*n) at ``x`` (..., size), given psi and kappa (..., F, n) at the
        paths; the weights from the curvatures ``weigh`` (..., F, n) when given (held while
        a step is judged, as the fits hold them), else from ``kappa``, and the readings'
        variance factors ``factors`` ((qu, qa), (F, n) each: :meth:`Stream.factors`;
        default 1). The leading axes stack followers of one model and anchor."""
        lay, m = self.lay, self.model
        n = u.shape[1]
        lead = x.shape[:-1]
        zs, js, raws = [], [], []
        for b, block in enumerate(m.blocks):
            y = np.zeros((*lead, n))
            var = np.zeros((*lead, n))
            jac = np.zeros((*lead, n, lay.size))
            for i, sign in block:
                r = m.radii[i]
                k = kappa[..., i, :]
                e = x[..., lay.eps[i], None] if i in lay.eps else 0.0
                tau = x[..., lay.tau[i], None] if i in lay.tau else 0.0
                y += sign * (angle[i] + u[i] - psi[..., i, :])
                kw = k if weigh is None else weigh[..., i, :]
                q = SAMPLES if factors is None else (factors[0][i], factors[1][i])
                var += reading_variance(m.noise, r, kw, q)
                jac[..., i] = -sign * k
                if i in lay.eps:
                    v = u[i] - self.anchor_u[i] + tau * (rate[i] - self.anchor_rate[i])
                    jac[..., lay.eps[i]] = sign * k * r * v
                if i in lay.tau:
                    y += sign * tau * rate[i]
                    jac[..., lay.tau[i]] = sign * (
                        rate[i] + k * r * (1.0 + e) * (rate[i] - self.anchor_rate[i])
                    )
                if i in lay.gain:
                    du = u[i] - self._gauge(i)
                    y -= sign * x[..., lay.gain[i], None] * du
                    jac[..., lay.gain[i]] = -sign * du
            o = lay.offset[b]
            if o is not None:
                y -= x[..., o, None]
                jac[..., o] = -1.0
            w = 1.0 / np.sqrt(var)
            raw = wrap_angle(y)
            raws.append(raw)
            zs.append(w * raw)
            js.append(w[..., None] * jac)
        return np.concatenate(zs, -1), np.concatenate(js, -2), np.concatenate(raws, -1)

    def rows_one(
        self,
        xs: list[list[float]],
        u: list[float],
        angle: list[float],
        rate: list[float],
        q: tuple[list[float], list[float]],
        profile: Profile,
    ) -> tuple[list[list[float]], list[list[list[float]]], list[list[float]]]:
        """:meth:`rows_at` for one reading (an online update's usual case), in plain floats:
        the same (C, B), (C, B, size) and (C, B) values, as nested lists, for followers
        ``xs`` (C lists of parameters), the reading's u, angle and rate of each finger and
        its variance factors ``q`` (qu, qa), the paths evaluated on ``profile`` in one
        call. A few dozen float operations a follower instead of some forty numpy calls
        on arrays of one element."""
        lay, m = self.lay, self.model
        fingers = range(m.fingers)
        su, sa = m.noise.floored
        floor = NOISE_FLOOR**2  # as :func:`~tactloc.localize.noise.reading_variance` has it
        vu = [max(q[0][i] * su**2, floor) for i in fingers]
        va = [max(q[1][i] * sa**2, floor) for i in fingers]
        eps = [lay.eps.get(i) for i in fingers]
        tau = [lay.tau.get(i) for i in fingers]
        gain = [lay.gain.get(i) for i in fingers]
        gauge = [self._gauge(i) for i in fingers]
        au, ar = [float(a) for a in self.anchor_u], [float(a) for a in self.anchor_rate]
        paths = []
        for x in xs:
            for i in fingers:
                ei, ti = eps[i], tau[i]
                e = x[ei] if ei is not None else 0.0
                t = x[ti] if ti is not None else 0.0
                paths.append(x[i] - m.radii[i] * (1.0 + e) * (u[i] - au[i] + t * (rate[i] - ar[i])))
        psi, kappa = profile.psi_kappa(np.asarray(paths))
        psi_l, kappa_l = psi.tolist(), kappa.tolist()
        size, two_pi = lay.size, 2.0 * math.pi
        zs, jms, raws = [], [], []
        for c, x in enumerate(xs):
            zc, jc, rc = [], [], []
            for b, block in enumerate(m.blocks):
                y = var = 0.0
                jac = [0.0] * size
                for i, sign in block:
                    r, k = m.radii[i], kappa_l[c * m.fingers + i]
                    ei, ti, gi = eps[i], tau[i], gain[i]
                    e = x[ei] if ei is not None else 0.0
                    t = x[ti] if ti is not None else 0.0
                    y += sign * (angle[i] + u[i] - psi_l[c * m.fingers + i])
                    var += va[i] + vu[i] * (1.0 + r * k) ** 2
                    jac[i] = -sign * k
                    if ei is not None:
                        jac[ei] = sign * k * r * (u[i] - au[i] + t * (rate[i] - ar[i]))
                    if ti is not None:
                        y += sign * t * rate[i]
                        jac[ti] = sign * (rate[i] + k * r * (1.0 + e) * (rate[i] - ar[i]))
                    if gi is not None:
                        du = u[i] - gauge[i]
                        y -= sign * x[gi] * du
                        jac[gi] = -sign * du
                o = lay.offset[b]
                if o is not None:
                    y -= x[o]
                    jac[o] = -1.0
                w = 1.0 / math.sqrt(var)
                raw = (y + math.pi) % two_pi - math.pi
                rc.append(raw)
                zc.append(w * raw)
                jc.append([w * j for j in jac])
            zs.append(zc)
            jms.append(jc)
            raws.append(rc)
        return zs, jms, raws

    def _prior(self, x: FloatArray) -> tuple[float, FloatArray, FloatArray, float]:
        """The priors' term of chi2 at ``x``, its gradient (half of it: the convention of
        J^T z), its information, and the term as the fit weighs it: the calibration
        priors (one row each), or the general Gaussian prior of a continuation
        (:meth:`continued`) in their place (its gradient and information weighted by
        :attr:`prior_scale`)."""
        p = self.lay.size
        if self.prior_mean is not None and self.prior_info is not None:
            d = x - self.prior_mean
            g = self.prior_info @ d
            w = self.prior_scale
            value = float(d @ g)
            return value, w * g, w * self.prior_info, w * value
        lay, pr = self.lay, self.model.priors
        rows = (
            [(j, pr[i].mean, pr[i].sigma) for i, j in lay.eps.items()]
            + [(j, 0.0, pr[i].latency_sigma) for i, j in lay.tau.items()]
            + [(j, 0.0, pr[i].gain_sigma) for i, j in lay.gain.items()]
        )
        slots = np.array([r[0] for r in rows], dtype=np.int64)
        means = np.array([r[1] for r in rows], dtype=float)
        inv = 1.0 / np.array([r[2] for r in rows], dtype=float)
        res = (x[slots] - means) * inv
        grad = np.zeros(p)
        grad[slots] = res * inv
        info = np.zeros((p, p))
        info[slots, slots] = inv**2
        value = float(res @ res)
        return value, grad, info, value

    def prior_chi2(self) -> float:
        return self._prior(self.x)[0]

    def _evaluate(
        self, profile: Profile, x: FloatArray, u: FloatArray, rate: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        s = self.paths(x, u, rate)
        psi, kappa = profile.psi_kappa(s.ravel())
        return psi.reshape(s.shape), kappa.reshape(s.shape)

    # -- starting and re-anchoring -----------------------------------------------------------
    @classmethod
    def start(
        cls,
        profile: Profile,
        model: Model,
        candidate: Candidate,
        stream: Stream,
        offsets: FloatArray | None = None,
    ) -> Follower:
        """A follower of ``candidate``, found on the readings of ``stream``; refitted on them.

        The candidate's contacts give the start (its fitted radius, latency and
        gain included); ``offsets`` (one per block with an offset) default to the
        circular mean of the residuals.
        """
        t, u, angle, rate = stream.view()
        lay = model.layout()
        x = np.zeros(lay.size)
        for k in candidate.contacts:
            i = k.finger
            pr = model.priors[i]
            g = k.u_gain or 0.0
            if i in lay.gain:
                x[lay.gain[i]] = g / (1.0 + g)
            if i in lay.eps:
                rad = (k.radius_fitted / k.radius - 1.0) if k.radius_fitted else pr.mean
                x[lay.eps[i]] = (1.0 + rad) / (1.0 + g) - 1.0
            if i in lay.tau:
                x[lay.tau[i]] = (k.latency or pr.latency) - pr.latency
            x[i] = k.s_start
        anchor = (u[:, 0].copy(), rate[:, 0].copy())
        f = cls(model, x, anchor)
        # the start refers to the first reading: A_i = s_start exactly there (v = 0)
        psi, kappa = f._evaluate(profile, x, u, rate)
        given = iter(offsets) if offsets is not None else None
        n = u.shape[1]
        for b, o in enumerate(lay.offset):
            if o is None:
                continue
            if given is not None:
                x[o] = float(next(given))
                continue
            _, _, raw = f.rows_at(x, u, angle, rate, psi, kappa, factors=stream.factors())
            x[o] = float(np.angle(np.mean(np.exp(1j * raw[b * n : (b + 1) * n]))))
        drop = [int(np.searchsorted(t, tk)) for tk in candidate.outliers]
        f.dropped = [k for k in drop if k < t.shape[0]]
        f.refit(profile, stream)
        return f

    @classmethod
    def continued(
        cls,
        profile: Profile,
        model: Model,
        candidate: Candidate,
        last: LastReading,
        stream: Stream,
    ) -> Follower:
        """A follower of an earlier localization's ``candidate`` on a continuation log's
        readings ``stream`` (its first reading the continuation's first instant), its fit
        starting from everything the earlier readings said: the candidate's parameters at
        the earlier last reading ``last`` carried across the gap (the fingers roll on:
        s = s_K - r (1 + eps) (v - v_K)) as a Gaussian prior with their covariance, its
        chi2 and dof added (reported as one fit of both logs; judged also on what
        the continuation's readings add: :attr:`excess`).

        Raises
        ------
        ValueError
            When the candidate has no fitted parameters, or they do not match ``model``.
        """
        fitted = candidate.fitted
        if fitted is None:
            raise ValueError("the candidate has no fitted parameters")
        _, u, _, rate = stream.view()
        lay = model.layout()
        anchor = (u[:, 0].copy(), rate[:, 0].copy())
        f = cls(model, np.zeros(lay.size), anchor)
        names = fitted.names
        pub = np.array(fitted.values, dtype=float)
        # x = phi(published); its Jacobian m (size, published)
        m = np.zeros((lay.size, len(names)))
        x = np.zeros(lay.size)

        def at(name: str) -> int:
            k = fitted.index(name)
            if k is None:
                raise ValueError(f"the candidate's parameters lack {name!r} (has {list(names)})")
            return k

        offsets = [b for b, o in enumerate(lay.offset) if o is not None]
        for b in offsets:
            o = lay.offset[b]
            assert o is not None
            name = "offset" if len(model.blocks) == 1 else f"offset{b}"
            x[o], m[o, at(name)] = pub[at(name)], 1.0
            for i, sign in model.blocks[b]:
                if i in lay.gain:
                    g = at(f"gamma{i}")
                    du = float(anchor[0][i] - last.u[i])
                    x[o] += sign * pub[g] * du
                    m[o, g] = sign * du
        for i, r in enumerate(model.radii):
            k_s = at(f"s{i}")
            e = tau = 0.0
            if i in lay.eps:
                k_e = at(f"eps{i}")
                e = pub[k_e]
                x[lay.eps[i]], m[lay.eps[i], k_e] = e, 1.0
            if i in lay.tau:
                k_t = at(f"latency{i}")
                tau = pub[k_t] - model.priors[i].latency
                x[lay.tau[i]], m[lay.tau[i], k_t] = tau, 1.0
            if i in lay.gain:
                k_g = at(f"gamma{i}")
                x[lay.gain[i]], m[lay.gain[i], k_g] = pub[k_g], 1.0
            drate = float(anchor[1][i] - last.u_rate[i])
            dv = float(anchor[0][i] - last.u[i]) + tau * drate
            x[i] = pub[k_s] - r * (1.0 + e) * dv
            m[i, k_s] = 1.0
            if i in lay.eps:
                m[i, at(f"eps{i}")] = -r * dv
            if i in lay.tau:
                m[i, at(f"latency{i}")] = -r * (1.0 + e) * drate
        cov = m @ np.array(fitted.covariance, dtype=float) @ m.T
        f.x = x
        f.prior_mean = x.copy()
        f.prior_info = np.linalg.pinv(cov)
        f.chi2_base = float(candidate.chi2)
        f.dof_base = int(candidate.dof)
        t = stream.view()[0]
        if candidate.noise_correlation_time > 0 and t.size > 1:
            rho = math.exp(-float(np.median(np.diff(t))) / candidate.noise_correlation_time)
            f.prior_scale = (1.0 + rho) / (1.0 - rho)
        f.screened(profile, stream)
        return f

    def screened(self, profile: Profile, stream: Stream) -> None:
        """Refit on every reading of ``stream``, then leave out the spikes among them
        (:func:`~tactloc.localize.fit.outliers` of each block's residuals, as the fits
        judge a whole log) and refit once more: readings taken many at once (a whole
        continuation log) are not judged one by one as :meth:`update` judges them.

        The spikes allowed are :data:`~tactloc.localize.fit.MAX_OUTLIER_FRACTION` of
        the readings of the earlier logs too (the fit is judged as one of them all:
        a continuation of half a second holds 50 readings, and a sensor spiking one
        sample in a hundred on each finger hits 2-4 of them, more than 5 % of 50),
        and a run at either end may be one (the prior says what came before; the last
        readings are left out as :meth:`update` leaves them pending)."""
        self.refit(profile, stream)
        n = stream.count
        nb = len(self.model.blocks)
        keep = np.tile(self._keep(n), nb)
        z = self._objective(profile, self.x, stream, keep)[1]
        budget = MAX_OUTLIER_FRACTION * (n + self.dof_base / nb)
        bad = np.zeros(n, dtype=bool)
        for b in range(nb):
            bad |= outliers(z[b * n : (b + 1) * n], budget, ends=self.dof_base > 0)
        new = set(np.flatnonzero(bad).tolist()) - set(self.dropped)
        if new:
            self.dropped = sorted({*self.dropped, *new})
            self.refit(profile, stream)

    def fitted(self, stream: Stream) -> Fitted:
        """The parameters as a localization publishes them (at the last reading of
        ``stream``), with their covariance (inflated as ``sigma_s`` is); the latency as
        fitted after the readings' realignment, as the fits give it."""
        lay, model = self.lay, self.model
        _, u, _, rate = stream.view(stream.count - 1)
        ends = self.paths(self.x, u, rate)[:, 0]
        grads = self.end_gradient(stream)
        names: list[str] = []
        values: list[float] = []
        rows: list[FloatArray] = []
        for i in range(model.fingers):
            names.append(f"s{i}")
            values.append(float(ends[i]))
            rows.append(grads[i])
        for b, o in enumerate(lay.offset):
            if o is None:
                continue
            names.append("offset" if len(model.blocks) == 1 else f"offset{b}")
            row = np.zeros(lay.size)
            row[o] = 1.0
            value = float(self.x[o])
            for i, sign in model.blocks[b]:
                if i in lay.gain:
                    du = float(self.anchor_u[i] - u[i, 0])
                    value -= sign * float(self.x[lay.gain[i]]) * du
                    row[lay.gain[i]] = -sign * du
            values.append(value)
            rows.append(row)
        # the latency as fitted, after the readings' realignment (the localization adds
        # the prior's mean back, as it does for the contacts)
        for prefix, slots in (("eps", lay.eps), ("latency", lay.tau), ("gamma", lay.gain)):
            for i, j in slots.items():
                names.append(f"{prefix}{i}")
                values.append(float(self.x[j]))
                row = np.zeros(lay.size)
                row[j] = 1.0
                rows.append(row)
        grad = np.array(rows)
        return fitted_of(names, np.array(values), self.inflated, grad)

    def _keep(self, count: int) -> FloatArray:
        keep = np.ones(count)
        if self.dropped:
            keep[np.asarray(self.dropped)] = 0.0
        return keep

    def _objective(
        self,
        profile: Profile,
        x: FloatArray,
        stream: Stream,
        keep: FloatArray,
        weigh: FloatArray | None = None,
    ) -> tuple[float, FloatArray, FloatArray, FloatArray, FloatArray, float, FloatArray, float]:
        """(the objective, weighted residuals, Jacobian, information, gradient, sum of the
        squared residuals in radians, the curvatures at the paths, chi2) at ``x`` over
        every reading (``keep`` masks the spikes out), the priors included (weighted in
        the objective, not in chi2: :attr:`prior_scale`); weights as in :meth:`rows_at`."""
        _, u, angle, rate = stream.view()
        psi, kappa = self._evaluate(profile, x, u, rate)
        z, jm, raw = self.rows_at(x, u, angle, rate, psi, kappa, weigh, stream.factors())
        z, jm = z * keep, jm * keep[:, None]
        value, pgrad, pinfo, weighed = self._prior(x)
        info = jm.T @ jm + pinfo
        grad = jm.T @ z + pgrad
        ss = float(np.sum((raw * keep) ** 2))
        data = float(z @ z) + self.chi2_base
        return data + weighed, z, jm, info, grad, ss, kappa, data + value

    def refit(self, profile: Profile, stream: Stream, iterations: int = 0) -> bool:
        """Re-anchor: Levenberg-Marquardt over every reading so far (spikes left out),
        from the estimate (Gauss-Newton steps while they lower chi2; damped when one
        overshoots along a curved valley). At most ``iterations`` steps (default
        :data:`REFIT_ITERATIONS`); returns whether it converged (an online caller
        spreads a re-anchoring over updates, a step each)."""
        n = stream.count
        keep = np.tile(self._keep(n), len(self.model.blocks))
        x = self.x.copy()
        chi2, z, _, info, grad, raw_ss, kappa, judged = self._objective(profile, x, stream, keep)
        damping = REFIT_DAMPING
        converged = False
        steps = iterations or REFIT_ITERATIONS
        for k in range(steps):
            taken: FloatArray | None = None
            trial: tuple[Any, ...] = ()
            for _ in range(REFIT_DAMPINGS):
                # Levenberg-Marquardt: the Gauss-Newton step, damped while it overshoots
                # (a follower that drifted along a curved valley is sigmas off the minimum)
                step = -_solve(info + damping * np.diag(np.diag(info)), grad)
                if -float(grad @ step) < REFIT_DECREMENT:
                    break  # the step would move chi2 by less than that: at the minimum
                # judged with the weights held (the fits' fixed point, not the minimum of
                # chi2 with the weights moving too: that one lies a fraction of a sigma off)
                trial = self._objective(profile, x + step, stream, keep, kappa)
                if trial[0] <= chi2:
                    damping = max(damping / 10.0, REFIT_DAMPING)
                    taken = step
                    break
                damping *= 10.0
            if taken is None:
                converged = True  # no step lowers chi2: at the minimum
                break
            x = x + taken
            if k == steps - 1 and iterations:
                # the last of a step-at-a-time re-anchoring: its trial stands (the weights
                # of the point before; the next step starts afresh anyway)
                chi2, z, _, info, grad, raw_ss, kappa, judged = trial
                sd = np.sqrt(np.clip(np.diag(_inverse(info)), 0.0, None))
                converged = bool(
                    np.all(np.abs(taken) <= ANCHOR_TOLERANCE * np.where(sd > 0, sd, 1.0))
                )
                break
            chi2, z, _, info, grad, raw_ss, kappa, judged = self._objective(
                profile, x, stream, keep
            )
            sd = np.sqrt(np.clip(np.diag(_inverse(info)), 0.0, None))
            if np.all(np.abs(taken) <= REFIT_TOLERANCE * np.where(sd > 0, sd, 1.0)):
                converged = True
                break
        self.x, self.info, self.chi2, self._raw_ss = x, info, judged, raw_ss
        self.rows = int(np.count_nonzero(keep))
        self.anchored_at = n
        self._covariance = None
        self._gate = self.covariance
        t = stream.view()[0]
        dt = float(np.median(np.diff(t))) if n > 1 else 0.0
        self.inflation = noise_correlation(z[:n][keep[:n] > 0], dt)[1]
        return converged

    # -- following ---------------------------------------------------------------------------
    def due(self, count: int) -> bool:
        """Whether the readings have grown enough since the last re-anchoring.

        (Re-anchoring also when the recursive steps have moved the estimate by a
        sigma since was tried: on the clean ellipse log it tripled the refits, 35 to
        95, and their time, for no better final answer.)"""
        return count >= REFIT_GROWTH * max(self.anchored_at, 1)

    def update(self, profile: Profile, stream: Stream, start: int) -> None:
        """Take readings ``start`` onwards of ``stream`` (:func:`update_all` does it for
        several followers at once)."""
        update_all([self], profile, stream, start)

    def _judged(
        self,
        profile: Profile,
        stream: Stream,
        start: int,
        z: FloatArray,
        jm: FloatArray,
        raw: FloatArray,
        level: FloatArray,
    ) -> None:
        """Absorb the new rows, leaving out suspected spikes (and taking a run of them back
        once it is too long to be spikes)."""
        n = level.size
        nb = len(self.model.blocks)
        keep = np.ones(n, dtype=bool)
        budget = MAX_OUTLIER_FRACTION * ((self.rows + self.dof_base) / nb + n) - len(self.dropped)
        for k in range(n):  # n is a handful per update
            if level[k] > OUTLIER_SIGMAS**2 and budget > 0:
                self.pending.append(start + k)
                keep[k] = False
                if len(self.pending) > MAX_OUTLIER_RUN:
                    # a lasting step: not spikes; take them back (they are judged by chi2)
                    self._take_back(profile, stream)
                    keep[k] = True
            elif self.pending:
                self.dropped += self.pending
                budget -= len(self.pending)
                self.pending = []
        rows = np.tile(keep, nb)
        self._absorb(z[rows], jm[rows], raw[rows])

    def _take_back(self, profile: Profile, stream: Stream) -> None:
        """Absorb the readings of the pending run after all (``pending[:-1]``; the last is
        the caller's)."""
        back = self.pending[:-1]
        self.pending = []
        if not back:
            return
        idx = np.asarray(back)
        _, u, angle, rate = stream.view()
        u, angle, rate = u[:, idx], angle[:, idx], rate[:, idx]
        qu, qa = stream.factors()
        psi, kappa = self._evaluate(profile, self.x, u, rate)
        z, jm, raw = self.rows_at(
            self.x, u, angle, rate, psi, kappa, factors=(qu[:, idx], qa[:, idx])
        )
        self._absorb(z, jm, raw)

    def _absorb(self, z: FloatArray, jm: FloatArray, raw: FloatArray) -> None:
        if z.size == 0:
            return
        self._raw_ss += float(raw @ raw)
        info = self.info + jm.T @ jm
        grad = jm.T @ z
        step = -_solve(info, grad)
        self.x = self.x + step
        self.info = info
        self._covariance = None
        self.chi2 += float(z @ z + grad @ step)
        self.rows += int(z.size)

    # -- judging and reporting ---------------------------------------------------------------
    @property
    def covariance(self) -> FloatArray:
        """Covariance of the parameters (size, size), not inflated: the information's inverse."""
        if self._covariance is None:
            self._covariance = _inverse(self.info)
        return self._covariance

    @property
    def inflated(self) -> FloatArray:
        """Covariance of the parameters (size, size) with the readings' information
        deflated for correlated noise (by :attr:`inflation`, as the fits do). A
        continuation's prior information is not: it was deflated when its log was
        fitted (inflating the whole covariance compounded it along a chain of
        continuations: a replan every 0.5 s under 50 ms AR(1) noise saw sigma_s grow
        0.6, 0.8, 1.2, 2.1 mm over four of them)."""
        if self.prior_info is None or (self.inflation == 1.0 and self.prior_scale == 1.0):
            return self.covariance * self.inflation
        key = (self.info, self.inflation, self.prior_scale)
        cached = self._inflated
        if cached is None or cached[0] is not key[0] or cached[1:3] != key[1:]:
            # (an update's digest asks for it; info is replaced, never changed in place)
            data = self.info - self.prior_scale * self.prior_info
            cached = self._inflated = (*key, _inverse(self.prior_info + data / self.inflation))
        return cached[3]

    @property
    def residual(self) -> float:
        """RMS of the residuals in radians over the readings taken."""
        return math.sqrt(self._raw_ss / max(self.rows, 1))

    @property
    def dof(self) -> int:
        return self.rows + self.dof_base

    @property
    def excess(self) -> float:
        """chi2 over its acceptance limit (<= 1: it fits): of every reading so far, or for
        a continuation (:meth:`continued`) the smaller of that and of what its own readings
        add to the earlier logs' (chi2 - chi2_base over its own rows: the innovation test
        of a sequential fit). Judged only as one fit of all the logs, an earlier log
        accepted near its limit refused every continuation of it (a 20 ms late stream on
        the ellipse: the first log at chi2 259 for 197 dof, a replan's readings adding
        352 for 298, 611 against 598); judged only on its own readings, a short one is
        refused by a chance excess the earlier readings dilute (model-exact, the ellipse:
        86.6 for 49 rows against 85.4, 477 against 594 with them). Readings that do not
        fit (a slip, another roll) fail both."""
        whole = self.chi2 / acceptance_limit(max(self.dof, 1))
        if self.prior_info is None:
            return whole
        return min(whole, (self.chi2 - self.chi2_base) / acceptance_limit(max(self.rows, 1)))

    def fits(self) -> bool:
        """The localization's own acceptance test on every reading so far (:attr:`excess`)."""
        return self.excess <= 1.0

    def current(self, stream: Stream) -> FloatArray:
        """Each finger's contact arc length (unwrapped) at the last reading, (F,)."""
        _, u, _, rate = stream.view(stream.count - 1)
        return self.paths(self.x, u, rate)[:, 0]

    def end_gradient(self, stream: Stream) -> FloatArray:
        """d s_end / d x for each finger, (F, size)."""
        lay = self.lay
        _, u, _, rate = stream.view(stream.count - 1)
        g = np.zeros((self.model.fingers, lay.size))
        for i, r in enumerate(self.model.radii):
            e = self.x[lay.eps[i]] if i in lay.eps else 0.0
            tau = self.x[lay.tau[i]] if i in lay.tau else 0.0
            v = u[i, 0] - self.anchor_u[i] + tau * (rate[i, 0] - self.anchor_rate[i])
            g[i, i] = 1.0
            if i in lay.eps:
                g[i, lay.eps[i]] = -r * v
            if i in lay.tau:
                g[i, lay.tau[i]] = -r * (1.0 + e) * (rate[i, 0] - self.anchor_rate[i])
        return g

    def end_covariance(self, stream: Stream) -> FloatArray:
        """Covariance of the fingers' current contacts (F, F), m^2, inflated for
        correlated noise as the fits are."""
        g = self.end_gradient(stream)
        return np.asarray(g @ self.inflated @ g.T)

    def calibration(self, i: int) -> tuple[float | None, float | None, float | None,
                                             float | None, float | None, float | None]:  # fmt: skip
        """Finger i's (radius error, its sigma, latency (after realignment), its sigma,
        gain g, its sigma); None where not fitted."""
        lay, x, cov = self.lay, self.x, self.inflated

        def sd(j: int) -> float:
            return math.sqrt(max(float(cov[j, j]), 0.0))

        gain = gain_sd = None
        e = x[lay.eps[i]] if i in lay.eps else 0.0
        gamma = x[lay.gain[i]] if i in lay.gain else 0.0
        if i in lay.gain:
            gain = float(gamma / (1.0 - gamma))
            gain_sd = sd(lay.gain[i]) / (1.0 - gamma) ** 2
        rad = rad_sd = None
        if i in lay.eps or i in lay.gain:
            g = gain or 0.0
            rad = (1.0 + float(e)) * (1.0 + g) - 1.0
            slots = [j for j in (lay.eps.get(i), lay.gain.get(i)) if j is not None]
            grad = []
            if i in lay.eps:
                grad.append(1.0 + g)
            if i in lay.gain:
                grad.append((1.0 + float(e)) / (1.0 - gamma) ** 2)
            gv = np.array(grad)
            sub = cov[np.ix_(slots, slots)]
            rad_sd = math.sqrt(max(float(gv @ sub @ gv), 0.0))
        lat = lat_sd = None
        if i in lay.tau:
            lat, lat_sd = float(x[lay.tau[i]]), sd(lay.tau[i])
        return rad, rad_sd, lat, lat_sd, gain, gain_sd


def update_all(followers: list[Follower], profile: Profile, stream: Stream, start: int) -> None:
    """Give readings ``start`` onwards of ``stream`` to every follower, as one computation:
    the followers of one search share the model and the anchor, so their paths, one
    profile evaluation, their rows and the recursive update are stacked (a leading
    axis of followers); only a follower with a suspected spike is taken on its own.
    One reading (an online update's usual case) takes a path in floats
    (:func:`_update_one`): the same numbers, without numpy's cost per call on arrays of
    one element."""
    if not followers or start >= stream.count:
        return
    if stream.count - start == 1:  # (the usual update: one reading)
        _update_one(followers, profile, stream, start)
    else:
        _update_stacked(followers, profile, stream, start)


def _update_stacked(
    followers: list[Follower], profile: Profile, stream: Stream, start: int
) -> None:
    """:func:`update_all` on arrays stacked over the followers (any number of readings)."""
    _, u, angle, rate = stream.view(start)
    n = u.shape[1]
    lead = followers[0]
    x = np.stack([f.x for f in followers])
    psi, kappa = lead._evaluate(profile, x, u, rate)  # (C, F, n)
    z, jm, raw = lead.rows_at(
        x, u, angle, rate, psi, kappa, factors=stream.factors(start)
    )  # (C, m), (C, m, p), (C, m)
    gates = np.stack([f._gate for f in followers])
    finite = np.all(np.isfinite(gates), axis=(1, 2))
    gates[~finite] = 0.0
    spread = np.einsum("cij,cjk,cik->ci", jm, gates, jm)
    scale2 = np.array([max(1.0, f.chi2 / max(f.dof, 1)) for f in followers])
    nb = len(lead.model.blocks)
    level = (z**2 / ((1.0 + spread) * scale2[:, None])).reshape(len(followers), nb, n).max(1)
    alone = np.any(level > OUTLIER_SIGMAS**2, axis=1) | np.array(
        [bool(f.pending) for f in followers]
    )
    for c in np.flatnonzero(alone):
        followers[c]._judged(profile, stream, start, z[c], jm[c], raw[c], level[c])
    quick = np.flatnonzero(~alone)
    if quick.size == 0:
        return
    jq, zq = jm[quick], z[quick]
    info = np.stack([followers[c].info for c in quick]) + np.einsum("cmi,cmj->cij", jq, jq)
    grad = np.einsum("cmi,cm->ci", jq, zq)
    try:
        step = -np.linalg.solve(info, grad[..., None])[..., 0]
    except np.linalg.LinAlgError:
        step = -np.stack([_solve(a, g) for a, g in zip(info, grad, strict=True)])
    dchi2 = np.sum(zq * zq, axis=1) + np.sum(grad * step, axis=1)
    dss = np.sum(raw[quick] ** 2, axis=1)
    for k, c in enumerate(quick):
        f = followers[c]
        f.x = x[c] + step[k]
        f.info = info[k]
        f._covariance = None
        f.chi2 += float(dchi2[k])
        f._raw_ss += float(dss[k])
        f.rows += zq.shape[1]


def _gate_rows(f: Follower) -> list[list[float]]:
    """The follower's gate (a recent covariance) as nested lists, zero when not finite
    (as :func:`update_all` takes it); cached until the gate is replaced."""
    cached = f._gate_cache
    if cached is None or cached[0] is not f._gate:
        g = f._gate
        rows: list[list[float]] = (
            g.tolist() if bool(np.all(np.isfinite(g))) else np.zeros_like(g).tolist()
        )
        cached = f._gate_cache = (g, rows)
    return cached[1]


def _update_one(followers: list[Follower], profile: Profile, stream: Stream, start: int) -> None:
    """:func:`update_all` for one new reading (``start == stream.count - 1``): the same
    gate and recursive step, its rows in floats (:meth:`Follower.rows_one`) and each
    follower's step on its own (a few numpy calls on (size, size), none on one-element
    arrays)."""
    lead = followers[0]
    _, u, angle, rate = stream.view(start)
    qu, qa = stream.factors(start)
    zs, jms, raws = lead.rows_one(
        [f.x.tolist() for f in followers], u[:, 0].tolist(), angle[:, 0].tolist(),
        rate[:, 0].tolist(), (qu[:, 0].tolist(), qa[:, 0].tolist()), profile,
    )  # fmt: skip
    limit = OUTLIER_SIGMAS**2
    for f, z, jrows, raw in zip(followers, zs, jms, raws, strict=True):
        gate = _gate_rows(f)
        scale2 = max(1.0, f.chi2 / max(f.dof, 1))
        level = 0.0
        for zb, jr in zip(z, jrows, strict=True):
            spread = sum(
                a * sum(g * b for g, b in zip(row, jr, strict=True))
                for a, row in zip(jr, gate, strict=True)
            )
            level = max(level, zb * zb / ((1.0 + spread) * scale2))
        jm = np.array(jrows)
        if level > limit or f.pending:
            f._judged(profile, stream, start, np.array(z), jm, np.array(raw), np.array([level]))
            continue
        f._absorb(np.array(z), jm, np.array(raw))


def _solve(info: FloatArray, grad: FloatArray) -> FloatArray:
    try:
        return np.asarray(np.linalg.solve(info, grad))
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.lstsq(info, grad, rcond=None)[0])


def _inverse(info: FloatArray) -> FloatArray:
    try:
        return np.asarray(np.linalg.inv(info))
    except np.linalg.LinAlgError:
        return np.full(info.shape, np.inf)
