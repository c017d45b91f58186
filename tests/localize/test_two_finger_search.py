"""Two-finger pair search: complete against a dense 2-D brute-force reference."""

from __future__ import annotations

import numpy as np
import pytest

from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.localize.two_finger import PairProblem, monotone_pieces, search_pairs
from tests.conftest import SHAPES
from tests.localize.reference2 import brute_force_pairs
from tests.localize.test_one_finger_search import random_profile


def problem_from_truth(prof: Profile, s0: float, g0: float, lengths0, lengths1) -> PairProblem:  # type: ignore[no-untyped-def]
    d = tuple(
        float(prof.window([s0], lengths0[k])[0] - prof.window([g0], lengths1[k])[0])
        for k in range(2)
    )
    return PairProblem(tuple(lengths0), tuple(lengths1), d)  # type: ignore[arg-type]


def check(
    prof: Profile, problem: PairProblem, truth: tuple[float, float] | None = None
) -> np.ndarray:
    p = prof.perimeter
    got = search_pairs(prof, problem)
    pairs = np.column_stack([got.s, got.sigma])
    ref = brute_force_pairs(prof, problem.lengths0, problem.lengths1, problem.deltas)
    for x in ref:
        d = np.abs((pairs - x + p / 2) % p - p / 2)
        assert pairs.size, f"nothing found; the reference has {x}"
        assert np.any(np.all(d < 1e-8 * max(1, p), axis=1)), f"missing {x}"
    if pairs.size:
        r = problem.residuals(prof, got.s, got.sigma)
        assert np.max(np.abs(r)) < 1e-9
    if truth is not None:
        d = np.abs((pairs - np.array(truth) + p / 2) % p - p / 2)
        assert np.any(np.all(d < 1e-9, axis=1))
    return pairs


@pytest.mark.parametrize("seed", range(25))
def test_complete_on_random_shapes_and_motions(seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    prof = random_profile(rng)
    p = prof.perimeter
    s0, g0 = rng.uniform(0, p, 2)
    l1 = rng.uniform(0.02, 0.15) * p * rng.choice([-1, 1])
    m1 = rng.uniform(0.02, 0.15) * p * rng.choice([-1, 1])
    lengths0 = (l1, l1 * rng.uniform(1.5, 2.5))
    lengths1 = (m1, m1 * rng.uniform(1.5, 2.5))
    check(prof, problem_from_truth(prof, s0, g0, lengths0, lengths1), (s0, g0))


def test_ellipse_solutions_come_in_twins() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03))
    p = prof.perimeter
    pr = problem_from_truth(prof, 0.02, 0.15, (0.03, 0.06), (-0.02, -0.045))
    pairs = check(prof, pr, (0.02, 0.15))
    shifted = np.mod(pairs + p / 2, p)  # point symmetry moves both contacts by half the perimeter
    for x in shifted:
        assert np.any(np.all(np.abs((pairs - x + p / 2) % p - p / 2) < 1e-8, axis=1))


def test_non_convex_spline() -> None:
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    pr = problem_from_truth(prof, 0.03, 0.19, (0.02, 0.05), (-0.015, -0.04))
    pairs = check(prof, pr, (0.03, 0.19))
    assert len(pairs) > 1


def test_monotone_pieces_cover_the_circle() -> None:
    x = np.sin(np.linspace(0, 4 * np.pi, 400, endpoint=False))
    pieces = monotone_pieces(x)
    assert len(pieces) == 4
    assert pieces[-1][1] - pieces[0][0] == 400
    for a, b in pieces:
        seg = x[np.arange(a, b + 1) % 400]
        d = np.diff(seg)
        assert np.all(d >= 0) or np.all(d <= 0)


def well_posed(prof: Profile, pr: PairProblem, x: np.ndarray) -> bool:
    """False for a near-tangent intersection (exempt: either method may miss or split it)."""
    a = prof.window_derivative(x[:1], pr.lengths0[0])[0]
    b = prof.window_derivative(x[1:], pr.lengths1[0])[0]
    c = prof.window_derivative(x[:1], pr.lengths0[1])[0]
    d = prof.window_derivative(x[1:], pr.lengths1[1])[0]
    return abs(a * d - b * c) > 1e-2 * (abs(a * d) + abs(b * c))


