"""Foxglove-viewable MCAP output: official schemas, strict reading, copied input, the object's pose."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from tactloc.io.foxglove import foxglove_schema
from tactloc.io.log_file import read_log
from tests.cli import run
from tests.conftest import SAMPLE_LOGS, SHAPES

SCHEMAS = {f"foxglove.{n}": foxglove_schema(n) for n in ("SceneUpdate", "FrameTransform")}


def messages(path: Path) -> list[tuple[str, str, bytes, int]]:
    with open(path, "rb") as fh:
        return [
            (ch.topic, sch.name if sch else "", m.data, m.log_time)
            for sch, ch, m in make_reader(fh).iter_messages(log_time_order=False)
        ]


def strict_read(path: Path) -> None:
    with open(path, "rb") as fh:
        for _ in StreamReader(fh, validate_crcs=True).records:
            pass


def check_foxglove(path: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for topic, schema, data, _ in messages(path):
        counts[topic] = counts.get(topic, 0) + 1
        if schema in SCHEMAS:
            jsonschema.validate(json.loads(data), SCHEMAS[schema])
    strict_read(path)
    return counts


def test_schemas_are_the_official_ones() -> None:
    assert SCHEMAS["foxglove.SceneUpdate"]["title"] == "foxglove.SceneUpdate"
    assert "entities" in SCHEMAS["foxglove.SceneUpdate"]["required"]
    assert SCHEMAS["foxglove.FrameTransform"]["required"] == [
        "timestamp",
        "parent_frame_id",
        "child_frame_id",
        "translation",
        "rotation",
    ]


@pytest.mark.slow
def test_localization_scene_transform_and_input(tmp_path: Path) -> None:
    log = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"
    out = tmp_path / "view.mcap"
    r = run(
        "localize",
        str(log),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--format",
        "mcap",
        "--with-input",
        "-o",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    counts = check_foxglove(out)
    assert counts["/tactloc/localization"] == 1
    assert counts["/tactloc/scene"] > 30
    assert counts["/tactloc/object"] > 100
    # --with-input: every input channel with all its messages, and the metadata
    inp: dict[str, int] = {}
    for topic, _, _, _ in messages(log):
        inp[topic] = inp.get(topic, 0) + 1
    for topic, n in inp.items():
        assert counts[topic] == n
    with open(out, "rb") as fh:
        meta = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    assert meta["tactloc"]["fingers"] == "2"
    # the object frame follows the simulated object: at the origin, turning by theta_B
    truth = read_log(log).ground_truth
    assert truth is not None
    for topic, _, data, t in messages(out):
        if topic != "/tactloc/object":
            continue
        tf = json.loads(data)
        theta = 2 * np.arctan2(tf["rotation"]["z"], tf["rotation"]["w"])
        true_theta = np.interp(t, truth.pose_t_ns, truth.pose[:, 2])
        assert abs(np.angle(np.exp(1j * (theta - true_theta)))) < 0.05
        assert np.hypot(tf["translation"]["x"], tf["translation"]["y"]) < 1e-3
    # output messages use the recording's timestamps
    times = [t for topic, _, _, t in messages(out) if topic == "/tactloc/scene"]
    lo, hi = min(t for _, _, _, t in messages(log)), max(t for _, _, _, t in messages(log))
    assert lo <= min(times)
    assert max(times) <= hi


@pytest.mark.slow
def test_plan_scene(tmp_path: Path) -> None:
    out = tmp_path / "plan.mcap"
    r = run(
        "plan-grasp",
        str(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--format",
        "mcap",
        "-o",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    counts = check_foxglove(out)
    assert counts["/tactloc/scene"] > 2
    assert counts["/tactloc/controls/finger0"] == counts["/tactloc/controls/finger1"] > 100


def test_with_input_needs_mcap() -> None:
    r = run(
        "localize",
        str(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"),
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--with-input",
    )
    assert r.returncode == 2
    assert "--with-input goes with --format mcap" in r.stderr
