"""Simulated trials of the advised roll (``next-roll``): shared by the tests (a few trials)
and ``benchmarks/active_touch.py`` (the issue's full counts).

A trial: a finger (or two, on a free object) rolls a short way from a random
start, too short to localize uniquely; the localization's advice is taken (two
fingers: given the disks' true distance, as the hand's kinematics would); the
same motion then goes on with the advised roll (each finger's contact stops
once it has rolled its advised arc length; one finger keeps its rate, two
fingers roll at once with each contact at its log speed, the schedule the
advice states) and the extended log is localized.
It succeeds when one location (or one class of locations related by the
outline's symmetry) remains and the truth is in it; the same with half the
advised roll tells whether the advice is wildly conservative.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from tactloc import defaults
from tactloc.errors import InsufficientDataError, NoSolutionError, ScenarioError
from tactloc.geometry.periodic import cyclic_difference
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.advice import SEPARATION, Advice, next_roll, symmetry_of
from tactloc.localize.noise import FingerPrior, Noise
from tactloc.localize.readings import readings_at
from tactloc.localize.result import Localization
from tactloc.localize.run import DISTINCT_FRACTION, localize_readings
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate

NOISE = Noise(0.004, 0.0005, "log")
RADIUS = 0.005
#: The finger's speed (rad/s) and the object's (two fingers), as in the sample logs.
OMEGA = 2.0
OBJECT_OMEGA = 0.3
#: The first roll's contact arc, as a fraction of the perimeter (drawn uniformly):
#: short enough to leave an ambiguity on most outlines.
FIRST_ROLL = (0.04, 0.08)
#: The advised roll, then half of it.
FRACTIONS = (1.0, 0.5)
#: Rate of the finger streams (Hz).
RATE = 100.0


@dataclass(frozen=True)
class Trial:
    """What happened in one trial (``outcome`` is ``unique``, ``skipped`` or a reason)."""

    outcome: str
    advice: Advice | None = None
    resolved: bool = False  # one class left after the advised roll, the truth in it
    wrong: bool = False  # one class left, the truth not in it
    half_ambiguous: bool = False  # more than one class left after half the roll


#: One localization of the extended log: its locations (candidate groups) and whether
#: the first holds the truth; None when it refused.
Outcome = tuple[list[list[int]], bool] | None


def classes(loc: Localization, profile: Profile) -> list[list[int]]:
    """The feasible candidates grouped into locations: closer than the distinct unit, or
    related by the outline's symmetry."""
    p = profile.perimeter
    ends = [
        np.array([k.s_end for k in sorted(c.contacts, key=lambda k: k.finger)])
        for c in loc.candidates
        if c.feasible
    ]
    fingers = ends[0].size if ends else 1
    # two fingers with their angle offset fitted: each contact shifted on its own (advice's rule)
    sym = dataclasses.replace(symmetry_of(profile), independent=fingers > 1)
    shifts = sym.vectors(p, fingers)
    unit = DISTINCT_FRACTION * p
    out: list[list[int]] = []
    for i, e in enumerate(ends):
        for group in out:
            f = ends[group[0]]
            d = cyclic_difference(e[None, :] - shifts, f[None, :], p)
            if sym.order == 0 or np.any(np.all(np.abs(d) < unit, axis=1)):
                group.append(i)
                break
        else:
            out.append([i])
    return out


def _truth_in(loc: Localization, group: list[int], truth: np.ndarray, p: float) -> bool:
    feas = [c for c in loc.candidates if c.feasible]
    for i in group:
        ks = sorted(feas[i].contacts, key=lambda k: k.finger)
        e = np.array([k.s_end for k in ks])
        sig = np.array([max(k.sigma_s, 1e-6) for k in ks])
        if np.all(np.abs(cyclic_difference(e, truth, p)) <= np.maximum(5 * sig, 1e-3 * p)):
            return True
    return False


def _steps(values: list[float], at: list[float]) -> PiecewiseLinear:
    """``values[0]`` until ``at[0]``, then ``values[1]`` until ``at[1]``, ... (steps of 1 us)."""
    eps = 1e-6
    knots, vals = [], []
    for k, t in enumerate(at):
        knots += [t, t + eps]
        vals += [values[k], values[k + 1]]
    return PiecewiseLinear(np.array(knots), np.array(vals))


