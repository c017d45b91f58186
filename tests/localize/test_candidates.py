"""One-finger localization from logs: recovery of the truth, --at completeness, honesty, no fit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.errors import NoSolutionError
from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.noise import Noise
from tactloc.localize.readings import readings_at
from tactloc.localize.stationary import localize_one_finger
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.conftest import SHAPES
from tests.localize.reference import brute_force_segments
from tests.localize.test_one_finger_search import random_profile
from tests.localize.truth import arc_distance, true_s

REALISTIC = {"noise_u": 0.004, "noise_angle": 0.0005, "contact_rate": 100.0, "angle_rate": 250.0}


def one_finger(
    prof: Profile, start: float, omega: float, radius: float = 0.006, **kw: object
) -> Scenario:
    args: dict[str, object] = {
        "fingers": (FingerMotion(radius, start, PiecewiseLinear.constant(omega)),),
        "duration": 3.0,
    }
    args.update(kw)
    return Scenario(**args)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve)


def test_noise_free_recovers_the_truth_to_1e_6_of_the_perimeter(kidney: Profile) -> None:
    log = simulate(one_finger(kidney, 0.07, 2.0), kidney).log
    rd = readings_at(log)
    loc = localize_one_finger(kidney, rd, Noise(0.0, 0.0))
    best = loc.candidates[0].contacts[0]
    p = kidney.perimeter
    assert arc_distance(best.s_start, true_s(log, 0, rd.t_ref_ns, loc.t_start, p), p) < 1e-6 * p
    assert arc_distance(best.s_end, true_s(log, 0, rd.t_ref_ns, loc.t_end, p), p) < 1e-6 * p
    assert loc.readings == len(log.fingers[0].u)


def test_at_two_instants_lists_every_brute_force_segment(kidney: Profile) -> None:
    log = simulate(one_finger(kidney, 0.2, 1.5), kidney).log
    rd = readings_at(log, [0.2, 2.5])
    length, theta = (float(x[-1]) for x in rd.rolled())
    ref = brute_force_segments(kidney, length, theta)
    loc = localize_one_finger(kidney, rd, Noise(0.0, 0.0))
    starts = np.sort([c.contacts[0].s_start for c in loc.candidates])
    assert ref.size >= 2  # the kidney has several segments with this (L, theta)
    assert starts.size == ref.size
    np.testing.assert_allclose(starts, ref, atol=1e-8 * kidney.perimeter)
    assert loc.ambiguous


def test_more_readings_remove_the_ambiguity(kidney: Profile) -> None:
    log = simulate(one_finger(kidney, 0.2, 1.5), kidney).log
    loc = localize_one_finger(kidney, readings_at(log), Noise(0.0, 0.0))
    assert not loc.ambiguous
    assert len(loc.candidates) == 1


def test_symmetric_twins_stay_ambiguous() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03))
    log = simulate(one_finger(prof, 0.03, 2.0, **REALISTIC, seed=3), prof).log
    loc = localize_one_finger(prof, readings_at(log), Noise(0.004, 0.0005))
    assert loc.ambiguous
    a, b = (c.contacts[0].s_start for c in loc.candidates[:2])
    assert arc_distance(a, b, prof.perimeter) == pytest.approx(prof.perimeter / 2, abs=1e-3)


@pytest.mark.parametrize("seed", range(6))
def test_realistic_noise_within_half_a_millimetre(kidney: Profile, seed: int) -> None:
    rng = np.random.default_rng(seed)
    start = float(rng.uniform(0, kidney.perimeter))
    sc = one_finger(
        kidney,
        start,
        float(rng.choice([-1, 1]) * rng.uniform(2.0, 2.6)),
        **REALISTIC,
        seed=seed,
        jitter=0.0005,
    )
    try:
        log = simulate(sc, kidney).log
    except Exception:  # an impossible path for this start: skip that draw
        pytest.skip("impossible scenario for this draw")
    rd = readings_at(log)
    loc = localize_one_finger(kidney, rd, Noise(0.004, 0.0005))
    best = loc.candidates[0].contacts[0]
    truth = true_s(log, 0, rd.t_ref_ns, loc.t_end, kidney.perimeter)
    err = arc_distance(best.s_end, truth, kidney.perimeter)
    assert err < max(0.5e-3, 3 * best.sigma_s)


@pytest.mark.slow
def test_uncertainty_is_honest_over_50_noisy_logs() -> None:
    """RMS of (error / sigma_s) over 50 seeded simulations lies in [0.7, 1.4]."""
    z = []
    rng = np.random.default_rng(2024)
    while len(z) < 50:
        prof = random_profile(rng)
        p = prof.perimeter
        start = float(rng.uniform(0, p))
        omega = float(rng.choice([-1, 1]) * rng.uniform(1.5, 3.0))
        sc = one_finger(
            prof,
            start,
            omega,
            radius=0.005,
            duration=2.0,
            **REALISTIC,
            seed=int(rng.integers(1 << 30)),
        )
        try:
            log = simulate(sc, prof).log
        except Exception:  # impossible path (finger does not fit a concavity): draw again
            continue
        rd = readings_at(log)
        try:
            loc = localize_one_finger(prof, rd, Noise(0.004, 0.0005))
        except NoSolutionError:
            z.append(math.inf)
            continue
        # symmetric outlines: the twin is as good; compare with the closest
        cands = loc.candidates if loc.ambiguous else loc.candidates[:1]
        truth = true_s(log, 0, rd.t_ref_ns, loc.t_end, p)
        best = min(cands, key=lambda c: arc_distance(c.contacts[0].s_end, truth, p)).contacts[0]
        z.append(arc_distance(best.s_end, truth, p) / best.sigma_s)
    rms = math.sqrt(float(np.mean(np.square(z))))
    assert 0.7 <= rms <= 1.4, rms


def test_log_from_another_object_has_no_fit(kidney: Profile) -> None:
    other = Profile(load_shape(SHAPES / "clover.yaml").curve)
    log = simulate(one_finger(other, 0.05, 2.5, **REALISTIC, seed=1), other).log
    with pytest.raises(
        NoSolutionError,
        match=r"no location fits the readings: the best chi2 is .* with "
        r"\d+ degrees of freedom, and the noise \(u 0.004 rad, angle 0.0005 rad\) allows "
        r"at most .*; the log may come from another object, or a finger slipped",
    ):
        localize_one_finger(kidney, readings_at(log), Noise(0.004, 0.0005))


def test_marching_and_search_give_the_same_candidates(kidney: Profile) -> None:
    log = simulate(one_finger(kidney, 0.2, 1.5), kidney).log
    rd = readings_at(log, [0.2, 2.5])
    a = localize_one_finger(kidney, rd, Noise(0.0, 0.0), method="search")
    b = localize_one_finger(kidney, rd, Noise(0.0, 0.0), method="marching")
    sa = sorted(c.contacts[0].s_start for c in a.candidates)
    sb = sorted(c.contacts[0].s_start for c in b.candidates)
    np.testing.assert_allclose(sa, sb, atol=1e-9)
    assert b.method == "marching"


def test_a_circle_gives_one_continuum_candidate() -> None:
    prof = Profile(ellipse_curve(0.03, 0.03))
    log = simulate(one_finger(prof, 0.05, 2.0, duration=2.0, **REALISTIC), prof).log
    loc = localize_one_finger(prof, readings_at(log), Noise(0.004, 0.0005))
    assert len(loc.candidates) == 1
    contact = loc.candidates[0].contacts[0]
    assert contact.s_start_range is not None
    assert contact.s_start_range[1] - contact.s_start_range[0] == pytest.approx(
        prof.perimeter, rel=1e-6
    )
    assert loc.ambiguous
