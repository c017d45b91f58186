r"""Plan the rolling that brings both contacts to a grasp at the same moment.

Open loop, as in the earlier paper (section 4), assuming the object keeps its
angular velocity :math:`\omega_B`: each contact moves at a constant speed along
the outline, :math:`\dot s_i = d_i / T`, by commanding

.. math::

    \omega_i(t) = \frac{d_i}{T}\,\Big(\kappa(s_i(t)) + \frac{1}{r_i}\Big) + \omega_B .

The sensitivity of a final contact to an error in :math:`\omega_B` is
:math:`\partial s_i(T) / \partial\omega_B = -\int_0^T dt / (\kappa(s_i) + 1/r_i)`.

Target choice (``docs/grasp.md``): every pair (a, b) of a grid over the
outline (plus the exact antipodal pairs) inside the force-closure region for
the friction coefficient, within the width limit, with both finger assignments
and both rolling directions per finger that keep the contacts from meeting or
crossing, scored by

``score = margin / atan(mu) + min(tolerance_s / (0.01 P), 1) + 0.5 [stability > 0] - 2 D / P``

with D the longer of the two rolling distances; the best one whose paths keep
single point contacts and apart disks is planned, the next ones are listed as
alternatives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tactloc import defaults
from tactloc._types import FloatArray
from tactloc.errors import NoSolutionError, ParameterError, TactlocError, check_positive
from tactloc.geometry.periodic import cyclic_difference
from tactloc.geometry.profile import Profile
from tactloc.grasp.antipodal import (
    GraspQuality,
    antipodal_pairs,
    grasp_quality,
    in_family,
    parallel_families,
)
from tactloc.kinematics.rolling import (
    PiecewiseLinear,
    disk_centre,
    disks_conflict,
    roll,
    single_contact_problem,
)

__all__ = ["FingerControl", "GraspPlan", "GraspTarget", "plan_grasp", "predict_contacts"]


#: Grid of candidate grasp points per axis.
TARGET_GRID = 256
#: How many alternatives are reported besides the plan.
ALTERNATIVES = 5
#: Plan samples: at least this many, and dense enough that the contact moves at
#: most this fraction of the perimeter between samples.
MIN_SAMPLES = 200
SAMPLE_FRACTION = 1.0 / 4000
#: Path samples checked for single contact and disk clearance.
PATH_CHECKS = 200


@dataclass(frozen=True)
class GraspTarget:
    """Where a finger goes: arc length, point (object frame), sensitivity to omega_B (m s/rad)."""

    finger: int
    s: float
    point: tuple[float, float]
    ds_domega_b: float


@dataclass(frozen=True)
class FingerControl:
    """The planned rolling of one finger: samples of time, omega, contact and disk centre."""

    finger: int
    radius: float
    t: FloatArray
    omega: FloatArray
    s: FloatArray
    centre: FloatArray


@dataclass(frozen=True)
class GraspPlan:
    """A grasp plan (see the module docstring and ``docs/results.md``)."""

    friction: float
    object_angular_velocity: float
    duration: float
    max_omega: float
    start: tuple[tuple[int, float], tuple[int, float]]
    targets: tuple[GraspTarget, GraspTarget]
    grasp: GraspQuality
    controls: tuple[FingerControl, FingerControl]
    alternatives: tuple[dict[str, float], ...]

    @property
    def commands(self) -> tuple[PiecewiseLinear, PiecewiseLinear]:
        """Each finger's commanded angular velocity as a function of the plan's time (s
        since its start; linear between samples, the last one held after the end)."""
        c0, c1 = self.controls
        return PiecewiseLinear(c0.t, c0.omega), PiecewiseLinear(c1.t, c1.omega)


def _candidates(
    profile: Profile, friction: float, max_width: float | None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Grid pairs (a, b), a < b, in force closure: a, b, margin, tolerance, stability."""
    n = profile.resolution
    m = min(TARGET_GRID, n)
    idx = np.linspace(0, n, m, endpoint=False).astype(int)
    s = np.asarray(profile.s)[idx]
    pts = np.asarray(profile.points)[idx]
    psi = np.asarray(profile.psi)[idx]
    kap = np.asarray(profile.kappa)[idx]
    nin = np.column_stack([-np.sin(psi), np.cos(psi)])
    i, j = np.triu_indices(m, 1)
    d = pts[j] - pts[i]
    w = np.hypot(d[:, 0], d[:, 1])
    c = d / w[:, None]
    ang_a = np.arccos(np.clip(np.sum(c * nin[i], axis=1), -1, 1))
    ang_b = np.arccos(np.clip(-np.sum(c * nin[j], axis=1), -1, 1))
    half = math.atan(friction)
    margin = half - np.maximum(ang_a, ang_b)
    ok = margin > 0
    if max_width is not None:
        ok &= w <= max_width
    i, j, w, ang_a, ang_b, margin = i[ok], j[ok], w[ok], ang_a[ok], ang_b[ok], margin[ok]
    ka, kb = kap[i], kap[j]
    tol = np.minimum(
        (half - ang_a) / (np.abs(ka - 1 / w) + 1 / w), (half - ang_b) / (np.abs(kb - 1 / w) + 1 / w)
    )
    with np.errstate(divide="ignore"):
        stab = np.where((ka != 0) & (kb != 0), 1 / ka + 1 / kb - w, np.inf)
    a, b = s[i], s[j]
    # the exact antipodal pairs (best margins) join the grid
    exact = antipodal_pairs(profile, friction)
    for pp in exact:  # a few dozen pairs
        q = pp.quality
        if q.margin > 0 and (max_width is None or q.width <= max_width):
            a = np.r_[a, pp.s[0]]
            b = np.r_[b, pp.s[1]]
            margin = np.r_[margin, q.margin]
            tol = np.r_[tol, q.tolerance_s]
            stab = np.r_[stab, q.stability]
    return a, b, margin, tol, stab


