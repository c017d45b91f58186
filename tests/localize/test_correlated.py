"""Correlated noise (issue 15, item 4): the covariance follows the residuals' correlation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.fit import MAX_CORRELATION_TIME, noise_correlation
from tactloc.localize.noise import FingerPrior, Noise
from tactloc.localize.readings import readings_at
from tactloc.localize.run import localize_readings
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate
from tests.conftest import SHAPES
from tests.localize.truth import arc_distance, true_s


def _ar1(rho: float, n: int, rng: np.random.Generator) -> np.ndarray:
    e = np.empty(n)
    e[0] = rng.normal()
    for k in range(1, n):  # reference code: the recursion itself
        e[k] = rho * e[k - 1] + math.sqrt(1 - rho * rho) * rng.normal()
    return e


def test_white_noise_is_not_inflated_and_ar1_noise_is() -> None:
    rng = np.random.default_rng(0)
    assert noise_correlation(rng.normal(size=300), 0.01) == (0.0, 1.0)
    rho, f = noise_correlation(_ar1(0.6, 3000, rng), 0.01)
    assert rho == pytest.approx(0.6, abs=0.05)
    assert f == pytest.approx((1 + rho) / (1 - rho))


def test_a_smooth_misfit_is_not_taken_for_noise() -> None:
    t = np.linspace(0, 3, 300)
    rho, f = noise_correlation(5 * np.sin(2 * t) + np.random.default_rng(1).normal(size=300), 0.01)
    assert rho > 0.9
    assert f == 1.0  # left to the chi2 test


def test_the_correlation_time_taken_is_bounded() -> None:
    rng = np.random.default_rng(2)
    cap = math.exp(-0.01 / MAX_CORRELATION_TIME)
    rho, f = noise_correlation(_ar1(0.97, 20000, rng), 0.01)  # 0.33 s: beyond the bound
    assert rho > cap
    assert f == 1.0  # not absorbed as noise: a misfit that slow is for the chi2 test
    rho, f = noise_correlation(_ar1(0.75, 20000, rng), 0.01)  # 35 ms: within it
    assert f == pytest.approx((1 + rho) / (1 - rho))


@pytest.mark.slow
def test_uncertainty_is_honest_with_ar1_noise() -> None:
    """AR(1) noise of 20 ms at 100 Hz: RMS(err / sigma_s) within [0.7, 1.4] over 40 logs."""
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    p = prof.perimeter
    z, taus = [], []
    for seed in range(40):
        sc = Scenario(
            fingers=(FingerMotion(0.006, 0.0075 * seed, PiecewiseLinear.constant(2.0)),),
            duration=3.0,
            noise_u=0.004,
            noise_angle=0.0005,
            seed=seed,
            errors=SensorErrors(correlation_time=0.02),
        )
        log = simulate(sc, prof).log
        rd = readings_at(log)
        loc = localize_readings(
            prof, rd, Noise(0.004, 0.0005), max_candidates=None, priors=(FingerPrior(0.03),)
        )
        truth = true_s(log, 0, rd.t_ref_ns, loc.t_end, p)
        best = min(loc.candidates, key=lambda c: arc_distance(c.contacts[0].s_end, truth, p))
        z.append(arc_distance(best.contacts[0].s_end, truth, p) / best.contacts[0].sigma_s)
        taus.append(best.noise_correlation_time)
    rms = math.sqrt(float(np.mean(np.square(z))))
    assert 0.7 <= rms <= 1.4, rms
    assert float(np.median(taus)) == pytest.approx(0.02, rel=0.25)  # the correlation time is found
