"""Typed results to JSON and back; the reader names the field it cannot use."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from tactloc.api import localize, plan_grasp_from
from tactloc.errors import ResultError
from tactloc.io.output import dumps
from tactloc.io.results import (
    localization_from_json,
    localization_to_json,
    plan_from_json,
    plan_to_json,
    read_localization,
)
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"


@pytest.fixture(scope="module")
def two_finger() -> Any:
    return localize(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap", KIDNEY)


def test_a_localization_survives_json(two_finger: Any) -> None:
    text = dumps(localization_to_json(two_finger))
    back = read_localization("loc.json", text)
    assert back.result == two_finger.result  # every candidate, contact and covariance
    assert (back.shape, back.shape_sha256, back.notes) == (
        two_finger.shape,
        two_finger.shape_sha256,
        two_finger.notes,
    )
    assert back.profile is None
    again = json.loads(dumps(localization_to_json(back)))
    assert again == json.loads(text)


def test_a_continuum_keeps_its_ranges_and_infinite_sigma() -> None:
    rep = localize(SAMPLE_LOGS / "one-finger-ellipse-clean.mcap", SHAPES / "ellipse.yaml")
    back = read_localization("x", dumps(localization_to_json(rep)))
    assert back.result == rep.result
    sig = [k.sigma_s for c in back.result.candidates for k in c.contacts]
    assert all(s > 0 and (math.isfinite(s) or s == math.inf) for s in sig)


def test_a_plan_survives_json(two_finger: Any) -> None:
    plan = plan_grasp_from(two_finger, KIDNEY)
    assert plan.profile is two_finger.profile  # planned on the localization's own profile
    doc = json.loads(dumps(plan_to_json(plan)))
    back = plan_from_json(doc, "plan.json")
    assert back.plan.targets == plan.plan.targets
    assert back.plan.duration == plan.plan.duration
    for a, b in zip(back.plan.controls, plan.plan.controls, strict=True):
        assert a.t.tolist() == b.t.tolist()
        assert a.omega.tolist() == b.omega.tolist()
    assert (back.t_ref_ns, back.t_start) == (plan.t_ref_ns, plan.t_start)


def _doc(two_finger: Any) -> dict[str, Any]:
    return json.loads(dumps(localization_to_json(two_finger)))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(kind="grasp_plan"), r"expected a localization \(kind: localization\)"),
        (lambda d: d.update(format=2), r"localization format 2 is not supported \(1 is\)"),
        (lambda d: d.pop("t_end"), r"the localization lacks the field `t_end`"),
        (lambda d: d.update(candidates=[]), r"the localization has no candidates"),
        (
            lambda d: d["candidates"][0]["contacts"][1].pop("s_end"),
            r"lacks the field `candidates\[0\]\.contacts\[1\]\.s_end`",
        ),
        (
            lambda d: d["candidates"][0]["contacts"][0].update(s_start="x"),
            r"field `candidates\[0\]\.contacts\[0\]\.s_start` = 'x' must be a number",
        ),
        (
            lambda d: d["candidates"][0]["contacts"][0].update(point_end=[1]),
            r"field `candidates\[0\]\.contacts\[0\]\.point_end` = \[1\] must be a pair of numbers",
        ),
        (
            lambda d: d["candidates"][0].update(dof=1.5),
            r"field `candidates\[0\]\.dof` = 1.5 must be an integer",
        ),
        (
            lambda d: d["candidates"][0].update(covariance=[[1, 0]]),
            r"field `candidates\[0\]\.covariance` = \[\[1, 0\]\] must be a 2x2 matrix",
        ),
        (lambda d: d.update(candidates={}), r"field `candidates` must be a list"),
    ],
)
def test_bad_localizations_are_refused_naming_the_field(
    two_finger: Any, change: Any, message: str
) -> None:
    doc = _doc(two_finger)
    change(doc)
    with pytest.raises(ResultError, match=r"^loc.json: .*" + message):
        localization_from_json(doc, "loc.json")


def test_not_json_names_the_place() -> None:
    with pytest.raises(
        ResultError, match=r"^x.json: not a JSON document \(Expecting value at line 1\)"
    ):
        read_localization("x.json", "nope")


def test_bad_plans_are_refused_naming_the_field(two_finger: Any) -> None:
    doc = json.loads(dumps(plan_to_json(plan_grasp_from(two_finger, KIDNEY))))
    doc["controls"][0]["omega"] = ["fast"]
    with pytest.raises(
        ResultError, match=r"field `controls\[0\]\.omega` must be a list of numbers"
    ):
        plan_from_json(doc, "plan.json")
    doc["controls"] = doc["controls"][1:]
    with pytest.raises(ResultError, match=r"a grasp plan has two targets and two controls"):
        plan_from_json(doc, "plan.json")
    with pytest.raises(ResultError, match=r"expected a grasp plan \(kind: grasp_plan\)"):
        plan_from_json({"kind": "localization"}, "plan.json")
