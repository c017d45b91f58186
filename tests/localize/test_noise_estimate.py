"""Noise from the data (issue 15, item 3): estimated when unstated, corrected when contradicted."""

from __future__ import annotations

import pytest

from tactloc.errors import NoSolutionError
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.noise import FingerPrior, Noise
from tactloc.localize.readings import readings_at
from tactloc.localize.run import localize_readings
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.conftest import SHAPES
from tests.localize.truth import arc_distance, true_s

PRIOR = (FingerPrior(0.03),)


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve)


def _log(prof: Profile, seed: int, start: float | None = None) -> object:
    """One finger rolling 3 s at 2 rad/s from ``start`` (m; default 0.03 + 0.05 seed)."""
    s0 = 0.03 + 0.05 * seed if start is None else start
    sc = Scenario(
        fingers=(FingerMotion(0.006, s0, PiecewiseLinear.constant(2.0)),),
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=seed,
    )
    return simulate(sc, prof).log


@pytest.mark.parametrize(
    ("stated", "note"),
    [
        (Noise(0.002, 0.00025, "log"), "is contradicted by residuals"),
        (Noise(0.005, 0.001, "default"), "the log states no noise: estimated"),
    ],
)
def test_the_noise_is_taken_from_residuals_that_look_like_noise(
    kidney: Profile, stated: Noise, note: str
) -> None:
    for seed in (0, 1):
        log = _log(kidney, seed)
        rd = readings_at(log)  # type: ignore[arg-type]
        loc = localize_readings(kidney, rd, stated, max_candidates=None, priors=PRIOR)
        assert loc.noise.source == "estimated"
        assert loc.noise.u == pytest.approx(0.004, rel=0.25)
        assert any(note in n for n in loc.notes)
        k = loc.candidates[0].contacts[0]
        truth = true_s(log, 0, rd.t_ref_ns, loc.t_end, kidney.perimeter)  # type: ignore[arg-type]
        assert arc_distance(k.s_end, truth, kidney.perimeter) <= 3 * k.sigma_s


def test_a_right_noise_is_kept(kidney: Profile) -> None:
    rd = readings_at(_log(kidney, 0))  # type: ignore[arg-type]
    loc = localize_readings(kidney, rd, Noise(0.004, 0.0005, "log"), priors=PRIOR)
    assert loc.noise == Noise(0.004, 0.0005, "log")


def test_another_object_is_not_made_to_fit_by_a_larger_noise(kidney: Profile) -> None:
    other = Profile(load_shape(SHAPES / "clover.yaml").curve)
    sc = Scenario(
        fingers=(FingerMotion(0.006, 0.05, PiecewiseLinear.constant(2.5)),),
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=1,
    )
    rd = readings_at(simulate(sc, other).log)
    for noise in (Noise(0.004, 0.0005, "log"), Noise(0.005, 0.001, "default")):
        with pytest.raises(NoSolutionError, match="no location fits the readings"):
            localize_readings(kidney, rd, noise, min_consistent=1.0, priors=PRIOR)


def test_a_slip_is_still_a_slip_when_the_log_states_no_noise(kidney: Profile) -> None:
    import dataclasses

    import numpy as np

    rd = readings_at(_log(kidney, 0))  # type: ignore[arg-type]
    k0 = rd.count // 2
    u = rd.u.copy()
    u[0, k0:] += 0.3  # the finger slipped: a lasting step in u
    slipped = dataclasses.replace(rd, u=u)
    loc = localize_readings(kidney, slipped, Noise(0.005, 0.001, "default"), priors=PRIOR)
    assert loc.consistent_until is not None
    assert loc.consistent_until <= float(rd.t[k0])
    assert loc.noise.source == "default"  # not estimated from the prefix
    assert np.isfinite(loc.candidates[0].chi2)


def test_a_first_localization_whose_noise_needs_no_rescaling_keeps_its_profiled_sigmas(
    kidney: Profile,
) -> None:
    """With no noise stated, the first localization is found without the sigmas' profile
    likelihood (its residuals only give the noise); when the noise it assumed turns out
    right (within NOISE_TOLERANCE) it is the one kept, so its candidates are refitted
    with it: the same candidates and sigmas as when that noise is stated."""
    from tactloc.localize import run

    rd = readings_at(_log(kidney, 5, start=0.05))  # type: ignore[arg-type]
    stated = localize_readings(kidney, rd, Noise(0.004, 0.0005, "log"), priors=PRIOR)
    best = min(stated.candidates, key=lambda c: c.chi2)
    factor = (best.chi2 / best.dof) ** 0.5
    assert abs(factor - 1.0) < run.NOISE_TOLERANCE  # the stated noise needs no rescaling
    assumed = localize_readings(kidney, rd, Noise(0.004, 0.0005, "default"), priors=PRIOR)
    assert assumed.noise.source == "default"  # kept: not re-estimated
    assert len(assumed.candidates) == len(stated.candidates)
    for a, b in zip(assumed.candidates, stated.candidates, strict=True):
        assert a.chi2 == pytest.approx(b.chi2, rel=1e-7)  # (refitted from its seeds)
        (ka,), (kb,) = a.contacts, b.contacts
        assert ka.s_end == pytest.approx(kb.s_end, abs=1e-7)
        assert ka.sigma_s == pytest.approx(kb.sigma_s, rel=1e-4)  # profiled, as stated
    unprofiled = run._solve(
        kidney, rd, Noise(0.004, 0.0005, "default"), object_free=False, method="search",
        calibrated=False, starts=1, seed=0, priors=PRIOR, sigmas=False,
    )  # fmt: skip
    assert any(
        u.contacts[0].sigma_s != pytest.approx(b.contacts[0].sigma_s, rel=1e-2)
        for u, b in zip(unprofiled.candidates, stated.candidates, strict=True)
    )  # (so the refit is what gives the sigmas above)
