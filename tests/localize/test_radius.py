"""The fitted effective radius (issue 15, item 1): right on imperfect data, honest, complete."""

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
from tactloc.localize.noise import FingerPrior, Noise, Priors, resolve_priors
from tactloc.localize.readings import Readings, readings_at, thinned
from tactloc.localize.result import Localization, acceptance_limit
from tactloc.localize.run import localize_readings
from tactloc.series import LogSetup, TactileLog
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate
from tests.conftest import SHAPES
from tests.localize.reference_radius import brute_force_fits
from tests.localize.test_one_finger_search import random_profile
from tests.localize.truth import arc_distance, true_s

NOISE = Noise(0.004, 0.0005)
PRIOR = FingerPrior(0.03)


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve)


def _one(prof: Profile, start: float, err: float, seed: int, omega: float = 2.0) -> Scenario:
    return Scenario(
        fingers=(FingerMotion(0.006, start, PiecewiseLinear.constant(omega)),),
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=seed,
        errors=SensorErrors(radius=(err,)),
    )


@pytest.mark.parametrize(("err", "seed"), [(0.05, 0), (-0.05, 1), (0.02, 2), (0.0, 3)])
def test_one_finger_radius_errors_are_absorbed(kidney: Profile, err: float, seed: int) -> None:
    """The log states the radius (1 + err) times the truth: the truth stays within 3 sigma."""
    log = simulate(_one(kidney, 0.03 + 0.06 * seed, err, seed), kidney).log
    rd = readings_at(log)
    loc = localize_readings(kidney, rd, NOISE, max_candidates=None, priors=(PRIOR,))
    best = loc.candidates[0].contacts[0]
    truth = true_s(log, 0, rd.t_ref_ns, loc.t_end, kidney.perimeter)
    assert arc_distance(best.s_end, truth, kidney.perimeter) <= 3 * best.sigma_s
    assert best.radius_fitted is not None
    assert best.radius_sigma is not None
    assert abs(best.radius_fitted - 0.006) <= 3 * best.radius_sigma
    # the radius taken as stated is confidently wrong (or refused) for a large error
    if abs(err) >= 0.05:
        try:
            exact = localize_readings(kidney, rd, NOISE, max_candidates=None)
        except NoSolutionError:
            return
        k = exact.candidates[0].contacts[0]
        assert arc_distance(k.s_end, truth, kidney.perimeter) > 3 * k.sigma_s


def _two_fingers(
    prof: Profile, fingers: tuple[tuple[float, float, float], ...], object_omega: float,
    seed: int, radius_errors: tuple[float, ...],
) -> tuple[TactileLog, Readings, Localization]:  # fmt: skip
    """Two fingers ((radius, start, omega) each) for 3 s on the free ``prof``, the radii
    stated (1 + err) times the true ones; the log, its readings and their localization
    (calibrated angles, the 3 % radius prior)."""
    sc = Scenario(
        fingers=tuple(FingerMotion(r, s, PiecewiseLinear.constant(w)) for r, s, w in fingers),
        duration=3.0,
        object_omega=PiecewiseLinear.constant(object_omega),
        object_free=True,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=seed,
        errors=SensorErrors(radius=radius_errors),
    )
    log = simulate(sc, prof).log
    rd = readings_at(log)
    loc = localize_readings(
        prof, rd, NOISE, object_free=True, calibrated=True, priors=(PRIOR, PRIOR)
    )
    return log, rd, loc


def test_two_finger_radius_errors_are_absorbed(kidney: Profile) -> None:
    log, rd, loc = _two_fingers(
        kidney, ((0.006, 0.03, 2.0), (0.005, 0.19, -1.9)), 0.25, 4, (0.04, -0.03)
    )
    best = loc.candidates[0]
    for k, r in zip(best.contacts, (0.006, 0.005), strict=True):
        truth = true_s(log, k.finger, rd.t_ref_ns, loc.t_end, kidney.perimeter)
        assert arc_distance(k.s_end, truth, kidney.perimeter) <= 3 * k.sigma_s
        assert k.radius_fitted is not None
        assert k.radius_sigma is not None
        assert abs(k.radius_fitted - r) <= 3 * k.radius_sigma


