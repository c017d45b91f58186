"""Replanning a grasp while it is executed: closer than open loop, never farther."""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tactloc.api import replan
from tactloc.errors import NoSolutionError, ParameterError, ResultError
from tactloc.geometry.profile import Profile
from tactloc.grasp.plan import plan_grasp
from tactloc.io.shape_file import load_shape
from tests.cli import run
from tests.conftest import SHAPES
from tests.grasp.test_plan import execute
from tests.replan_trials import Trial, contacts_following, every, execution_files, run_trial

KIDNEY = SHAPES / "kidney.yaml"


@functools.cache
def _kidney() -> tuple[object, Profile]:
    shape = load_shape(KIDNEY)
    return shape, Profile(shape.curve)


def _trial(error: float) -> Trial:
    shape, prof = _kidney()
    p = prof.perimeter
    return Trial(shape, prof, (0.08 * p, 0.55 * p), (1.5, -1.2), 0.8, error)  # type: ignore[arg-type]


@pytest.mark.slow
@pytest.mark.parametrize("error", [0.3, -0.3])
def test_replanning_ends_closer_than_open_loop(error: float) -> None:
    trial = _trial(error)
    open_loop = run_trial(trial, [])
    half = run_trial(trial, [0.5])
    often = run_trial(trial, every(0.5, open_loop.duration))
    # a 30 % error in the object's rotation misses the targets by millimetres open loop
    assert open_loop.error > 1e-3
    assert half.replans == 1
    assert often.replans >= 3
    # the targets on this shape (measured: 14-44x at half, 34-78x every 0.5 s)
    assert half.error < open_loop.error / 3
    assert often.error < open_loop.error / 10
    # and against the last plan's targets as well (the same ones here)
    assert often.error_final < open_loop.error / 10


@pytest.mark.slow
@pytest.mark.parametrize(
    ("latency", "spikes", "seed"),
    [(0.02, 0.0, 0), (0.0, 0.01, 0), (0.0, 0.01, 2)],
    ids=["contact-stream-20ms-late", "1%-spikes", "1%-spikes-seed-2"],
)
def test_replanning_off_the_model_still_closes_in(latency: float, spikes: float, seed: int) -> None:
    """The logs do not say their contact streams lag, or that they spike: each replan's
    continuation fits the lag across the plan's speed step (realigning its readings by
    it) and leaves the spikes out, its last reading's too. Before, every replan was
    refused, blaming a slip (measured now: 17x and 15x). Seed 2: a realignment by a
    latency fitted within its noise moved a spike into two readings, one below the
    spike threshold, and refused the replan; a realignment that fits worse is now
    taken back."""
    shape, prof = _kidney()
    p = prof.perimeter
    trial = Trial(
        shape, prof, (0.08 * p, 0.55 * p), (1.5, -1.2), 0.8, 0.3, min_duration=1.0,  # type: ignore[arg-type]
        latency=latency, spike_fraction=spikes, spike_size=0.05 if spikes else 0.0, seed=seed,
    )  # fmt: skip
    open_loop = run_trial(trial, [])
    often = run_trial(trial, every(0.5, open_loop.duration))
    assert often.replans >= 3
    assert often.error < open_loop.error / 5


def test_plan_to_given_targets_reaches_them() -> None:
    _, prof = _kidney()
    p = prof.perimeter
    start = (0.1 * p, 0.5 * p)
    free = plan_grasp(prof, start, (0.006, 0.005), 0.3)
    goal = (free.targets[0].s, free.targets[1].s)
    later = (start[0] + 0.01, start[1] - 0.005)
    again = plan_grasp(prof, later, (0.006, 0.005), 0.3, targets=goal)
    assert again.targets[0].s == pytest.approx(goal[0], abs=1e-9)
    assert again.targets[1].s == pytest.approx(goal[1], abs=1e-9)
    slower = plan_grasp(prof, later, (0.006, 0.005), 0.3, targets=goal, duration=2 * again.duration)
    assert slower.duration == pytest.approx(2 * again.duration)
    errors = execute(prof, again, later, 0.3)
    assert max(abs(e) for e in errors) < 1e-4 * p
    with pytest.raises(NoSolutionError, match=r"the targets \(.*\) m cannot be reached from"):
        # finger 1 asked to the place finger 0 is going to: the contacts would meet
        plan_grasp(prof, later, (0.006, 0.005), 0.3, targets=(goal[0], goal[0] + 0.001))


