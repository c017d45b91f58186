"""Simulate disk fingers rolling on an outline and produce a log with ground truth.

One finger on a stationary object, or two fingers on a free object whose
angular velocity is prescribed (dynamics are out of scope, as in the papers'
simulations). The contact kinematics are integrated by
:func:`tactloc.kinematics.rolling.roll`; each finger's angle is its start value
plus the closed-form integral of its commanded omega; u follows from no slip;
the object pose and the truth from the rolling geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.errors import ScenarioError
from tactloc.geometry.periodic import wrap_angle
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import (
    PiecewiseLinear,
    RolledPath,
    disk_centre,
    disks_conflict,
    roll,
    single_contact_problem,
)
from tactloc.series import FingerSeries, GroundTruth, LogSetup, TactileLog, TimeSeries

__all__ = [
    "FingerMotion",
    "Scenario",
    "Simulation",
    "simulate",
]


#: Time samples per second (at least 400 in all) at which the feasibility of a
#: scenario (single contact, disks apart) is checked.
CHECK_RATE_HZ = 200.0


@dataclass(frozen=True)
class FingerMotion:
    """One finger of a scenario.

    Attributes
    ----------
    radius : float
        Disk radius, metres.
    start_s : float
        Start contact, arc length (metres) from the shape's start point.
    omega : PiecewiseLinear
        Commanded angular velocity (rad/s) over time (s).
    start_angle : float
        Finger angle at t = 0 (rad, world frame).
    """

    radius: float
    start_s: float
    omega: PiecewiseLinear
    start_angle: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """Everything a simulation needs (see ``docs/scenario-format.md``).

    Rates are in Hz, noise 1-sigma in radians, jitter 1-sigma in seconds.
    ``phase`` offsets shift each stream's first sample (unsynchronized streams).
    """

    fingers: tuple[FingerMotion, ...]
    duration: float
    object_omega: PiecewiseLinear = field(default_factory=lambda: PiecewiseLinear.constant(0.0))
    object_free: bool = False
    contact_rate: float = 100.0
    angle_rate: float = 250.0
    position_rate: float = 50.0
    truth_rate: float = 100.0
    noise_u: float = 0.0
    noise_angle: float = 0.0
    jitter: float = 0.0
    wrap_angles: bool = False
    seed: int | None = 0
    shape_name: str | None = None


@dataclass(frozen=True)
class Simulation:
    """The simulated log and the exact paths behind it."""

    log: TactileLog
    paths: tuple[RolledPath, ...]
    theta_b: PiecewiseLinear


def _check(scenario: Scenario, profile: Profile) -> None:
    def bad(what: str) -> ScenarioError:
        return ScenarioError(f"impossible scenario: {what}")

    if len(scenario.fingers) not in (1, 2):
        raise bad(f"{len(scenario.fingers)} fingers; a scenario has 1 or 2")
    if len(scenario.fingers) == 1 and scenario.object_free:
        raise bad("one finger on a free object cannot be simulated or localized; use 2 fingers")
    numbers = {
        "duration": scenario.duration,
        "contact_rate": scenario.contact_rate,
        "angle_rate": scenario.angle_rate,
        "position_rate": scenario.position_rate,
        "truth_rate": scenario.truth_rate,
    }
    for name, value in numbers.items():
        if not math.isfinite(value) or value <= 0:
            raise bad(f"`{name}` = {value!r} must be a finite number > 0")
    for name, value in (
        ("noise_u", scenario.noise_u),
        ("noise_angle", scenario.noise_angle),
        ("jitter", scenario.jitter),
    ):
        if not math.isfinite(value) or value < 0:
            raise bad(f"`{name}` = {value!r} must be a finite number >= 0")
    for i, f in enumerate(scenario.fingers):
        if not math.isfinite(f.radius) or f.radius <= 0:
            raise bad(f"finger {i}: `radius` = {f.radius!r} must be a finite number > 0")
        if not math.isfinite(f.start_s):
            raise bad(f"finger {i}: `start` = {f.start_s!r} must be finite")
        if not np.all(np.isfinite(f.omega.value)) or not np.all(np.isfinite(f.omega.t)):
            raise bad(f"finger {i}: `omega` has non-finite values")
    if not np.all(np.isfinite(scenario.object_omega.value)):
        raise bad("`object.omega` has non-finite values")
    if not scenario.object_free and np.any(scenario.object_omega.value != 0):
        raise bad("a stationary object (object_free: false) cannot turn; set object_free: true")


def _feasibility(
    scenario: Scenario, profile: Profile, paths: list[RolledPath], times: FloatArray
) -> None:
    for i, (f, path) in enumerate(zip(scenario.fingers, paths, strict=True)):
        s = path(times)
        problem = single_contact_problem(profile, s, f.radius)
        if problem is not None:
            k, why = problem
            raise ScenarioError(
                f"impossible scenario: finger {i} (radius {f.radius:g} m) cannot keep a "
                f"single point contact: at t = {times[k]:.4g} s, {why}; use a smaller radius "
                "(the shape allows at most the `max_finger_radius` of `tactloc shape check`) "
                "or another path"
            )
    if len(paths) == 2:
        radii = (scenario.fingers[0].radius, scenario.fingers[1].radius)
        bad = disks_conflict(profile, paths[0](times), paths[1](times), radii)
        if bad is not None and bad.kind == "cross":
            raise ScenarioError(
                "impossible scenario: the two contacts would meet or cross at "
                f"t = {times[bad.index]:.4g} s"
            )
        if bad is not None:
            raise ScenarioError(
                f"impossible scenario: the two disks would meet at t = {times[bad.index]:.4g} s "
                f"(centres {bad.gap:.4g} m apart, radii sum {sum(radii):.4g} m)"
            )


def _sample_times(
    rate: float, duration: float, phase: float, jitter: float, rng: np.random.Generator
) -> FloatArray:
    n = math.floor((duration - phase) * rate) + 1
    t = phase + np.arange(n) / rate
    if jitter > 0:
        t = t + rng.normal(0.0, jitter, n)
    t = np.sort(np.clip(t, 0.0, duration))
    return np.asarray(t, dtype=float)


def _ns(t: FloatArray) -> NDArray[np.int64]:
    return np.round(t * 1e9).astype(np.int64)


def simulate(scenario: Scenario, profile: Profile) -> Simulation:
    """Simulate ``scenario`` on ``profile``'s outline.

    Returns
    -------
    Simulation
        The log (with ``ground_truth``), the exact contact paths s_i(t) and the
        object angle theta_B(t) (as an object with ``integral``).

    Raises
    ------
    ScenarioError
        For impossible scenarios: a finger whose disk would touch the outline at
        a second point or for which kappa + 1/r <= 0 on its path, two disks or
        contacts that would meet, non-finite values, rates <= 0, one finger on a
        free object.
    """
    _check(scenario, profile)
    rng = np.random.default_rng(scenario.seed)
    duration = scenario.duration
    paths: list[RolledPath] = []
    for i, f in enumerate(scenario.fingers):
        try:
            paths.append(
                roll(profile, f.start_s, f.radius, f.omega, scenario.object_omega, duration)
            )
        except ValueError as exc:
            raise ScenarioError(
                f"impossible scenario: finger {i} (radius {f.radius:g} m) cannot keep a single "
                f"point contact: {exc}; use a finger radius below the smallest concave radius"
            ) from None
    check_t = np.linspace(0.0, duration, max(400, int(duration * CHECK_RATE_HZ)) + 1)
    _feasibility(scenario, profile, paths, check_t)

    def theta_b(t: FloatArray) -> FloatArray:
        return scenario.object_omega.integral(t)

    fingers = []
    truth_t, truth_s, truth_xy = [], [], []
    for f, path in zip(scenario.fingers, paths, strict=True):
        s0 = path(np.zeros(1))[0]
        psi0 = float(profile.tangent_angle([s0])[0])
        # geometry at t = 0 fixes u0: angle + u = theta_B + psi(s) + pi/2
        u0 = float(theta_b(np.zeros(1))[0]) + psi0 + math.pi / 2 - f.start_angle
        phase = rng.uniform(0.0, 1.0 / scenario.contact_rate)
        tc = _sample_times(scenario.contact_rate, duration, phase, scenario.jitter, rng)
        u = u0 - (path(tc) - s0) / f.radius
        phase = rng.uniform(0.0, 1.0 / scenario.angle_rate)
        ta = _sample_times(scenario.angle_rate, duration, phase, scenario.jitter, rng)
        ang = f.start_angle + f.omega.integral(ta)
        u = u + rng.normal(0.0, scenario.noise_u, u.size) if scenario.noise_u else u
        ang = ang + rng.normal(0.0, scenario.noise_angle, ang.size) if scenario.noise_angle else ang
        if scenario.wrap_angles:
            u, ang = wrap_angle(u), wrap_angle(ang)
        tp = _sample_times(scenario.position_rate, duration, 0.0, 0.0, rng)
        centre = _world(profile, path(tp), f.radius, theta_b(tp))
        fingers.append(
            FingerSeries(
                u=TimeSeries(_ns(tc), u),
                angle=TimeSeries(_ns(ta), ang),
                position=(TimeSeries(_ns(tp), centre[:, 0]), TimeSeries(_ns(tp), centre[:, 1])),
            )
        )
        tt = _sample_times(scenario.truth_rate, duration, 0.0, 0.0, rng)
        st = path(tt)
        truth_t.append(_ns(tt))
        truth_s.append(profile.wrap(st))
        truth_xy.append(profile.point(st))
    tpose = _sample_times(scenario.truth_rate, duration, 0.0, 0.0, rng)
    pose = np.column_stack([np.zeros_like(tpose), np.zeros_like(tpose), theta_b(tpose)])
    setup = LogSetup.of(
        tuple(float(f.radius) for f in scenario.fingers),
        scenario.object_free,
        shape=scenario.shape_name,
        noise_u=float(scenario.noise_u),
        noise_angle=float(scenario.noise_angle),
        angles_calibrated=True,
    )
    truth = GroundTruth(tuple(truth_t), tuple(truth_s), tuple(truth_xy), _ns(tpose), pose)
    log = TactileLog(setup=setup, fingers=tuple(fingers), ground_truth=truth, source="<simulated>")
    return Simulation(log, tuple(paths), scenario.object_omega)


def _world(profile: Profile, s: FloatArray, radius: float, theta: FloatArray) -> FloatArray:
    """Disk centres in the world frame: R(theta_B) c_object (the object sits at the origin)."""
    c = disk_centre(profile, s, radius)
    ct, st = np.cos(theta), np.sin(theta)
    return np.column_stack([ct * c[:, 0] - st * c[:, 1], st * c[:, 0] + ct * c[:, 1]])