def _moves(start: float, target: FloatArray, p: float) -> tuple[FloatArray, FloatArray]:
    """Forward and backward rolling distances from start to each target."""
    fwd = np.mod(target - start, p)
    return fwd, fwd - p


def plan_grasp(
    profile: Profile,
    start: tuple[float, float],
    radii: tuple[float, float],
    omega_b: float,
    *,
    friction: float = defaults.FRICTION,
    max_width: float | None = None,
    max_omega: float = defaults.MAX_OMEGA,
    duration: float | None = None,
    targets: tuple[float, float] | None = None,
) -> GraspPlan:
    """Plan the rolling of two fingers from contacts ``start`` (s, sigma) to a grasp.

    ``targets`` (finger 0's, finger 1's arc length), when given, are where to go
    instead of choosing (a replan: the same grasp from where the contacts are
    now); each finger rolls the way that keeps the contacts apart, the shorter
    when both do.

    Raises
    ------
    NoSolutionError
        When no force-closure grasp is reachable (exit status 3), or the
        ``targets`` are not.
    TactlocError
        When |omega_B| already reaches ``max_omega``, a given ``duration`` would
        need a faster finger, or a parameter is out of range.
    """
    check_positive("friction", friction)
    check_positive("max_omega", max_omega)
    if abs(omega_b) >= max_omega:
        raise TactlocError(
            f"the object already turns at {omega_b:.4g} rad/s, at or beyond `max_omega` = "
            f"{max_omega:g} rad/s: no finger speed keeps within the limit; raise `max_omega`",
            parameters=("max_omega",),
        )
    s0, s1 = start
    if targets is not None:
        chosen = _to_targets(profile, start, targets, radii)
        plans: list[tuple[float, float, float, int, float, float]] = []
    else:
        chosen, plans = _chosen(profile, start, radii, friction, max_width)
    _, d0, d1, _, _, _ = chosen
    controls, total = _controls(profile, (s0, s1), (d0, d1), radii, omega_b, max_omega, duration)
    goals = []
    for i, (si, di) in enumerate(((s0, d0), (s1, d1))):
        end = si + di
        pt = profile.point(np.array([end]))[0]
        sens = _sensitivity(profile, controls[i], float(di), float(total))
        goals.append(
            GraspTarget(
                i, float(profile.wrap(np.array([end]))[0]), (float(pt[0]), float(pt[1])), sens
            )
        )
    quality = grasp_quality(profile, goals[0].s, goals[1].s, friction)
    alts = tuple(
        {
            "s": [
                float(profile.wrap(np.array([s0 + e[1]]))[0]),
                float(profile.wrap(np.array([s1 + e[2]]))[0]),
            ],
            "score": e[0],
            "rolling_distance": max(abs(e[1]), abs(e[2])),
        }
        for e in plans
    )
    return GraspPlan(
        friction=friction,
        object_angular_velocity=omega_b,
        duration=total,
        max_omega=max_omega,
        start=(
            (0, float(profile.wrap(np.array([s0]))[0])),
            (1, float(profile.wrap(np.array([s1]))[0])),
        ),
        targets=(goals[0], goals[1]),
        grasp=quality,
        controls=(controls[0], controls[1]),
        alternatives=alts,  # type: ignore[arg-type]
    )