def test_replan_from_the_command_line(tmp_path: Path) -> None:
    plan, exe = execution_files(_trial(-0.3), 0.5, tmp_path)
    r = run("plan-grasp", "--replan", exe, "--plan", plan, "--shape", KIDNEY)
    assert r.returncode == 0, r.stderr
    new = json.loads(r.stdout)
    old = json.loads(plan.read_text())
    assert new["kind"] == "grasp_plan"
    for a, b in zip(new["targets"], old["targets"], strict=True):
        assert a["s"] == pytest.approx(b["s"], abs=1e-9)
    # later, and in about the time that remained
    began = old["t_ref_ns"] + old["t_start"] * 1e9
    now = new["t_ref_ns"] + new["t_start"] * 1e9
    assert now > began
    assert new["duration"] == pytest.approx(old["duration"] - (now - began) / 1e9, abs=0.02)
    # the object's rotation measured anew: the plan assumed 0.8 / 0.7
    assert new["object_angular_velocity"] == pytest.approx(0.8, abs=0.1)
    assert abs(old["object_angular_velocity"] - 0.8) > 0.3
    assert new["start_localization"]["kind"] == "localization"
    assert len(new["start_localization"]["candidates"]) == 1
    # a replan of the replan goes on from there
    (tmp_path / "new.json").write_text(r.stdout)


def test_replan_starts_where_the_contacts_will_be(tmp_path: Path) -> None:
    """With ``lead`` the new plan starts that much after the log's last reading, from the
    contacts predicted to then along the executed plan: where they truly are (within their
    sigma), not where they were (a finger rolls millimetres in a tenth of a second)."""
    from tactloc.io.results import read_plan

    trial = _trial(-0.3)
    plan_path, exe = execution_files(trial, 0.5, tmp_path)
    old = read_plan("plan.json", plan_path.read_text())
    now = replan(exe, old, KIDNEY)
    later = replan(exe, old, KIDNEY, lead=0.1)
    begin = now.t_ref_ns + round(now.t_start * 1e9)
    assert later.t_ref_ns + round(later.t_start * 1e9) == begin + 100_000_000
    at = replan(exe, old, KIDNEY, start_ns=begin + 100_000_000)
    assert at.plan.start == later.plan.start
    assert later.plan.duration == pytest.approx(now.plan.duration - 0.1, abs=2e-3)
    for report, t_ns in ((now, begin), (later, begin + 100_000_000)):
        truth = contacts_following(trial, old, t_ns)
        cov = np.array(report.start_covariance)
        for i in range(2):
            off = report.plan.start[i][1] - truth[i]
            assert abs(off) < 4.0 * math.sqrt(cov[i, i]), (i, off, cov)
    moved = [later.plan.start[i][1] - now.plan.start[i][1] for i in range(2)]
    assert max(abs(m) for m in moved) > 1e-3  # the prediction matters at this lead
    with pytest.raises(ParameterError, match=r"`lead` = -0\.1 s must be a finite number >= 0"):
        replan(exe, old, KIDNEY, lead=-0.1)
    with pytest.raises(ParameterError, match=r"`lead` = 0\.1 s and `start_ns` = .* give one"):
        replan(exe, old, KIDNEY, lead=0.1, start_ns=begin)
    with pytest.raises(ParameterError, match=r"`start_ns` = .* is 0\.001 s before the log's last"):
        replan(exe, old, KIDNEY, start_ns=begin - 1_000_000)
    r = run("plan-grasp", "--replan", exe, "--plan", plan_path, "--shape", KIDNEY, "--lead", "0.1")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["t_ref_ns"] + doc["t_start"] * 1e9 == pytest.approx(begin + 1e8, abs=1e3)


def test_replan_errors(tmp_path: Path) -> None:
    plan, exe = execution_files(_trial(-0.3), 0.5, tmp_path)
    doc = json.loads(plan.read_text())
    doc.pop("start_localization")
    old = tmp_path / "old.json"
    old.write_text(json.dumps(doc))
    with pytest.raises(ResultError, match=r"old\.json: the plan lacks its `start_localization`"):
        replan(exe, old, KIDNEY)
    with pytest.raises(ResultError, match=r"the plan was made on outline 'kidney'"):
        replan(exe, plan, SHAPES / "ellipse.yaml")
    for args, message in (
        (("--replan", exe), "--replan EXEC.mcap and --plan plan.json go together"),
        (("--replan", exe, "--plan", plan, "loc.json"), "--replan takes no LOCALIZATION|LOG"),
        (("--replan", exe, "--plan", plan, "--duration", "1"), "do not go with --replan"),
        ((), r"Missing argument 'LOCALIZATION\|LOG' \(or --replan and --plan\)"),
    ):
        r = run("plan-grasp", *args, "--shape", KIDNEY)
        assert r.returncode == 2
        import re

        assert re.search(message, r.stderr), r.stderr
    assert np.isfinite(doc["duration"])


