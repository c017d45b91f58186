"""Readings: the finger streams of a log sampled at chosen instants.

Every stream is interpolated linearly on its unwrapped series. Instants are in
seconds after ``t_ref``, the smallest timestamp on the ``/finger*/contact`` and
``/finger*/angle`` topics.

A value interpolated a fraction w of the way between two samples with
independent noise of variance sigma^2 has variance ((1 - w)^2 + w^2) sigma^2:
half of it midway. Streams are rarely sampled at the same instants (each
sensor has its own clock), so the readings carry that factor per stream and
instant (:attr:`Readings.u_variance`, :attr:`Readings.angle_variance`) and the
residual variances use it (:func:`tactloc.localize.noise.reading_variance`):
without it the acceptance test would take a stream interpolated midway for
twice as noisy as it is, and pass rivals it should reject.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.errors import LogError
from tactloc.series import TactileLog, TimeSeries

__all__ = [
    "Readings",
    "contact_spans",
    "default_instants",
    "interpolation_variance",
    "readings_at",
    "stream_rate",
    "thinned",
]


@dataclass(frozen=True)
class Readings:
    """Finger data at K instants.

    Attributes
    ----------
    t_ref_ns : int
        Reference time, ns.
    t : ndarray, shape (K,)
        Instants, seconds after ``t_ref_ns``, increasing.
    u : ndarray, shape (F, K)
        Contact angle on each finger (rad, unwrapped).
    angle : ndarray, shape (F, K)
        Finger angles (rad, unwrapped).
    radii : tuple of float
    explicit : bool
        True when the instants were given (``at``), False when tactloc chose them.
    spans : tuple of (float, float)
        The in-contact spans of the log (seconds after ``t_ref_ns``) where every
        finger touched; the instants lie in one of them.
    notes : tuple of str
        What the user should know about the choice (lost contact).
    rate : ndarray, shape (F, K), optional
    u_variance, angle_variance : ndarray, shape (F, K), optional
        Each reading's noise variance relative to one sample's (the module
        docstring: 1 at a sample, 1/2 midway between two); None: every reading
        is a sample.
    """

    t_ref_ns: int
    t: FloatArray
    u: FloatArray
    angle: FloatArray
    radii: tuple[float, ...]
    explicit: bool
    spans: tuple[tuple[float, float], ...] = ()
    notes: tuple[str, ...] = ()
    #: du/dt of each finger at the instants (rad/s, (F, K)) from its whole
    #: contact stream (:func:`stream_rate`), when known; else :meth:`rates`
    #: derives it from the readings
    rate: FloatArray | None = None
    u_variance: FloatArray | None = None
    angle_variance: FloatArray | None = None

    @property
    def count(self) -> int:
        """K, the number of instants."""
        return int(self.t.shape[0])

    def subset(self, index: slice | NDArray[np.int64]) -> Readings:
        """The readings at ``index`` (a slice or increasing indices) of the instants."""
        return dataclasses.replace(
            self,
            t=self.t[index],
            u=self.u[:, index],
            angle=self.angle[:, index],
            rate=None if self.rate is None else self.rate[:, index],
            u_variance=None if self.u_variance is None else self.u_variance[:, index],
            angle_variance=None if self.angle_variance is None else self.angle_variance[:, index],
        )

    def finger(self, i: int) -> Readings:
        """Finger ``i``'s readings alone (a one-finger :class:`Readings`)."""
        k = slice(i, i + 1)
        return dataclasses.replace(
            self,
            u=self.u[k],
            angle=self.angle[k],
            radii=(self.radii[i],),
            rate=None if self.rate is None else self.rate[k],
            u_variance=None if self.u_variance is None else self.u_variance[k],
            angle_variance=None if self.angle_variance is None else self.angle_variance[k],
        )

    def variance_factors(self, finger: int) -> tuple[FloatArray | float, FloatArray | float]:
        """(u's, the angle's) variance factors of finger ``finger`` at the instants, (K,)
        each, or 1.0 where every reading is a sample (see the module docstring)."""
        qu = 1.0 if self.u_variance is None else self.u_variance[finger]
        qa = 1.0 if self.angle_variance is None else self.angle_variance[finger]
        return qu, qa

    def despiked(self) -> Readings:
        """The readings with isolated spikes removed: each stream median-filtered over
        :data:`DESPIKE_WINDOW` instants (for seeding the searches; the fits use the
        readings themselves and reject outliers explicitly).

        Readings at instants the caller chose (``explicit``), or too few, are kept as they are.
        """
        if self.explicit or self.count < DESPIKE_WINDOW:
            return self
        return dataclasses.replace(
            self,
            u=running_median(self.u, DESPIKE_WINDOW),
            angle=running_median(self.angle, DESPIKE_WINDOW),
        )

    def rates(self) -> FloatArray:
        """du/dt of each finger's contact angle at the instants, rad/s, shape (F, K).

        The stream's own (:attr:`rate`) when known, else :func:`stream_rate` of
        the readings themselves. How the fits see a latency (:mod:`tactloc.localize.fit`).
        """
        if self.rate is not None:
            return self.rate
        derived: FloatArray | None = self.__dict__.get("_derived_rate")
        if derived is None:  # computed once per object (every fit asks), not a field
            derived = np.array([stream_rate(self.t, u) for u in self.u]).reshape(self.u.shape)
            object.__setattr__(self, "_derived_rate", derived)
        return derived

    def rolled(self, finger: int = 0) -> tuple[FloatArray, FloatArray]:
        r"""Arc lengths and total curvatures since the first instant.

        :math:`L_k = -r (u_k - u_0)` and :math:`\theta_k = \Delta angle_k + \Delta u_k`.
        """
        du = self.u[finger] - self.u[finger, 0]
        da = self.angle[finger] - self.angle[finger, 0]
        return -self.radii[finger] * du, da + du


