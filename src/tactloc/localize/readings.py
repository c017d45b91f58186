"""Readings: the finger streams of a log sampled at chosen instants.

Every stream is interpolated linearly on its unwrapped series. Instants are in
seconds after ``t_ref``, the smallest timestamp on the ``/finger*/contact`` and
``/finger*/angle`` topics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc.errors import LogError
from tactloc.series import TactileLog, TimeSeries

__all__ = ["Readings", "default_instants", "readings_at"]

FloatArray = NDArray[np.float64]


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
        True when the instants were given (``--at``), False when tactloc chose them.
    """

    t_ref_ns: int
    t: FloatArray
    u: FloatArray
    angle: FloatArray
    radii: tuple[float, ...]
    explicit: bool

    @property
    def count(self) -> int:
        """K, the number of instants."""
        return int(self.t.shape[0])

    def rolled(self, finger: int = 0) -> tuple[FloatArray, FloatArray]:
        r"""Arc lengths and total curvatures since the first instant.

        :math:`L_k = -r (u_k - u_0)` and :math:`\theta_k = \Delta angle_k + \Delta u_k`.
        """
        du = self.u[finger] - self.u[finger, 0]
        da = self.angle[finger] - self.angle[finger, 0]
        return -self.radii[finger] * du, da + du


def _seconds(series: TimeSeries, t_ref_ns: int) -> FloatArray:
    return np.asarray((series.t_ns - t_ref_ns) / 1e9, dtype=float)


def _span_error(log: TactileLog, name: str, series: TimeSeries, t: float) -> LogError:
    a, b = ((x - log.t_ref_ns) / 1e9 for x in series.span_ns)
    return LogError(
        f"{log.source}: instant {t:g} s is outside the span of {name}, [{a:.6g}, {b:.6g}] s "
        "(instants are seconds after the first finger timestamp)"
    )


def default_instants(log: TactileLog) -> FloatArray:
    """The default instants: every finger-0 contact sample inside every stream's span."""
    ref = log.t_ref_ns
    lo = max(max(f.u.span_ns[0], f.angle.span_ns[0]) for f in log.fingers)
    hi = min(min(f.u.span_ns[1], f.angle.span_ns[1]) for f in log.fingers)
    t = log.fingers[0].u.t_ns
    t = t[(t >= lo) & (t <= hi)]
    t = np.unique(t)
    if t.size < 2:
        raise LogError(
            f"{log.source}: fewer than 2 contact samples lie where every finger stream has data; "
            "nothing to localize from"
        )
    return np.asarray((t - ref) / 1e9, dtype=float)


def readings_at(log: TactileLog, at: Sequence[float] | None = None) -> Readings:
    """Sample every finger stream at the instants ``at`` (default: :func:`default_instants`).

    Raises
    ------
    LogError
        When fewer than 2 instants are given, they do not increase, or one lies
        outside a stream's span (the message names the stream and its span).
    """
    explicit = at is not None
    t = np.asarray(at, dtype=float) if at is not None else default_instants(log)
    if explicit:
        if t.size < 2:
            raise LogError(f"{log.source}: --at needs at least 2 instants, not {t.size}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise LogError(
                f"{log.source}: --at instants must be finite and increasing, not {list(t)}"
            )
    ref = log.t_ref_ns
    us, angles = [], []
    for i, f in enumerate(log.fingers):
        for name, series in ((f"/finger{i}/contact", f.u), (f"/finger{i}/angle", f.angle)):
            ts = _seconds(series, ref)
            tol = 1e-9  # instants are given in seconds; allow rounding at the span ends
            bad = (t < ts[0] - tol) | (t > ts[-1] + tol)
            if np.any(bad):
                raise _span_error(log, name, series, float(t[np.flatnonzero(bad)[0]]))
        us.append(np.interp(t, _seconds(f.u, ref), f.u.value))
        angles.append(np.interp(t, _seconds(f.angle, ref), f.angle.value))
    return Readings(
        t_ref_ns=ref,
        t=t,
        u=np.array(us),
        angle=np.array(angles),
        radii=log.setup.radii,
        explicit=explicit,
    )
