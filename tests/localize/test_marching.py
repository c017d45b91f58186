"""The paper's marching algorithm: same set as the search, the paper's bounds, its convergence rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.features import inflections, vertices
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.localize.marching import march, march_segments, march_stationary
from tactloc.localize.one_finger import search_segments
from tests.conftest import SHAPES, shape_paths
from tests.localize.test_one_finger_search import random_profile


def same_set(a: np.ndarray, b: np.ndarray, p: float) -> bool:
    return a.size == b.size and bool(np.allclose(np.sort(a), np.sort(b), atol=1e-9 * p))


@pytest.mark.parametrize("seed", range(25))
def test_marching_finds_the_same_set_as_the_search(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    prof = random_profile(rng)
    p = prof.perimeter
    for _ in range(3):
        length = float(rng.choice([-1, 1]) * rng.uniform(0.02, 1.4) * p)
        theta = float(prof.window([rng.uniform(0, p)], length)[0])
        fast = search_segments(prof, length, theta)
        slow = march_segments(prof, length, theta)
        keep = ~fast.tangent  # touching roots are exempt (either method may report them)
        assert same_set(fast.starts[keep], slow.starts[~slow.tangent], p), (length, theta)


@pytest.mark.parametrize("path", shape_paths(), ids=lambda p: p.stem)
def test_increment_bounds_of_the_paper(path: object) -> None:
    prof = Profile(load_shape(path).curve, 8192)  # type: ignore[arg-type]
    n = prof.resolution
    convex = inflections(prof).size == 0
    for frac, s0 in [(0.08, 0.1), (0.3, 0.25), (0.55, 0.6), (0.9, 0.3)]:
        length = frac * prof.perimeter
        theta = float(prof.window([s0 * prof.perimeter], length)[0])
        steps = march_segments(prof, length, theta).steps
        m = math.ceil(length / prof.h)
        if convex:
            assert steps <= 2 * n + m
        else:
            assert steps <= 5 * n


@pytest.mark.parametrize(("s_true", "case"), [(0.02, 2), (0.10, 1)])
def test_local_convergence_rate_is_the_curvature_ratio(s_true: float, case: int) -> None:
    """Ellipse, marching from s = 0: Case 1 converges at kappa(a)/kappa(b), Case 2 at its inverse."""
    prof = Profile(ellipse_curve(0.05, 0.03), 4096)
    length = 0.05
    theta = float(prof.window([s_true], length)[0])
    phi0 = float(prof.window([0.0], length)[0])
    assert (phi0 < theta) == (case == 1)
    roots, stats = march(
        prof,
        np.asarray(prof.kappa),
        np.asarray(prof.psi),
        2 * math.pi,
        np.empty(0),
        length,
        theta,
        shortcut=False,
        trace=True,
    )
    a = float(roots[np.argmin(np.abs(roots - s_true))])
    assert a == pytest.approx(s_true, abs=1e-9)
    trace = np.array(stats.trace)
    gaps = a - trace[(trace < a) & (trace > a - 0.5 * prof.perimeter)]
    gaps = gaps[gaps > 1e-6]  # far from the root against interpolation error
    ratios = gaps[1:] / gaps[:-1]
    ka, kb = prof.curvature([a, a + length])
    expected = ka / kb if case == 1 else kb / ka
    assert expected < 1
    assert ratios[-1] == pytest.approx(expected, rel=2e-3)


def test_stationary_points_of_the_window_function() -> None:
    prof = Profile(load_shape("shapes/kidney.yaml").curve)
    length = 0.04
    pts, stats = march_stationary(prof, length)
    dense = np.linspace(0, prof.perimeter, 100_000, endpoint=False)
    d = prof.window_derivative(dense, length)
    changes = np.count_nonzero(np.signbit(d) != np.signbit(np.roll(d, -1)))
    assert pts.size == changes
    np.testing.assert_allclose(prof.window_derivative(pts, length), 0, atol=1e-6)
    assert stats.increments <= 5 * prof.resolution


def test_general_integral_over_length_l_segments() -> None:
    """The paper's generalization: the integral of f = kappa' over [s, s + L] equals C."""
    prof = Profile(load_shape("shapes/clover.yaml").curve)
    length, c = 0.03, 25.0
    roots, _ = march(
        prof, np.asarray(prof.dkappa), np.asarray(prof.kappa), 0.0, vertices(prof), length, c
    )
    dense = np.linspace(0, prof.perimeter, 100_000, endpoint=False)
    k = prof.curvature(np.r_[dense, dense + length])
    g = k[dense.size :] - k[: dense.size] - c
    changes = np.count_nonzero(np.signbit(g) != np.signbit(np.roll(g, -1)))
    assert roots.size == changes
    k2 = prof.curvature(np.r_[roots, roots + length])
    np.testing.assert_allclose(k2[roots.size :] - k2[: roots.size], c, atol=1e-4)


@pytest.mark.parametrize("frac", [0.02, 0.1, 0.3, 0.55, 0.9, -0.3])
def test_marching_reports_the_continua_of_straight_edges(frac: float) -> None:
    """On the plate, segments lying on straight edges (or spanning whole fillets between
    edges) form continua: the march crosses them cell by cell and reports the same
    intervals as the search (ends within two grid cells), and no point roots beside them."""
    prof = Profile(load_shape(SHAPES / "rounded-rectangle.yaml").curve, 8192)
    p, h = prof.perimeter, prof.h
    length = frac * p
    theta = float(prof.window([0.6 * p if frac > 0.5 else 0.25 * p], length)[0])
    fast, slow = search_segments(prof, length, theta), march_segments(prof, length, theta)
    assert slow.intervals.shape[0] == fast.intervals.shape[0] > 0
    for a, b in fast.intervals:
        d = np.abs((slow.intervals[:, 0] - a + p / 2) % p - p / 2)
        k = int(np.argmin(d))
        assert d[k] <= 2 * h
        assert (slow.intervals[k, 1] - slow.intervals[k, 0]) == pytest.approx(b - a, abs=2 * h)
    assert slow.starts.size == 0
