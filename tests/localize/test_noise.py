"""The noise model against Monte Carlo estimates on a real outline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.localize.noise import (
    DEFAULT_NOISE_ANGLE,
    DEFAULT_NOISE_U,
    Noise,
    pair_theta_sigma,
    reading_variance,
    resolve_noise,
    theta_sigma,
)
from tests.conftest import SHAPES

DRAWS = 40_000


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve, 4096)


def _theta_residuals(
    profile: Profile, noise: Noise, r: float, s0: float, s1: float, rng: np.random.Generator
) -> np.ndarray:
    """theta's error between two readings at contacts s0, s1, by drawing the sensor noise.

    The readings are formed as a logger would record them (u and angle with
    noise), and the residual is what the search compares: the measured turn
    angle + u minus the outline's tangent turning between the contacts the
    measured u implies (sigma = s + r u exact).
    """
    sigma = 0.7  # any: s = sigma - r u
    u = (sigma - np.array([s0, s1])) / r
    c = 0.3  # the angle offset: angle + u = psi(s) + C
    angle = profile.tangent_angle(np.array([s0, s1])) + c - u
    eu = rng.normal(0.0, noise.u, (DRAWS, 2))
    ea = rng.normal(0.0, noise.angle, (DRAWS, 2))
    um, am = u + eu, angle + ea
    y = am + um
    psi = profile.tangent_angle((sigma - r * um).ravel()).reshape(um.shape)
    res = (y - psi) - c
    return np.asarray(res[:, 1] - res[:, 0])


def test_reading_variance_matches_monte_carlo(kidney: Profile) -> None:
    rng = np.random.default_rng(1)
    noise = Noise(u=0.004, angle=0.0005)
    r = 0.006
    for s in np.linspace(0.0, kidney.perimeter, 7, endpoint=False):
        far = s + 0.3 * kidney.perimeter
        res = _theta_residuals(kidney, noise, r, float(s), float(far), rng)
        k = kidney.curvature(np.array([s, far]))
        predicted = float(np.sum(reading_variance(noise, r, k)))
        assert np.var(res) == pytest.approx(predicted, rel=0.05)


def test_theta_sigma_bounds_the_noise_and_is_reached_at_the_largest_curvature(
    kidney: Profile,
) -> None:
    rng = np.random.default_rng(2)
    noise = Noise(u=0.004, angle=0.0005)
    r = 0.006
    bound = theta_sigma(kidney, noise, r)
    kappa = kidney.curvature(kidney.s)
    sharp = float(kidney.s[np.argmax(np.abs(kappa))])
    # both readings where |kappa| is largest (a tiny roll): the bound is reached
    res = _theta_residuals(kidney, noise, r, sharp, sharp + 1e-6, rng)
    assert np.std(res) == pytest.approx(bound, rel=0.03)
    # the formula the code had before (1 + (r kappa)^2) falls short of it there
    kmax = float(np.max(np.abs(kappa)))
    old = math.sqrt(2 * noise.angle**2 + 2 * noise.u**2 * (1 + (r * kmax) ** 2))
    assert old < 0.9 * np.std(res)
    for s in np.linspace(0.0, kidney.perimeter, 9, endpoint=False):
        res = _theta_residuals(kidney, noise, r, float(s), float(s) + 0.05, rng)
        assert np.std(res) <= 1.03 * bound


def test_pair_theta_sigma_is_the_sum_of_two_fingers(kidney: Profile) -> None:
    noise = Noise(u=0.004, angle=0.0005)
    radii = (0.006, 0.005)
    one = [theta_sigma(kidney, noise, r) for r in radii]
    assert pair_theta_sigma(kidney, noise, radii) == pytest.approx(math.hypot(*one), rel=1e-12)


def test_resolve_noise_prefers_the_caller_then_the_log_then_the_defaults() -> None:
    assert resolve_noise(0.01, None, 0.002, 0.003) == Noise(0.01, 0.003, "options")
    assert resolve_noise(None, None, 0.002, 0.003) == Noise(0.002, 0.003, "log")
    assert resolve_noise(None, None, None, None) == Noise(
        DEFAULT_NOISE_U, DEFAULT_NOISE_ANGLE, "default"
    )


@pytest.mark.parametrize("bad", [-1.0, math.inf, math.nan])
def test_resolve_noise_refuses_bad_values(bad: float) -> None:
    with pytest.raises(ValueError, match=r"`noise_u` = .* must be a finite number >= 0"):
        resolve_noise(bad, None, None, None)
