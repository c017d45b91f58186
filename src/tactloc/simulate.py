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
from tactloc.series import (
    FingerSeries,
    GroundTruth,
    LogSetup,
    TactileLog,
    TimeSeries,
    stated_per_finger,
)

__all__ = [
    "FingerMotion",
    "Scenario",
    "SensorErrors",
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
    radius_sigma : float or None
        The relative 1-sigma of the effective radius the log states
        (``finger{i}_radius_sigma``), if any.
    contact_latency, contact_latency_sigma : float or None
        The contact stream's latency (s) and its 1-sigma the log states
        (``finger{i}_contact_latency``, ``..._sigma``), if any; the true lag is
        :attr:`SensorErrors.latency`.
    """

    radius: float
    start_s: float
    omega: PiecewiseLinear
    start_angle: float = 0.0
    radius_sigma: float | None = None
    contact_latency: float | None = None
    contact_latency_sigma: float | None = None


@dataclass(frozen=True)
class SensorErrors:
    """How a real hand's recording departs from the model (``errors:`` in a scenario).

    Applied to what is recorded; the ground truth is the true motion. Per-finger
    fields hold one value per finger (a single value applies to every finger).

    Attributes
    ----------
    radius : tuple of float
        The log states each radius as (1 + x) times the true one (x = 0.02: 2 % too large).
    latency : tuple of float
        Seconds the contact stream lags: the sample stamped t holds u(t - latency).
    u_gain : tuple of float
        u is recorded as (1 + g) u.
    u_drift : tuple of float
        u drifts by this many rad/s.
    correlation_time : float
        Seconds: the sensor noise is AR(1) with this correlation time at each
        stream's nominal rate (same 1-sigma as stated in ``noise``); 0: white.
    spike_fraction, spike_size : float
        This fraction of the u samples is off by +-``spike_size`` rad.
    stated_noise : (float, float) or None or "same"
        The noise (u, angle) the log's metadata states; ``None``: it states
        none; ``"same"`` (default): the true noise.
    """

    radius: tuple[float, ...] = (0.0,)
    latency: tuple[float, ...] = (0.0,)
    u_gain: tuple[float, ...] = (0.0,)
    u_drift: tuple[float, ...] = (0.0,)
    correlation_time: float = 0.0
    spike_fraction: float = 0.0
    spike_size: float = 0.0
    stated_noise: tuple[float, float] | str | None = "same"

    @staticmethod
    def per_finger(values: tuple[float, ...], i: int) -> float:
        """The value for finger ``i`` (the last one given applies to later fingers)."""
        return float(values[min(i, len(values) - 1)])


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
    errors: SensorErrors = field(default_factory=SensorErrors)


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
    e = scenario.errors
    for name, values, low in (
        ("errors.radius", e.radius, -1.0),
        ("errors.latency", e.latency, 0.0),
        ("errors.u_gain", e.u_gain, -1.0),
        ("errors.u_drift", e.u_drift, -math.inf),
        ("errors.correlation_time", (e.correlation_time,), 0.0),
        ("errors.spikes.fraction", (e.spike_fraction,), 0.0),
        ("errors.spikes.size", (e.spike_size,), 0.0),
    ):
        for v in values:
            if not math.isfinite(v) or v < low or (low == -1.0 and v == low):
                bound = f"> {low:g}" if low == -1.0 else f">= {low:g}"
                raise bad(f"`{name}` = {v!r} must be a finite number {bound}")
    if e.spike_fraction > 1:
        raise bad(f"`errors.spikes.fraction` = {e.spike_fraction!r} must be at most 1")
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


#: The errors' random stream, apart from the noise and jitter of the base scenario.
ERRORS_STREAM = 0x7E44


def _correlated(white: FloatArray, tau: float, rate: float) -> FloatArray:
    """AR(1) noise with correlation time ``tau`` (s) at ``rate`` (Hz), same 1-sigma as ``white``.

    ``e_k = a e_(k-1) + sqrt(1 - a^2) w_k`` with ``a = exp(-1 / (rate tau))``,
    started in its stationary state; ``tau = 0`` returns ``white``.
    """
    if tau <= 0 or white.size == 0:
        return white
    from scipy.signal import lfilter

    a = math.exp(-1.0 / (rate * tau))
    b = math.sqrt(1 - a * a)
    out, _ = lfilter([b], [1.0, -a], white, zi=[(1.0 - b) * white[0]])  # out[0] = white[0]
    return np.asarray(out, dtype=float)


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
    err = scenario.errors
    # the errors draw from their own generator: a scenario without errors gives the same log
    err_rng = np.random.default_rng([scenario.seed or 0, ERRORS_STREAM])
    for i, (f, path) in enumerate(zip(scenario.fingers, paths, strict=True)):
        s0 = path(np.zeros(1))[0]
        psi0 = float(profile.tangent_angle([s0])[0])
        # geometry at t = 0 fixes u0: angle + u = theta_B + psi(s) + pi/2
        u0 = float(theta_b(np.zeros(1))[0]) + psi0 + math.pi / 2 - f.start_angle
        phase = rng.uniform(0.0, 1.0 / scenario.contact_rate)
        tc = _sample_times(scenario.contact_rate, duration, phase, scenario.jitter, rng)
        lag = err.per_finger(err.latency, i)
        u = u0 - (path(np.clip(tc - lag, 0.0, None) if lag else tc) - s0) / f.radius
        phase = rng.uniform(0.0, 1.0 / scenario.angle_rate)
        ta = _sample_times(scenario.angle_rate, duration, phase, scenario.jitter, rng)
        ang = f.start_angle + f.omega.integral(ta)
        u = (1.0 + err.per_finger(err.u_gain, i)) * u + err.per_finger(err.u_drift, i) * tc
        if scenario.noise_u:
            eu = rng.normal(0.0, scenario.noise_u, u.size)
            u = u + _correlated(eu, err.correlation_time, scenario.contact_rate)
        if scenario.noise_angle:
            ea = rng.normal(0.0, scenario.noise_angle, ang.size)
            ang = ang + _correlated(ea, err.correlation_time, scenario.angle_rate)
        if err.spike_fraction > 0:
            hit = err_rng.random(u.size) < err.spike_fraction
            u = u + np.where(hit, err.spike_size * err_rng.choice([-1.0, 1.0], u.size), 0.0)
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
    stated = err.stated_noise
    if stated == "same":
        stated = (float(scenario.noise_u), float(scenario.noise_angle))
    setup = LogSetup.of(
        tuple(
            float(f.radius) * (1.0 + err.per_finger(err.radius, i))
            for i, f in enumerate(scenario.fingers)
        ),
        scenario.object_free,
        shape=scenario.shape_name,
        noise_u=None if stated is None else float(stated[0]),
        noise_angle=None if stated is None else float(stated[1]),
        angles_calibrated=True,
        radius_sigma=stated_per_finger([f.radius_sigma for f in scenario.fingers]),
        contact_latency=stated_per_finger([f.contact_latency for f in scenario.fingers]),
        contact_latency_sigma=stated_per_finger(
            [f.contact_latency_sigma for f in scenario.fingers]
        ),
    )
    truth = GroundTruth(tuple(truth_t), tuple(truth_s), tuple(truth_xy), _ns(tpose), pose)
    log = TactileLog(setup=setup, fingers=tuple(fingers), ground_truth=truth, source="<simulated>")
    return Simulation(log, tuple(paths), scenario.object_omega)


def _world(profile: Profile, s: FloatArray, radius: float, theta: FloatArray) -> FloatArray:
    """Disk centres in the world frame: R(theta_B) c_object (the object sits at the origin)."""
    c = disk_centre(profile, s, radius)
    ct, st = np.cos(theta), np.sin(theta)
    return np.column_stack([ct * c[:, 0] - st * c[:, 1], st * c[:, 0] + ct * c[:, 1]])
