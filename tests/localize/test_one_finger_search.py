"""The all-segment search is complete against an independent brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.geometry.curves import ellipse_curve, limacon_curve, polar_curve, spline_curve
from tactloc.geometry.features import self_intersection
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.localize.one_finger import grid_window, search_segments
from tests.conftest import SHAPES, shape_paths
from tests.localize.reference import brute_force_segments

#: reported roots must satisfy phi_L(s) = theta to this (rad)
EXACT = 1e-9


def random_profile(rng: np.random.Generator) -> Profile:
    kind = rng.integers(0, 5)
    if kind == 0:
        a, b = rng.uniform(0.02, 0.06, 2)
        return Profile(ellipse_curve(a, b, (0.0, 0.0), rng.uniform(0, 3)), 8192)
    if kind == 1:
        a = rng.uniform(0.005, 0.02)
        return Profile(limacon_curve(a, a * rng.uniform(1.2, 3.0)), 8192)
    if kind == 2:
        k = int(rng.integers(2, 6))
        return Profile(polar_curve(f"3 + {rng.uniform(0.1, 0.6):.3f}*cos({k}*phi)", 0.01), 8192)
    while True:  # convex-ish (3) or wobbly (4) star-shaped splines
        n = int(rng.integers(6, 12))
        ang = np.sort(rng.uniform(0, 2 * math.pi, n))
        if np.min(np.diff(np.r_[ang, ang[0] + 2 * math.pi])) < 0.2:
            continue
        wob = 0.05 if kind == 3 else 0.35
        rad = 0.03 * (1 + wob * rng.uniform(-1, 1, n))
        prof = Profile(spline_curve(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])), 8192)
        if self_intersection(prof) is None and abs(prof.total_turning - 2 * math.pi) < 1e-6:
            return prof


def check_complete(prof: Profile, length: float, theta: float) -> None:
    found = search_segments(prof, length, theta)
    ref = brute_force_segments(prof, length, theta)
    p = prof.perimeter
    got = found.starts
    for r in ref:
        d = np.abs(np.angle(np.exp(2j * math.pi * (got - r) / p))) * p / (2 * math.pi)
        # a root is located only as well as its conditioning allows: where phi_L is nearly
        # flat (near-tangent roots, exempt as the issue says) 1e-12 rad moves s by 1e-12/|phi_L'|
        slope = abs(float(prof.window_derivative([r], length)[0]))
        tol = 1e-9 * p + 1e-12 / max(slope, 1e-300)
        assert got.size, f"no start found; the reference has {r}"
        assert d.min() < tol, f"reference root {r} not found (L={length}, theta={theta})"
    if got.size:
        err = np.abs(prof.window(got, length) - theta)
        assert err.max() < EXACT, "a reported start is not an exact solution"
        assert np.all((got >= 0) & (got < p))


@pytest.mark.parametrize("seed", range(40))
def test_complete_on_random_shapes_lengths_and_angles(seed: int) -> None:
    rng = np.random.default_rng(seed)
    prof = random_profile(rng)
    p = prof.perimeter
    for _ in range(3):
        length = float(rng.choice([-1, 1]) * rng.uniform(0.01, 1.6) * p)
        s_true = rng.uniform(0, p)
        theta = float(prof.window([s_true], length)[0])
        check_complete(prof, length, theta)
        found = search_segments(prof, length, theta).starts
        assert (
            np.min(np.abs(np.angle(np.exp(2j * math.pi * (found - s_true) / p))))
            * p
            / (2 * math.pi)
            < 1e-9 * p
        )
    # an arbitrary theta, possibly with no solution at all
    check_complete(prof, float(rng.uniform(0.05, 0.6) * p), float(rng.uniform(-1, 8)))


@pytest.mark.parametrize("path", shape_paths(), ids=lambda p: p.stem)
def test_complete_on_every_bundled_shape(path: object) -> None:
    prof = Profile(load_shape(path).curve)  # type: ignore[arg-type]
    p = prof.perimeter
    for frac, s0 in [(0.08, 0.1), (0.3, 0.25), (0.55, 0.6), (1.3, 0.9), (-0.2, 0.4)]:
        length = frac * p
        theta = float(prof.window([s0 * p], length)[0])
        check_complete(prof, length, theta)


def test_rolling_back_mirrors_rolling_forward() -> None:
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    fwd = search_segments(prof, 0.05, 1.1)
    back = search_segments(prof, -0.05, -1.1)
    # the segment [s, s + L] forward is [s', s'] with s' = s + L read backwards
    np.testing.assert_allclose(np.sort(prof.wrap(fwd.starts + 0.05)), back.starts, atol=1e-10)


def test_theta_above_two_pi_and_wrapping() -> None:
    prof = Profile(load_shape(SHAPES / "clover.yaml").curve)
    p = prof.perimeter
    length = 1.4 * p
    theta = float(prof.window([0.95 * p], length)[0])
    assert theta > 2 * math.pi
    found = search_segments(prof, length, theta)
    assert np.min(np.abs(found.starts - 0.95 * p)) < 1e-9 * p
    assert found.starts.size % 4 == 0  # four-fold symmetry


def test_ellipse_solutions_come_in_point_symmetric_twins() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03))
    theta = float(prof.window([0.03], 0.04)[0])
    found = search_segments(prof, 0.04, theta).starts
    assert found.size == 4  # twins by point symmetry and by mirror symmetry
    np.testing.assert_allclose(np.sort(prof.wrap(found + prof.perimeter / 2)), found, atol=1e-9)


def test_circle_gives_a_continuum() -> None:
    prof = Profile(ellipse_curve(0.03, 0.03), 4096)
    length = 0.02
    found = search_segments(prof, length, length / 0.03)
    assert found.starts.size == 0
    assert found.intervals.shape == (1, 2)
    assert found.intervals[0, 1] - found.intervals[0, 0] == pytest.approx(prof.perimeter)


def test_no_solution_gives_an_empty_set() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03))
    found = search_segments(prof, 0.02, 3.0)  # far more turning than any 2 cm arc has
    assert found.starts.size == 0
    assert found.intervals.size == 0


def test_grid_window_matches_exact_window() -> None:
    prof = Profile(load_shape(SHAPES / "nurbs-lobe.yaml").curve)
    for length in (0.013, -0.07, 0.3, 1.7 * prof.perimeter):
        np.testing.assert_allclose(
            grid_window(prof, length), prof.window(prof.s, length), atol=1e-6
        )