def _localize(profile: Profile, log: object, until: float, fingers: int) -> Localization:
    rd = readings_at(log)  # type: ignore[arg-type]
    keep = np.nonzero(rd.t <= until)[0]
    rd = rd.subset(keep)
    # the command's defaults: radius 3 %, latency 10 ms, gain 1 % (1 % only on a stationary
    # object: two fingers on a free object fit no gain)
    gain = defaults.GAIN_SIGMA if fingers == 1 else 0.0
    prior = FingerPrior(defaults.RADIUS_SIGMA, 0.0, defaults.LATENCY_SIGMA, 0.0, gain)
    return localize_readings(
        profile,
        rd,
        NOISE,
        object_free=fingers == 2,
        max_candidates=None,
        priors=(prior,) * fingers,
    )


def _steady(
    profile: Profile, s1: float, length: float, speed: float, radius: float,
    t1: float, stop: float, w0: float, w_b: float,
) -> PiecewiseLinear:  # fmt: skip
    """A finger's angular velocity: ``w0`` until ``t1``, then what keeps its contact moving
    at ``speed`` (m/s, u at a steady rate: the schedule the advice states) along the
    outline from ``s1`` in the direction of ``length`` until ``stop``, then ``w_b`` (still
    relative to the object). omega - omega_B = ds/dt (kappa + 1/r)."""
    if length == 0.0 or stop <= t1:
        return _steps([w0, w_b], [t1])
    tau = np.linspace(0.0, stop - t1, 200)
    s = s1 + math.copysign(speed, length) * tau
    w = w_b + math.copysign(speed, length) * (profile.curvature(s) + 1.0 / radius)
    eps = 1e-6
    return PiecewiseLinear(np.r_[t1 - eps, t1 + tau, stop + eps], np.r_[w0, w, w_b])


def _two_finger_roll(
    profile: Profile, sim: object, loc: Localization, advice: Advice,
    target: dict[int, float], scenario: object, t1: float, w0: list[float], w_b: float,
    seed: int,
) -> Trial:  # fmt: skip
    """Two fingers: both roll at once, each contact at its log speed until it has rolled its
    length (as the advice states), then the advised roll and half of it are localized."""
    span = max(loc.t_end - loc.t_start, 1e-9)
    speed = [max(abs(float(loc.rolled[g])) / span, 1e-6) for g in range(2)]
    now = np.array([t1])
    s1 = [float(sim.paths[g](now)[0]) for g in range(2)]  # type: ignore[attr-defined]
    outcome: list[Outcome] = []
    for frac in FRACTIONS:
        stops = [t1 + frac * abs(target.get(g, 0.0)) / speed[g] for g in range(2)]
        until = max(stops)
        omegas = [
            _steady(profile, s1[g], target.get(g, 0.0), speed[g], RADIUS, t1, stops[g], w0[g], w_b)
            for g in range(2)
        ]
        try:
            outcome.append(_rolled_on(profile, scenario(omegas, until + 0.02, seed), until, 2))  # type: ignore[operator]
        except ScenarioError as exc:
            if frac == 1.0:
                return Trial(f"skipped: {exc}"[:80], advice)
            outcome.append(None)
    return _verdict(advice, outcome)


def _rolled_on(profile: Profile, sc: Scenario, until: float, fingers: int) -> Outcome:
    """The extended log localized up to ``until``: its locations and whether the first
    holds the truth; None when the localization refused.

    Raises
    ------
    ScenarioError
        When the extended motion is impossible.
    """
    p = profile.perimeter
    sim2 = simulate(sc, profile)
    try:
        loc2 = _localize(profile, sim2.log, until, fingers)
    except (NoSolutionError, InsufficientDataError):
        return None
    truth = np.mod([float(sim2.paths[g](np.array([loc2.t_end]))[0]) for g in range(fingers)], p)
    groups = classes(loc2, profile)
    return groups, bool(groups) and _truth_in(loc2, groups[0], truth, p)


def _verdict(advice: Advice, outcome: list[Outcome]) -> Trial:
    """The trial's result from the outcomes of the advised roll and of half of it."""
    full, half = outcome[:2]
    resolved = full is not None and len(full[0]) == 1 and full[1]
    wrong = full is not None and len(full[0]) == 1 and not full[1]
    half_amb = half is None or len(half[0]) > 1
    return Trial("advised", advice, resolved=resolved, wrong=wrong, half_ambiguous=half_amb)


