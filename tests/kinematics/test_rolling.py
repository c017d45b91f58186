"""Rolling kinematics: piecewise-linear integrals and the contact ODE."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import PiecewiseLinear, contact_rate, roll


def test_piecewise_linear_integral_is_exact() -> None:
    f = PiecewiseLinear(np.array([0.5, 1.0, 2.0]), np.array([1.0, -1.0, 2.0]))
    for t in [0.0, 0.2, 0.7, 1.5, 3.0]:
        ref = quad(lambda x: float(f(x)), 0, t, points=[0.5, 1.0, 2.0])[0]
        assert float(f.integral([t])[0]) == pytest.approx(ref, abs=1e-14)
    assert float(PiecewiseLinear.constant(2.5).integral(4.0)) == 10.0


def test_roll_obeys_the_contact_ode() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03))
    omega = PiecewiseLinear(np.array([0.0, 1.0, 2.0]), np.array([1.0, -0.5, 2.0]))
    omega_b = PiecewiseLinear.constant(0.3)
    path = roll(prof, 0.02, 0.006, omega, omega_b, 3.0)
    t = np.linspace(0.05, 2.95, 30)
    h = 1e-5
    fd = (path(t + h) - path(t - h)) / (2 * h)
    np.testing.assert_allclose(
        fd, contact_rate(prof, path(t), omega(t), omega_b(t), 0.006), rtol=1e-6
    )
    assert float(path(np.zeros(1))[0]) == pytest.approx(0.02, abs=1e-15)


def test_circle_rolls_at_the_closed_form_rate() -> None:
    """On a circle of radius R, ds/dt = omega / (1/R + 1/r) exactly."""
    big, r, w = 0.04, 0.01, 1.3
    prof = Profile(ellipse_curve(big, big))
    path = roll(prof, 0.0, r, PiecewiseLinear.constant(w), PiecewiseLinear.constant(0.0), 2.0)
    assert float(path(np.array([2.0]))[0]) == pytest.approx(2.0 * w / (1 / big + 1 / r), rel=1e-11)
