"""The chi2 that screens seeds and tells basins apart fits what the fits fit.

Leaving the gain and latency out of it made every point between two fits far
apart look like no ridge (their own chi2 without the gain was as high as any
between), so a second location that fit (chi2 520 against a limit of 613) was
dropped as "the same minimum" as the best one, 61 mm away (issue 17's trials
on the c-clip).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from tactloc.api import simulate_log
from tactloc.geometry.profile import Profile
from tactloc.io.recording import read_recording
from tactloc.io.shape_file import load_shape
from tactloc.localize.fit import fit_one_finger
from tactloc.localize.noise import FingerPrior, Noise, calibrated_chi2
from tactloc.localize.readings import readings_at
from tactloc.localize.stationary import _chi2_at
from tests.conftest import SHAPES


def test_calibrated_chi2_equals_an_independent_least_squares() -> None:
    rng = np.random.default_rng(3)
    k = 60
    w = rng.uniform(50, 200, (2, k))
    cols = [rng.normal(0, 1, k), np.linspace(-1, 1, k)]
    sig = [0.02, 0.5]
    res = rng.normal(0, 0.01, (2, k)) + 0.3  # an offset to fit
    got = calibrated_chi2(w, res, True, cols, sig)
    for row in range(2):

        def f(x: np.ndarray, row: int = row) -> np.ndarray:
            model = x[0] + x[1] * cols[0] + x[2] * cols[1]
            return np.r_[w[row] * (res[row] - model), x[1] / sig[0], x[2] / sig[1]]

        ref = least_squares(f, np.zeros(3), xtol=1e-14, ftol=1e-14).fun
        assert abs(got[row] - float(ref @ ref)) <= 1e-8 * float(ref @ ref)


def test_the_basin_check_sees_a_fit_at_its_own_chi2(tmp_path: Path) -> None:
    shape = SHAPES / "kidney.yaml"
    path = tmp_path / "g.mcap"
    simulate_log(
        {
            "shape": str(shape),
            "duration": 2.0,
            "rates": {"contact": 100, "angle": 100},
            "noise": {"u": 0.004, "angle": 0.0005},
            "seed": 4,
            "fingers": [{"radius": 0.006, "start": {"fraction": 0.3}, "omega": [[0.0, 2.0]]}],
            "errors": {"u_gain": 0.02},
        },
        path,
    )
    rd = readings_at(read_recording(path))
    profile = Profile(load_shape(shape).curve, 4096)
    noise = Noise(0.004, 0.0005, "log")
    prior = FingerPrior(0.03, 0.0, 0.0, 0.0, 0.01)
    sigma0 = 0.3 * profile.perimeter + 0.006 * float(rd.u[0, 0])
    fit = fit_one_finger(profile, rd, noise, sigma0, 0, prior)
    assert fit.u_gain is not None
    assert abs(fit.u_gain) > 0.005  # the gain matters here
    at = _chi2_at(profile, rd, noise, np.array([fit.sigma_ref]), 0, np.array([fit.eps]), prior)
    # the closed form fits offset and gain exactly where the fit iterated them
    assert abs(float(at[0]) - fit.chi2) <= 0.02 * fit.chi2 + 1.0
    without = _chi2_at(
        profile, rd, noise, np.array([fit.sigma_ref]), 0, np.array([fit.eps]),
        FingerPrior(0.03, 0.0, 0.0, 0.0, 0.0),
    )  # fmt: skip
    assert float(without[0]) > fit.chi2 + 10.0  # what the basin check used to see


def test_a_rival_that_needs_an_implausible_gain_is_listed_after_the_truth(tmp_path: Path) -> None:
    """Once the rival was no longer merged into the truth's basin, it fit better (chi2 259.9
    against 263.4) with the gain 3.1 prior sigmas off, and the log was refused as "a
    calibration problem": the truth, within every prior, is listed first instead."""
    from tactloc.api import localize

    path = tmp_path / "one.mcap"
    simulate_log(
        {
            "shape": str(SHAPES / "kidney.yaml"),
            "rates": {"contact": 100, "angle": 250},
            "noise": {"u": 0.004, "angle": 0.0005},
            "jitter": 0.0005,
            "seed": 3,
            "duration": 3.0,
            "fingers": [{"radius": 0.006, "start": {"fraction": 0.2}, "omega": 2.0}],
        },
        path,
    )
    rep = localize(path, SHAPES / "kidney.yaml")
    first = rep.result.candidates[0]
    assert rep.log_data is not None
    assert rep.log_data.ground_truth is not None
    assert rep.readings is not None
    truth = rep.log_data.ground_truth.contact_at(
        0, rep.readings.t_ref_ns + rep.result.t_end * 1e9, rep.perimeter
    )
    k = first.contacts[0]
    assert abs(k.s_end - truth) < 3 * k.sigma_s
    assert any(c.chi2 < first.chi2 for c in rep.result.candidates[1:])
    assert any("need a calibration beyond 3 prior sigmas" in n for n in rep.result.notes)
