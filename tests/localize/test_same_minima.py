"""Which fits end in one minimum (:func:`tactloc.localize.pipeline.same_minima`, the
check that :func:`~tactloc.localize.pipeline.distinct_minima` makes of a fit against
every kept one in one evaluation), on landscapes whose basins are known."""

from __future__ import annotations

import numpy as np

from tactloc.localize.pipeline import same_minima, same_minimum

P = 0.3  # perimeter (m)


def two_bowls(x: np.ndarray) -> np.ndarray:
    """Basins at s = 0.05, 0.15 and 0.25 (first coordinate, periodic P), ridges at 0, 0.1
    and 0.2 between them; quadratic in the second coordinate."""
    s = np.mod(x[:, 0], P)
    return 1e4 * (1.0 + np.cos(2.0 * np.pi * s / 0.1)) + 1e6 * (x[:, 1] - 0.02) ** 2


def test_one_basin_a_ridge_and_the_wrap() -> None:
    a = np.array([0.05, 0.02])
    others = np.array(
        [
            [0.06, 0.021],  # the same basin
            [0.15, 0.02],  # beyond the ridge at 0.1
            [0.05 + P, 0.02],  # a itself, one turn on
            [0.05 + 1e-12, 0.02],  # a, within the distance taken as one point
            [0.25 + 0.004, 0.02],  # the basin at 0.25 = -0.05: across the ridge at 0 (the wrap)
        ]
    )
    got = same_minima(two_bowls, a, others, P, 1)
    assert got.tolist() == [True, False, True, True, False]
    # the one-by-one form says the same
    assert [same_minimum(two_bowls, a, b, P, 1) for b in others] == got.tolist()


def test_one_evaluation_for_all_and_none_for_none() -> None:
    calls: list[int] = []

    def counted(x: np.ndarray) -> np.ndarray:
        calls.append(x.shape[0])
        return two_bowls(x)

    a = np.array([0.05, 0.02])
    others = np.array([[0.06, 0.02], [0.15, 0.02], [0.04, 0.019]])
    assert same_minima(counted, a, others, P, 1).tolist() == [True, False, True]
    assert len(calls) == 1
    assert same_minima(counted, a, np.empty((0, 2)), P, 1).shape == (0,)
    assert len(calls) == 1