#: Seconds over which :meth:`Readings.rates` smooths du/dt: a hand's speed
#: changes over tenths of a second, while the noise of du/dt falls as the window
#: grows (about 3.5 sigma_u / (window * sqrt(readings in it)) for a quadratic
#: fit: 0.015 rad/s at 100 Hz and sigma_u 0.004, 0.3 mrad of u per 20 ms of latency).
RATE_WINDOW = 0.2
#: Fewer readings than this: du/dt by finite differences, unsmoothed.
RATE_MIN_READINGS = 5


#: Instants of the median filter that removes isolated spikes before seeding: a
#: spike two readings long is removed, a lasting step (a slip) is kept.
DESPIKE_WINDOW = 5


def running_median(x: FloatArray, size: int) -> FloatArray:
    """The median of each sample's ``size`` neighbours (odd; along the last axis), the ends
    repeated beyond the edges: ``scipy.ndimage.median_filter(x, size, mode="nearest")``
    along that axis, without importing :mod:`scipy.ndimage` (a tenth of the command's
    start-up)."""
    from numpy.lib.stride_tricks import sliding_window_view

    half = size // 2
    pad = [(0, 0)] * (x.ndim - 1) + [(half, half)]
    windows = sliding_window_view(np.pad(x, pad, mode="edge"), size, axis=-1)
    return np.asarray(np.median(windows, axis=-1))


def savgol_slope(y: FloatArray, window: int) -> FloatArray:
    """The derivative (per sample) of a quadratic least-squares fit over ``window`` (odd)
    samples around each one: :func:`scipy.signal.savgol_filter` with ``polyorder=2,
    deriv=1`` and its default ``mode="interp"``, without importing :mod:`scipy.signal`
    (with :mod:`scipy.stats`, a third of the command's start-up).

    Inside, a symmetric window's quadratic has the straight line's slope at its
    centre, ``sum j y_(k+j) / sum j^2``; the first and last ``window // 2``
    samples take the derivative of the quadratic fitted to the first and last
    ``window`` samples.
    """
    half = window // 2
    j = np.arange(-half, half + 1, dtype=float)
    out = np.empty_like(np.asarray(y, dtype=float))
    # np.convolve flips its kernel: pass the weights reversed
    out[half : y.size - half] = np.convolve(y, (j / np.sum(j * j))[::-1], mode="valid")
    x = np.arange(window, dtype=float)
    head = np.polyfit(x, y[:window], 2)
    tail = np.polyfit(x, y[y.size - window :], 2)
    out[:half] = 2.0 * head[0] * x[:half] + head[1]
    out[y.size - half :] = 2.0 * tail[0] * x[window - half :] + tail[1]
    return out