def test_two_finger_seeds_are_polished_at_the_radii_the_prior_allows(tmp_path: Path) -> None:
    """A NURBS lobe twice the bundled size (42 cm), the radius stated 3 % too large (one
    prior sigma): seeds polished at the stated radius alone ended 7 mm from the truth,
    their fits went down into a wrong minimum 9 mm off (chi2 291 against the truth's 249),
    and the truth was listed nowhere. The best candidate now holds it, and is the lowest
    minimum that multi-start Levenberg-Marquardt from 200 random starts finds too."""
    shape = tmp_path / "big-lobe.yaml"
    text = (SHAPES / "nurbs-lobe.yaml").read_text()
    shape.write_text(text.replace("curve:\n", "curve:\n  scale: 2.0\n", 1))
    prof = Profile(load_shape(shape).curve, 4096)
    log, rd, loc = _two_fingers(
        prof, ((0.0059185, 0.26181, 2.469), (0.0059185, 0.15024, -1.581)), 0.2988, 21, (0.03,)
    )
    best = loc.candidates[0]
    for k in best.contacts:
        truth = true_s(log, k.finger, rd.t_ref_ns, loc.t_end, prof.perimeter)
        assert arc_distance(k.s_end, truth, prof.perimeter) <= 3 * k.sigma_s
    lm = localize_readings(
        prof, rd, NOISE, object_free=True, calibrated=True, priors=(PRIOR, PRIOR),
        method="lm", starts=200,
    )  # fmt: skip
    assert best.chi2 == pytest.approx(min(c.chi2 for c in lm.candidates), rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("shape", "start", "err"), [("ellipse", 0.05, 0.04), ("kidney", 0.12, -0.04)]
)
def test_the_fits_are_every_minimum_over_s_and_eps(shape: str, start: float, err: float) -> None:
    """Against a brute-force grid over (s, eps): the same minima, the same radius errors."""
    prof = Profile(load_shape(SHAPES / f"{shape}.yaml").curve, 4096)
    sc = _one(prof, start, err, 1)
    sc = Scenario(**{**sc.__dict__, "duration": 1.5})
    rd = thinned(readings_at(simulate(sc, prof).log), 60)
    loc = localize_readings(prof, rd, NOISE, max_candidates=None, priors=(PRIOR,))
    ref = brute_force_fits(
        prof,
        rd.u[0],
        rd.angle[0],
        rd.radii[0],
        (NOISE.u, NOISE.angle),
        PRIOR.sigma,
        acceptance_limit(rd.count - 2),
    )
    assert ref, "the reference finds the truth"
    assert len(loc.candidates) == len(ref)
    for s, e, _ in ref:
        c = min(loc.candidates, key=lambda c: arc_distance(c.contacts[0].s_end, s, prof.perimeter))
        k = c.contacts[0]
        assert k.radius_fitted is not None
        assert k.radius_sigma is not None
        # the reference's weights follow the path; the fit's are refreshed: a valley this
        # flat (s and eps trade) lets their minima differ by a fraction of a sigma
        assert arc_distance(k.s_end, s, prof.perimeter) <= 0.25 * k.sigma_s
        assert abs(k.radius_fitted / rd.radii[0] - 1 - e) <= 0.25 * k.radius_sigma / rd.radii[0]


@pytest.mark.parametrize(("err", "fitted"), [(0.3, 6.0), (0.8, 6.0)])
def test_a_radius_far_off_its_prior_is_refused_naming_it(
    tmp_path: Path, err: float, fitted: float
) -> None:
    """The stated radius is 30 % / 80 % too large: a refusal naming the radius the readings need."""
    log = tmp_path / "off.mcap"
    simulate_log(
        {
            "duration": 3.0,
            "fingers": [{"radius": 0.006, "start": 0.05, "omega": 2.0}],
            "noise": {"u": 0.004, "angle": 0.0005},
            "errors": {"radius": err},
            "seed": 1,
        },
        log,
        shape=SHAPES / "kidney.yaml",
    )
    with pytest.raises(NoSolutionError) as info:
        localize(log, SHAPES / "kidney.yaml")
    assert info.value.cause == "calibration"
    message = str(info.value)
    assert f"finger 0's effective radius at {fitted:.3g}" in message
    assert f"off the stated {6 * (1 + err):.4g} mm (prior 1-sigma 3%): a calibration problem" in (
        message
    )


