"""Measured points -> a closed B-spline outline: accuracy against the true outline, the
order of the points, the fit's own uncertainty, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.errors import ShapeError
from tactloc.geometry.curves import bspline_curve
from tactloc.geometry.fit import fit_outline, order_points
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tests.conftest import SHAPES


def _sampled(name: str, m: int, noise: float, seed: int) -> tuple[Profile, np.ndarray]:
    prof = Profile(load_shape(SHAPES / f"{name}.yaml").curve)
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.0, prof.perimeter, m)
    return prof, prof.point(s) + rng.normal(0.0, noise, (m, 2))


def _errors(truth: Profile, fitted: Profile) -> tuple[float, float]:
    """(largest distance of the fitted outline from the truth, m; RMS error of its psi, rad),
    by brute force: every fitted grid point against a dense sampling of the truth."""
    from scipy.spatial import cKDTree

    grid = np.linspace(0.0, truth.perimeter, 200_000, endpoint=False)
    d, idx = cKDTree(truth.point(grid)).query(fitted.points)
    dpsi = np.angle(np.exp(1j * (fitted.psi - truth.evaluate(grid[idx]).psi)))
    return float(d.max()), float(np.sqrt(np.mean(dpsi**2)))


@pytest.mark.parametrize("name", ["kidney", "ellipse", "clover"])
def test_fitting_noisy_points_recovers_the_outline(name: str) -> None:
    """2000 points, 0.05 mm noise, in random order: the residuals are the noise, the
    fitted outline lies within 0.1 mm of the true one everywhere, its perimeter within
    1e-4, and its psi error is of the size the fit reports (RMS below the largest
    reported 1-sigma)."""
    truth, pts = _sampled(name, 2000, 5e-5, 1)
    f = fit_outline(pts, 5e-5)
    assert f.order in ("angle", "nearest")
    assert f.rms == pytest.approx(5e-5, rel=0.1)
    fitted = Profile(bspline_curve(f.control_points, 3, None, f.knots))
    assert fitted.perimeter == pytest.approx(truth.perimeter, rel=1e-4)
    dev, psi_rms = _errors(truth, fitted)
    assert dev < 1e-4
    assert psi_rms < f.psi_sigma
    assert 0.0 < f.position_sigma < 1e-4
    # along the outline: its largest is the reported one, and the stretches cover it
    along = f.psi_sigma_along
    assert float(along[:, 1].max()) == pytest.approx(f.psi_sigma)
    assert along[-1, 0] + along[1, 0] == pytest.approx(fitted.perimeter, rel=1e-5)


def test_points_in_order_or_reversed_keep_their_start() -> None:
    """Ordered points stay in their order (s = 0 at the first); clockwise ones are turned
    counterclockwise, still from the first point."""
    truth, _ = _sampled("ellipse", 10, 0.0, 0)
    s = np.linspace(0.0, truth.perimeter, 400, endpoint=False)
    pts = truth.point(s)
    _, how = order_points(pts)
    assert how == "given"
    for given in (pts, pts[::-1]):
        f = fit_outline(given, 1e-6)
        curve = bspline_curve(f.control_points, 3, None, f.knots)
        start = Profile(curve).point(np.array([0.0]))[0]
        assert float(np.hypot(*(start - given[0]))) < 1e-5
        assert Profile(curve).total_turning == pytest.approx(2 * math.pi, abs=1e-6)


def test_refusals_name_the_problem() -> None:
    truth, pts = _sampled("kidney", 400, 5e-5, 2)
    with pytest.raises(ShapeError, match=r"10 points: a closed outline needs at least 16"):
        fit_outline(pts[:10], 5e-5)
    with pytest.raises(ShapeError, match=r"`noise` = 0.0 must be the points' 1-sigma noise > 0"):
        fit_outline(pts, 0.0)
    bad = pts.copy()
    bad[3] = np.nan
    with pytest.raises(ShapeError, match=r"point 3 is not finite"):
        fit_outline(bad, 5e-5)
    with pytest.raises(ShapeError, match=r"points must be pairs \(x, y\): got an array of shape"):
        fit_outline(pts[:, :1], 5e-5)
    # an open arc (a third of the outline missing) and two outlines side by side
    s = np.sort(np.random.default_rng(3).uniform(0.0, 0.66 * truth.perimeter, 400))
    with pytest.raises(ShapeError, match=r"the points do not form one closed outline: in the "
                       r"best order found a step of .* times the points' spacing"):  # fmt: skip
        fit_outline(truth.point(s), 5e-5)
    with pytest.raises(ShapeError, match=r"do not form one closed outline"):
        fit_outline(np.vstack([pts, pts + 0.5]), 5e-5)
