"""A contact angle's gain (u recorded as (1 + g) u): fitted on a stationary object, never a
confident wrong answer (issue 15, item 6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tactloc.api import localize, simulate_log
from tactloc.errors import NoSolutionError
from tests.conftest import SHAPES

KIDNEY = SHAPES / "kidney.yaml"


def _scenario(seed: int, errors: dict[str, float]) -> dict[str, object]:
    """The realism benchmark's one-finger case (benchmarks/realism.py)."""
    a = float(np.random.default_rng([seed, 7]).uniform(0.0, 1.0))
    return {
        "shape": str(KIDNEY),
        "duration": 3.0,
        "rates": {"contact": 100, "angle": 250},
        "noise": {"u": 0.004, "angle": 0.0005},
        "jitter": 0.0005,
        "seed": seed,
        "fingers": [
            {
                "radius": 0.006,
                "start": {"fraction": a},
                "omega": [[0.0, 1.5], [1.0, 2.5], [2.0, 1.5], [3.0, 2.5]],
            }
        ],
        "errors": errors,
    }


def _nearest_z(path: Path, **options: float) -> float:
    rep = localize(path, KIDNEY, **options)
    truth = rep.log_data.ground_truth if rep.log_data else None
    assert truth is not None
    assert rep.readings is not None
    t_ns = rep.readings.t_ref_ns + rep.result.t_end * 1e9
    p = rep.perimeter
    out = []
    for c in rep.result.candidates:
        k = c.contacts[0]
        d = (k.s_end - truth.contact_at(0, t_ns, p)) % p
        out.append(min(d, p - d) / k.sigma_s)
    return min(out)


@pytest.mark.parametrize(("seed", "errors"), [(1, {"u_gain": 0.03}), (2, {"u_drift": 0.0067})])
def test_a_gain_or_drift_is_no_confident_wrong_answer(
    tmp_path: Path, seed: int, errors: dict[str, float]
) -> None:
    path = tmp_path / "g.mcap"
    simulate_log(_scenario(seed, errors), path)
    # taken as exact, u's scale put this log 58 (drift: 6.5) sigma off
    assert _nearest_z(path, gain_sigma=0.0) > 5.0
    refusal = ""
    try:
        z = _nearest_z(path)
    except NoSolutionError as exc:
        refusal, z = str(exc), 0.0
    assert z <= 5.0
    assert not refusal or "calibration" in refusal


def test_the_gain_is_fitted_and_reported(tmp_path: Path) -> None:
    path = tmp_path / "g.mcap"
    simulate_log(_scenario(0, {"u_gain": 0.015}), path)
    rep = localize(path, KIDNEY)
    k = rep.result.candidates[0].contacts[0]
    assert k.u_gain is not None
    assert k.u_gain_sigma is not None
    assert abs(k.u_gain - 0.015) <= 3 * k.u_gain_sigma
    assert rep.result.gain_sigma == (0.01,)
    assert rep.result.gain_source == "default"
    # the effective radius is the physical one: r (1 + eps) (1 + g)
    assert k.radius_fitted is not None
    assert k.radius_sigma is not None
    assert abs(k.radius_fitted - 0.006) <= 3 * k.radius_sigma


def test_a_gain_beyond_its_prior_is_named(tmp_path: Path) -> None:
    """3 % is 3 prior sigmas: the fit stops there, so the location is not reported."""
    path = tmp_path / "g.mcap"
    simulate_log(_scenario(0, {"u_gain": 0.03}), path)
    with pytest.raises(NoSolutionError, match=r"contact angle recorded \+[23]\.\d% off its scale"):
        localize(path, KIDNEY)


def test_two_finger_refusals_that_name_a_radius_mention_the_gain(tmp_path: Path) -> None:
    """On a free object the gain is not fitted by default: a 3 % gain reads as radii far off."""
    doc = _scenario(0, {"u_gain": 0.03})
    a = doc["fingers"][0]["start"]["fraction"]  # type: ignore[index]
    doc["object"] = {"free": True, "omega": 0.25}
    doc["fingers"] = [
        doc["fingers"][0],  # type: ignore[index]
        {
            "radius": 0.005,
            "start": {"fraction": (a + 0.5) % 1.0},
            "omega": [[0.0, -1.5], [1.5, -2.5], [3.0, -1.5]],
        },
    ]
    path = tmp_path / "g2.mcap"
    simulate_log(doc, path)
    with pytest.raises(NoSolutionError, match=r"`gain_sigma` fits its gain\): a calibration"):
        localize(path, KIDNEY)


def test_a_bad_gain_width_is_refused() -> None:
    from tactloc.localize.noise import resolve_priors
    from tactloc.series import LogSetup

    with pytest.raises(
        ValueError, match=r"`gain_sigma` = 0.7 must be a relative 1-sigma below 0.5"
    ):
        resolve_priors(None, None, LogSetup.of((0.006,), False), None, 0.7)
    with pytest.raises(ValueError, match=r"`gain_sigma` = -0.1 must be a finite number >= 0"):
        resolve_priors(None, None, LogSetup.of((0.006,), False), None, -0.1)
