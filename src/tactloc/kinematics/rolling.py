r"""Rolling of disk fingers on an outline without slip.

Conventions (``docs/log-format.md``): the outline runs counterclockwise; a disk
of radius r rolls on it from outside.

* geometry: :math:`\theta_F + u = \theta_B + \psi(s) + \pi/2`;
* no slip: :math:`r\,\dot u = -\dot s`;
* together: :math:`\dot s = (\omega - \omega_B) / (\kappa(s) + 1/r)`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tactloc._types import FloatArray
from tactloc.geometry.periodic import wrap_angle
from tactloc.geometry.profile import Profile

__all__ = [
    "ODE_RTOL",
    "DiskConflict",
    "PiecewiseLinear",
    "RolledPath",
    "contact_rate",
    "disk_centre",
    "disks_conflict",
    "roll",
    "single_contact_problem",
]


#: Relative tolerance of the contact ODE (DOP853): far below any sensor noise.
ODE_RTOL = 1e-12
#: Absolute tolerance, as a fraction of the perimeter.
ODE_ATOL_PERIMETER = 1e-13


@dataclass(frozen=True)
class PiecewiseLinear:
    """A piecewise-linear function of time, constant beyond its ends.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Increasing knot times, seconds.
    value : ndarray, shape (K,)
    """

    t: FloatArray
    value: FloatArray

    @classmethod
    def constant(cls, value: float) -> PiecewiseLinear:
        return cls(np.array([0.0]), np.array([float(value)]))

    def __call__(self, t: ArrayLike) -> FloatArray:
        return np.asarray(np.interp(np.asarray(t, dtype=float), self.t, self.value), dtype=float)

    def integral(self, t: ArrayLike) -> FloatArray:
        """Closed-form integral from 0 to t (exact for the piecewise-linear function)."""
        tt = np.asarray(t, dtype=float)
        # knots covering 0 and every t; the function is constant beyond its ends
        lo = min(0.0, float(np.min(tt, initial=0.0)), float(self.t[0])) - 1.0
        hi = max(float(np.max(tt, initial=0.0)), float(self.t[-1])) + 1.0
        kx = np.unique(np.r_[lo, self.t, hi])
        kv = self(kx)
        cum = np.r_[0.0, np.cumsum(np.diff(kx) * (kv[:-1] + kv[1:]) / 2.0)]

        def from_lo(x: FloatArray) -> FloatArray:
            j = np.clip(np.searchsorted(kx, x, side="right") - 1, 0, len(kx) - 2)
            dx = x - kx[j]
            slope = (kv[j + 1] - kv[j]) / (kx[j + 1] - kx[j])
            return np.asarray(cum[j] + kv[j] * dx + 0.5 * slope * dx * dx, dtype=float)

        return np.asarray(from_lo(tt) - from_lo(np.zeros(1))[0], dtype=float)


def contact_rate(
    profile: Profile, s: ArrayLike, omega: ArrayLike, omega_b: ArrayLike, radius: float
) -> FloatArray:
    """ds/dt = (omega - omega_B) / (kappa(s) + 1/r), m/s."""
    kappa = profile.curvature(s)
    rate = (np.asarray(omega) - np.asarray(omega_b)) / (kappa + 1.0 / radius)
    return np.asarray(rate, dtype=float)


def disk_centre(profile: Profile, s: ArrayLike, radius: float) -> FloatArray:
    """Disk centre alpha(s) + r n_out(s) in the object frame, shape (M, 2)."""
    ev = profile.evaluate(s)
    return np.asarray(ev.point + radius * ev.normal_out)


@dataclass(frozen=True)
class RolledPath:
    """A contact's path s(t) from :func:`roll`.

    Attributes
    ----------
    t0, t1 : float
        Time span, seconds.
    s0 : float
        Start arc length (not wrapped).
    solution : callable
        Dense output: ``solution(t)`` gives s(t), unwrapped, metres.
    """

    t0: float
    t1: float
    s0: float
    solution: Callable[[FloatArray], FloatArray]

    def __call__(self, t: ArrayLike) -> FloatArray:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        return np.asarray(self.solution(tt), dtype=float).reshape(tt.shape)


def roll(
    profile: Profile,
    s0: float,
    radius: float,
    omega: PiecewiseLinear,
    omega_b: PiecewiseLinear,
    duration: float,
) -> RolledPath:
    """Integrate ds/dt = (omega(t) - omega_B(t)) / (kappa(s) + 1/r) from s(0) = s0.

    Uses :func:`scipy.integrate.solve_ivp` (DOP853, rtol :data:`ODE_RTOL`) with
    dense output; the knots of the angular-velocity profiles are integration
    boundaries so that their kinks do not cost accuracy.

    Raises
    ------
    ValueError
        When the contact reaches a point where kappa + 1/r <= 0.
    """
    from scipy.integrate import solve_ivp

    inv_r = 1.0 / radius

    def rhs(t: float, y: FloatArray) -> FloatArray:
        k = float(profile.curvature(y[:1])[0])
        denom = k + inv_r
        if denom <= 0:
            raise ValueError(f"kappa + 1/r = {denom:.4g} <= 0 at s = {y[0]:.6g}")
        w = float(omega(t)) - float(omega_b(t))
        return np.array([w / denom])

    cuts = np.unique(
        np.r_[
            0.0,
            omega.t[(omega.t > 0) & (omega.t < duration)],
            omega_b.t[(omega_b.t > 0) & (omega_b.t < duration)],
            duration,
        ]
    )
    pieces: list[tuple[float, float, Callable[[FloatArray], FloatArray]]] = []
    y = float(s0)
    atol = ODE_ATOL_PERIMETER * profile.perimeter
    for a, b in itertools.pairwise(cuts):
        sol = solve_ivp(
            rhs, (a, b), [y], method="DOP853", rtol=ODE_RTOL, atol=atol, dense_output=True
        )
        if not sol.success:  # pragma: no cover - DOP853 on a smooth scalar ODE
            raise ValueError(f"the contact ODE failed on [{a:g}, {b:g}] s: {sol.message}")
        pieces.append((float(a), float(b), sol.sol))
        y = float(sol.y[0, -1])
    starts = np.array([p[0] for p in pieces])

    def dense(t: FloatArray) -> FloatArray:
        out = np.empty_like(t)
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
        for i in np.unique(idx):  # one call per piece (a handful), vectorized within
            m = idx == i
            out[m] = pieces[i][2](np.clip(t[m], pieces[i][0], pieces[i][1]))[0]
        return out

    return RolledPath(0.0, float(duration), float(s0), dense)


def geometry_residual(
    profile: Profile,
    s: ArrayLike,
    finger_angle: ArrayLike,
    u: ArrayLike,
    theta_b: ArrayLike,
) -> FloatArray:
    """finger_angle + u - theta_B - psi(s) - pi/2, wrapped to [-pi, pi) (0 when consistent)."""
    r = (
        np.asarray(finger_angle)
        + np.asarray(u)
        - np.asarray(theta_b)
        - profile.tangent_angle(s)
        - math.pi / 2
    )
    return wrap_angle(r)


#: A disk "touches elsewhere" when it comes closer than this fraction of its
#: radius (plus one grid spacing) to an outline sample away from the contact.
CLEARANCE = 1e-6


def single_contact_problem(profile: Profile, s: ArrayLike, radius: float) -> tuple[int, str] | None:
    """Why a disk of ``radius`` rolling through contacts ``s`` cannot keep one point contact.

    Returns
    -------
    (index, reason) or None
        The first sample of ``s`` where the disk fits no more (kappa + 1/r <= 0:
        it does not fit a concavity) or touches the outline at a second point;
        None when every sample is fine.
    """
    ss = np.atleast_1d(np.asarray(s, dtype=float))
    ev = profile.evaluate(ss)
    bad = np.flatnonzero(ev.kappa + 1.0 / radius <= 0)
    if bad.size:
        k = int(bad[0])
        return k, (
            f"kappa + 1/r = {ev.kappa[k] + 1 / radius:.4g} 1/m <= 0 at s = "
            f"{profile.wrap(ss[k]):.6g} m: the disk does not fit the concavity"
        )
    centres = ev.point + radius * ev.normal_out
    d, _ = profile.point_tree.query(centres)
    close = np.flatnonzero(d < radius * (1 - CLEARANCE) - profile.h)
    if close.size:
        k = int(close[0])
        return k, (
            f"at s = {profile.wrap(ss[k]):.6g} m the disk would touch the outline at a second point"
        )
    return None


@dataclass(frozen=True)
class DiskConflict:
    """Why two disks cannot roll along the paths given: at which sample, and how.

    Attributes
    ----------
    kind : {"cross", "overlap"}
        The two contacts meet or cross on the outline; or the two disks overlap.
    index : int
        The first sample (crossing) or the closest one (overlap).
    gap : float
        Distance of the disk centres at ``index``, metres.
    """

    kind: str
    index: int
    gap: float


def disks_conflict(
    profile: Profile, s0: ArrayLike, s1: ArrayLike, radii: tuple[float, float]
) -> DiskConflict | None:
    """The one check that two disks, at contacts ``s0[k]`` and ``s1[k]`` (M,), stay apart.

    The contacts must keep their order around the outline (``floor((s1 - s0) / P)``
    constant: they never meet or cross) and the disk centres must stay at least
    ``r0 + r1`` apart. Returns the first sample where either fails (the
    crossing when both fail there), or None when both hold.
    """
    a, b = np.asarray(s0, dtype=float), np.asarray(s1, dtype=float)
    turns = np.floor((b - a) / profile.perimeter)
    c0 = disk_centre(profile, a, radii[0])
    c1 = disk_centre(profile, b, radii[1])
    gap = np.linalg.norm(c0 - c1, axis=1)
    crossed = np.flatnonzero(turns != turns[0])
    overlap = np.flatnonzero(gap < radii[0] + radii[1])
    if crossed.size and (not overlap.size or crossed[0] <= overlap[0]):
        k = int(crossed[0])
        return DiskConflict("cross", k, float(gap[k]))
    if overlap.size:
        k = int(overlap[0])
        return DiskConflict("overlap", k, float(gap[k]))
    return None
