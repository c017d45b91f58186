"""The simulator obeys the physics (checked so that the test could fail) and refuses impossible scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from tactloc.errors import ScenarioError
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear, geometry_residual
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.conftest import SHAPES


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve)


def omega_profile() -> PiecewiseLinear:
    return PiecewiseLinear(np.array([0.0, 1.0, 2.5]), np.array([1.2, -0.4, 1.6]))


def two_finger(prof: Profile, **kw: object) -> Scenario:
    args: dict[str, object] = {
        "fingers": (
            FingerMotion(0.006, 0.02, omega_profile(), 0.3),
            FingerMotion(0.005, 0.17, PiecewiseLinear.constant(-0.8), -1.0),
        ),
        "duration": 3.0,
        "object_omega": PiecewiseLinear(np.array([0.0, 3.0]), np.array([0.2, -0.3])),
        "object_free": True,
        "jitter": 0.0004,
        "seed": 5,
    }
    args.update(kw)
    return Scenario(**args)  # type: ignore[arg-type]


def test_logged_values_obey_the_rolling_relations(kidney: Profile) -> None:
    sc = two_finger(kidney)
    sim = simulate(sc, kidney)
    log = sim.log
    for i, (f, motion, path) in enumerate(zip(log.fingers, sc.fingers, sim.paths, strict=True)):
        # finger angle = start + integral of the commanded omega, at its own timestamps
        ta = f.angle.t_ns / 1e9
        knots = list(motion.omega.t)
        ref = np.array(
            [
                motion.start_angle
                + quad(lambda x, m=motion: float(m.omega(x)), 0, t, points=knots)[0]
                for t in ta[::37]
            ]
        )
        np.testing.assert_allclose(f.angle.value[::37], ref, atol=1e-12)
        # u - u0 = -(s - s0) / r with s from the dense ODE solution
        tc = f.u.t_ns / 1e9
        s = path(tc)
        s_start = path(np.zeros(1))[0]
        u0 = f.u.value[0] + (s[0] - s_start) / motion.radius
        np.testing.assert_allclose(f.u.value - u0, -(s - s_start) / motion.radius, atol=1e-12)
        # the geometry identity at the contact stream's timestamps (angle from its closed form)
        angle = motion.start_angle + motion.omega.integral(tc)
        theta_b = sc.object_omega.integral(tc)
        res = geometry_residual(kidney, s, angle, f.u.value, theta_b)
        assert np.max(np.abs(res)) < 1e-9, f"finger {i}"
        # ground truth s is the wrapped path
        gt = log.ground_truth
        assert gt is not None
        np.testing.assert_allclose(
            gt.contact_s[i], kidney.wrap(path(gt.contact_t_ns[i] / 1e9)), atol=1e-15
        )
        assert np.all((gt.contact_s[i] >= 0) & (gt.contact_s[i] < kidney.perimeter))


def test_one_finger_object_never_moves(kidney: Profile) -> None:
    sc = Scenario(fingers=(FingerMotion(0.006, 0.05, PiecewiseLinear.constant(1.5)),), duration=2.0)
    log = simulate(sc, kidney).log
    assert log.ground_truth is not None
    assert np.all(log.ground_truth.pose == 0.0)
    assert log.setup.metadata["object_free"] == "false"
    # positions: the disk centre is at distance r from the contact point, along the outward normal
    px, py = log.fingers[0].position  # type: ignore[misc]
    gt = log.ground_truth
    s = np.interp(px.t_ns, gt.contact_t_ns[0], np.unwrap(gt.contact_s[0], period=kidney.perimeter))
    ev = kidney.evaluate(s)
    centre = np.column_stack([px.value, py.value])
    np.testing.assert_allclose(np.linalg.norm(centre - ev.point, axis=1), 0.006, rtol=1e-6)


def test_deterministic_for_a_seed(kidney: Profile) -> None:
    a = simulate(two_finger(kidney, noise_u=0.004, noise_angle=0.0005), kidney).log
    b = simulate(two_finger(kidney, noise_u=0.004, noise_angle=0.0005), kidney).log
    c = simulate(two_finger(kidney, noise_u=0.004, noise_angle=0.0005, seed=6), kidney).log
    np.testing.assert_array_equal(a.fingers[0].u.value, b.fingers[0].u.value)
    np.testing.assert_array_equal(a.fingers[1].angle.t_ns, b.fingers[1].angle.t_ns)
    assert not np.array_equal(a.fingers[0].u.value, c.fingers[0].u.value)


def test_noise_has_the_stated_size(kidney: Profile) -> None:
    sc = Scenario(
        fingers=(FingerMotion(0.006, 0.05, PiecewiseLinear.constant(1.0)),),
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        angle_rate=1000.0,
        contact_rate=1000.0,
        seed=2,
    )
    clean = simulate(Scenario(**{**sc.__dict__, "noise_u": 0.0, "noise_angle": 0.0}), kidney).log
    noisy = simulate(sc, kidney).log
    du = noisy.fingers[0].u.value - clean.fingers[0].u.value
    da = noisy.fingers[0].angle.value - clean.fingers[0].angle.value
    assert np.std(du) == pytest.approx(0.004, rel=0.1)
    assert np.std(da) == pytest.approx(0.0005, rel=0.1)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"duration": 0.0}, r"`duration` = 0.0 must be a finite number > 0"),
        ({"contact_rate": -1.0}, r"`contact_rate` = -1.0 must be a finite number > 0"),
        ({"angle_rate": math.nan}, r"`angle_rate` = nan must be a finite number > 0"),
        ({"noise_u": -0.1}, r"`noise_u` = -0.1 must be a finite number >= 0"),
        ({"object_free": False}, r"a stationary object \(object_free: false\) cannot turn"),
    ],
)
def test_invalid_numbers_are_refused(
    kidney: Profile, change: dict[str, object], message: str
) -> None:
    with pytest.raises(ScenarioError, match=message):
        simulate(two_finger(kidney, **change), kidney)


def test_one_finger_on_a_free_object_is_refused(kidney: Profile) -> None:
    sc = Scenario(
        fingers=(FingerMotion(0.006, 0.05, PiecewiseLinear.constant(1.0)),),
        duration=1.0,
        object_free=True,
    )
    with pytest.raises(ScenarioError, match=r"one finger on a free object cannot be simulated"):
        simulate(sc, kidney)


def test_finger_too_big_for_the_concavity_is_refused(kidney: Profile) -> None:
    # the kidney's concavity has radius ~8.3 mm near s ~ 0.22; a 12 mm finger rolls into it
    sc = Scenario(fingers=(FingerMotion(0.012, 0.17, PiecewiseLinear.constant(2.0)),), duration=3.0)
    with pytest.raises(
        ScenarioError, match=r"finger 0 \(radius 0.012 m\) cannot keep a single point contact"
    ):
        simulate(sc, kidney)


def test_disk_touching_a_second_point_is_refused() -> None:
    clip = Profile(load_shape(SHAPES / "c-clip.yaml").curve)
    # a 12 mm disk (above the clip's 8.4 mm global limit, below its local one) rolling over the tips
    sc = Scenario(fingers=(FingerMotion(0.012, 0.0, PiecewiseLinear.constant(-2.0)),), duration=1.5)
    with pytest.raises(
        ScenarioError,
        match=r"cannot keep a single point contact: at t = .* s, at s = .* m the disk would touch the outline at a second point",
    ):
        simulate(sc, clip)


def test_disks_that_would_meet_are_refused(kidney: Profile) -> None:
    sc = Scenario(
        fingers=(
            FingerMotion(0.006, 0.02, PiecewiseLinear.constant(3.0)),
            FingerMotion(0.006, 0.08, PiecewiseLinear.constant(-3.0)),
        ),
        duration=3.0,
        object_free=True,
    )
    with pytest.raises(ScenarioError, match=r"the two disks would meet at t = "):
        simulate(sc, kidney)


def test_contacts_may_roll_back(kidney: Profile) -> None:
    sc = Scenario(
        fingers=(FingerMotion(0.006, 0.05, PiecewiseLinear.constant(-1.0)),), duration=1.0
    )
    gt = simulate(sc, kidney).log.ground_truth
    assert gt is not None
    s = np.unwrap(gt.contact_s[0], period=kidney.perimeter)
    assert s[-1] < s[0]