def _chosen(
    profile: Profile,
    start: tuple[float, float],
    radii: tuple[float, float],
    friction: float,
    max_width: float | None,
) -> tuple[
    tuple[float, float, float, int, float, float],
    list[tuple[float, float, float, int, float, float]],
]:
    """The best reachable target pair (score, moves, swap, a, b) and the alternatives."""
    p = profile.perimeter
    a, b, margin, tol, stab = _candidates(profile, friction, max_width)
    if a.size == 0:
        raise NoSolutionError(
            f"no force-closure grasp exists for friction {friction:g}"
            + (f" within width {max_width:g} m" if max_width is not None else "")
        )
    s0, s1 = start
    half = math.atan(friction)
    gap0 = float(np.mod(s1 - s0, p))  # finger 1 ahead of finger 0 by this much
    min_gap = radii[0] + radii[1]
    options = []
    for t0, t1, swap in ((a, b, False), (b, a, True)):  # finger 0 to a or to b
        f0, b0 = _moves(s0, t0, p)
        f1, b1 = _moves(s1, t1, p)
        for m0 in (f0, b0):
            for m1 in (f1, b1):
                new_gap = gap0 + m1 - m0
                keep = (new_gap > min_gap) & (new_gap < p - min_gap)
                dist = np.maximum(np.abs(m0), np.abs(m1))
                score = (
                    margin / half
                    + np.minimum(tol / (0.01 * p), 1.0)
                    + 0.5 * (stab > 0)
                    - 2.0 * dist / p
                )
                options.append((np.where(keep, score, -np.inf), m0, m1, swap))
    scores = np.stack([o[0] for o in options])  # (8, K)
    order = np.dstack(np.unravel_index(np.argsort(-scores, axis=None), scores.shape))[0]
    plans: list[tuple[float, float, float, int, float, float]] = []
    chosen = None
    for oi, k in order[:4000]:  # best first; stop at the first feasible plan
        sc = scores[oi, k]
        if not np.isfinite(sc):
            break
        _, d0a, d1a, swap = options[oi]
        d0, d1 = float(d0a[k]), float(d1a[k])
        if _paths_ok(profile, (s0, s1), (d0, d1), radii):
            entry = (float(sc), d0, d1, int(swap), float(a[k]), float(b[k]))
            if chosen is None:
                chosen = entry
            elif (
                len(plans) < ALTERNATIVES
                and abs(entry[4] - chosen[4]) + abs(entry[5] - chosen[5]) > 0.01 * p
            ):
                plans.append(entry)
            if len(plans) >= ALTERNATIVES:
                break
    if chosen is None:
        raise NoSolutionError(
            "no force-closure grasp is reachable: every target would make the contacts meet or "
            "cross, or a finger lose its single point contact on the way"
        )
    return _family_middle(profile, (s0, s1), radii, chosen), plans


def _family_middle(
    profile: Profile,
    start: tuple[float, float],
    radii: tuple[float, float],
    chosen: tuple[float, float, float, int, float, float],
) -> tuple[float, float, float, int, float, float]:
    """The chosen target moved to the middle of its family of parallel edges, if it lies
    on one and the middle is reachable the same way round: every point of the family is
    an exact antipodal grasp, the middle the farthest from the fillets at its ends."""
    p = profile.perimeter
    score, d0, d1, swap, a, b = chosen
    for ra, rb in parallel_families(profile):
        if not in_family(profile, (a, b), (ra, rb)):
            continue
        mid_a, mid_b = 0.5 * (ra[0] + ra[1]), 0.5 * (rb[0] + rb[1])
        straight = abs(cyclic_difference(a, mid_a, p)) + abs(cyclic_difference(b, mid_b, p))
        crossed = abs(cyclic_difference(a, mid_b, p)) + abs(cyclic_difference(b, mid_a, p))
        if crossed < straight:  # a lies on rb's edge
            mid_a, mid_b = mid_b, mid_a
        # the same way round as chosen: each finger's move changed by how far its target moved
        t0, t1 = (mid_b, mid_a) if swap else (mid_a, mid_b)
        m0 = d0 + float(cyclic_difference(t0, b if swap else a, p))
        m1 = d1 + float(cyclic_difference(t1, a if swap else b, p))
        if _paths_ok(profile, start, (m0, m1), radii):
            return (score, m0, m1, swap, float(profile.wrap(mid_a)), float(profile.wrap(mid_b)))
    return chosen


