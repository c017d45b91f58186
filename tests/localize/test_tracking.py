"""The followers' one-reading path (:meth:`Follower.rows_one`, ``_update_one``) against
the stacked arrays (:meth:`Follower.rows_at`, ``_update_stacked``) it stands in for."""

from __future__ import annotations

import copy
import functools

import numpy as np
import pytest

from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.localize import tracking
from tactloc.localize.noise import FingerPrior, Noise
from tactloc.localize.tracking import Follower, Model, Stream
from tests.conftest import SHAPES

FULL = FingerPrior(sigma=0.03, latency_sigma=0.01, gain_sigma=0.02)
RADIUS = FingerPrior(sigma=0.03)
MODELS = {
    "one finger, everything fitted": ((0.006,), False, False, (FULL,)),
    "one finger, stated": ((0.006,), False, False, (FingerPrior(),)),
    "two free, uncalibrated": ((0.006, 0.005), True, False, (FULL, RADIUS)),
    "two free, calibrated": ((0.006, 0.005), True, True, (RADIUS, FULL)),
    "two on a stationary object": ((0.006, 0.005), False, False, (FULL, FULL)),
}


@functools.cache
def _kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve, 4096)


def _setup(name: str, seed: int) -> tuple[list[Follower], Stream]:
    radii, free, calibrated, priors = MODELS[name]
    model = Model.of(radii, free, calibrated, priors, Noise(0.004, 0.0005))
    rng = np.random.default_rng(seed)
    f = len(radii)
    stream = Stream.empty(f)
    k = 40
    t = np.arange(k) * 0.01
    u = np.cumsum(rng.normal(0.3, 0.05, (f, k)), axis=1) * 0.1
    angle = rng.normal(0.0, 0.5, (f, k))
    rate = rng.normal(2.0, 0.5, (f, k))
    stream.append(t, u, angle, rate, rng.uniform(0.5, 1.0, (f, k)), rng.uniform(0.5, 1.0, (f, k)))
    followers = []
    for c in range(3):
        size = model.layout().size
        x = rng.normal(0.0, 0.01, size)
        x[:f] = rng.uniform(0.0, _kidney().perimeter, f)
        anchor = (rng.normal(0.0, 0.3, f), rng.normal(1.0, 0.5, f))
        fol = Follower(model, x, anchor)
        fol.info = np.eye(size) * 1e4 + rng.normal(0.0, 1.0, (size, size)) * 0.0
        fol._gate = np.eye(size) * 1e-6
        # (readings of random parameters misfit by hundreds of sigma: a chi2 as large lets
        # the first two pass the spike gate, the third's is judged a spike)
        fol.chi2, fol.rows = (1e9 if c < 2 else 30.0), 40
        followers.append(fol)
    return followers, stream


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("seed", [0, 1])
def test_the_rows_of_one_reading_are_those_of_the_stacked_arrays(name: str, seed: int) -> None:
    followers, stream = _setup(name, seed)
    lead, start = followers[0], stream.count - 1
    _, u, angle, rate = stream.view(start)
    qu, qa = stream.factors(start)
    x = np.stack([f.x for f in followers])
    psi, kappa = lead._evaluate(_kidney(), x, u, rate)
    z, jm, raw = lead.rows_at(x, u, angle, rate, psi, kappa, factors=(qu, qa))
    zo, jo, ro = lead.rows_one(
        x.tolist(), u[:, 0].tolist(), angle[:, 0].tolist(), rate[:, 0].tolist(),
        (qu[:, 0].tolist(), qa[:, 0].tolist()), _kidney(),
    )  # fmt: skip
    np.testing.assert_allclose(np.array(zo), z, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.array(jo), jm, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(np.array(ro), raw, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_one_readings_update_is_the_stacked_update(name: str) -> None:
    """The same steps, chi2 and information, and the same spikes judged alone: a follower
    stepped, one whose suspected run of spikes this reading ends, one whose reading is
    a spike."""
    followers, stream = _setup(name, 3)
    followers[1].pending = [stream.count - 3]
    a, b = copy.deepcopy(followers), copy.deepcopy(followers)
    start = stream.count - 1
    tracking._update_one(a, _kidney(), stream, start)
    tracking._update_stacked(b, _kidney(), stream, start)
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_allclose(fa.x, fb.x, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(fa.info, fb.info, rtol=1e-12, atol=1e-9)
        assert fa.chi2 == pytest.approx(fb.chi2, rel=1e-12)
        assert fa.rows == fb.rows
        assert fa.pending == fb.pending
        assert fa.dropped == fb.dropped
    assert a[0].rows > 40  # stepped
    assert a[1].dropped == [stream.count - 3]  # the run ended: its spikes left out
    assert a[1].pending == []
    # (random parameters misfit this reading by hundreds of sigma: a spike, left out for
    # now; unless the wrapped residual happens to be small)
    assert a[2].pending == [start] or a[2].rows > 40


def test_one_instants_interpolation_and_rate_are_the_streams() -> None:
    """``_Series.at`` and the cached ``_Series.rate_at`` (one instant, in floats) against
    ``_interp`` and ``_Series.rates`` (the arrays they stand in for)."""
    from tactloc.localize import online

    rng = np.random.default_rng(7)
    series = online._Series()
    t = np.cumsum(rng.integers(8_000_000, 12_000_000, 200))
    for when, value in zip(t.tolist(), np.cumsum(rng.normal(0.01, 0.003, 200)).tolist()):
        series.add(int(when), value)
    series.add(int(t[-1]) + 10_000_000, 3.0)  # a wrap (unwrapped by add) and growth
    ref = int(t[0]) - 5_000_000
    for when in [int(t[0]) - 1, int(t[0]), int(t[50]), int(t[50]) + 3_333_333, int(t[-1]) + 1]:
        v, q = series.at(when)
        vs, qs = online._interp(series, np.array([when]), ref)
        assert v == pytest.approx(float(vs[0]), rel=1e-12, abs=1e-12)
        assert q == pytest.approx(float(qs[0]), rel=1e-9)
    half = 10
    rates, _ = series.rates(20, 180, half, ref)
    for j in (20, 21, 100, 180, 100):  # (100 twice: the cached value)
        assert series.rate_at(j, half) == pytest.approx(float(rates[j - 20]), rel=1e-9, abs=1e-12)