def test_plans_roll_with_the_fitted_effective_radius() -> None:
    """A compliant fingertip rolls on its effective radius, not the nominal one the log
    states (here 4 % too large): a plan made with the localization's fitted radius ends
    where it aims; one made with the stated radius ends millimetres off."""
    from tactloc.api import localize, plan_grasp_from
    from tactloc.kinematics.rolling import PiecewiseLinear
    from tactloc.simulate import FingerMotion, Scenario, simulate
    from tests.replan_trials import _History, _simulate

    shape, prof = _kidney()
    p = prof.perimeter
    trial = Trial(shape, prof, (0.08 * p, 0.55 * p), (1.5, -1.2), 0.8, 0.0, radius_error=0.04)  # type: ignore[arg-type]
    first = _simulate(trial, _History(trial), trial.roll)
    loc = localize("<sim>", shape, recording=first.log, profile=prof)  # type: ignore[arg-type]
    report = plan_grasp_from(loc, KIDNEY, object_omega=0.8)
    contacts = sorted(loc.result.candidates[0].contacts, key=lambda k: k.finger)
    truth = [float(first.paths[i](np.array([trial.roll]))[0]) for i in range(2)]
    for i, k in enumerate(contacts):
        assert k.radius == pytest.approx(1.04 * trial.radii[i])
        assert k.radius_fitted is not None
        assert k.radius_sigma is not None
        assert abs(k.radius_fitted - trial.radii[i]) < 3 * k.radius_sigma
        assert report.plan.controls[i].radius == k.radius_fitted
    stated = plan_grasp(
        prof, (contacts[0].s_end, contacts[1].s_end), (contacts[0].radius, contacts[1].radius),
        0.8, targets=(report.plan.targets[0].s, report.plan.targets[1].s),
    )  # fmt: skip

    def final_error(plan: object) -> float:
        controls = plan.controls  # type: ignore[attr-defined]
        sc = Scenario(
            fingers=tuple(
                FingerMotion(trial.radii[i], truth[i], PiecewiseLinear(c.t, c.omega))
                for i, c in enumerate(controls)
            ),
            duration=plan.duration,  # type: ignore[attr-defined]
            object_omega=PiecewiseLinear.constant(0.8),
            object_free=True,
        )
        sim = simulate(sc, prof)
        ends = [float(sim.paths[i](np.array([sc.duration]))[0]) for i in range(2)]
        goal = [report.plan.targets[i].s for i in range(2)]
        return max(abs((ends[i] - goal[i] + p / 2) % p - p / 2) for i in range(2))

    sigma = max(k.sigma_s for k in contacts)
    fitted_error, stated_error = final_error(report.plan), final_error(stated)
    assert fitted_error < 4 * sigma
    assert stated_error > 3 * fitted_error


def test_a_first_plan_starts_where_the_rolling_fingers_will_be(tmp_path: Path) -> None:
    """``plan_grasp_from(lead=)``: until the plan takes effect the fingers roll on at their
    last angular velocities; the plan starts from the contacts predicted to then."""
    from tactloc.api import localize, plan_grasp_from
    from tactloc.io.output import dumps
    from tactloc.io.results import localization_to_json
    from tests.replan_trials import _History, _simulate

    trial = _trial(0.0)
    history = _History(trial)  # the first roll's commands, held after its end
    first = _simulate(trial, history, trial.roll)
    loc = localize("<sim>", trial.shape, recording=first.log, profile=trial.profile)  # type: ignore[arg-type]
    lead = 0.3
    now = plan_grasp_from(loc, KIDNEY, object_omega=0.8)
    later = plan_grasp_from(loc, KIDNEY, object_omega=0.8, lead=lead)
    assert later.t_start == pytest.approx(now.t_start + lead, abs=1e-9)
    end = now.t_ref_ns + round(now.t_start * 1e9)
    assert plan_grasp_from(
        loc, KIDNEY, object_omega=0.8, start_ns=end + 300_000_000
    ).plan.start == (later.plan.start)
    t_first = (end - first.log.t_ref_ns) / 1e9
    on = _simulate(trial, history, t_first + lead)
    for report, t in ((now, t_first), (later, t_first + lead)):
        cov = np.array(report.start_covariance)
        for i in range(2):
            truth = float(on.paths[i](np.array([t]))[0])
            assert abs(report.plan.start[i][1] - truth) < 4.0 * math.sqrt(cov[i, i])
    moved = [later.plan.start[i][1] - now.plan.start[i][1] for i in range(2)]
    assert max(abs(m) for m in moved) > 1e-3
    for i in range(2):  # where the contacts are then: far closer than where they were
        truth = float(on.paths[i](np.array([t_first + lead]))[0])
        assert abs(later.plan.start[i][1] - truth) < 0.2 * abs(now.plan.start[i][1] - truth)
    path = tmp_path / "loc.json"
    path.write_text(dumps(localization_to_json(loc)) + "\n")
    r = run("plan-grasp", path, "--shape", KIDNEY, "--object-omega", "0.8", "--lead", "0.3")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["t_start"] == pytest.approx(later.t_start, abs=1e-6)
    for a, b in zip(doc["start"], later.plan.start, strict=True):
        assert a["s"] == pytest.approx(b[1], abs=1e-9)