def run_trial(
    profile: Profile,
    rng: np.random.Generator,
    fingers: int = 1,
    separation: float = SEPARATION,
    errors: SensorErrors | None = None,
) -> Trial:
    """One seeded trial on ``profile`` (see the module docstring)."""
    p = profile.perimeter
    signs = rng.choice([-1.0, 1.0], fingers)
    starts = rng.uniform(0, p, fingers)
    if fingers == 2:  # roughly opposite, as a hand holds a part
        starts[1] = (starts[0] + p * rng.uniform(0.35, 0.65)) % p
    short = float(rng.uniform(*FIRST_ROLL)) * p  # contact arc of the first roll
    rel = OMEGA - (OBJECT_OMEGA if fingers == 2 else 0.0)
    kmax = float(np.max(np.abs(profile.kappa)))
    t1 = short * (kmax + 1 / RADIUS) / abs(rel) / 2.0
    w_b = OBJECT_OMEGA if fingers == 2 else 0.0

    def scenario(omegas: list[PiecewiseLinear], duration: float, seed: int) -> Scenario:
        return Scenario(
            fingers=tuple(
                FingerMotion(RADIUS, float(starts[g]), omegas[g]) for g in range(fingers)
            ),
            duration=duration,
            object_omega=PiecewiseLinear.constant(w_b),
            object_free=fingers == 2,
            contact_rate=RATE,
            angle_rate=RATE,
            noise_u=NOISE.u,
            noise_angle=NOISE.angle,
            seed=seed,
            errors=errors or SensorErrors(),
        )

    seed = int(rng.integers(1 << 30))
    first = [PiecewiseLinear.constant(w_b + signs[g] * rel) for g in range(fingers)]
    try:
        sim = simulate(scenario(first, t1 * 1.001, seed), profile)
        loc = _localize(profile, sim.log, t1, fingers)
    except (ScenarioError, NoSolutionError, InsufficientDataError) as exc:
        return Trial(f"skipped: {type(exc).__name__}")
    if len(classes(loc, profile)) <= 1:
        return Trial("unique")
    gap = None
    if fingers == 2:  # what the hand's own kinematics says: the disks' distance now
        from tactloc.kinematics.rolling import disk_centre

        now = np.array([loc.t_end])
        c = [disk_centre(profile, sim.paths[g](now), RADIUS)[0] for g in range(2)]
        gap = float(np.linalg.norm(c[0] - c[1]))
    advice = next_roll(profile, loc, separation=separation, disk_gap=gap)
    best = advice.best
    if best is None:
        return Trial("no separating roll", advice)
    # the advised roll: each finger keeps rolling (or turns back) until its contact has
    # moved by its length, then holds still relative to the object
    target = {r.finger: r.length for r in best.rolls}
    if fingers == 2:
        w0 = [float(first[g](np.zeros(1))[0]) for g in range(2)]
        return _two_finger_roll(profile, sim, loc, advice, target, scenario, t1, w0, w_b, seed)
    speed = [abs(float(loc.rolled[g])) / max(t1, 1e-9) for g in range(fingers)]
    w0 = [float(first[g](np.zeros(1))[0]) for g in range(fingers)]
    after, horizon = [], t1
    for g in range(fingers):
        length = target.get(g, 0.0)
        rolled_sign = math.copysign(1.0, loc.rolled[g]) if loc.rolled[g] else 1.0
        same = math.copysign(1.0, length) == rolled_sign
        after.append(w_b if length == 0.0 else w_b + (signs[g] if same else -signs[g]) * rel)
        horizon = max(horizon, t1 + 2.0 * abs(length) / max(speed[g], 1e-6) + 0.2)
    try:
        long = simulate(
            scenario([_steps([w0[g], after[g]], [t1]) for g in range(fingers)], horizon, seed),
            profile,
        )
    except ScenarioError as exc:
        return Trial(f"skipped: {exc}"[:80], advice)
    grid = np.linspace(t1, horizon, 20001)
    moved = [long.paths[g](grid) - long.paths[g](np.array([t1]))[0] for g in range(fingers)]
    outcome: list[Outcome] = []
    for frac in FRACTIONS:
        ends = []
        for g in range(fingers):
            hit = np.nonzero(np.abs(moved[g]) >= frac * abs(target.get(g, 0.0)))[0]
            ends.append(float(grid[hit[0]]) if target.get(g) and hit.size else t1)
        until = max(ends)
        final = [
            _steps([w0[g], after[g], w_b], [t1, max(e, t1 + 1e-5)]) for g, e in enumerate(ends)
        ]
        try:
            outcome.append(_rolled_on(profile, scenario(final, until + 0.02, seed), until, fingers))
        except ScenarioError:
            outcome.append(None)
    return _verdict(advice, outcome)
