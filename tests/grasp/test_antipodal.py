"""Antipodal pairs: complete against a brute-force reference; quality measures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.grasp.antipodal import antipodal_pairs, chord_angles, grasp_quality
from tactloc.io.shape_file import load_shape
from tests.conftest import SHAPES, shape_paths
from tests.grasp.reference import brute_force_antipodal
from tests.localize.test_one_finger_search import random_profile


def same(prof: Profile, got: np.ndarray, ref: np.ndarray) -> None:
    p = prof.perimeter
    for x in ref:
        d = np.abs((got - x + p / 2) % p - p / 2)
        assert np.any(np.all(d < 1e-9 * p, axis=1)), f"missing {x}"
    assert len(got) == len(ref)


def _outside_families(prof: Profile, pairs: list, brute: np.ndarray) -> np.ndarray:  # type: ignore[type-arg]
    """The brute-force pairs that are not points of one of ``pairs``' families."""
    p = prof.perimeter
    ranges = [pp.s_range for pp in pairs if pp.s_range is not None]

    def inside(x: np.ndarray) -> bool:
        return any(
            all(
                any(min(r) - 1e-9 <= v % p <= max(r) + 1e-9 for r in rng)  # type: ignore[union-attr]
                for v in x
            )
            for rng in ranges
        )

    return np.array([x for x in brute if not inside(x)]).reshape(-1, 2)


@pytest.mark.parametrize("path", shape_paths(), ids=lambda p: p.stem)
def test_every_bundled_shape_matches_brute_force(path: object) -> None:
    """Isolated pairs against the grid-and-Newton reference; continua (parallel edges)
    against the brute-force family scan (each family is found from both its edges)."""
    from tactloc.grasp.antipodal import parallel_families
    from tests.grasp.reference import antipodal_residual, brute_force_continua, brute_force_families

    prof = Profile(load_shape(path).curve)  # type: ignore[arg-type]
    pairs = antipodal_pairs(prof)
    iso = [pp for pp in pairs if pp.s_range is None]
    got = np.array([pp.s for pp in iso]).reshape(-1, 2)
    brute = brute_force_antipodal(prof)
    same(prof, got, _outside_families(prof, pairs, brute))
    # parallel-edge families are the exact-opposite-tangent scan's (found from both their
    # edges; Newton stalls on them); every other continuum the brute force traces (dotted
    # lines of pairs: concentric arcs) is one family
    parallel = len(parallel_families(prof))
    assert 2 * parallel == len(brute_force_families(prof))
    assert len(pairs) - len(iso) == parallel + brute_force_continua(prof, brute)
    for pp in pairs:
        if pp.s_range is not None:  # both ends and the middle of a family are antipodal
            (a0, a1), (b0, b1) = pp.s_range
            for a, b in ((a0, b0), (a1, b1), pp.s):
                assert antipodal_residual(prof, a, b) < 1e-9
    for pp in iso:  # exact pairs: both chord angles vanish, so the margin is atan(mu)
        assert pp.quality.margin == pytest.approx(math.atan(0.5), abs=1e-7)
        assert pp.s[0] < pp.s[1]


@pytest.mark.parametrize("seed", range(8))
def test_random_splines_match_brute_force(seed: int) -> None:
    prof = random_profile(np.random.default_rng(3000 + seed))
    got = np.array([pp.s for pp in antipodal_pairs(prof)]).reshape(-1, 2)
    same(prof, got, brute_force_antipodal(prof))


def test_ellipse_has_exactly_two() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03, (0.01, 0.0), 0.4))
    pairs = antipodal_pairs(prof)
    assert len(pairs) == 2
    widths = sorted(pp.quality.width for pp in pairs)
    np.testing.assert_allclose(widths, [0.06, 0.10], rtol=1e-9)


def test_four_fold_symmetry_gives_a_multiple_of_four() -> None:
    prof = Profile(load_shape(SHAPES / "clover.yaml").curve)
    assert len(antipodal_pairs(prof)) % 4 == 0


def test_circle_is_one_continuum() -> None:
    prof = Profile(ellipse_curve(0.03, 0.03), 4096)
    pairs = antipodal_pairs(prof)
    assert len(pairs) == 1
    assert pairs[0].s_range is not None


def test_quality_measures() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03))
    p = prof.perimeter
    q = grasp_quality(prof, 0.0, p / 2, 0.5)  # across the major axis
    assert q.width == pytest.approx(0.10)
    ka = 0.05 / 0.03**2  # curvature at the end of the major axis: a / b^2
    assert q.stability == pytest.approx(2 / ka - 0.10, rel=1e-9)
    assert q.tolerance_s == pytest.approx(math.atan(0.5) / (abs(ka - 10) + 10), rel=1e-9)
    # move one contact: the margin drops by the chord's angle, to first order (kappa_a - 1/w) delta
    delta = 1e-4
    q2 = grasp_quality(prof, delta, p / 2, 0.5)
    ang_a, ang_b, _ = chord_angles(prof, np.array([delta]), np.array([p / 2]))
    assert q2.margin == pytest.approx(math.atan(0.5) - max(ang_a[0], ang_b[0]))
    assert max(ang_a[0], ang_b[0]) == pytest.approx(abs(ka - 10) * delta, rel=1e-3)
    # outside the friction cone: no force closure
    q3 = grasp_quality(prof, 0.02, p / 2, 0.1)
    assert q3.margin < 0
    assert q3.tolerance_s == 0.0


def test_parallel_edges_are_families_and_the_rest_matches_brute_force() -> None:
    """The plate (60 x 40 mm, 5 mm fillets): its two pairs of opposite edges are two
    families (each once, from either edge), at the ranges a brute-force scan of the
    grid finds (within two grid steps), planned to their middle; the isolated pairs
    (on the diagonal fillets) match the brute-force reference outside the families."""

    from pathlib import Path

    from tests.grasp.reference import brute_force_families

    plate = Path(__file__).resolve().parents[2] / "shapes" / "rounded-rectangle.yaml"
    prof = Profile(load_shape(plate).curve)
    p = prof.perimeter
    pairs = antipodal_pairs(prof)
    families = [pp for pp in pairs if pp.s_range is not None]
    ref = brute_force_families(prof)
    step = p / 3000
    # the reference finds each family from both of its edges
    assert len(families) == 2
    assert len(ref) == 4
    for pp in families:
        (a0, a1), (b0, b1) = pp.s_range  # type: ignore[misc]
        lo, hi = sorted((a0 % p, a1 % p))
        blo, bhi = sorted((b0 % p, b1 % p))
        match = [
            r
            for r in ref
            if abs(r[0] - lo) <= 2 * step
            and abs(r[1] - hi) <= 2 * step
            and abs(min(r[2:]) - blo) <= 2 * step
            and abs(max(r[2:]) - bhi) <= 2 * step
        ]
        assert match, (pp.s_range, ref)
        assert pp.s[0] == pytest.approx((0.5 * (a0 + a1)) % p, abs=1e-12)
        assert pp.quality.width in (pytest.approx(0.06), pytest.approx(0.04))
    iso = np.array([pp.s for pp in pairs if pp.s_range is None]).reshape(-1, 2)
    brute = brute_force_antipodal(prof)

    def in_family(x: np.ndarray) -> bool:
        return any(
            min(r) - 1e-9 <= v % p <= max(r) + 1e-9
            for pp in families
            for r in pp.s_range  # type: ignore[union-attr]
            for v in x
        )

    same(prof, iso, np.array([x for x in brute if not in_family(x)]).reshape(-1, 2))
    assert len(iso) == 2
