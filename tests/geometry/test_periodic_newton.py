"""geometry/periodic.py (one wrap convention, cyclic runs) and geometry/newton.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.geometry.newton import newton_2x2
from tactloc.geometry.periodic import cyclic_difference, runs, wrap_angle


def test_wrap_angle_is_half_open_at_pi() -> None:
    x = np.array([-math.pi, math.pi, 3 * math.pi, 0.5, -0.5 - 4 * math.pi])
    w = wrap_angle(x)
    assert np.all((w >= -math.pi) & (w < math.pi))
    assert w[0] == pytest.approx(-math.pi)
    assert w[1] == pytest.approx(-math.pi)  # +pi maps to -pi: one convention, [-pi, pi)
    assert w[3] == pytest.approx(0.5)
    assert w[4] == pytest.approx(-0.5)
    rng = np.random.default_rng(0)
    y = rng.uniform(-50, 50, 1000)
    assert np.allclose(np.cos(wrap_angle(y)), np.cos(y))
    assert np.allclose(np.sin(wrap_angle(y)), np.sin(y))


def test_cyclic_difference_is_the_short_way() -> None:
    p = 0.3
    assert cyclic_difference(0.29, 0.01, p) == pytest.approx(-0.02)
    assert cyclic_difference(0.01, 0.29, p) == pytest.approx(0.02)
    d = cyclic_difference(np.linspace(0, 3, 50), 0.1, p)
    assert np.all((d >= -p / 2) & (d < p / 2))


def test_runs_are_cyclic_and_filtered_by_length() -> None:
    m = np.array([1, 1, 0, 0, 1, 1, 1, 0, 1], dtype=bool)
    # the run at the end wraps into the start: indices 8, 9 (= 0), 10 (= 1)
    assert runs(m, 2) == [(4, 6), (8, 10)]
    assert runs(m, 4) == []
    assert runs(np.ones(5, dtype=bool), 3) == [(0, 5)]
    assert runs(np.zeros(5, dtype=bool), 1) == []


def test_newton_finds_both_roots_of_a_circle_and_a_line() -> None:
    # x^2 + y^2 = 1, y = x: roots (+-1/sqrt 2, +-1/sqrt 2)
    def system(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        one = np.ones_like(x)
        return x**2 + y**2 - 1, y - x, 2 * x, 2 * y, -one, one

    x, y = newton_2x2(system, np.array([0.9, -0.6]), np.array([0.5, -0.9]), 1.0, 20)
    r = 1 / math.sqrt(2)
    assert np.allclose(x, [r, -r])
    assert np.allclose(y, [r, -r])


def test_newton_limits_the_step_and_survives_a_singular_jacobian() -> None:
    def system(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        z = np.zeros_like(x)
        return x - 10, y, z + 1e-300, z, z, z  # singular: the point stays

    x, y = newton_2x2(system, np.array([0.0]), np.array([0.0]), 0.5, 3)
    assert x[0] == 0.0
    assert y[0] == 0.0

    def far(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        one, z = np.ones_like(x), np.zeros_like(x)
        return x - 10, y, one, z, z, one

    x, y = newton_2x2(far, np.array([0.0]), np.array([0.0]), 0.5, 3)
    assert x[0] == pytest.approx(1.5)  # three steps of at most 0.5
