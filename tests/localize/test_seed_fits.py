"""The two-finger search's batched seed fits (:func:`tactloc.localize.fit.fit_two_finger_seeds`)
against MINPACK's fits one by one (:func:`tactloc.localize.fit.fit_two_fingers`) from the
same starts: the same minima, the same hopeless seeds, and parameters the readings do not
move left where they are."""

from __future__ import annotations

import numpy as np
import pytest

from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize import fit
from tactloc.localize.noise import NO_PRIOR, FingerPrior, Noise
from tactloc.localize.readings import Readings, readings_at, thinned
from tactloc.localize.result import acceptance_limit
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.conftest import SHAPES
from tests.localize.truth import true_s

NOISE = Noise(0.004, 0.0005)
#: the shipped calibration priors' kind: both radii and finger 0's latency fitted
PRIORS = (FingerPrior(0.03, 0.0, 0.005), FingerPrior(0.03))


def _rolled(
    prof: Profile,
    s: tuple[float, float],
    omega: tuple[float, float],
    duration: float,
    seed: int,
    radii: tuple[float, float] = (0.006, 0.005),
) -> tuple[Readings, np.ndarray]:
    """Readings (at most 160, as the search's seed fits use) of both fingers rolling from
    arc lengths ``s`` (metres) at ``omega`` (rad/s), and the fits' true sigma_ref (the
    current contact plus r u at the last reading)."""
    sim = simulate(
        Scenario(
            fingers=tuple(
                FingerMotion(r, a, PiecewiseLinear.constant(w))
                for r, a, w in zip(radii, s, omega, strict=True)
            ),
            duration=duration,
            object_omega=PiecewiseLinear.constant(0.2),
            object_free=True,
            noise_u=NOISE.u,
            noise_angle=NOISE.angle,
            seed=seed,
        ),
        prof,
    )
    rd = thinned(readings_at(sim.log), 160)
    t = float(rd.t[-1])
    truth = np.array(
        [
            true_s(sim.log, i, rd.t_ref_ns, t, prof.perimeter) + rd.radii[i] * float(rd.u[i, -1])
            for i in range(2)
        ]
    )
    return rd, truth


def _log(shape: str, s0: float, s1: float, seed: int) -> tuple[Profile, Readings, np.ndarray]:
    prof = Profile(load_shape(SHAPES / f"{shape}.yaml").curve)
    p = prof.perimeter
    return (prof, *_rolled(prof, (s0 * p, s1 * p), (1.8, -1.5), 1.5, seed))


def _one_by_one(prof, rd, starts, limit):  # type: ignore[no-untyped-def]
    return [
        fit.fit_two_fingers(prof, rd, NOISE, (float(a), float(b)), False, PRIORS, limit=limit)
        for a, b in starts
    ]


@pytest.mark.parametrize(
    ("shape", "s0", "s1", "seed"),
    [("kidney", 0.1, 0.6, 1), ("ellipse", 0.05, 0.45, 2), ("cam", 0.3, 0.8, 3)],
)
def test_seeds_near_the_truth_end_in_minpacks_minimum(
    shape: str, s0: float, s1: float, seed: int
) -> None:
    prof, rd, truth = _log(shape, s0, s1, seed)
    limit = acceptance_limit(rd.count - 3)
    rng = np.random.default_rng(seed)
    starts = truth + rng.normal(0.0, 0.002, (6, 2))  # within the truth's basin
    batched = fit.fit_two_finger_seeds(prof, rd, NOISE, starts, False, PRIORS, limit)
    reference = _one_by_one(prof, rd, starts, limit)
    for b, r in zip(batched, reference, strict=True):
        assert r.chi2 <= limit  # (the case tests what it means to: fits that fit)
        # (both stop once the weights are settled to WEIGHT_REFRESH_TOLERANCE: chi2 agrees
        # to about that, far closer than to any other minimum's)
        assert b.chi2 == pytest.approx(r.chi2, rel=1e-4)
        sd = np.sqrt(np.diag(r.covariance))
        assert np.all(np.abs(np.subtract(b.sigma_ref, r.sigma_ref)) <= 1e-2 * sd)
        assert b.dof == r.dof
        assert b.outliers == r.outliers


