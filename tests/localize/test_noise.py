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
    variance_scale,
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


def test_an_interpolated_reading_has_the_variance_the_readings_say() -> None:
    """Monte Carlo: white noise sampled at 100 Hz, interpolated at instants a fraction w
    between samples, has ((1 - w)^2 + w^2) times a sample's variance."""
    from tactloc.localize.readings import interpolation_variance

    rng = np.random.default_rng(5)
    ts = np.arange(2001) * 0.01
    w = rng.uniform(0, 1, 2000)
    t = ts[:-1] + 0.01 * w
    draws = rng.normal(0.0, 1.0, (200, ts.size))
    values = np.array([np.interp(t, ts, d) for d in draws])
    q = interpolation_variance(t, ts)
    np.testing.assert_allclose(q, (1 - w) ** 2 + w**2, rtol=1e-9)
    # the pooled variance of the interpolated values, binned by their predicted factor
    for lo, hi in ((0.5, 0.6), (0.6, 0.8), (0.8, 1.0)):
        sel = (q >= lo) & (q < hi)
        assert np.var(values[:, sel]) / np.mean(q[sel]) == pytest.approx(1.0, abs=0.03)
    assert np.all(interpolation_variance(ts, ts) == 1.0)  # at the samples
    assert interpolation_variance(np.array([-1.0, 30.0]), ts).tolist() == [1.0, 1.0]


def test_chi2_is_calibrated_when_the_instants_fall_between_samples(kidney: Profile) -> None:
    """Readings taken midway between the contact samples (``at``): the truth's chi2 is about
    its degrees of freedom (without the interpolation's variance it was half of them, and
    the acceptance test let rivals through)."""
    from tactloc.kinematics.rolling import PiecewiseLinear
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import localize_readings
    from tactloc.simulate import FingerMotion, Scenario, simulate

    noise = Noise(0.004, 0.0005, "log")
    ratios = []
    for seed in range(6):
        sc = Scenario(
            fingers=(FingerMotion(0.005, 0.1 + 0.1 * seed, PiecewiseLinear.constant(2.0)),),
            duration=3.0,
            contact_rate=100.0,
            angle_rate=100.0,
            noise_u=noise.u,
            noise_angle=noise.angle,
            seed=seed,
        )
        log = simulate(sc, kidney).log
        tu = (log.fingers[0].u.t_ns - log.t_ref_ns) / 1e9
        ta = (log.fingers[0].angle.t_ns - log.t_ref_ns) / 1e9
        mid = 0.5 * (tu[1:] + tu[:-1])
        at = mid[(mid > max(tu[0], ta[0])) & (mid < min(tu[-1], ta[-1]))]
        rd = readings_at(log, list(at))
        assert rd.u_variance is not None
        np.testing.assert_allclose(rd.u_variance, 0.5, atol=1e-6)
        loc = localize_readings(kidney, rd, noise, max_candidates=None)
        best = min(loc.candidates, key=lambda c: c.chi2)
        ratios.append(best.chi2 / best.dof)
    # chi2 / dof of ~300 readings scatters by ~0.08 per log; six pooled by ~0.035
    assert float(np.mean(ratios)) == pytest.approx(1.0, abs=0.12)


def test_the_interpolation_variance_is_that_of_a_two_sample_blend() -> None:
    """Against a reading-by-reading reference: at a fraction w between the samples either
    side, (1 - w)^2 + w^2 of a sample's variance; 1 at a sample, outside the samples and
    between two samples of one instant."""
    from tactloc.localize.readings import interpolation_variance

    def reference(t: float, ts: np.ndarray) -> float:
        if ts.size < 2 or t <= ts[0] or t >= ts[-1]:
            return 1.0
        k = int(np.searchsorted(ts, t, "right"))
        a, b = ts[k - 1], ts[k]
        w = 0.0 if b <= a else (t - a) / (b - a)
        return (1.0 - w) ** 2 + w**2

    rng = np.random.default_rng(4)
    for _ in range(300):
        ts = np.sort(rng.uniform(0.0, 1.0, int(rng.integers(1, 12))))
        if ts.size > 2 and rng.random() < 0.3:
            ts[1] = ts[2]  # two samples of one instant
        t = np.r_[rng.uniform(-0.2, 1.2, int(rng.integers(1, 8))), ts]
        got = interpolation_variance(t, ts)
        want = np.array([reference(float(x), ts) for x in t])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)


def test_variance_scale_bounds_every_readings_variance_growth() -> None:
    """chi2 under a larger noise is at least chi2 / variance_scale at any parameters:
    every reading's variance (floors, interpolation factors and curvatures included)
    grows by at most that factor, and by that factor where one stream dominates."""
    rng = np.random.default_rng(4)
    kappa = rng.normal(0.0, 60.0, 2000)
    factors = (rng.uniform(0.5, 1.0, 2000), rng.uniform(0.5, 1.0, 2000))
    for a, b in [
        (Noise(0.004, 0.0005), Noise(0.012, 0.0005)),
        (Noise(0.004, 0.0005), Noise(0.005, 0.004)),
        (Noise(0.0, 0.0), Noise(0.004, 0.0005)),
        (Noise(0.004, 0.0005), Noise(0.002, 0.0001)),  # smaller: at least 1
    ]:
        scale = variance_scale(a, b)
        assert scale >= 1.0
        ratio = reading_variance(b, 0.006, kappa, factors) / reading_variance(
            a, 0.006, kappa, factors
        )
        assert np.all(ratio <= scale * (1.0 + 1e-12))
    assert variance_scale(Noise(0.004, 0.0), Noise(0.012, 0.0)) == pytest.approx(9.0)