def test_a_radius_too_small_is_refused_not_answered_wrong(kidney: Profile) -> None:
    """Stated 30 % too small: a fit inside the prior puts the contact 240 sigma off; refused."""
    log = simulate(_one(kidney, 0.05, -0.3, 1), kidney).log
    with pytest.raises(NoSolutionError, match=r"a calibration problem, not another object"):
        localize_readings(kidney, readings_at(log), NOISE, priors=(PRIOR,))


def test_where_the_prior_comes_from() -> None:
    plain = LogSetup.of((0.006, 0.005), True)
    stated = LogSetup.of((0.006, 0.005), True, radius_sigma=(0.01, 0.02))
    assert stated.metadata["finger1_radius_sigma"] == "0.02"

    def radius(p: Priors) -> tuple[tuple[float, ...], str]:
        return tuple(f.sigma for f in p.fingers), p.radius_source

    assert radius(resolve_priors(None, None, plain)) == ((0.03, 0.03), "default")
    assert radius(resolve_priors(None, None, stated)) == ((0.01, 0.02), "log")
    assert radius(resolve_priors(0.0, None, stated)) == ((0.0, 0.0), "options")
    with pytest.raises(
        ValueError, match=r"`radius_sigma` = 1.5 must be a relative 1-sigma below 1"
    ):
        resolve_priors(1.5, None, plain)


def test_a_log_states_its_radius_sigma(tmp_path: Path) -> None:
    log = tmp_path / "s.mcap"
    simulate_log(
        {
            "duration": 1.0,
            "fingers": [{"radius": 0.006, "start": 0.05, "omega": 2.0, "radius_sigma": 0.01}],
        },
        log,
        shape=SHAPES / "kidney.yaml",
    )
    assert read_log(log).setup.radius_sigma == (0.01,)
    rep = localize(log, SHAPES / "kidney.yaml")
    assert rep.result.radius_sigma == (0.01,)
    assert rep.result.radius_sigma_source == "log"


@pytest.mark.slow
def test_uncertainty_is_honest_with_radius_errors_from_the_prior() -> None:
    """RMS(error / sigma_s) in [0.7, 1.4] over 50 logs on random shapes, radius errors ~ N(0, 3%)."""
    z = []
    rng = np.random.default_rng(15)
    while len(z) < 50:
        prof = random_profile(rng)
        err = float(rng.normal(0.0, PRIOR.sigma))
        sc = Scenario(
            fingers=(
                FingerMotion(
                    0.005,
                    float(rng.uniform(0, prof.perimeter)),
                    PiecewiseLinear.constant(float(rng.choice([-1, 1]) * rng.uniform(1.5, 3.0))),
                ),
            ),
            duration=2.0,
            noise_u=0.004,
            noise_angle=0.0005,
            seed=int(rng.integers(1 << 30)),
            errors=SensorErrors(radius=(err,)),
        )
        try:
            log = simulate(sc, prof).log
        except Exception:  # impossible path: draw again
            continue
        rd = readings_at(log)
        try:
            loc = localize_readings(prof, rd, NOISE, max_candidates=None, priors=(PRIOR,))
        except NoSolutionError:
            z.append(math.inf)
            continue
        cands = loc.candidates if loc.ambiguous else loc.candidates[:1]
        truth = true_s(log, 0, rd.t_ref_ns, loc.t_end, prof.perimeter)
        best = min(cands, key=lambda c: arc_distance(c.contacts[0].s_end, truth, prof.perimeter))
        k = best.contacts[0]
        if k.s_start_range is not None:
            continue  # a continuum (a circle): no single position to compare
        z.append(arc_distance(k.s_end, truth, prof.perimeter) / k.sigma_s)
    rms = math.sqrt(float(np.mean(np.square(z))))
    assert 0.7 <= rms <= 1.4, rms
