"""Scenario documents: defaults, fractions, and pinned refusals."""

from __future__ import annotations

from pathlib import Path

import pytest

from tactloc.errors import ScenarioError
from tactloc.io.scenario_file import load_scenario, scenario_from_mapping

BASE = {"duration": 2.0, "fingers": [{"radius": 0.006, "start": 0.1, "omega": 1.0}]}


def test_defaults_and_fraction() -> None:
    doc = {
        **BASE,
        "fingers": [{"radius": 0.006, "start": {"fraction": 0.25}, "omega": [[0, 1], [1, 2]]}],
    }
    sc = scenario_from_mapping(doc).build(0.4, "kidney")
    assert sc.fingers[0].start_s == pytest.approx(0.1)
    assert sc.contact_rate == 100.0
    assert sc.angle_rate == 250.0
    assert sc.noise_u == 0.0
    assert sc.object_free is False
    assert sc.shape_name == "kidney"
    assert float(sc.fingers[0].omega(0.5)) == pytest.approx(1.5)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"duration": None}, r"field `duration` = None: must be a number"),
        ({"duration": -1}, r"field `duration` = -1: must be > 0"),
        ({"spin": 1}, r"unknown field `spin`; allowed here: duration, errors, fingers, jitter"),
        ({"fingers": []}, r"field `fingers` = \[\]: must be a list of 1 or 2 fingers"),
        ({"fingers": [{"radius": 0.006, "start": 0.1}]}, r"missing field `fingers\[0\].omega`"),
        (
            {"fingers": [{"radius": 0, "start": 0.1, "omega": 1}]},
            r"`fingers\[0\].radius` = 0: must be > 0",
        ),
        (
            {"fingers": [{"radius": 0.006, "start": 0.1, "omega": [[1, 2], [0, 1]]}]},
            r"`fingers\[0\].omega` = .*: times must be strictly increasing",
        ),
        (
            {"fingers": [{"radius": 0.006, "start": 0.1, "omega": "fast"}]},
            r"must be a number \(rad/s\) or a list of \[t, omega\] pairs",
        ),
        (
            {"fingers": [{"radius": 0.006, "start": {"frac": 0.1}, "omega": 1}]},
            r"unknown field `fingers\[0\].start.frac`; allowed here: fraction",
        ),
        ({"rates": {"contact": 0}}, r"`rates.contact` = 0: must be > 0"),
        ({"rates": {"imu": 5}}, r"unknown field `rates.imu`"),
        ({"noise": {"u": -1}}, r"`noise.u` = -1: must be >= 0"),
        ({"noise": {"u": float("nan")}}, r"`noise.u` = nan: must be a finite number"),
        ({"object": {"free": "yes"}}, r"`object.free` = 'yes': must be true or false"),
        ({"seed": -3}, r"`seed` = -3: must be an integer >= 0"),
        ({"wrap_angles": 1}, r"`wrap_angles` = 1: must be true or false"),
    ],
)
def test_bad_scenarios_are_refused(change: dict[str, object], message: str) -> None:
    doc = {**BASE, **change}
    if change.get("duration", 0) is None:
        del doc["duration"]
        message = r"missing field `duration` \(seconds\)"
    with pytest.raises(ScenarioError, match=message):
        scenario_from_mapping(doc).build(0.4)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"nope.yaml: no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: [1\n")
    with pytest.raises(ScenarioError, match=r"bad.yaml: invalid YAML at line 2"):
        load_scenario(bad)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n")
    with pytest.raises(ScenarioError, match=r"list.yaml: a scenario must be a YAML mapping"):
        load_scenario(listy)
    rel = tmp_path / "rel.yaml"
    rel.write_text("shape: shapes/x.yaml\nduration: 1\n")
    assert load_scenario(rel).shape == str(tmp_path / "shapes" / "x.yaml")
