"""Grasp plans: executed in the simulator they reach their targets; sensitivities; refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.errors import NoSolutionError, TactlocError
from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.grasp.plan import GraspPlan, plan_grasp
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.conftest import SHAPES


def execute(
    prof: Profile, plan: GraspPlan, start: tuple[float, float], omega_b: float
) -> list[float]:
    """Run the plan's controls in the simulator; return the signed final errors (m)."""
    sc = Scenario(
        fingers=tuple(
            FingerMotion(c.radius, start[i], PiecewiseLinear(c.t, c.omega))
            for i, c in enumerate(plan.controls)
        ),
        duration=plan.duration,
        object_omega=PiecewiseLinear.constant(omega_b),
        object_free=True,
    )
    sim = simulate(sc, prof)
    p = prof.perimeter
    ends = [float(sim.paths[i](np.array([plan.duration]))[0]) for i in range(2)]
    return [(ends[i] - plan.targets[i].s + p / 2) % p - p / 2 for i in range(2)]


@pytest.mark.parametrize(
    ("shape", "start", "omega_b"),
    [
        ("kidney", (0.06, 0.21), 0.25),
        ("ellipse", (0.03, 0.16), -0.3),
        ("nurbs-lobe", (0.02, 0.12), 0.1),
    ],
)
@pytest.mark.slow
def test_executed_plan_reaches_its_targets(
    shape: str, start: tuple[float, float], omega_b: float
) -> None:
    prof = Profile(load_shape(SHAPES / f"{shape}.yaml").curve)
    plan = plan_grasp(prof, start, (0.006, 0.005), omega_b, max_omega=3.0)
    assert plan.grasp.margin > 0
    for c in plan.controls:
        assert np.max(np.abs(c.omega)) <= 3.0 + 1e-9
        assert c.t[0] == 0.0
        assert c.t[-1] == pytest.approx(plan.duration)
    errors = execute(prof, plan, start, omega_b)
    assert max(abs(e) for e in errors) < 1e-4 * prof.perimeter
    # an error of 20% in omega_B moves the final contacts by the reported sensitivities
    delta = 0.2 * omega_b
    off = execute(prof, plan, start, omega_b + delta)
    for i in range(2):
        predicted = plan.targets[i].ds_domega_b * delta
        assert off[i] - errors[i] == pytest.approx(predicted, rel=0.15, abs=1e-6)


def test_contacts_never_meet_or_cross() -> None:
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    plan = plan_grasp(prof, (0.06, 0.21), (0.006, 0.005), 0.25)
    p = prof.perimeter
    gap = (plan.controls[1].s - plan.controls[0].s) / p
    assert np.all(np.floor(gap) == np.floor(gap[0]))
    dist = np.linalg.norm(plan.controls[0].centre - plan.controls[1].centre, axis=1)
    assert dist.min() >= 0.011


def test_a_stationary_circle_sensitivity_has_the_closed_form() -> None:
    """On a circle kappa is constant: ds/d omega_B = -T / (1/R + 1/r)."""
    big = 0.03
    prof = Profile(ellipse_curve(big, big), 4096)
    plan = plan_grasp(prof, (0.0, 0.09), (0.006, 0.006), 0.0)
    for t in plan.targets:
        assert t.ds_domega_b == pytest.approx(-plan.duration / (1 / big + 1 / 0.006), rel=1e-9)


def test_duration_and_speed_limits() -> None:
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    plan = plan_grasp(prof, (0.06, 0.21), (0.006, 0.005), 0.25, max_omega=3.0)
    slow = plan_grasp(
        prof, (0.06, 0.21), (0.006, 0.005), 0.25, max_omega=3.0, duration=2 * plan.duration
    )
    assert slow.duration == pytest.approx(2 * plan.duration)
    with pytest.raises(
        TactlocError,
        match=r"`duration` = .* s needs a finger to turn at .* rad/s, beyond `max_omega` = 3; give at least",
    ):
        plan_grasp(
            prof, (0.06, 0.21), (0.006, 0.005), 0.25, max_omega=3.0, duration=0.5 * plan.duration
        )
    with pytest.raises(
        TactlocError,
        match=r"the object already turns at 4 rad/s, at or beyond `max_omega` = 3 rad/s",
    ):
        plan_grasp(prof, (0.06, 0.21), (0.006, 0.005), 4.0, max_omega=3.0)