def _to_targets(
    profile: Profile,
    start: tuple[float, float],
    targets: tuple[float, float],
    radii: tuple[float, float],
) -> tuple[float, float, float, int, float, float]:
    """The moves to given targets: each finger's direction that keeps the contacts apart
    and single, the shorter longest roll first."""
    p = profile.perimeter
    s0, s1 = start
    gap0 = float(np.mod(s1 - s0, p))
    min_gap = radii[0] + radii[1]
    f0, b0 = _moves(s0, np.array([targets[0]]), p)
    f1, b1 = _moves(s1, np.array([targets[1]]), p)
    options = sorted(
        (
            (max(abs(m0), abs(m1)), float(m0), float(m1))
            for m0 in (f0[0], b0[0])
            for m1 in (f1[0], b1[0])
        ),
    )
    for _, m0, m1 in options:
        new_gap = gap0 + m1 - m0
        if min_gap < new_gap < p - min_gap and _paths_ok(profile, start, (m0, m1), radii):
            return (0.0, m0, m1, 0, float(targets[0]), float(targets[1]))
    raise NoSolutionError(
        f"the targets ({targets[0]:.6g}, {targets[1]:.6g}) m cannot be reached from "
        f"({s0:.6g}, {s1:.6g}) m: every way there makes the contacts meet or cross, or a "
        "finger lose its single point contact"
    )


def _sensitivity(profile: Profile, ctrl: FingerControl, move: float, total: float) -> float:
    r"""First-order change of the final contact per rad/s of error in omega_B.

    Linearizing ds/dt = (omega - omega_B) / q(s), q = kappa + 1/r, about the plan
    (where ds/dt = d/T) gives for y = ds/d omega_B

    .. math:: \dot y = -1/q - (d/T)\,(\kappa'(s)/q)\,y, \qquad y(0) = 0,

    so :math:`y(T) = -\int_0^T q^{-1} e^{-(A(T) - A(t))} dt` with
    :math:`A = \int (d/T) \kappa'/q`. Where kappa is constant along the path this is
    :math:`-\int_0^T dt/(\kappa + 1/r)`; the feedback term matters where the
    curvature changes along the path.
    """
    from scipy.integrate import cumulative_trapezoid, trapezoid

    ev = profile.evaluate(ctrl.s)
    q = ev.kappa + 1.0 / ctrl.radius
    a = (move / total) * ev.dkappa / q
    big_a = cumulative_trapezoid(a, ctrl.t, initial=0.0)
    integrand = np.exp(-(big_a[-1] - big_a)) / q
    return -float(trapezoid(integrand, ctrl.t))


def _paths_ok(
    profile: Profile,
    start: tuple[float, float],
    moves: tuple[float, float],
    radii: tuple[float, float],
) -> bool:
    tau = np.linspace(0.0, 1.0, PATH_CHECKS)
    paths = [start[i] + moves[i] * tau for i in range(2)]
    for i in range(2):
        if single_contact_problem(profile, paths[i], radii[i]) is not None:
            return False
    return disks_conflict(profile, paths[0], paths[1], radii) is None


