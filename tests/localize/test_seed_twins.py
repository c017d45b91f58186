"""The two-finger search's seed twins (``free_object._basin_twins_dropped``): seeds a
millimetre apart on one slope of one basin are fitted once."""

from __future__ import annotations

import numpy as np
import pytest

import tactloc.localize.free_object as fo
from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.localize.noise import NO_PRIOR, Noise


@pytest.fixture
def landscape(monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    """Replace the pair chi2 by ``f(x)`` (x: (M, 2) contacts) for the test."""

    def use(f):  # type: ignore[no-untyped-def]
        def chi2(profile, readings, noise, x, calibrated, priors=None, eps=None):  # type: ignore[no-untyped-def]
            return f(np.asarray(x))

        monkeypatch.setattr(fo, "_pair_chi2", chi2)

    return use


PROFILE = Profile(ellipse_curve(0.05, 0.03), resolution=256)
P = PROFILE.perimeter
CELL = fo.TWIN_SEED_CELL * P


def dropped(seeds: np.ndarray) -> np.ndarray:
    readings = None  # (unused by the stand-in chi2)
    return fo._basin_twins_dropped(
        PROFILE,
        readings,
        Noise(0.004, 0.0005),
        seeds,
        False,
        (NO_PRIOR, NO_PRIOR),  # type: ignore[arg-type]
    )


def bowl(centre: np.ndarray):  # type: ignore[no-untyped-def]
    return lambda x: 1e6 * np.sum((x - centre) ** 2, axis=1)


def test_a_seed_on_the_slope_of_a_better_ones_basin_is_dropped(landscape) -> None:  # type: ignore[no-untyped-def]
    m = np.array([0.1, 0.05])
    landscape(bowl(m))
    seeds = m + np.array([[0.004, 0.002], [0.004 + 0.3 * CELL, 0.002 - 0.2 * CELL]])
    assert dropped(seeds).shape == (1, 2)
    assert np.allclose(dropped(seeds), seeds[:1])
    # uphill from the better one as well as downhill: one slope of one basin
    assert dropped(seeds[::-1]).shape == (1, 2)


def test_seeds_across_a_basin_or_a_ridge_or_far_apart_are_all_kept(landscape) -> None:  # type: ignore[no-untyped-def]
    m = np.array([0.1, 0.05])
    landscape(bowl(m))
    across = m + np.array([[0.3, 0.1], [-0.3, -0.1]]) * CELL
    assert dropped(across).shape == (2, 2)  # chi2 falls, then rises: a basin between
    far = m + np.array([[0.004, 0.0], [0.004 + 1.5 * CELL, 0.0]])
    assert dropped(far).shape == (2, 2)

    def ridge(x: np.ndarray) -> np.ndarray:  # two wells either side of s0 = 0.1
        return np.asarray(1e3 - 1e9 * (x[:, 0] - 0.1) ** 2 + 1e6 * (x[:, 1] - 0.05) ** 2)

    landscape(ridge)
    sides = np.array([[0.1 + 0.2 * CELL, 0.05], [0.1 - 0.2 * CELL, 0.05]])
    assert dropped(sides).shape == (2, 2)


def test_a_dropped_seed_drops_no_other_and_the_perimeter_wraps(landscape) -> None:  # type: ignore[no-untyped-def]
    m = np.array([0.0005, 0.05])
    landscape(lambda x: 1e6 * np.sum((np.mod(x - m + P / 2, P) - P / 2) ** 2, axis=1))
    # a chain a 0.6 cell apart, on one slope (across s = 0): the first stands for the
    # second, and the third is more than a cell from the first, so it stays
    base = np.array([0.004, 0.002])
    chain = np.mod(m + base + np.outer([0.0, 0.6, 1.2], [-CELL, 0.0]) - [0.006, 0.0], P)
    out = dropped(chain)
    assert out.shape == (2, 2)
    assert np.allclose(out, chain[[0, 2]])
