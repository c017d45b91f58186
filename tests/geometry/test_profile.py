"""The arc-length profile against closed forms and independent quadrature."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import ellipe

from tactloc.geometry.curves import ellipse_curve, limacon_curve, polar_curve, spline_curve
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tests.conftest import shape_paths

KIDNEY = [[0.05, 0.0], [0.04, 0.03], [0.0, 0.04], [-0.035, 0.03],
          [-0.05, 0.0], [-0.03, -0.03], [0.0, -0.012], [0.03, -0.035]]  # fmt: skip


@pytest.mark.parametrize(
    ("a", "b", "rotation"), [(0.05, 0.03, 0.0), (0.02, 0.045, 0.7), (0.1, 0.01, -2.0)]
)
def test_ellipse_perimeter_matches_elliptic_integral(a: float, b: float, rotation: float) -> None:
    prof = Profile(ellipse_curve(a, b, (0.01, -0.02), rotation))
    big, small = max(a, b), min(a, b)
    exact = 4 * big * ellipe(1 - (small / big) ** 2)
    assert prof.perimeter == pytest.approx(exact, rel=1e-9)


def test_ellipse_curvature_matches_formula() -> None:
    a, b = 0.05, 0.03
    prof = Profile(ellipse_curve(a, b))
    s = np.linspace(-0.3, 0.6, 101)
    t = prof.parameter(s)
    exact = a * b / (a**2 * np.sin(t) ** 2 + b**2 * np.cos(t) ** 2) ** 1.5
    np.testing.assert_allclose(prof.curvature(s), exact, rtol=1e-12)
    # and the parameter really is the one at that arc length (independent quadrature)
    speed = lambda u: math.hypot(a * math.sin(u), b * math.cos(u))  # noqa: E731
    for si, ti in zip(s[::10], t[::10]):
        turns = math.floor(si / prof.perimeter)
        length = quad(speed, 0, ti, epsabs=1e-14, limit=200)[0] + turns * prof.perimeter
        assert length == pytest.approx(si, abs=1e-11)


def test_limacon_curvature_matches_formula() -> None:
    a, b = 0.015, 0.025
    prof = Profile(limacon_curve(a, b))
    s = np.linspace(0, prof.perimeter, 57)
    phi = prof.parameter(s)
    r, r1, r2 = b + a * np.cos(phi), -a * np.sin(phi), -a * np.cos(phi)
    exact = (r**2 + 2 * r1**2 - r * r2) / (r**2 + r1**2) ** 1.5
    np.testing.assert_allclose(prof.curvature(s), exact, rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("path", shape_paths(), ids=lambda p: p.stem)
def test_total_turning_of_every_bundled_shape_is_two_pi(path: object) -> None:
    prof = Profile(load_shape(path).curve)  # type: ignore[arg-type]
    assert prof.total_turning == pytest.approx(2 * math.pi, abs=1e-12)
    # independently: integrate kappa over the perimeter
    # (64 pieces: spline knots make kappa' jump, which quad resolves piece by piece; the
    # joints of lines and arcs, where kappa itself jumps, are piece ends too)
    from tactloc.geometry.features import curvature_jumps

    jumps = [j[0] for j in curvature_jumps(prof)]
    edges = np.unique(np.r_[np.linspace(0, prof.perimeter, 65), jumps])
    edges = edges[np.r_[True, np.diff(edges) > 1e-6 * prof.perimeter]]
    integral = sum(
        quad(lambda x: float(prof.curvature([x])[0]), lo, hi, epsabs=1e-13, limit=400)[0]
        for lo, hi in zip(edges[:-1], edges[1:])
    )
    assert integral == pytest.approx(2 * math.pi, abs=1e-8)
    assert float(prof.total_curvature(0.0, prof.perimeter)) == pytest.approx(2 * math.pi, abs=1e-12)


def test_total_curvature_matches_quadrature_of_kappa() -> None:
    """Independent reference in the spline's own parameter, piece by piece between knots:
    s(t) = int |alpha'| dt and Phi = int (alpha' x alpha'') / |alpha'|^2 dt."""
    curve = spline_curve(KIDNEY)
    prof = Profile(curve)
    knots = np.r_[curve.breakpoints, curve.period]

    def integrate(func: object, t0: float, t1: float) -> float:
        turns = np.arange(math.floor(t0 / curve.period) - 1, math.ceil(t1 / curve.period) + 1)
        cuts = (knots[None, :] + curve.period * turns[:, None]).ravel()
        edges = np.unique(np.clip(np.r_[t0, t1, cuts], t0, t1))
        return sum(
            quad(func, lo, hi, epsabs=1e-14, limit=200)[0]  # type: ignore[arg-type]
            for lo, hi in zip(edges[:-1], edges[1:])
        )

    def speed(t: float) -> float:
        d = curve.derivatives([t], 1)[1, 0]
        return math.hypot(d[0], d[1])

    def turning(t: float) -> float:
        d = curve.derivatives([t], 2)
        return (d[1, 0, 0] * d[2, 0, 1] - d[1, 0, 1] * d[2, 0, 0]) / (d[1, 0] @ d[1, 0])

    for ta, tb in [(0.01, 0.05), (0.1, 0.25), (0.27, 0.33), (0.05, 0.05 + 2.6 * curve.period)]:
        sa, sb = integrate(speed, 0.0, ta), integrate(speed, 0.0, tb)
        ref = integrate(turning, ta, tb)
        assert float(prof.total_curvature(sa, sb)) == pytest.approx(ref, abs=1e-9)