def test_a_converged_seed_is_a_minimum_minpack_does_not_improve() -> None:
    """Starts anywhere on the outline: each batched fit that did not stand as it was
    (hopeless, stalled far off) is at a minimum, which MINPACK started there confirms."""
    prof, rd, _ = _log("kidney", 0.2, 0.7, 4)
    limit = acceptance_limit(rd.count - 3)
    rng = np.random.default_rng(4)
    starts = rng.uniform(0.0, prof.perimeter, (24, 2))
    batched = fit.fit_two_finger_seeds(prof, rd, NOISE, starts, False, PRIORS, limit)
    polished = 0
    for b in batched:
        if b.chi2 > fit.FAR_FACTOR * limit:
            continue
        again = fit.fit_two_fingers(
            prof, rd, NOISE, b.sigma_ref, False, PRIORS, drop=b.outliers, x0=b.parameters,
            tol=fit.FIT_XTOL,
        )  # fmt: skip
        # (the weights at the end differ from those fitted with by up to the refresh
        # tolerance, and so may chi2 by twice that: MINPACK's own fits refitted move as much)
        assert again.chi2 >= b.chi2 * (1.0 - 2.0 * fit.WEIGHT_REFRESH_TOLERANCE)
        polished += 1
    assert polished >= 3


def test_seeds_of_another_shapes_readings_misfit_as_minpacks_do() -> None:
    """Readings of the limacon fitted on the kidney: every seed misfits, the best as well
    as MINPACK's best; a seed that stands (hopeless, stalled far off) has no outliers'
    second run, as MINPACK's hopeless fits have none."""
    _, rd, _ = _log("limacon", 0.1, 0.55, 5)
    kidney = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    limit = acceptance_limit(rd.count - 3)
    starts = np.random.default_rng(5).uniform(0.0, kidney.perimeter, (12, 2))
    batched = fit.fit_two_finger_seeds(kidney, rd, NOISE, starts, False, PRIORS, limit)
    reference = _one_by_one(kidney, rd, starts, limit)
    assert all(b.chi2 > fit.FAR_FACTOR * limit for b in batched)
    best = min(r.chi2 for r in reference)
    assert min(b.chi2 for b in batched) == pytest.approx(best, rel=1e-3)
    assert all(b.outliers == () for b in batched if b.chi2 > fit.HOPELESS_FACTOR * limit)


def test_contacts_the_readings_do_not_move_stay_where_they_start() -> None:
    """Both contacts on straight edges, the whole roll on them: the readings do not place
    either contact (their Jacobian columns are zero, which MINPACK's scaling, and the
    batch's, takes as 1 rather than as a singular equation), and every such start fits
    where it is."""
    prof = Profile(load_shape(SHAPES / "rounded-rectangle.yaml").curve)
    rd, truth = _rolled(prof, (0.005, 0.121), (1.5, -1.2), 1.0, 9, (0.006, 0.006))
    limit = acceptance_limit(rd.count - 3)
    # the whole roll shifted along the same edges (finger 0 rolled 9 mm up from 5 mm on
    # [0, 30] mm, finger 1 7 mm down to 114 mm on [96, 126] mm)
    starts = np.array([[truth[0] + 0.004 * k, truth[1] - 0.004 * k] for k in range(4)])
    batched = fit.fit_two_finger_seeds(prof, rd, NOISE, starts, False, (NO_PRIOR, NO_PRIOR), limit)
    for b, s in zip(batched, starts, strict=True):
        assert np.allclose(b.sigma_ref, s, atol=1e-9)
        assert b.chi2 <= limit


def test_fits_standing_in_one_batch_are_each_seeds_own() -> None:
    """The seeds a batch reports as they stand (:func:`fit._pair_fits_standing`, one curve
    evaluation for all) are the fits each would be alone: the same chi2 (against the
    residuals summed directly, without the readings left out), dof, outliers and
    covariance."""
    prof, rd, truth = _log("kidney", 0.2, 0.7, 6)
    pm = fit._PairModel(prof, rd, NOISE, False, PRIORS)
    rng = np.random.default_rng(6)
    x = pm.starts(np.vstack([truth, rng.uniform(0.0, prof.perimeter, (4, 2))]))
    x[:, 3:] += rng.normal(0.0, 0.01, (x.shape[0], x.shape[1] - 3))  # calibrations off 0
    drops: list[tuple[int, ...] | None] = [None, (3, 40), None, (0,), None]
    together = fit._pair_fits_standing(pm, rd, x, drops)
    for k, f in enumerate(together):
        alone = fit._pair_fits_standing(pm, rd, x[k : k + 1], [drops[k]])[0]
        keep = np.ones(pm.n, dtype=bool)
        keep[list(drops[k] or ())] = False
        z = pm.residual(x[k], pm.weights(x[k]), pm.model(x[k])[0])
        assert f.chi2 == pytest.approx(float(np.sum(z[: pm.n][keep] ** 2) + np.sum(z[pm.n :] ** 2)))
        assert f.chi2 == pytest.approx(alone.chi2, rel=1e-12)
        assert f.dof == alone.dof == int(np.count_nonzero(keep)) - 3
        assert f.outliers == alone.outliers == tuple(drops[k] or ())
        assert np.allclose(f.parameter_covariance, alone.parameter_covariance, rtol=1e-9)
        assert f.sigma_ref == (float(x[k, 0]), float(x[k, 1]))
