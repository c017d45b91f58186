"""`tactloc localize` on the sample logs and on logs written in the test."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from tactloc.geometry.profile import Profile
from tactloc.io.log_file import read_log
from tactloc.io.shape_file import load_shape
from tests.cli import EXACT_MODEL, run
from tests.conftest import ROOT, SAMPLE_LOGS, SHAPES
from tests.localize.reference import brute_force_segments
from tests.localize.truth import arc_distance, true_s

SCHEMA = json.loads((ROOT / "docs" / "schemas" / "localization.schema.json").read_text())
ONE_FINGER = sorted(SAMPLE_LOGS.glob("one-finger-*.mcap"))


def shape_of(log: Path) -> Path:
    name = read_log(log).setup.shape
    return SHAPES / f"{name}.yaml"


@pytest.mark.parametrize("log", ONE_FINGER, ids=lambda p: p.stem)
def test_every_one_finger_sample_recovers_the_truth(log: Path) -> None:
    shape = shape_of(log)
    result = run("localize", str(log), "--shape", str(shape))
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    jsonschema.validate(doc, SCHEMA)
    assert doc["shape_sha256"] == load_shape(shape).sha256
    assert doc["fingers"] == 1
    assert doc["readings"] > 200
    data = read_log(log)
    p = doc["perimeter"]
    truth_end = true_s(data, 0, doc["t_ref_ns"], doc["t_end"], p)
    truth_start = true_s(data, 0, doc["t_ref_ns"], doc["t_start"], p)
    best = doc["candidates"][0]
    twins = [c for c in doc["candidates"] if c["chi2"] <= best["chi2"] * 1.01 + 1e-9]
    noisy = float(data.setup.metadata.get("noise_u", "0")) > 0
    errs = []
    for c in twins:  # the truth is the top candidate or tied with a symmetry twin
        k = c["contacts"][0]
        errs.append(
            max(arc_distance(k["s_end"], truth_end, p), arc_distance(k["s_start"], truth_start, p))
        )
        tol = max(0.5e-3, 3 * k["sigma_s"]) if noisy else 1e-6 * p
    assert min(errs) < tol
    if doc["ambiguous"]:
        assert "Warning: ambiguous" in result.stderr


def test_at_two_instants_lists_every_segment() -> None:
    log = SAMPLE_LOGS / "one-finger-ellipse-clean.mcap"
    # the papers' exact model (radius as stated): the reference takes L = r du exactly
    result = run(
        "localize",
        str(log),
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "--at",
        "0.1,2.0",
        *EXACT_MODEL,
    )
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    prof = Profile(load_shape(SHAPES / "ellipse.yaml").curve)
    data = read_log(log)
    t = np.array([0.1, 2.0]) + doc["t_ref_ns"] / 1e9
    f = data.fingers[0]
    u = np.interp(t, f.u.t_ns / 1e9, f.u.value)
    a = np.interp(t, f.angle.t_ns / 1e9, f.angle.value)
    length, theta = -0.006 * (u[1] - u[0]), (a[1] - a[0]) + (u[1] - u[0])
    ref = brute_force_segments(prof, length, theta)
    got = np.sort([c["contacts"][0]["s_start"] for c in doc["candidates"]])
    assert got.size == ref.size == 4
    np.testing.assert_allclose(got, ref, atol=1e-7)
    assert doc["t_start"] == 0.1
    assert doc["t_end"] == 2.0
    assert doc["readings"] == 2


def test_log_from_another_object_exits_3() -> None:
    result = run(
        "localize",
        str(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "clover.yaml"),
    )
    assert result.returncode == 3
    assert result.stderr.startswith("Error: no location fits the readings: the best chi2 is")
    assert result.stdout == ""


def test_mcap_output_and_file_output(tmp_path: Path) -> None:
    log = SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"
    out = tmp_path / "loc.mcap"
    result = run(
        "localize",
        str(log),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--format",
        "mcap",
        "-o",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    with open(out, "rb") as fh:
        msgs = list(make_reader(fh).iter_messages(topics=["/tactloc/localization"]))
    assert len(msgs) == 1
    doc = json.loads(msgs[0][2].data)
    assert doc["kind"] == "localization"
    jsonschema.validate(doc, SCHEMA)
    js = tmp_path / "loc.json"
    assert (
        run("localize", str(log), "--shape", str(SHAPES / "kidney.yaml"), "-o", str(js)).returncode
        == 0
    )
    assert json.loads(js.read_text())["candidates"] == doc["candidates"]


def test_marching_method_from_the_cli() -> None:
    log = SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"
    a = json.loads(run("localize", str(log), "--shape", str(SHAPES / "kidney.yaml")).stdout)
    b = json.loads(
        run(
            "localize", str(log), "--shape", str(SHAPES / "kidney.yaml"), "--method", "marching"
        ).stdout
    )
    assert b["method"] == "marching"
    assert a["candidates"][0]["contacts"][0]["s_end"] == pytest.approx(
        b["candidates"][0]["contacts"][0]["s_end"], abs=1e-9
    )


@pytest.mark.parametrize(
    ("args", "status", "message"),
    [
        (["--at", "0.1"], 1, "--at needs at least 2 instants, not 1"),
        (["--at", "0.5,0.2"], 1, "--at instants must be finite and increasing"),
        (["--at", "0.1,99"], 1, "instant 99 s is outside the span of /finger0/contact, \\[0"),
        (["--at", "x,y"], 2, "is not a comma-separated list of numbers"),
        (["--noise-u", "-1"], 2, "--noise-u = -1.0 must be a finite number >= 0"),
        (
            ["--method", "lm"],
            2,
            "--method = lm does not apply to one finger \\(or a stationary object\\); valid here: search, marching",
        ),
        (["--method", "newton"], 2, "Invalid value for '--method'"),
    ],
)
def test_localize_errors(args: list[str], status: int, message: str) -> None:
    import re

    result = run(
        "localize",
        str(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        *args,
    )
    assert result.returncode == status
    assert re.search(message, result.stderr), result.stderr


def test_one_finger_on_a_free_object_is_refused(tmp_path: Path) -> None:
    from tests.logs_helpers import stamp, write_raw

    meta = {"format": "1", "fingers": "1", "finger0_radius": "0.006", "object_free": "true"}
    msgs = []
    for k in range(20):
        t = k * 10_000_000
        msgs.append(("/finger0/contact", t, {"timestamp": stamp(t), "u": 0.01 * k}))
        msgs.append(("/finger0/angle", t, {"timestamp": stamp(t), "angle": 0.02 * k}))
    log = tmp_path / "free.mcap"
    write_raw(log, meta, msgs)
    result = run("localize", str(log), "--shape", str(SHAPES / "ellipse.yaml"))
    assert result.returncode == 1
    assert "one finger on a free object cannot be localized" in result.stderr


TWO_FINGER = sorted(SAMPLE_LOGS.glob("two-finger-*.mcap"))


@pytest.mark.parametrize("log", TWO_FINGER, ids=lambda p: p.stem)
def test_every_two_finger_sample_recovers_the_truth(log: Path) -> None:
    shape = shape_of(log)
    result = run("localize", str(log), "--shape", str(shape))
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    jsonschema.validate(doc, SCHEMA)
    assert doc["fingers"] == 2
    assert doc["object_free"] is True
    data = read_log(log)
    p = doc["perimeter"]
    truths = [true_s(data, i, doc["t_ref_ns"], doc["t_end"], p) for i in range(2)]
    best = doc["candidates"][0]
    twins = [
        c for c in doc["candidates"] if c["feasible"] and c["chi2"] <= best["chi2"] * 1.01 + 1e-9
    ]

    def worst(c: dict) -> float:  # type: ignore[type-arg]
        return max(
            arc_distance(k["s_end"], t, p) - max(0.5e-3, 3 * k["sigma_s"])
            for k, t in zip(c["contacts"], truths, strict=True)
        )

    assert min(worst(c) for c in twins) < 0
    assert len(best["covariance"]) == 2
    assert abs(best["object_angular_velocity"] - 0.25) < 0.15


def test_two_finger_at_three_instants_lists_every_pair(tmp_path: Path) -> None:
    from tests.localize.reference2 import brute_force_pairs

    log = SAMPLE_LOGS / "two-finger-ellipse-clean.mcap"
    result = run(
        "localize",
        str(log),
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "--at",
        "0.1,1.2,2.5",
        "--no-calibrated",
        *EXACT_MODEL,
    )
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    data = read_log(log)
    prof = Profile(load_shape(SHAPES / "ellipse.yaml").curve)
    t = np.array([0.1, 1.2, 2.5]) + doc["t_ref_ns"] / 1e9
    vals = []
    for i, f in enumerate(data.fingers):
        u = np.interp(t, f.u.t_ns / 1e9, f.u.value)
        a = np.interp(t, f.angle.t_ns / 1e9, f.angle.value)
        vals.append((-data.setup.radii[i] * (u - u[0]), (a - a[0]) + (u - u[0])))
    d = vals[0][1] - vals[1][1]
    ref = brute_force_pairs(prof, vals[0][0][1:], vals[1][0][1:], d[1:])
    got = np.array(
        [[c["contacts"][0]["s_start"], c["contacts"][1]["s_start"]] for c in doc["candidates"]]
    )
    p = prof.perimeter
    assert len(ref) >= 2
    assert len(got) == len(ref)
    for x in ref:
        assert np.any(np.all(np.abs((got - x + p / 2) % p - p / 2) < 1e-7, axis=1))


def test_lm_baseline_from_the_cli() -> None:
    log = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"
    result = run(
        "localize",
        str(log),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--method",
        "lm",
        "--starts",
        "20",
        "--seed",
        "3",
    )
    assert result.returncode in (0, 3), result.stderr
    if result.returncode == 0:
        assert json.loads(result.stdout)["method"] == "lm"


def test_method_that_does_not_apply_is_refused() -> None:
    result = run(
        "localize",
        str(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--method",
        "marching",
    )
    assert result.returncode == 2
    assert (
        "--method = marching does not apply to two fingers on a free object; valid here: search, global, lm"
        in result.stderr
    )


def test_impossible_pairs_stay_listed_after_the_feasible_ones() -> None:
    log = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"
    result = run(
        "localize",
        str(log),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--at",
        "0.1,1.2,2.5",
        "--no-calibrated",
        "--max-candidates",
        "0",  # three instants leave many candidates: list them all
    )
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    flags = [c["feasible"] for c in doc["candidates"]]
    assert False in flags
    assert flags == sorted(flags, reverse=True)  # feasible first
    for c in doc["candidates"]:
        if not c["feasible"]:
            assert re.search(
                r"the two (contacts would meet or cross|disks would overlap) at t = ", c["reason"]
            )
    feasible = [c for c in doc["candidates"] if c["feasible"]]
    assert doc["ambiguous"] == (len(feasible) > 1)
