"""Inflections, vertices, concave radius and the largest finger, against algebra and brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from tactloc.errors import ShapeError
from tactloc.geometry.curves import ellipse_curve, limacon_curve, spline_curve
from tactloc.geometry.features import (
    features,
    inflections,
    max_finger_radius,
    min_concave_radius,
    self_intersection,
    vertices,
)
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tests.conftest import SHAPES, shape_paths


def brute_force_finger_radius(prof: Profile, m: int = 2500) -> float:
    """Independent reference: min over sample pairs of |q-p|^2 / (2 (q-p).n_out), plus the local limit."""
    s = np.linspace(0, prof.perimeter, m, endpoint=False)
    ev = prof.evaluate(s)
    d = ev.point[None, :, :] - ev.point[:, None, :]
    num = (d * d).sum(-1)
    den = 2 * (d * ev.normal_out[:, None, :]).sum(-1)
    with np.errstate(all="ignore"):
        # q beside p along a straight edge: den is a rounding of 0, not a bound
        lim = np.where(den > 2e-9 * np.sqrt(num), num / den, np.inf)
    np.fill_diagonal(lim, np.inf)
    dense = np.linspace(0, prof.perimeter, 200_000, endpoint=False)
    kmin = prof.curvature(dense).min()
    local = -1 / kmin if kmin < 0 else math.inf
    return min(float(lim.min()), local)


def test_ellipse_vertices_are_the_axis_ends() -> None:
    prof = Profile(ellipse_curve(0.05, 0.03))
    p = prof.perimeter
    np.testing.assert_allclose(vertices(prof), [0, p / 4, p / 2, 3 * p / 4], atol=1e-9 * p)
    assert inflections(prof).size == 0
    assert min_concave_radius(prof) is None
    assert max_finger_radius(prof) is None


def test_circle_has_no_vertices_or_inflections() -> None:
    prof = Profile(ellipse_curve(0.03, 0.03))
    assert vertices(prof).size == 0
    assert inflections(prof).size == 0


def test_limacon_inflections_where_the_algebra_puts_them() -> None:
    a, b = 0.015, 0.025
    prof = Profile(limacon_curve(a, b))
    # r^2 + 2 r'^2 - r r'' = b^2 + 3ab cos(phi) + 2a^2 = 0
    phi = math.acos(-(b * b + 2 * a * a) / (3 * a * b))
    speed = lambda u: math.hypot(b + a * math.cos(u), a * math.sin(u))  # noqa: E731
    s1 = quad(speed, 0, phi, epsabs=1e-15)[0]
    s2 = quad(speed, 0, 2 * math.pi - phi, epsabs=1e-15)[0]
    np.testing.assert_allclose(inflections(prof), [s1, s2], atol=1e-9 * prof.perimeter)
    # vertices: phi = 0 and pi, plus the two curvature maxima in between
    vs = vertices(prof)
    assert vs.size == 4
    assert vs[0] == pytest.approx(0.0, abs=1e-9 * prof.perimeter)
    assert np.min(np.abs(vs - prof.perimeter / 2)) < 1e-9 * prof.perimeter
    # kappa(pi) = (r - r'')/r^2 with r = b - a, r'' = a
    assert min_concave_radius(prof) == pytest.approx((b - a) ** 2 / (2 * a - b), rel=1e-12)


@pytest.mark.parametrize("path", shape_paths(), ids=lambda p: p.stem)
def test_max_finger_radius_matches_brute_force(path: object) -> None:
    prof = Profile(load_shape(path).curve)  # type: ignore[arg-type]
    ref = brute_force_finger_radius(prof)
    got = max_finger_radius(prof)
    if math.isinf(ref):
        assert got is None
    else:
        assert got is not None
        # the reference samples pairs; it can only be above the true minimum
        assert got <= ref * (1 + 1e-9)
        assert got == pytest.approx(ref, rel=2e-4)


def test_max_finger_radius_is_global_on_the_c_clip() -> None:
    prof = Profile(load_shape(SHAPES / "c-clip.yaml").curve)
    local = min_concave_radius(prof)
    radius = max_finger_radius(prof)
    assert local is not None
    assert radius is not None
    assert radius < 0.6 * local  # the tips nearly close: far below the local limit


@st.composite
def star_points(draw: st.DrawFn, wobble: float) -> list[list[float]]:
    n = draw(st.integers(6, 14))
    gaps = np.array(draw(st.lists(st.floats(0.5, 1.5), min_size=n, max_size=n)))
    angles = np.cumsum(gaps) / gaps.sum() * 2 * math.pi
    radii = 0.03 * (1 + wobble * np.array(draw(st.lists(st.floats(-1, 1), min_size=n, max_size=n))))
    return np.column_stack([radii * np.cos(angles), radii * np.sin(angles)]).tolist()


def _profile_or_skip(points: list[list[float]]) -> Profile:
    prof = Profile(spline_curve(points), 8192)
    assume(self_intersection(prof) is None)
    return prof


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(star_points(0.05), star_points(0.35)))
def test_random_splines_properties(points: list[list[float]]) -> None:
    try:
        prof = _profile_or_skip(points)
    except ShapeError:
        assume(False)
        raise
    p = prof.perimeter
    assert prof.total_turning == pytest.approx(2 * math.pi, abs=1e-9)
    # Phi is additive over adjacent segments, also past s = 0 and over several turns
    rng = np.random.default_rng(0)
    a, b, c = np.sort(rng.uniform(-p, 3 * p, (3, 20)), axis=0)
    np.testing.assert_allclose(
        prof.total_curvature(a, b) + prof.total_curvature(b, c),
        prof.total_curvature(a, c),
        atol=1e-10,
    )
    # inflections: exactly where kappa changes sign on an independent dense sample
    infl = inflections(prof)
    dense = np.linspace(0, p, 50_000, endpoint=False)
    k = prof.curvature(dense)
    changes = np.count_nonzero(np.sign(k) != np.sign(np.roll(k, -1)))
    assert infl.size == changes
    eps = 1e-7 * p
    if infl.size:
        assert np.all(prof.curvature(infl - eps) * prof.curvature(infl + eps) < 0)
        np.testing.assert_allclose(prof.curvature(infl), 0, atol=1e-6)
    vs = vertices(prof)
    if vs.size:
        dk = prof.evaluate(np.r_[vs - eps, vs + eps]).dkappa
        assert np.all(dk[: vs.size] * dk[vs.size :] <= 0)
    f = features(prof)
    assert f.curvature_min <= k.min() + 1e-9
    assert f.curvature_max >= k.max() - 1e-9