def test_total_curvature_wraps_rolls_back_and_counts_turns() -> None:
    prof = Profile(spline_curve(KIDNEY))
    p = prof.perimeter
    a = np.array([0.01, 0.2, 0.29, 0.1])
    b = np.array([0.07, 0.25, 0.33, 0.1 + 2.5 * p])
    phi = prof.total_curvature(a, b)
    np.testing.assert_allclose(prof.total_curvature(b, a), -phi, atol=1e-15)
    # wrapping past s = 0 equals the sum of the two pieces
    assert phi[2] == pytest.approx(
        float(prof.total_curvature(0.29, p) + prof.total_curvature(0.0, 0.33 - p)), abs=1e-12
    )
    # 2.5 turns: two full turns plus the half
    assert phi[3] == pytest.approx(
        4 * math.pi + float(prof.total_curvature(0.1, 0.1 + 0.5 * p)), abs=1e-11
    )
    # shifting both ends by a perimeter changes nothing
    np.testing.assert_allclose(prof.total_curvature(a + p, b + p), phi, atol=1e-11)
    np.testing.assert_allclose(prof.total_curvature(a - 3 * p, b - 3 * p), phi, atol=1e-11)


def test_window_function_and_its_derivative() -> None:
    prof = Profile(polar_curve("4.5/(1 + 0.2*cos(4*phi))", 0.01))
    s = np.linspace(0, prof.perimeter, 23)
    length = 0.07
    np.testing.assert_allclose(prof.window(s, length), prof.total_curvature(s, s + length))
    h = 1e-6
    fd = (prof.window(s + h, length) - prof.window(s - h, length)) / (2 * h)
    np.testing.assert_allclose(prof.window_derivative(s, length), fd, rtol=1e-6, atol=1e-6)


def test_grid_matches_exact_evaluation_and_resolution_converges() -> None:
    curve = spline_curve(KIDNEY)
    coarse, fine = Profile(curve, 2048), Profile(curve, 65536)
    assert coarse.perimeter == pytest.approx(fine.perimeter, rel=1e-9)
    s = np.linspace(0, coarse.perimeter, 101)
    np.testing.assert_allclose(coarse.tangent_angle(s), fine.tangent_angle(s), atol=1e-9)
    np.testing.assert_allclose(coarse.psi, coarse.tangent_angle(coarse.s), atol=0)
    assert coarse.s[1] == pytest.approx(coarse.perimeter / 2048)


def test_resolution_below_minimum_is_refused() -> None:
    with pytest.raises(ValueError, match="`resolution` must be at least 64, not 10"):
        Profile(ellipse_curve(1.0, 2.0), 10)


