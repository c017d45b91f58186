"""Replanning a grasp while it is executed: closer than open loop, never farther."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest

from tactloc.api import replan
from tactloc.errors import NoSolutionError, ResultError
from tactloc.geometry.profile import Profile
from tactloc.grasp.plan import plan_grasp
from tactloc.io.shape_file import load_shape
from tests.cli import run
from tests.conftest import SHAPES
from tests.grasp.test_plan import execute
from tests.replan_trials import Trial, every, execution_files, run_trial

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
    # the targets on this shape (measured: 8-41x at half, 14-23x every 0.5 s)
    assert half.error < open_loop.error / 3
    assert often.error < open_loop.error / 10
    # and against the last plan's targets as well (the same ones here)
    assert often.error_final < open_loop.error / 10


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
