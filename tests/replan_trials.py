"""Closed-loop grasping in the simulator: open loop against replanning (issue 19, part 4).

One trial: two fingers roll on a free object for ``roll`` seconds; that log is
localized and a grasp planned with the object's angular velocity assumed
``1 + error`` times off its true value; the plan is executed in the simulator
with the true one, either open loop, or with replans (``tactloc.api.replan``:
the log of the execution so far localized with the plan's start as the prior,
the same targets planned for in the time left) at chosen instants. Every
simulation runs the whole control history from the start (the simulator is
deterministic in the motion), and each replan sees only the execution log since
the last one. Used by ``tests/grasp/test_replan.py`` and ``benchmarks/replan.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactloc.api import localize, plan_grasp_from, replan
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import Shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.advice import symmetry_of
from tactloc.reports import PlanReport
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate

#: A step in a finger's commanded omega is a ramp this short (s).
STEP = 1e-6


@dataclass(frozen=True)
class Trial:
    """A closed-loop scenario: the object, the fingers' first roll, the assumption's error."""

    shape: Shape
    profile: Profile
    start: tuple[float, float]
    roll_omega: tuple[float, float]
    omega_true: float
    error: float  # the plan assumes omega_true / (1 + error)
    roll: float = 2.0
    radii: tuple[float, float] = (0.006, 0.005)
    noise: tuple[float, float] = (0.002, 0.0005)
    max_omega: float = 4.0
    seed: int = 0
    #: the relative 1-sigma of the radius prior of every localization (None: the default)
    radius_sigma: float | None = None
    #: the first plan's shortest duration (s): a plan the fingers' fastest turn would end
    #: sooner is slowed to it (None: the shortest within max_omega, however short)
    min_duration: float | None = None
    #: the logs state each radius (1 + radius_error) times the true one (a compliant
    #: fingertip's effective radius, off the nominal one the hand reports)
    radius_error: float = 0.0
    #: seconds the contact stream lags behind the angle stream (the same for both fingers)
    latency: float = 0.0
    #: this fraction of the u samples is off by +-spike_size rad
    spike_fraction: float = 0.0
    spike_size: float = 0.0
    #: seconds: the sensor noise is AR(1) with this correlation time (0: white)
    correlation_time: float = 0.0

    @property
    def sensor_errors(self) -> SensorErrors:
        """How every simulated log departs from the model."""
        return SensorErrors(
            radius=(self.radius_error,),
            latency=(self.latency,),
            spike_fraction=self.spike_fraction,
            spike_size=self.spike_size,
            correlation_time=self.correlation_time,
        )


@dataclass(frozen=True)
class Outcome:
    """Final contact errors (m, per finger, signed) against the original targets and against
    the last plan's (on a symmetric outline, against the nearest symmetric copy of them),
    the replans made and the time it took."""

    against_original: tuple[float, float]
    against_final: tuple[float, float]
    replans: int
    duration: float
    notes: tuple[str, ...] = ()

    @property
    def error(self) -> float:
        """The larger of the two fingers' errors against the original targets (m)."""
        return max(abs(x) for x in self.against_original)

    @property
    def error_final(self) -> float:
        return max(abs(x) for x in self.against_final)


class _History:
    """Each finger's commanded omega so far, as knots (t, omega)."""

    def __init__(self, trial: Trial) -> None:
        self.t = [np.array([0.0, trial.roll]) for _ in range(2)]
        self.w = [np.array([w, w]) for w in trial.roll_omega]

    def add(self, plan: PlanReport, at: float, until: float | None = None) -> None:
        """Follow ``plan``'s controls from ``at`` (s, the trial's clock) on, up to ``until``."""
        for i, c in enumerate(plan.plan.controls):
            now = float(np.interp(at, self.t[i], self.w[i]))  # what it commanded until then
            keep = self.t[i] < at
            t = at + c.t
            t[0] = at + STEP  # a step from the old command to the new
            self.t[i] = np.r_[self.t[i][keep], at, t]
            self.w[i] = np.r_[self.w[i][keep], now, c.omega]

    def motion(self, trial: Trial, i: int) -> FingerMotion:
        return FingerMotion(trial.radii[i], trial.start[i], PiecewiseLinear(self.t[i], self.w[i]))


def _simulate(trial: Trial, history: _History, duration: float):  # type: ignore[no-untyped-def]
    sc = Scenario(
        fingers=(history.motion(trial, 0), history.motion(trial, 1)),
        duration=duration,
        object_omega=PiecewiseLinear.constant(trial.omega_true),
        object_free=True,
        noise_u=trial.noise[0],
        noise_angle=trial.noise[1],
        seed=trial.seed,
        shape_name=trial.shape.name,
        errors=trial.sensor_errors,
    )
    return simulate(sc, trial.profile)


def _cyclic(d: float, p: float) -> float:
    return (d + p / 2) % p - p / 2


