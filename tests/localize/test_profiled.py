"""The profile-likelihood check of a fit's sigmas (:func:`tactloc.localize.pipeline.profiled`).

The fits here are stand-ins whose profile chi2 is a known function of the held
contact, so what the check must find (the sigma, the vertex) is known exactly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

from tactloc.localize.fit import OneFingerFit, TwoFingerFit
from tactloc.localize.pipeline import PROFILE_RECENTRE, profiled

SD = 1e-3  # the linearized sigma of the fit, metres


def one(centre: float, chi2: float, sd: float = SD, inflation: float = 1.0) -> OneFingerFit:
    cov = np.diag([sd**2, 0.01])
    return OneFingerFit(centre, 0.0, cov, chi2, 100, 0.0, inflation=inflation)


def held(
    profile: Callable[[float], float], inflation: float = 1.0
) -> Callable[[int, float], OneFingerFit]:
    """pinned(j, value) for a one-finger profile chi2(value)."""
    return lambda _j, v: one(v, profile(v), inflation=inflation)


def test_a_linear_model_is_left_alone() -> None:
    fit = one(0.2, 50.0)
    out = profiled(fit, held(lambda v: 50.0 + ((v - 0.2) / SD) ** 2), 1)
    assert out is fit


def test_a_flatter_profile_widens_the_sigma_to_its_own() -> None:
    true_sd = 2.5 * SD
    out = profiled(one(0.2, 50.0), held(lambda v: 50.0 + ((v - 0.2) / true_sd) ** 2), 1)
    assert math.sqrt(out.covariance[0, 0]) == pytest.approx(true_sd, rel=0.05)
    assert out.covariance[1, 1] == pytest.approx(0.01)  # the other parameters untouched


def test_the_flatter_side_of_an_asymmetric_valley_counts() -> None:
    # steep towards larger s, a long tail towards smaller: the tail's sigma is 3 SD
    def chi2(v: float) -> float:
        d = (v - 0.2) / SD
        return 50.0 + (d**2 if d > 0 else (d / 3.0) ** 2)

    out = profiled(one(0.2, 50.0), held(chi2), 1)
    assert math.sqrt(out.covariance[0, 0]) == pytest.approx(3 * SD, rel=0.1)


def test_a_fit_short_of_its_minimum_moves_to_the_vertex() -> None:
    vertex = 0.2 + 1.2 * SD
    fit = one(0.2, 50.0 + 1.2**2)
    out = profiled(fit, held(lambda v: 50.0 + ((v - vertex) / SD) ** 2), 1)
    assert out.sigma_ref == pytest.approx(vertex, abs=1e-3 * SD)
    assert out.chi2 == pytest.approx(50.0)


def test_a_vertex_within_the_recentring_distance_stays() -> None:
    vertex = 0.2 + 0.5 * PROFILE_RECENTRE * SD
    fit = one(0.2, 50.0 + (0.5 * PROFILE_RECENTRE) ** 2)
    out = profiled(fit, held(lambda v: 50.0 + ((v - vertex) / SD) ** 2), 1)
    assert out.sigma_ref == 0.2


def test_correlated_noise_counts_a_rise_per_independent_reading() -> None:
    # the fit's sigma already carries the inflation: rises of 4 x inflation are linear
    fit = one(0.2, 50.0, inflation=4.0)
    out = profiled(fit, held(lambda v: 50.0 + 4.0 * ((v - 0.2) / SD) ** 2, inflation=4.0), 1)
    assert out is fit


def test_two_contacts_are_checked_each_and_their_correlation_kept() -> None:
    cov = np.array([[SD**2, 0.5 * SD * 2 * SD], [0.5 * SD * 2 * SD, (2 * SD) ** 2]])
    fit = TwoFingerFit((0.1, 0.3), 0.0, cov, 80.0, 200, 0.0)
    wide = (SD, 4 * SD)  # finger 0 linear; finger 1 twice as uncertain as linearized

    def pinned(j: int, v: float) -> TwoFingerFit:
        x = list(fit.sigma_ref)
        x[j] = v
        return dataclasses.replace(
            fit, sigma_ref=(x[0], x[1]), chi2=80.0 + ((v - fit.sigma_ref[j]) / wide[j]) ** 2
        )

    out = profiled(fit, pinned, 2)
    sd = np.sqrt(np.diag(out.covariance))
    assert sd == pytest.approx([SD, 4 * SD], rel=0.05)
    rho = out.covariance[0, 1] / (sd[0] * sd[1])
    assert rho == pytest.approx(0.5)


def test_fits_many_sigmas_apart_are_never_merged_as_one_minimum() -> None:
    """The line between two fits is sampled at three points only: a narrow ridge between
    minima centimetres apart can fall between them (a limacon's truth was merged into a
    fit 10 sigma away). Fits within a few sigmas with no ridge are still one minimum."""
    from tactloc.localize.pipeline import SAME_MINIMUM_SIGMAS, distinct_minima

    def flat(x: np.ndarray) -> np.ndarray:  # no ridge anywhere on the line
        return np.full(x.shape[0], 100.0)

    near = [one(0.100, 100.0), one(0.100 + 0.5 * SD, 100.0)]
    assert len(distinct_minima(near, flat, 1.0)) == 1
    far = [one(0.100, 100.0), one(0.100 + 2 * SAME_MINIMUM_SIGMAS * SD, 101.0)]
    kept = distinct_minima(far, flat, 1.0)
    assert [f.sigma_ref for f in kept] == [0.100, 0.100 + 2 * SAME_MINIMUM_SIGMAS * SD]


def test_the_best_few_distinct_minima_are_the_first_of_them_all() -> None:
    """``most``: what a refusal reports (its best few distinct minima) is the start of the
    whole list, twins of a kept fit dropped before they count."""
    from tactloc.localize.pipeline import distinct_minima

    def bowls(x: np.ndarray) -> np.ndarray:  # basins every 0.1 m, ridges between
        return 100.0 * (1.0 + np.cos(2.0 * np.pi * (x[:, 0] - 0.05) / 0.1 + np.pi))

    fits = [
        one(0.350, 103.0),
        one(0.150, 100.0),
        one(0.150 + 0.5 * SD, 100.5),  # the best one's twin
        one(0.250, 102.0),
        one(0.050, 101.0),
    ]
    every = distinct_minima(fits, bowls, 1.0)
    assert [f.sigma_ref for f in every] == [0.150, 0.050, 0.250, 0.350]
    for most in (1, 2, 3, 9):
        best = distinct_minima(fits, bowls, 1.0, most=most)
        assert [f.sigma_ref for f in best] == [f.sigma_ref for f in every[:most]]
