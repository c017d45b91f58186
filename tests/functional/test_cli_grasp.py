"""`tactloc antipodal` and `tactloc plan-grasp`, including the localize | plan-grasp pipeline."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tactloc.geometry.profile import Profile
from tactloc.io.log_file import read_log
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.cli import Result
from tests.cli import run as run_cli
from tests.conftest import SAMPLE_LOGS, SHAPES

TWO_FINGER = sorted(SAMPLE_LOGS.glob("two-finger-*.mcap"))


def run(*args: str, stdin: str | None = None) -> Result:
    return run_cli(*args, input=stdin)


def shape_of(log: Path) -> Path:
    return SHAPES / f"{read_log(log).setup.shape}.yaml"


@pytest.mark.slow
@pytest.mark.parametrize("log", TWO_FINGER, ids=lambda p: p.stem)
def test_pipeline_plan_passes_the_simulator(log: Path) -> None:
    shape = shape_of(log)
    cmd = (
        f"{sys.executable} -m tactloc.cli localize {log} --shape {shape} | "
        f"{sys.executable} -m tactloc.cli plan-grasp --shape {shape} - --max-omega 4"
    )
    out = subprocess.run(cmd, shell=True, capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    plan = json.loads(out.stdout)
    assert plan["kind"] == "grasp_plan"
    assert plan["assumes"] == "constant object angular velocity"
    assert plan["shape_sha256"] == load_shape(shape).sha256
    prof = Profile(load_shape(shape).curve)
    p = prof.perimeter
    starts = [st["s"] for st in sorted(plan["start"], key=lambda x: x["finger"])]
    ctrls = sorted(plan["controls"], key=lambda c: c["finger"])
    for c in ctrls:
        assert max(abs(w) for w in c["omega"]) <= 4 + 1e-9
    sc = Scenario(
        fingers=tuple(
            FingerMotion(
                c["radius"], starts[i], PiecewiseLinear(np.array(c["t"]), np.array(c["omega"]))
            )
            for i, c in enumerate(ctrls)
        ),
        duration=plan["duration"],
        object_omega=PiecewiseLinear.constant(plan["object_angular_velocity"]),
        object_free=True,
    )
    sim = simulate(sc, prof)
    for i, target in enumerate(sorted(plan["targets"], key=lambda x: x["finger"])):
        end = float(sim.paths[i](np.array([plan["duration"]]))[0])
        err = (end - target["s"] + p / 2) % p - p / 2
        assert abs(err) < 1e-4 * p
    assert plan["grasp"]["margin"] > 0


def test_plan_from_a_log_and_as_mcap(tmp_path: Path) -> None:
    log = SAMPLE_LOGS / "two-finger-ellipse-clean.mcap"
    out = tmp_path / "plan.mcap"
    r = run(
        "plan-grasp",
        str(log),
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "--format",
        "mcap",
        "-o",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "Warning: the localization is ambiguous" in r.stderr  # the ellipse's twin
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        topics = {c.topic for _, c, _ in reader.iter_messages()}
    assert {
        "/tactloc/grasp_plan",
        "/tactloc/controls/finger0",
        "/tactloc/controls/finger1",
    } <= topics


def test_plan_errors(tmp_path: Path) -> None:
    loc = run(
        "localize",
        str(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "kidney.yaml"),
    )
    assert loc.returncode == 0
    r = run("plan-grasp", "-", "--shape", str(SHAPES / "ellipse.yaml"), stdin=loc.stdout)
    assert r.returncode == 1
    assert "the localization was computed on outline 'kidney'" in r.stderr
    assert "not on 'ellipse'" in r.stderr
    r = run(
        "plan-grasp",
        "-",
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--max-width",
        "0.01",
        stdin=loc.stdout,
    )
    assert r.returncode == 3
    assert r.stderr.startswith("Error: no force-closure grasp exists")
    r = run("plan-grasp", "-", "--shape", str(SHAPES / "kidney.yaml"), stdin="{not json")
    assert r.returncode == 1
    assert "<stdin>: not a JSON document" in r.stderr
    one = run(
        "localize",
        str(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "kidney.yaml"),
    )
    r = run("plan-grasp", "-", "--shape", str(SHAPES / "kidney.yaml"), stdin=one.stdout)
    assert r.returncode == 1
    assert "a grasp needs a two-finger localization, not 1 finger" in r.stderr
    r = run(
        "plan-grasp",
        "-",
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--object-omega",
        "9",
        stdin=loc.stdout,
    )
    assert r.returncode == 1
    assert "at or beyond --max-omega" in r.stderr
    shape_doc = run("shape", "check", "--json", str(SHAPES / "kidney.yaml")).stdout
    r = run("plan-grasp", "-", "--shape", str(SHAPES / "kidney.yaml"), stdin=shape_doc)
    assert r.returncode == 1
    assert "expected a localization (kind: localization), not 'shape'" in r.stderr


def test_antipodal_json() -> None:
    r = run("antipodal", str(SHAPES / "ellipse.yaml"), "--json", "--friction", "0.3")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["kind"] == "antipodal"
    assert doc["friction"] == 0.3
    assert len(doc["pairs"]) == 2
    for pp in doc["pairs"]:
        assert set(pp) >= {"s", "points", "width", "tolerance_s", "stability"}
    text = run("antipodal", str(SHAPES / "clover.yaml"))
    assert text.returncode == 0
    assert "clover: 16 antipodal pairs" in text.stdout
    bad = run("antipodal", str(SHAPES / "ellipse.yaml"), "--friction", "-1")
    assert bad.returncode == 2
    assert "--friction = -1.0 must be a finite number > 0" in bad.stderr


def test_plan_validates_against_its_schema() -> None:
    import jsonschema

    from tests.conftest import ROOT

    schema = json.loads((ROOT / "docs" / "schemas" / "grasp_plan.schema.json").read_text())
    r = run(
        "plan-grasp",
        str(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "kidney.yaml"),
    )
    assert r.returncode == 0, r.stderr
    jsonschema.validate(json.loads(r.stdout), schema)