def stream_rate(t: FloatArray, u: FloatArray) -> FloatArray:
    """du/dt (rad/s) of one stream sampled at increasing times ``t`` (s), shape of ``u``.

    Smoothed over :data:`RATE_WINDOW` seconds: a quadratic Savitzky-Golay fit,
    after the median filter that removes isolated spikes, in the samples' index
    so that uneven spacing is followed (du/dk divided by dt/dk); finite
    differences below :data:`RATE_MIN_READINGS` samples.
    """
    k = t.size
    if k < RATE_MIN_READINGS:
        return np.asarray(np.gradient(u, t)) if k > 1 else np.zeros_like(u)
    dt = float(np.median(np.diff(t)))
    n = round(RATE_WINDOW / dt) if dt > 0 else RATE_MIN_READINGS
    n = min(max(n | 1, RATE_MIN_READINGS), k if k % 2 else k - 1)
    du = savgol_slope(running_median(u, DESPIKE_WINDOW), n)
    dk = savgol_slope(t, n)
    return np.asarray(du / dk)


def thinned(readings: Readings, max_count: int) -> Readings:
    """At most ``max_count`` of the readings, evenly spread, always with the first and last.

    Returns ``readings`` itself when it has no more than ``max_count``.
    """
    if readings.count <= max_count:
        return readings
    idx = np.unique(np.round(np.linspace(0, readings.count - 1, max_count)).astype(np.int64))
    return readings.subset(idx)


def interpolation_variance(t: FloatArray, ts: FloatArray) -> FloatArray:
    """Variance of a stream sampled at ``ts`` (increasing) and interpolated linearly at
    ``t``, relative to one sample's: (1 - w)^2 + w^2, w the fraction of the way from
    the sample before to the sample after (1 at a sample and outside the samples)."""
    t = np.asarray(t, dtype=float)
    if ts.size < 2:
        return np.ones(t.shape)
    # (ufuncs and methods rather than np.clip / np.where: the online follower calls this
    # for every stream at every update, on a sample or two)
    hi = np.minimum(np.maximum(ts.searchsorted(t, "right"), 1), ts.size - 1)
    before = ts[hi - 1]
    gap = ts[hi] - before
    flat = gap <= 0
    gap[flat] = 1.0
    w = (t - before) / gap
    w[flat] = 0.0
    w = np.minimum(np.maximum(w, 0.0), 1.0)
    return np.asarray(1.0 - 2.0 * w * (1.0 - w))


def _seconds(series: TimeSeries, t_ref_ns: int) -> FloatArray:
    return np.asarray((series.t_ns - t_ref_ns) / 1e9, dtype=float)


def _span_error(log: TactileLog, name: str, series: TimeSeries, t: float) -> LogError:
    a, b = ((x - log.t_ref_ns) / 1e9 for x in series.span_ns)
    return LogError(
        f"{log.source}: instant {t:g} s is outside the span of {name}, [{a:.6g}, {b:.6g}] s "
        "(instants are seconds after the first finger timestamp)"
    )


def contact_spans(log: TactileLog) -> list[tuple[int, int]]:
    """The spans (ns, inclusive) where every finger stream has data and no finger lost contact.

    Raises
    ------
    LogError
        When the finger streams do not overlap in time.
    """
    lo = max(max(f.u.span_ns[0], f.angle.span_ns[0]) for f in log.fingers)
    hi = min(min(f.u.span_ns[1], f.angle.span_ns[1]) for f in log.fingers)
    if hi <= lo:
        raise LogError(
            f"{log.source}: the finger streams do not overlap in time; nothing to localize from"
        )
    cuts = sorted((a, b) for f in log.fingers for a, b in f.lost if b > lo and a < hi)
    spans = []
    start = lo
    for a, b in cuts:
        if a > start:
            spans.append((start, a))
        start = max(start, b)
    if start < hi:
        spans.append((start, hi))
    return spans


def _span_list(spans: list[tuple[int, int]], ref: int) -> str:
    return ", ".join(f"[{(a - ref) / 1e9:.6g}, {(b - ref) / 1e9:.6g}]" for a, b in spans)