def _exact_at(prof: Profile, s: float) -> tuple[float, float, np.ndarray]:
    """psi (mod 2 pi), kappa and the point at arc length s, by quadrature and root finding
    on the curve itself: independent of the profile's maps."""
    from scipy.optimize import brentq

    curve = prof.curve

    def speed(t: float) -> float:
        return float(np.hypot(*curve.derivatives(np.array([t]), 1)[1][0]))

    breaks = np.r_[np.asarray(curve.breakpoints, dtype=float), curve.period]

    def s_of(t: float) -> float:
        # piece by piece: the speed's higher derivatives jump at the breakpoints
        ends = np.r_[breaks[breaks < t], t]
        return sum(
            quad(speed, a, b, epsabs=1e-15, epsrel=1e-13)[0] for a, b in zip(ends[:-1], ends[1:])
        )

    guess = float(prof.parameter(s)[0])
    span = curve.period / 50
    t = brentq(lambda u: s_of(u) - s, max(guess - span, 0.0), min(guess + span, curve.period),
               xtol=1e-15, rtol=1e-15)  # fmt: skip
    d = curve.derivatives(np.array([t]), 2)
    d1, d2 = d[1][0], d[2][0]
    kappa = (d1[0] * d2[1] - d1[1] * d2[0]) / np.hypot(*d1) ** 3
    return float(np.arctan2(d1[1], d1[0])), float(kappa), d[0][0]


@pytest.mark.parametrize("path", shape_paths(), ids=lambda p: p.stem)
def test_fast_evaluation_is_exact_against_quadrature(path: object) -> None:
    """psi to 1e-10 rad at any arc length (the issue's pin), kappa and points alike, on
    every bundled shape: the piecewise quintic is used, not the curve (psi_error)."""
    from tactloc.geometry.profile import PSI_TOLERANCE

    prof = Profile(load_shape(path).curve)
    assert prof.psi_error <= PSI_TOLERANCE
    rng = np.random.default_rng(3)
    scale = float(np.max(np.abs(prof.kappa)))
    for s in rng.uniform(0.0, prof.perimeter, 6):
        psi, kappa, point = _exact_at(prof, float(s))
        ev = prof.evaluate(np.array([s, s + prof.perimeter]))
        assert abs((ev.psi[0] - psi + math.pi) % (2 * math.pi) - math.pi) < 1e-10
        assert ev.psi[1] - ev.psi[0] == pytest.approx(2 * math.pi, abs=1e-12)
        assert abs(ev.kappa[0] - kappa) < 1e-8 * scale
        np.testing.assert_allclose(ev.point[0], point, atol=1e-12)


def test_fast_evaluation_follows_the_curve_across_its_breakpoints() -> None:
    """A spline's kappa' jumps at its knots: each interval takes its own side's values."""
    prof = Profile(spline_curve(np.array(KIDNEY)))
    knots = prof.curve.breakpoints[1:]
    s_knots = np.interp(knots, prof._node_t, prof._node_s)
    near = np.concatenate([s_knots - 1e-7, s_knots + 1e-7, s_knots + 3e-6])
    fast, slow = prof.evaluate(near), prof.evaluate_curve(near)
    np.testing.assert_allclose(fast.psi, slow.psi, atol=1e-12)
    np.testing.assert_allclose(fast.kappa, slow.kappa, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fast.dkappa, slow.dkappa, rtol=1e-6, atol=1e-6)


def test_a_coarse_profile_evaluates_through_the_curve() -> None:
    """Where the quintic cannot reach PSI_TOLERANCE (64 samples of the kidney), the curve's
    own derivatives are used: evaluation stays exact."""
    from tactloc.geometry.profile import PSI_TOLERANCE

    prof = Profile(spline_curve(np.array(KIDNEY)), 64)
    assert prof.psi_error > PSI_TOLERANCE
    s = np.linspace(0.0, prof.perimeter, 37)
    np.testing.assert_array_equal(prof.evaluate(s).psi, prof.evaluate_curve(s).psi)
