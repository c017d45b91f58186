"""`tactloc next-roll` and `localize --advise` on real files (issue 17, part 1)."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from tests.cli import run
from tests.conftest import ROOT, SAMPLE_LOGS, SHAPES

SCHEMA = json.loads((ROOT / "docs" / "schemas" / "next_roll.schema.json").read_text())
KIDNEY = str(SHAPES / "kidney.yaml")
ELLIPSE = str(SHAPES / "ellipse.yaml")
ONE = str(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
SHORT = ",".join(f"{t:.3f}" for t in np.linspace(0.01, 0.8, 80))


@pytest.fixture(scope="module")
def egg(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("egg") / "loc.json"
    r = run("localize", str(SAMPLE_LOGS / "one-finger-ellipse-clean.mcap"), "--shape", ELLIPSE,
            "-o", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    return out


def test_the_egg_twins_are_indistinguishable(egg: Path) -> None:
    r = run("next-roll", str(egg), "--shape", ELLIPSE)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, SCHEMA)
    assert doc["kind"] == "next_roll"
    assert doc["best"] is None
    assert doc["options"] == []
    (pair,) = doc["unseparated"]
    assert pair["reason"] == "indistinguishable"
    assert pair["shift_m"] == pytest.approx(doc["perimeter"] / 2, rel=1e-9)
    assert "no roll tells them apart" in r.stderr


def test_an_ambiguous_kidney_from_a_pipe_gets_a_separating_roll() -> None:
    loc = run("localize", ONE, "--shape", KIDNEY, "--at", SHORT)
    assert loc.returncode == 0, loc.stderr
    assert len(json.loads(loc.stdout)["candidates"]) >= 2
    r = run("next-roll", "-", "--shape", KIDNEY, input=loc.stdout)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, SCHEMA)
    best = doc["best"]
    assert best["separates_all"]
    assert best["finger"] == 0
    assert best["direction"] in ("forward", "backward")
    assert best["delta_u_rad"] == pytest.approx(
        -best["length_m"] / 0.006 * (1 if best["direction"] == "forward" else -1)
    )
    assert len(best["finger_rotation_rad_by_candidate"]) == len(doc["candidates"])
    # a cap below the advised length: nothing separates, exit 3
    capped = run("next-roll", "-", "--shape", KIDNEY, "--max-roll", str(best["length_m"] / 8),
                 input=loc.stdout)  # fmt: skip
    assert capped.returncode == 3, capped.stderr
    assert "no roll of up to" in capped.stderr
    assert json.loads(capped.stdout)["unseparated"]


def test_localize_advise_adds_the_advice(tmp_path: Path) -> None:
    r = run("localize", ONE, "--shape", KIDNEY, "--at", SHORT, "--advise", "--separation", "3")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["kind"] == "localization"
    assert doc["advice"]["separation"] == 3.0
    assert doc["advice"]["best"]["separates_all"]
    assert len(doc["rolled"]) == 1
    assert doc["rolled"][0] > 0  # the log rolls forward


def test_a_refusal_with_advise_writes_the_advice_and_exits_1(tmp_path: Path) -> None:
    out = tmp_path / "advice.json"
    r = run("localize", ONE, "--shape", KIDNEY, "--at", "0.02,0.04", "--advise", "-o", str(out))
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("Error: the readings carry too little")
    assert "(--advise says more)" in lines[0]
    assert "--max-candidates" in lines[0]
    doc = json.loads(out.read_text())
    jsonschema.validate(doc, SCHEMA)
    assert doc["kind"] == "next_roll"
    assert "too little information" in doc["refusal"]
    assert "--max-candidates" in doc["refusal"]  # written as the CLI says it
    assert doc["best"] is not None
    assert doc["best"]["separates_all"]


def test_another_shape_and_bad_options_are_refused(egg: Path) -> None:
    r = run("next-roll", str(egg), "--shape", KIDNEY)
    assert r.returncode == 1
    assert "the localization was computed on outline 'ellipse'" in r.stderr
    r = run("next-roll", str(egg), "--shape", ELLIPSE, "--separation", "-1")
    assert r.returncode == 2
    r = run("next-roll", str(egg), "--shape", ELLIPSE, "--finger", "1")
    assert r.returncode == 2
    assert "--finger = [1] must name fingers of the localization's 1 (0)" in r.stderr
    r = run("next-roll", str(egg), "--shape", ELLIPSE, "--disk-gap", "0")
    assert r.returncode == 2
    assert "--disk-gap" in r.stderr


def test_the_hands_disk_gap_is_echoed(egg: Path) -> None:
    r = run("next-roll", str(egg), "--shape", ELLIPSE, "--disk-gap", "0.05")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, SCHEMA)
    assert doc["disk_gap_m"] == pytest.approx(0.05)
    assert all(o["disks_meet"] is False for o in doc["options"])  # one finger: never


def test_plot_draws_the_advice(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    loc = tmp_path / "loc.json"
    r = run("localize", ONE, "--shape", KIDNEY, "--at", SHORT, "--advise", "-o", str(loc))
    assert r.returncode == 0, r.stderr
    png = tmp_path / "next.png"
    r = run("plot", KIDNEY, str(loc), "-o", str(png))
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000


def test_a_batch_with_advise_writes_the_advice_of_each_refusal() -> None:
    r = run("localize", ONE, ONE, "--shape", KIDNEY, "--at", "0.02,0.04", "--advise",
            "--jobs", "1")  # fmt: skip
    assert r.returncode == 1
    docs = [json.loads(x) for x in r.stdout.splitlines()]
    assert [d["kind"] for d in docs] == ["next_roll", "next_roll"]
    assert all("--max-candidates" in d["refusal"] for d in docs)
    r = run("localize", ONE, "--shape", KIDNEY, "--at", SHORT, "--advise", "--jobs", "1")
    assert r.returncode == 0, r.stderr
    assert "advice" in json.loads(r.stdout)
