"""Spikes are not slips (issue 15, item 5): isolated outliers are left out and reported."""

from __future__ import annotations

import numpy as np
import pytest

from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.fit import MAX_OUTLIER_RUN, outliers
from tactloc.localize.noise import FingerPrior, Noise
from tactloc.localize.readings import readings_at
from tactloc.localize.run import localize_readings
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate
from tests.conftest import SHAPES
from tests.localize.truth import arc_distance, true_s


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve)


def test_isolated_spikes_are_outliers_and_a_step_is_not() -> None:
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 1.0, 300)
    spiked = z.copy()
    spiked[[10, 11, 150, 299]] += 30.0
    # the last reading's spike may be a slip's first step: never rejected at the ends
    assert np.flatnonzero(outliers(spiked)).tolist() == [10, 11, 150]
    assert not outliers(z).any()
    step = z.copy()
    step[100 : 100 + MAX_OUTLIER_RUN + 1] += 30.0  # a lasting step: a slip, not spikes
    assert not outliers(step).any()
    many = z.copy()
    many[::10] += 30.0  # 10 %: a misfit, left to the chi2 test
    assert not outliers(many).any()
    # a noise stated 3x too small: the scale is the residuals' own
    assert np.flatnonzero(outliers(3 * spiked)).tolist() == [10, 11, 150]


@pytest.mark.parametrize("fingers", [1, 2])
@pytest.mark.parametrize("seed", [0, 3])
def test_one_percent_of_spikes_leave_the_answer_within_3_sigma(
    kidney: Profile, fingers: int, seed: int
) -> None:
    if fingers == 1:
        motion = (FingerMotion(0.006, 0.03 + 0.05 * seed, PiecewiseLinear.constant(2.0)),)
        kw: dict[str, object] = {}
    else:
        motion = (
            FingerMotion(0.006, 0.03, PiecewiseLinear.constant(2.0)),
            FingerMotion(0.005, 0.19, PiecewiseLinear.constant(-1.9)),
        )
        kw = {"object_free": True, "object_omega": PiecewiseLinear.constant(0.25)}
    sc = Scenario(
        fingers=motion,
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=seed,
        errors=SensorErrors(spike_fraction=0.01, spike_size=0.1),
        **kw,  # type: ignore[arg-type]
    )
    log = simulate(sc, kidney).log
    rd = readings_at(log)
    loc = localize_readings(
        kidney,
        rd,
        Noise(0.004, 0.0005),
        object_free=fingers == 2,
        calibrated=True,
        max_candidates=None,
        priors=(FingerPrior(0.03),) * fingers,
    )
    assert loc.consistent_until is None  # no slip is claimed
    best = loc.candidates[0]
    assert best.outliers
    assert any("isolated spikes" in n for n in loc.notes)
    for k in best.contacts:
        truth = true_s(log, k.finger, rd.t_ref_ns, loc.t_end, kidney.perimeter)
        assert arc_distance(k.s_end, truth, kidney.perimeter) <= 3 * k.sigma_s


def test_a_continuation_may_reject_runs_at_the_ends_and_count_earlier_readings() -> None:
    rng = np.random.default_rng(1)
    z = rng.normal(0.0, 1.0, 50)
    z[[0, 20, 35, 49]] += 30.0
    # alone: the runs at either end stay (a slip's step?) and 2 of 50 are at the 5 % cap
    assert np.flatnonzero(outliers(z)).tolist() == [20, 35]
    # a continuation knows what came before and leaves its last readings out, pending
    # (4 of 50 are over the cap of this log alone ...)
    assert not outliers(z, ends=True).any()
    # ... not of the earlier logs' readings too, with which it is judged as one fit
    budget = 0.05 * (50 + 300)
    assert np.flatnonzero(outliers(z, budget, ends=True)).tolist() == [0, 20, 35, 49]