def same_pairs(prof: Profile, pr: PairProblem, a: np.ndarray, b: np.ndarray) -> bool:
    p = prof.perimeter
    for x, other in ((x, b) for x in a):
        if well_posed(prof, pr, x) and not np.any(
            np.all(np.abs((other - x + p / 2) % p - p / 2) < 1e-9, axis=1)
        ):
            return False
    for x in b:
        if well_posed(prof, pr, x) and not np.any(
            np.all(np.abs((a - x + p / 2) % p - p / 2) < 1e-9, axis=1)
        ):
            return False
    return True


@pytest.mark.parametrize("seed", range(12))
def test_global_algorithm_gives_the_same_set(seed: int) -> None:
    from tactloc.localize.two_finger import global_pairs

    rng = np.random.default_rng(900 + seed)
    prof = random_profile(rng)
    p = prof.perimeter
    s0, g0 = rng.uniform(0, p, 2)
    l1 = rng.uniform(0.02, 0.15) * p * rng.choice([-1, 1])
    m1 = rng.uniform(0.02, 0.15) * p * rng.choice([-1, 1])
    pr = problem_from_truth(prof, s0, g0, (l1, 2 * l1), (m1, 1.8 * m1))
    fast = search_pairs(prof, pr)
    paper = global_pairs(prof, pr)
    fast_set = np.column_stack([fast.s, fast.sigma])
    paper_set = np.column_stack([paper.s, paper.sigma])
    assert same_pairs(prof, pr, fast_set, paper_set)


@pytest.mark.parametrize("seed", range(4))
def test_points_along_the_branches_lie_on_them_within_the_band(seed: int) -> None:
    """``along``: points ``spacing`` apart in s on the first equation's branches wherever
    the second is within the band; with noisy differences the true pair is near one."""
    rng = np.random.default_rng(900 + seed)
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    p = prof.perimeter
    s0, g0 = rng.uniform(0, p, 2)
    l1, m1 = 0.01 * rng.choice([-1, 1]), 0.01 * rng.choice([-1, 1])
    exact = problem_from_truth(prof, s0, g0, (l1, 2 * l1), (m1, 2 * m1))
    noisy = PairProblem(exact.lengths0, exact.lengths1, tuple(d + 0.003 for d in exact.deltas))
    band, spacing = 0.02, 0.02 * p
    got = search_pairs(prof, noisy, band, spacing)
    assert got.along.shape[0] > 0
    f1, f2 = noisy.residuals(prof, got.along[:, 0], got.along[:, 1])
    assert np.max(np.abs(f1)) < 1e-3  # on a branch (to the grid's interpolation)
    assert np.max(np.abs(f2)) < band + 1e-3
    # about `spacing` apart in s, on the grid
    steps = np.diff(np.unique(np.round(got.along[:, 0] / prof.h).astype(int)))
    assert np.all(steps >= round(spacing / prof.h) - 1)
    # brute force: at each s of the subgrid, every sigma where F_1 changes sign on a fine
    # grid and |F_2| is well inside the band has an along point there
    every = round(spacing / prof.h)
    s_sub = np.arange(0, prof.resolution, every) * prof.h
    g = np.linspace(0.0, p, 4001)[:-1]
    ss, gg = np.meshgrid(s_sub, g, indexing="ij")
    r1 = noisy.residuals(prof, ss.ravel(), gg.ravel())[0].reshape(ss.shape)
    i, j = np.nonzero(np.signbit(r1) != np.signbit(np.roll(r1, -1, axis=1)))
    root = g[j] + (g[1] - g[0]) * r1[i, j] / (r1[i, j] - np.roll(r1, -1, axis=1)[i, j])
    f2_ref = noisy.residuals(prof, s_sub[i], root)[1]
    inner = np.abs(f2_ref) < band / 2
    assert np.any(inner)
    for a, b in zip(s_sub[i][inner], root[inner], strict=True):
        gap = np.abs((got.along - np.array([a, b]) + p / 2) % p - p / 2)
        assert np.any((gap[:, 0] < 1e-9) & (gap[:, 1] < 1e-3 * p)), (a, b)
    # none without a spacing; the narrower band's points are the wider's
    assert search_pairs(prof, noisy, band).along.shape[0] == 0
    fewer = search_pairs(prof, noisy, band, spacing, along_band=band / 2).along
    assert 0 < fewer.shape[0] <= got.along.shape[0]
