"""Two fingers on a free object, from logs: truth, --at completeness, LM baseline, honesty."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tactloc.api import localize, simulate_log
from tactloc.errors import NoSolutionError
from tactloc.geometry.profile import Profile
from tactloc.io.log_file import read_log
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.free_object import localize_two_fingers
from tactloc.localize.noise import Noise
from tactloc.localize.readings import readings_at
from tactloc.localize.stationary import localize_stationary_pair
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.conftest import SAMPLE_LOGS, SHAPES
from tests.localize.reference2 import brute_force_pairs
from tests.localize.test_one_finger_search import random_profile
from tests.localize.truth import arc_distance, true_s

REALISTIC = {"noise_u": 0.004, "noise_angle": 0.0005, "contact_rate": 100.0, "angle_rate": 250.0}


def two(
    prof: Profile, s0: float, g0: float, w0: float = 2.0, w1: float = -1.6, **kw: object
) -> Scenario:
    del prof
    args: dict[str, object] = {
        "fingers": (
            FingerMotion(0.006, s0, PiecewiseLinear.constant(w0)),
            FingerMotion(0.005, g0, PiecewiseLinear.constant(w1)),
        ),
        "duration": 3.0,
        "object_omega": PiecewiseLinear.constant(0.25),
        "object_free": True,
    }
    args.update(kw)
    return Scenario(**args)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve)


def test_noise_free_recovers_both_contacts(kidney: Profile) -> None:
    log = simulate(two(kidney, 0.03, 0.19), kidney).log
    rd = readings_at(log)
    loc = localize_two_fingers(kidney, rd, Noise(0.0, 0.0), calibrated=False)
    best = loc.candidates[0]
    p = kidney.perimeter
    # finger 1's u is interpolated linearly at finger 0's instants: on the kidney its
    # curvature makes u'' reach ~1 rad/s^2, an error of ~1e-5 rad at 100 Hz, so a few
    # micrometres here rather than the one-finger 1e-6 of the perimeter
    for i, k in enumerate(best.contacts):
        assert arc_distance(k.s_end, true_s(log, i, rd.t_ref_ns, loc.t_end, p), p) < 1e-5 * p
    assert best.covariance is not None
    assert best.object_angular_velocity == pytest.approx(0.25, abs=1e-4)


def test_at_three_instants_lists_every_brute_force_pair(kidney: Profile) -> None:
    log = simulate(two(kidney, 0.03, 0.19), kidney).log
    rd = readings_at(log, [0.1, 1.2, 2.6])
    l0, th0 = rd.rolled(0)
    l1, th1 = rd.rolled(1)
    d = th0 - th1
    ref = brute_force_pairs(kidney, (l0[1], l0[2]), (l1[1], l1[2]), (d[1], d[2]))
    loc = localize_two_fingers(kidney, rd, Noise(0.0, 0.0), calibrated=False)
    got = np.array([[c.contacts[0].s_start, c.contacts[1].s_start] for c in loc.candidates])
    p = kidney.perimeter
    assert len(ref) > 1
    for x in ref:
        assert np.any(np.all(np.abs((got - x + p / 2) % p - p / 2) < 1e-7, axis=1)), x
    assert len(got) == len(ref)


def test_calibrated_angles_shrink_the_candidate_set(kidney: Profile) -> None:
    log = simulate(two(kidney, 0.03, 0.19), kidney).log
    rd = readings_at(log, [0.1, 1.2, 2.6])
    loose = localize_two_fingers(kidney, rd, Noise(0.0, 0.0), calibrated=False)
    tight = localize_two_fingers(kidney, rd, Noise(0.0, 0.0), calibrated=True)
    assert len(tight.candidates) < len(loose.candidates)


def test_lm_baseline_finds_a_subset(kidney: Profile) -> None:
    log = simulate(two(kidney, 0.03, 0.19), kidney).log
    rd = readings_at(log, [0.1, 1.2, 2.6])
    full = localize_two_fingers(kidney, rd, Noise(0.0, 0.0), calibrated=False)
    lm = localize_two_fingers(kidney, rd, Noise(0.0, 0.0), method="lm", starts=30, seed=1)
    p = kidney.perimeter
    ref = np.array([[c.contacts[0].s_start, c.contacts[1].s_start] for c in full.candidates])
    for c in lm.candidates:
        x = np.array([c.contacts[0].s_start, c.contacts[1].s_start])
        assert np.any(np.all(np.abs((ref - x + p / 2) % p - p / 2) < 1e-7, axis=1))
    assert lm.method == "lm"


def test_realistic_noise_on_a_non_convex_object(kidney: Profile) -> None:
    log = simulate(two(kidney, 0.03, 0.19, **REALISTIC, seed=4, jitter=0.0005), kidney).log
    rd = readings_at(log)
    loc = localize_two_fingers(kidney, rd, Noise(0.004, 0.0005), calibrated=True)
    best = loc.candidates[0]
    p = kidney.perimeter
    for i, k in enumerate(best.contacts):
        err = arc_distance(k.s_end, true_s(log, i, rd.t_ref_ns, loc.t_end, p), p)
        assert err < max(0.5e-3, 3 * k.sigma_s)
    assert abs(best.object_angular_velocity - 0.25) < 5 * best.object_angular_velocity_stderr + 1e-3


@pytest.mark.slow
def test_uncertainty_is_honest_over_50_noisy_two_finger_logs() -> None:
    z = []
    rng = np.random.default_rng(77)
    while len(z) < 100:  # 50 logs x 2 fingers
        prof = random_profile(rng)
        p = prof.perimeter
        s0 = float(rng.uniform(0, p))
        g0 = float(np.mod(s0 + rng.uniform(0.35, 0.65) * p, p))
        sc = two(
            prof,
            s0,
            g0,
            float(rng.uniform(1.5, 2.5)),
            float(-rng.uniform(1.5, 2.5)),
            duration=2.0,
            **REALISTIC,
            seed=int(rng.integers(1 << 30)),
        )
        try:
            log = simulate(sc, prof).log
        except Exception:  # an impossible draw (disks meet, finger does not fit): draw again
            continue
        rd = readings_at(log)
        try:
            loc = localize_two_fingers(prof, rd, Noise(0.004, 0.0005), calibrated=True)
        except NoSolutionError:
            z += [math.inf, math.inf]
            continue
        truths = [true_s(log, i, rd.t_ref_ns, loc.t_end, p) for i in range(2)]
        cands = loc.candidates if loc.ambiguous else loc.candidates[:1]
        best = min(
            cands,
            key=lambda c: sum(
                arc_distance(k.s_end, t, p) for k, t in zip(c.contacts, truths, strict=True)
            ),
        )
        z += [
            arc_distance(k.s_end, t, p) / k.sigma_s
            for k, t in zip(best.contacts, truths, strict=True)
        ]
    rms = math.sqrt(float(np.mean(np.square(z))))
    assert 0.7 <= rms <= 1.4, rms


def test_two_fingers_on_a_stationary_object(kidney: Profile) -> None:
    sc = Scenario(
        fingers=(
            FingerMotion(0.006, 0.03, PiecewiseLinear.constant(2.0)),
            FingerMotion(0.005, 0.19, PiecewiseLinear.constant(-1.8)),
        ),
        duration=3.0,
        object_free=False,
    )
    log = simulate(sc, kidney).log
    rd = readings_at(log)
    loc = localize_stationary_pair(kidney, rd, Noise(0.0, 0.0))
    assert loc.fingers == 2
    assert not loc.object_free
    best = loc.candidates[0]
    p = kidney.perimeter
    for i, k in enumerate(best.contacts):
        assert k.finger == i
        assert arc_distance(k.s_end, true_s(log, i, rd.t_ref_ns, loc.t_end, p), p) < 1e-6 * p


def test_distinct_exact_pairs_are_never_merged(tmp_path: Path) -> None:
    """A 40 x 25 mm egg, three noise-free instants: 16 exact pairs, whatever noise is assumed.

    Merging fits whose 3-sigma boxes overlapped lost 4 of them with a large
    assumed noise; only fits that converged to the same minimum are merged now.
    """
    shape = tmp_path / "egg.yaml"
    shape.write_text("format: 1\nname: egg\ncurve: {type: ellipse, a: 0.02, b: 0.0125}\n")
    log = tmp_path / "egg.mcap"
    simulate_log(
        {
            "duration": 4.74,
            "object": {"free": True, "omega": 0.3133},
            "fingers": [
                {"radius": 0.005, "start": 0.06593, "omega": 3.1229},
                {"radius": 0.004, "start": 0.02792, "omega": 2.5190},
            ],
        },
        log,
        shape=shape,
    )
    at = [0.05, 2.37, 4.69]
    sets = []
    for noise in (1e-5, 0.005, 0.02, 0.1):
        rep = localize(
            log,
            shape,
            at=at,
            calibrated=False,
            max_candidates=None,
            noise_u=noise,
            noise_angle=noise / 5,
        )
        sets.append(
            sorted((c.contacts[0].s_start, c.contacts[1].s_start) for c in rep.result.candidates)
        )
    assert len(sets[0]) == 16
    for other in sets[1:]:
        assert len(other) == 16
        assert np.allclose(np.array(other), np.array(sets[0]), atol=1e-6)
    # the close ones are said to overlap, not merged
    rep = localize(
        log, shape, at=at, calibrated=False, max_candidates=None, noise_u=0.1, noise_angle=0.02
    )
    assert any(c.overlaps for c in rep.result.candidates)
    assert any("intervals overlap" in n for n in rep.notes)


def _lists_truth(profile: Profile, log_path: Path, until: float, calibrated: bool) -> None:
    """The first ``until`` s of the log, every candidate listed: one of them within 4 of
    its sigmas (plus 0.1 mm) of the true contacts."""
    from tactloc.localize.noise import resolve_noise, resolve_priors
    from tactloc.localize.run import localize_readings, prefix

    log = read_log(log_path)
    noise = resolve_noise(None, None, log.setup.noise_u, log.setup.noise_angle)
    priors = resolve_priors(None, None, log.setup, None, None)
    rd = readings_at(log.realigned(priors.latency))
    part = prefix(rd, int(np.searchsorted(rd.t, until)))
    loc = localize_readings(
        profile, part, noise, object_free=True, calibrated=calibrated,
        priors=priors.fingers, max_candidates=None,
    )  # fmt: skip
    p = profile.perimeter
    truth = [true_s(log, i, rd.t_ref_ns, loc.t_end, p) for i in range(2)]
    near = [
        c
        for c in loc.candidates
        if all(
            arc_distance(k.s_end, truth[k.finger], p) <= 4.0 * k.sigma_s + 1e-4 for k in c.contacts
        )
    ]
    assert near, (truth, [[round(k.s_end, 4) for k in c.contacts] for c in loc.candidates])


@pytest.mark.parametrize("until", [0.30, 0.36, 0.40, 0.44, 0.46, 0.50])
def test_a_short_roll_lists_the_true_pair(until: float, kidney: Profile) -> None:
    """On a short roll the instant equations place a seed millimetres off along the
    valley of the two correlated contacts, where it screens far above the limit: the
    seeds are also screened a few Gauss-Newton steps down the valley. Before that, the
    first 0.40-0.46 s of the noisy kidney log (calibrated angles) listed one wrong pair
    alone (a confident wrong answer)."""
    log = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"
    _lists_truth(kidney, log, until, calibrated=read_log(log).setup.angles_calibrated)


#: Short rolls (benchmarks/short_rolls.py, seed 1) whose truth the search missed: on the
#: c-clip both contacts on its near-arcs (the seeds 15 mm off needed 5-6 valley steps,
#: three were taken), on the ellipse the truth's basin (chi2 70.8, behind a ridge of
#: 164) with no seed within 35 mm (the branch samples `ALONG_SPACING` reach it).
LONG_VALLEYS = {
    "c-clip": (724160, 0.332, (0.8909, -2.249), (0.2534, 1.232), 0.9),
    "ellipse": (872310, -0.009, (0.2145, 1.247), (0.5895, -1.571), 0.6),
}


@pytest.mark.parametrize("name", sorted(LONG_VALLEYS))
def test_a_short_roll_along_a_long_valley_lists_the_true_pair(name: str, tmp_path: Path) -> None:
    seed, omega, (f0, w0), (f1, w1), until = LONG_VALLEYS[name]
    doc = {
        "shape": str(SHAPES / f"{name}.yaml"),
        "duration": 1.5,
        "rates": {"contact": 100, "angle": 250},
        "noise": {"u": 0.004, "angle": 0.0005},
        "jitter": 0.0005,
        "seed": seed,
        "object": {"free": True, "omega": omega},
        "fingers": [
            {"radius": 0.006, "start": {"fraction": f0}, "omega": w0},
            {"radius": 0.005, "start": {"fraction": f1}, "omega": w1},
        ],
    }
    simulate_log(doc, tmp_path / "roll.mcap")
    profile = Profile(load_shape(SHAPES / f"{name}.yaml").curve)
    _lists_truth(profile, tmp_path / "roll.mcap", until, calibrated=True)
