"""`tactloc calibrate` (issue 15, item 7): a hand calibrated once, used everywhere."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from tactloc.api import calibrate, localize
from tactloc.errors import CalibrationError
from tactloc.geometry.profile import Profile
from tactloc.io.calibration_file import load_calibration, parse_calibration, write_calibration
from tactloc.io.log_file import write_log
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.calibration import Estimate, combine, likelihood
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate
from tests.cli import run
from tests.conftest import SHAPES
from tests.localize.truth import arc_distance, true_s

KIDNEY = SHAPES / "kidney.yaml"
#: the hand's true radius and how far off its nominal (stated) one is: 3 %
TRUE_RADIUS = 0.006
STATED_ERROR = 0.03
SPEEDS = PiecewiseLinear(np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.5, 2.5, 1.5, 2.5]))


def _log(tmp: Path, profile: Profile, k: int, lag: float = 0.012) -> Path:
    sc = Scenario(
        fingers=(FingerMotion(TRUE_RADIUS, 0.021 * k + 0.01, SPEEDS),),
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=100 + k,
        errors=SensorErrors(radius=(STATED_ERROR,), latency=(lag,)),
    )
    path = tmp / f"hand-{k}.mcap"
    write_log(simulate(sc, profile).log, path)
    return path


@pytest.fixture(scope="module")
def hand(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path], list[Path]]:
    tmp = tmp_path_factory.mktemp("hand")
    profile = Profile(load_shape(KIDNEY).curve)
    logs = [_log(tmp, profile, k) for k in range(10)]
    fresh = [_log(tmp, profile, k) for k in (11, 13)]
    return tmp, logs, fresh


def test_likelihood_divides_the_prior_out() -> None:
    # a posterior N(0.02, 0.01^2) under a prior N(0, 0.02^2): the data said N(0.0267, 0.0115^2)
    m, s = likelihood(Estimate(0.02, 0.01, 0.0, 0.02)) or (0.0, 0.0)
    assert m == pytest.approx(0.02 * (1 / 0.01**2) / (1 / 0.01**2 - 1 / 0.02**2))
    assert s == pytest.approx((1 / 0.01**2 - 1 / 0.02**2) ** -0.5)
    assert likelihood(Estimate(0.0, 0.02, 0.0, 0.02)) is None  # the prior came back: no data
    # disagreeing logs: the combined sigma is scaled by their scatter
    got = combine([Estimate(0.0, 0.001, 0.0, 1e9), Estimate(0.01, 0.001, 0.0, 1e9)])
    assert got is not None
    mean, sigma, scatter, n = got
    assert (mean, n) == (pytest.approx(0.005), 2)
    assert scatter == pytest.approx(np.sqrt(0.005**2 * 2 / 0.001**2))
    assert sigma == pytest.approx(0.001 / np.sqrt(2) * scatter)


def test_ten_logs_recover_the_hand_and_fresh_logs_use_it(
    hand: tuple[Path, list[Path], list[Path]],
) -> None:
    tmp, logs, fresh = hand
    cal = calibrate([str(p) for p in logs], KIDNEY, jobs=1)
    f = cal.fingers[0]
    assert f.radius == pytest.approx(TRUE_RADIUS * (1 + STATED_ERROR))
    assert abs(f.radius_effective - TRUE_RADIUS) <= 3 * f.radius_error_sigma * f.radius
    assert f.latency is not None
    assert f.latency_sigma is not None
    assert abs(f.latency - 0.012) <= 3 * f.latency_sigma
    # logs whose location stays ambiguous (two candidates) are skipped, and listed
    assert f.logs >= 6
    assert f.logs + len(cal.skipped) == 10
    assert all("ambiguous" in why for _, why in cal.skipped)
    out = tmp / "hand.yaml"
    write_calibration(cal, out)
    back = load_calibration(out)
    assert back.fingers[0].radius_error == pytest.approx(f.radius_error)
    for path in fresh:
        rep = localize(path, KIDNEY, calibration=out)
        assert rep.result.radius_sigma_source == "calibration"
        assert rep.result.latency_source == "calibration"
        k = rep.result.candidates[0].contacts[0]
        assert rep.log_data is not None
        assert rep.readings is not None
        s_true = true_s(rep.log_data, 0, rep.readings.t_ref_ns, rep.result.t_end, rep.perimeter)
        assert arc_distance(k.s_end, s_true, rep.perimeter) <= 3 * k.sigma_s
        assert k.radius_fitted is not None
        assert k.radius_sigma is not None
        assert abs(k.radius_fitted - TRUE_RADIUS) <= 3 * k.radius_sigma


def test_the_command_writes_the_file_and_localize_takes_it(
    hand: tuple[Path, list[Path], list[Path]],
) -> None:
    tmp, logs, fresh = hand
    out = tmp / "cli-hand.yaml"
    r = run("calibrate", *map(str, logs[:3]), "--shape", str(KIDNEY), "-o", str(out), "-j", "1")
    assert r.returncode == 0, r.stderr
    assert load_calibration(out).fingers[0].logs >= 2
    r = run("localize", str(fresh[0]), "--shape", str(KIDNEY), "--calibration", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["radius_prior"]["source"] == "calibration"
    r = run("calibrate", str(fresh[0]), "--shape", str(KIDNEY), "-j", "1")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    schema = json.loads(
        (SHAPES.parent / "docs" / "schemas" / "calibration.schema.json").read_text()
    )
    jsonschema.validate(doc, schema)
    assert doc["kind"] == "calibration"


def test_bad_calibration_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(
        CalibrationError, match=r"x.yaml: field `kind` = 'plan': must be 'calibration'"
    ):
        parse_calibration({"kind": "plan"}, "x.yaml")
    good = {"kind": "calibration", "format": 1, "fingers": [{"radius": 0.006}]}
    with pytest.raises(CalibrationError, match=r"missing field `fingers\[0\].radius_error`"):
        parse_calibration(good, "x.yaml")
    bad = {
        "kind": "calibration",
        "format": 1,
        "fingers": [{"radius": 0.006, "radius_error": 0.9, "radius_error_sigma": 0.01}],
    }
    with pytest.raises(CalibrationError, match=r"`fingers\[0\].radius_error` = 0.9: must lie in"):
        parse_calibration(bad, "x.yaml")
    r = run(
        "localize",
        str(SHAPES.parent / "sample_logs" / "one-finger-kidney-noisy.mcap"),
        "--shape",
        str(KIDNEY),
        "--calibration",
        str(tmp_path / "missing.yaml"),
    )
    assert r.returncode == 1
    assert "missing.yaml" in r.stderr
    assert "Traceback" not in r.stderr


def test_a_topic_map_names_its_calibration(tmp_path: Path) -> None:
    from tactloc.api import _calibration_of
    from tactloc.io.topic_map import parse_topic_map

    finger = {
        "radius": 0.006,
        "angle": {"topic": "/a", "field": "data"},
        "contact": {"topic": "/c", "field": "data"},
    }
    source = str(tmp_path / "map.yaml")
    tmap = parse_topic_map({"fingers": [finger], "calibration": "hand.yaml"}, source)
    assert tmap.calibration == tmp_path / "hand.yaml"
    write_calibration(
        calibrate_doc := parse_calibration(
            {
                "kind": "calibration",
                "format": 1,
                "fingers": [{"radius": 0.006, "radius_error": -0.02, "radius_error_sigma": 0.002}],
            },
            "x",
        ),
        tmp_path / "hand.yaml",
    )
    _, cal = _calibration_of(tmap, None)
    assert cal is not None
    assert cal.fingers[0].radius_error == calibrate_doc.fingers[0].radius_error
    prior = cal.fingers[0].prior(0.006)
    assert (prior.mean, prior.sigma) == (pytest.approx(-0.02), pytest.approx(0.002))
    assert prior.latency_sigma == 0.0