def default_instants(log: TactileLog) -> tuple[FloatArray, str | None]:
    """The default instants and, when contact was lost, a note saying which span they use.

    The instants are every finger-0 contact sample inside the in-contact span
    (:func:`contact_spans`) over which finger 0 rolled farthest.
    """
    ref = log.t_ref_ns
    spans = contact_spans(log)
    f0 = log.fingers[0].u
    best: tuple[float, int] | None = None
    chosen = spans[0] if spans else (0, -1)
    for a, b in spans:
        inside = f0.value[(f0.t_ns >= a) & (f0.t_ns <= b)]
        if inside.size < 2:
            continue
        key = (float(np.ptp(inside)) * log.setup.radii[0], b)
        if best is None or key > best:
            best, chosen = key, (a, b)
    t = f0.t_ns[(f0.t_ns >= chosen[0]) & (f0.t_ns <= chosen[1])]
    t = np.unique(t)
    if t.size < 2:
        raise LogError(
            f"{log.source}: fewer than 2 contact samples lie where every finger stream has data "
            "and touches; nothing to localize from"
        )
    note = None
    if len(spans) > 1 or any(f.lost for f in log.fingers):
        lost = sorted({c for f in log.fingers for c in f.lost})
        note = (
            f"{log.source}: contact was lost {len(lost)} times ({_span_list(lost, ref)} s); "
            f"rolling relates readings only within one in-contact span, so tactloc localized "
            f"on [{(chosen[0] - ref) / 1e9:.6g}, {(chosen[1] - ref) / 1e9:.6g}] s, the one with "
            f"the most rolling of the {len(spans)} spans ({_span_list(spans, ref)} s); "
            "choose another with `at`"
        )
    return np.asarray((t - ref) / 1e9, dtype=float), note


def readings_at(log: TactileLog, at: Sequence[float] | None = None) -> Readings:
    """Sample every finger stream at the instants ``at`` (default: :func:`default_instants`).

    Raises
    ------
    LogError
        When fewer than 2 instants are given, they do not increase, one lies
        outside a stream's span (the message names the stream and its span), or
        they straddle a loss of contact.
    """
    explicit = at is not None
    ref = log.t_ref_ns
    notes: list[str] = []
    if at is not None:
        t = np.asarray(at, dtype=float)
        if t.size < 2:
            raise LogError(
                f"{log.source}: `at` needs at least 2 instants, not {t.size}", parameters=("at",)
            )
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise LogError(
                f"{log.source}: `at` instants must be finite and increasing, not {list(t)}",
                parameters=("at",),
            )
    else:
        t, note = default_instants(log)
        notes += [note] if note else []
    for i, f in enumerate(log.fingers):
        for name, series in ((f"/finger{i}/contact", f.u), (f"/finger{i}/angle", f.angle)):
            ts = _seconds(series, ref)
            tol = 1e-9  # instants are given in seconds; allow rounding at the span ends
            bad = (t < ts[0] - tol) | (t > ts[-1] + tol)
            if np.any(bad):
                raise _span_error(log, name, series, float(t[np.flatnonzero(bad)[0]]))
        for a, b in f.lost:
            a_s, b_s = (a - ref) / 1e9, (b - ref) / 1e9
            if t[0] < b_s and t[-1] > a_s:
                spans = _span_list(contact_spans(log), ref)
                raise LogError(
                    f"{log.source}: the instants from {t[0]:g} to {t[-1]:g} s reach into the "
                    f"loss of contact of finger {i} between {a_s:.6g} and {b_s:.6g} s; rolling "
                    f"relates readings only within one in-contact span: {spans} s"
                )
    us, angles, rates, qu, qa = [], [], [], [], []
    for f in log.fingers:
        tu = _seconds(f.u, ref)
        ta = _seconds(f.angle, ref)
        us.append(np.interp(t, tu, f.u.value))
        angles.append(np.interp(t, ta, f.angle.value))
        qu.append(interpolation_variance(t, tu))
        qa.append(interpolation_variance(t, ta))
        # the rate near the instants only: a long log's stream is not smoothed whole
        lo, hi = np.searchsorted(tu, [t[0] - RATE_WINDOW, t[-1] + RATE_WINDOW])
        near = slice(max(int(lo) - 1, 0), min(int(hi) + 1, tu.size))
        rates.append(np.interp(t, tu[near], stream_rate(tu[near], f.u.value[near])))
    return Readings(
        t_ref_ns=ref,
        t=t,
        u=np.array(us),
        angle=np.array(angles),
        radii=log.setup.radii,
        explicit=explicit,
        spans=tuple(((a - ref) / 1e9, (b - ref) / 1e9) for a, b in contact_spans(log)),
        notes=tuple(notes),
        rate=np.array(rates),
        u_variance=np.array(qu),
        angle_variance=np.array(qa),
    )