def test_no_reachable_grasp_is_no_solution() -> None:
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    with pytest.raises(
        NoSolutionError, match=r"no force-closure grasp exists for friction 0.5 within width 0.01 m"
    ):
        plan_grasp(prof, (0.06, 0.21), (0.006, 0.005), 0.25, max_width=0.01)


def test_wider_friction_cone_gives_more_margin() -> None:
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    low = plan_grasp(prof, (0.06, 0.21), (0.006, 0.005), 0.25, friction=0.2)
    high = plan_grasp(prof, (0.06, 0.21), (0.006, 0.005), 0.25, friction=1.0)
    assert high.grasp.margin > low.grasp.margin
    assert low.grasp.margin <= math.atan(0.2) + 1e-12


@pytest.mark.parametrize("omega_b", [0.8, -0.3])
def test_predicted_contacts_match_the_simulator(omega_b: float) -> None:
    """``predict_contacts`` against the simulator running the same controls: mid-plan,
    past the plan's end (the last command held), and its Jacobian against a shifted start."""
    from tactloc.grasp.plan import predict_contacts

    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    start = (0.06, 0.21)
    radii = (0.006, 0.005)
    plan = plan_grasp(prof, start, radii, 0.25, max_omega=3.0)
    p = prof.perimeter
    delta = 1e-5  # small: the Jacobian is a derivative, and the kidney's curvature varies

    def simulated(begin: tuple[float, float], t: float) -> list[float]:
        sc = Scenario(
            fingers=tuple(
                FingerMotion(c.radius, begin[i], PiecewiseLinear(c.t, c.omega))
                for i, c in enumerate(plan.controls)
            ),
            duration=t,
            object_omega=PiecewiseLinear.constant(omega_b),
            object_free=True,
        )
        sim = simulate(sc, prof)
        return [float(sim.paths[i](np.array([t]))[0]) for i in range(2)]

    t1, t2 = 0.3 * plan.duration, 0.55 * plan.duration
    mid = simulated(start, t1)
    for t_to in (t2, 1.2 * plan.duration):
        got, jac = predict_contacts(prof, plan.commands, (mid[0], mid[1]), radii, omega_b, t1, t_to)
        want = simulated(start, t_to)
        shifted = simulated((start[0] + delta, start[1] + delta), t_to)
        shifted_mid = simulated((start[0] + delta, start[1] + delta), t1)
        for i in range(2):
            assert (got[i] - want[i] + p / 2) % p - p / 2 == pytest.approx(0.0, abs=1e-6 * p)
            # d s(t_to) / d s(t1) = [d s(t_to) / d s(0)] / [d s(t1) / d s(0)]
            ratio = (shifted[i] - want[i]) / (shifted_mid[i] - mid[i])
            assert jac[i, i] == pytest.approx(ratio, rel=2e-3)
        assert jac[0, 1] == jac[1, 0] == 0.0
    same, eye = predict_contacts(prof, plan.commands, (mid[0], mid[1]), radii, omega_b, t1, t1)
    assert same == (mid[0], mid[1])
    assert np.array_equal(eye, np.eye(2))


def test_predicted_contacts_refusals() -> None:
    from tactloc.grasp.plan import predict_contacts

    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    hold = (PiecewiseLinear.constant(3.0), PiecewiseLinear.constant(-3.0))
    with pytest.raises(TactlocError, match=r"`t_to` = 0\.1 s is before `t_from` = 0\.2 s"):
        predict_contacts(prof, hold, (0.06, 0.21), (0.006, 0.005), 0.0, 0.2, 0.1)
    # a 12 mm fingertip on the kidney (concave down to 8.3 mm): rolled on for long enough,
    # finger 0 reaches the concave part and cannot touch it at one point
    with pytest.raises(
        NoSolutionError,
        match=r"finger 0's contact, rolled on from s = 0\.06 m as commanded, loses its single "
        r"point contact \(kappa \+ 1/r = .* <= 0",
    ):
        predict_contacts(prof, hold, (0.06, 0.21), (0.012, 0.005), 0.0, 0.0, 60.0)