def _controls(
    profile: Profile,
    start: tuple[float, float],
    moves: tuple[float, float],
    radii: tuple[float, float],
    omega_b: float,
    max_omega: float,
    duration: float | None,
) -> tuple[list[FingerControl], float]:
    p = profile.perimeter
    longest = max(abs(moves[0]), abs(moves[1]))
    k = max(MIN_SAMPLES, math.ceil(longest / (SAMPLE_FRACTION * p)) + 1)
    tau = np.linspace(0.0, 1.0, k)
    q = [profile.curvature(start[i] + moves[i] * tau) + 1.0 / radii[i] for i in range(2)]
    need = max(abs(moves[i]) * float(np.max(q[i])) for i in range(2)) / (max_omega - abs(omega_b))
    if duration is None:
        total = max(need, 1e-9)
    else:
        if not math.isfinite(duration) or duration <= 0:
            check_positive("duration", duration)
        peak = max(float(np.max(np.abs(moves[i] / duration * q[i] + omega_b))) for i in range(2))
        if peak > max_omega * (1 + 1e-12):
            raise TactlocError(
                f"`duration` = {duration:g} s needs a finger to turn at {peak:.4g} rad/s, "
                f"beyond `max_omega` = {max_omega:g}; give at least {need:.4g} s",
                parameters=("duration", "max_omega"),
            )
        total = duration
    t = tau * total
    out = []
    for i in range(2):
        s = start[i] + moves[i] * tau
        omega = moves[i] / total * q[i] + omega_b
        out.append(FingerControl(i, radii[i], t, omega, s, disk_centre(profile, s, radii[i])))
    return out, total


def predict_contacts(
    profile: Profile,
    commands: tuple[PiecewiseLinear, PiecewiseLinear],
    start: tuple[float, float],
    radii: tuple[float, float],
    omega_b: float,
    t_from: float,
    t_to: float,
) -> tuple[tuple[float, float], FloatArray]:
    r"""Where the contacts roll to while the fingers turn as commanded.

    Integrates, for each finger from its contact ``start[i]`` at time ``t_from``
    to ``t_to`` (seconds on the commands' clock), the rolling relation plans are
    made of (:func:`~tactloc.kinematics.rolling.roll`, as the simulator does),

    .. math::

        \dot s_i = \frac{\omega_i(t) - \omega_B}{q(s_i)}, \qquad q = \kappa + 1/r_i .

    Its variational equation :math:`\dot y = -\dot s\,(\kappa'/q)\,y` integrates
    exactly, :math:`d \ln y = -d \ln q(s)` along the path, so the Jacobian is
    :math:`\partial s_i(t_{to}) / \partial s_i(t_{from}) = q(s_i(t_{from})) / q(s_i(t_{to}))`.

    Parameters
    ----------
    profile : Profile
        The outline.
    commands : (PiecewiseLinear, PiecewiseLinear)
        Each finger's commanded angular velocity (rad/s; constant beyond its ends,
        as a velocity-controlled finger holds its last command): a plan's
        :attr:`GraspPlan.commands`, or a constant for fingers rolling on as they were.
    start : (float, float)
        Finger 0's and finger 1's contacts (m) at ``t_from``.
    radii : (float, float)
        The fingers' effective radii (m).
    omega_b : float
        The object's angular velocity (rad/s).
    t_from, t_to : float
        Instants (s), ``t_to >= t_from``.

    Returns
    -------
    contacts : (float, float)
        The contacts at ``t_to`` (m, wrapped into [0, P)).
    jacobian : ndarray, shape (2, 2)
        d s(t_to) / d s(t_from): diagonal, the fingers roll independently.

    Raises
    ------
    NoSolutionError
        When a finger would roll to where it loses its single point contact
        (kappa + 1/r <= 0).
    """
    if not t_to >= t_from:
        raise ParameterError(
            f"`t_to` = {t_to!r} s is before `t_from` = {t_from!r} s: a prediction runs forward"
        )
    if t_to == t_from:
        return (float(start[0]), float(start[1])), np.eye(2)
    ends, scale = [], []
    for i in range(2):
        shifted = PiecewiseLinear(commands[i].t - t_from, commands[i].value)
        try:
            path = roll(
                profile, start[i], radii[i], shifted, PiecewiseLinear.constant(omega_b),
                t_to - t_from,
            )  # fmt: skip
        except ValueError as exc:
            raise NoSolutionError(
                f"finger {i}'s contact, rolled on from s = {start[i]:.6g} m as commanded, loses "
                f"its single point contact ({exc})"
            ) from exc
        end = float(path(np.array([t_to - t_from]))[0])
        q = profile.curvature(np.array([start[i], end])) + 1.0 / radii[i]
        ends.append(end)
        scale.append(float(q[0] / q[1]))
    s = profile.wrap(np.array(ends))
    jacobian: FloatArray = np.diag(scale)
    return (float(s[0]), float(s[1])), jacobian