def run_trial(trial: Trial, replans: list[float]) -> Outcome:
    """Execute the trial's plan with replans at these fractions of the plan's duration
    (``[]``: open loop; ``[0.5]``: once at half time; every 0.5 s: see :func:`every`)."""
    history = _History(trial)
    first = _simulate(trial, history, trial.roll)
    loc = localize(
        "<simulated>", trial.shape, recording=first.log, profile=trial.profile,
        radius_sigma=trial.radius_sigma,
    )  # fmt: skip
    # the plan takes effect when the first roll ends (the log's last reading is up to a
    # sample before): from the contacts predicted to then
    begin_ns = first.log.t_ref_ns + round(trial.roll * 1e9)
    plan = plan_grasp_from(
        loc, trial.shape.source, object_omega=trial.omega_true / (1.0 + trial.error),
        max_omega=trial.max_omega, start_ns=begin_ns,
    )  # fmt: skip
    if trial.min_duration is not None and plan.plan.duration < trial.min_duration:
        plan = plan_grasp_from(
            loc, trial.shape.source, object_omega=trial.omega_true / (1.0 + trial.error),
            max_omega=trial.max_omega, duration=trial.min_duration, start_ns=begin_ns,
        )  # fmt: skip
    original = plan
    begin = trial.roll
    history.add(plan, begin)
    end = begin + plan.plan.duration
    done = 0
    notes: list[str] = []
    last_cut = trial.roll
    for fraction in replans:
        at = trial.roll + fraction * original.plan.duration
        if at >= end - 0.05:
            break
        sim = _simulate(trial, history, at)
        t_ref = sim.log.t_ref_ns
        part = sim.log.between(t_ref + round(last_cut * 1e9) + 1, t_ref + round(at * 1e9) + 1)
        # the robot follows the new plan from when it has it, at the cut (planning takes
        # no time here): the plan starts there, from the contacts predicted to then
        new = replan(
            "<execution>", plan, trial.shape.source, recording=part,
            radius_sigma=trial.radius_sigma, start_ns=t_ref + round(at * 1e9),
        )  # fmt: skip
        notes += list(new.notes)
        history.add(new, at)
        plan, last_cut, done = new, at, done + 1
        end = at + new.plan.duration
    final = _simulate(trial, history, end)
    p = trial.profile.perimeter
    ends = [float(final.paths[i](np.array([end]))[0]) for i in range(2)]
    shifts = np.r_[0.0, symmetry_of(trial.profile).shifts(p)]

    def off(targets: tuple[float, float]) -> tuple[float, float]:
        # on a symmetric outline a grasp shifted by a symmetry is the same grasp (the
        # localization cannot tell the copies apart): the nearest copy counts
        errs = [[_cyclic(ends[i] - targets[i] - d, p) for i in range(2)] for d in shifts]
        best = min(errs, key=lambda e: max(abs(x) for x in e))
        return best[0], best[1]

    return Outcome(
        against_original=off((original.plan.targets[0].s, original.plan.targets[1].s)),
        against_final=off((plan.plan.targets[0].s, plan.plan.targets[1].s)),
        replans=done,
        duration=end - trial.roll,
        notes=tuple(notes),
    )


def every(period: float, duration: float) -> list[float]:
    """Replan fractions every ``period`` seconds of a plan of ``duration`` seconds."""
    k = int(duration / period)
    return [period * (j + 1) / duration for j in range(k)]


def execution_files(trial: Trial, fraction: float, folder: Path) -> tuple[Path, Path]:
    """A plan (``plan.json``, from the trial's first roll) and the log of its execution up
    to ``fraction`` of its duration (``exec.mcap``), written to ``folder``."""
    from tactloc.io.log_file import write_log
    from tactloc.io.output import dumps
    from tactloc.io.results import plan_to_json

    history = _History(trial)
    first = _simulate(trial, history, trial.roll)
    loc = localize("<simulated>", trial.shape, recording=first.log, profile=trial.profile)
    plan = plan_grasp_from(
        loc, trial.shape.source, object_omega=trial.omega_true / (1.0 + trial.error),
        max_omega=trial.max_omega, start_ns=first.log.t_ref_ns + round(trial.roll * 1e9),
    )  # fmt: skip
    history.add(plan, trial.roll)
    at = trial.roll + fraction * plan.plan.duration
    sim = _simulate(trial, history, at)
    t_ref = sim.log.t_ref_ns
    part = sim.log.between(t_ref + round(trial.roll * 1e9) + 1, t_ref + round(at * 1e9) + 1)
    (folder / "plan.json").write_text(dumps(plan_to_json(plan)) + "\n")
    write_log(part, folder / "exec.mcap")
    return folder / "plan.json", folder / "exec.mcap"


def contacts_following(trial: Trial, plan: PlanReport, t_ns: int) -> tuple[float, float]:
    """The true contacts (m) at ``t_ns`` (the simulated logs' clock) while the fingers
    follow ``plan`` from the end of the trial's first roll on."""
    history = _History(trial)
    history.add(plan, trial.roll)
    t_ref = _simulate(trial, history, trial.roll).log.t_ref_ns
    t = (t_ns - t_ref) / 1e9
    sim = _simulate(trial, history, t)
    return float(sim.paths[0](np.array([t]))[0]), float(sim.paths[1](np.array([t]))[0])
