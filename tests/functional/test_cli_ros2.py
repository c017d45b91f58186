"""ROS 2 recordings through --topics, and batch localization over many logs and bags."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from tactloc.api import simulate_log
from tactloc.io.log_file import read_log
from tests.cli import EXACT_MODEL, run
from tests.conftest import SAMPLE_LOGS, SHAPES
from tests.ros2_helpers import map_text, write_bag, write_ros2

KIDNEY = str(SHAPES / "kidney.yaml")
ELLIPSE = str(SHAPES / "ellipse.yaml")


SCENARIO = {
    "duration": 2.5,
    "object": {"free": True, "omega": 0.2},
    "fingers": [
        {"radius": 0.006, "start": 0.02, "omega": 1.5},
        {"radius": 0.005, "start": {"fraction": 0.55}, "omega": -1.2},
    ],
    "rates": {"contact": 120, "angle": 200},
    "noise": {"u": 0.003, "angle": 0.0005},
    "jitter": 0.0003,
}


@pytest.fixture(scope="module")
def trials(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Three simulated trials, each as a format-1 log, a ROS 2 bag directory and a map."""
    root = tmp_path_factory.mktemp("ros2")
    out: dict[str, Path] = {"root": root}
    bags = root / "bags"
    bags.mkdir()
    for seed, shape in ((1, KIDNEY), (2, KIDNEY), (3, ELLIPSE)):
        name = f"trial{seed}"
        log_path = root / f"{name}.mcap"
        simulate_log({**SCENARIO, "seed": seed}, log_path, shape=shape)
        log = read_log(log_path)
        write_bag(log, bags / name)
        write_ros2(log, root / f"{name}-ros2.mcap")
        out[name] = log_path
        (root / "map.yaml").write_text(map_text(log))  # same radii/noise for all three
    out["map"] = root / "map.yaml"
    out["bags"] = bags
    return out


def _best(doc: dict[str, object]) -> list[float]:
    cands = doc["candidates"]
    assert isinstance(cands, list)
    return [k["s_start"] for k in cands[0]["contacts"]]


@pytest.mark.parametrize("form", ["bag", "ros2-file"])
def test_a_ros2_recording_localizes_like_its_format1_log(
    trials: dict[str, Path], form: str
) -> None:
    ref = run("localize", str(trials["trial1"]), "--shape", KIDNEY)
    assert ref.returncode == 0, ref.stderr
    src = trials["bags"] / "trial1" if form == "bag" else trials["root"] / "trial1-ros2.mcap"
    got = run("localize", str(src), "--shape", KIDNEY, "--topics", str(trials["map"]))
    assert got.returncode == 0, got.stderr
    a, b = json.loads(ref.stdout), json.loads(got.stdout)
    assert b["log"] == str(src)
    assert len(a["candidates"]) == len(b["candidates"])
    assert _best(b) == pytest.approx(_best(a), abs=1e-9)
    assert b["candidates"][0]["chi2"] == pytest.approx(a["candidates"][0]["chi2"], rel=1e-6)
    assert b["readings"] == a["readings"]


def test_info_and_plan_grasp_read_a_bag(trials: dict[str, Path]) -> None:
    bag = str(trials["bags"] / "trial1")
    r = run("info", bag, "--topics", str(trials["map"]), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["fingers"] == 2
    assert doc["object_free"] is True
    assert {t["topic"] for t in doc["topics"]} == {
        "/joint_states",
        "/finger0/contact_point",
        "/finger1/contact_angle",
    }
    r = run("plan-grasp", bag, "--topics", str(trials["map"]), "--shape", KIDNEY)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["kind"] == "grasp_plan"


def test_ros2_errors_are_one_line(trials: dict[str, Path], tmp_path: Path) -> None:
    bag = str(trials["bags"] / "trial1")
    r = run("info", bag)
    assert r.returncode == 1
    assert r.stderr.strip() == (
        f"Error: {bag}: a ROS 2 bag directory; say where the finger readings are with "
        "a topic map, --topics (see docs/ros2.md)"
    )
    bad = tmp_path / "map.yaml"
    bad.write_text(
        trials["map"].read_text().replace("/finger1/contact_angle", "/finger1/contact_angel")
    )
    r = run("localize", bag, "--shape", KIDNEY, "--topics", str(bad))
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"Error: {bag}: topic /finger1/contact_angel (map field ")
    assert lines[0].endswith(
        "is not in the recording; similar: /finger1/contact_angle, /finger0/contact_point"
    )


@pytest.mark.slow
def test_a_folder_of_bags_in_one_command(trials: dict[str, Path]) -> None:
    """The docs/ros2.md example: every bag of a folder, JSON Lines in order, worst status."""
    # (radii as stated: this tests reading many bags, not the radius model, and stays quick)
    r = run(
        "localize",
        str(trials["bags"]),
        "--shape",
        KIDNEY,
        "--topics",
        str(trials["map"]),
        *EXACT_MODEL,
    )
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert [d["log"] for d in lines] == [str(trials["bags"] / f"trial{k}") for k in (1, 2, 3)]
    assert [d["kind"] for d in lines[:2]] == ["localization", "localization"]
    # trial 3 was recorded on the ellipse: no location on the kidney fits
    assert lines[2]["kind"] == "error"
    assert lines[2]["exit_status"] == 3
    assert lines[2]["error"].startswith("no pair of locations fits the readings")
    assert all("tactloc_version" in d for d in lines)
    assert r.returncode == 3


def test_batch_over_format1_logs_jobs_agree(trials: dict[str, Path], tmp_path: Path) -> None:
    logs = [str(trials["trial1"]), str(trials["trial2"])]
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"not an mcap file")

    def batch(jobs: str) -> Any:
        return run("localize", *logs, str(broken), "--shape", KIDNEY, *EXACT_MODEL, "--jobs", jobs)

    one, two = batch("1"), batch("2")
    assert one.returncode == two.returncode == 1
    assert one.stdout == two.stdout
    docs = [json.loads(x) for x in one.stdout.splitlines()]
    assert [d["log"] for d in docs] == [*logs, str(broken)]
    assert set(docs[2]) == {"kind", "tactloc_version", "log", "error", "exit_status"}
    assert docs[2]["kind"] == "error"
    assert docs[2]["exit_status"] == 1
    assert docs[2]["error"].startswith(f"{broken}: not an MCAP file (")
    for d, log in zip(docs[:2], logs):
        single = json.loads(
            run(
                "localize",
                log,
                "--shape",
                KIDNEY,
                *EXACT_MODEL,
            ).stdout
        )
        assert d == single


def test_a_folder_of_logs_is_searched(tmp_path: Path) -> None:
    folder = tmp_path / "logs"
    (folder / "day2").mkdir(parents=True)
    shutil.copy(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", folder / "b.mcap")
    shutil.copy(SAMPLE_LOGS / "one-finger-ellipse-clean.mcap", folder / "day2" / "a.mcap")
    (folder / "notes.txt").write_text("not a log")
    out = tmp_path / "out.jsonl"
    r = run("localize", str(folder), "--shape", KIDNEY, "-o", str(out))
    docs = [json.loads(x) for x in out.read_text().splitlines()]
    assert [Path(d["log"]).name for d in docs] == ["b.mcap", "a.mcap"]
    assert docs[0]["kind"] == "localization"
    assert docs[1]["kind"] == "error"
    assert r.returncode == 3
    empty = tmp_path / "empty"
    empty.mkdir()
    r = run("localize", str(empty), "--shape", KIDNEY)
    assert r.returncode == 1
    assert r.stderr.strip() == f"Error: {empty}: the directory holds no .mcap log and no ROS 2 bag"
    r = run(
        "localize",
        str(folder),
        "--shape",
        KIDNEY,
        "--format",
        "mcap",
        "-o",
        str(tmp_path / "x.mcap"),
    )
    assert r.returncode == 2
    assert "--format mcap and --with-input take one log, not many" in r.stderr


def test_a_bag_result_as_foxglove_mcap_with_the_input(
    trials: dict[str, Path], tmp_path: Path
) -> None:
    from mcap.reader import make_reader

    out = tmp_path / "view.mcap"
    bag = str(trials["bags"] / "trial1")
    r = run(
        "localize",
        bag,
        "--shape",
        KIDNEY,
        "--topics",
        str(trials["map"]),
        "--format",
        "mcap",
        "--with-input",
        "-o",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    with open(out, "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert {
        "/tactloc/localization",
        "/tactloc/scene",
        "/joint_states",
        "/finger0/contact_point",
        "/finger1/contact_angle",
    } <= topics


def test_plot_draws_a_bag(trials: dict[str, Path], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    bag = str(trials["bags"] / "trial1")
    out = tmp_path / "rec.png"
    r = run("plot", bag, "--topics", str(trials["map"]), "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_bytes().startswith(b"\x89PNG")
    out2 = tmp_path / "loc.png"
    r = run("plot", KIDNEY, bag, "--topics", str(trials["map"]), "-o", str(out2))
    assert r.returncode == 0, r.stderr
    assert out2.stat().st_size > 1000


def test_which_part_a_bag_comes_from(trials: dict[str, Path]) -> None:
    """Recognition reads bags through the topic map like one-shape localization."""
    bag = str(trials["bags"] / "trial3")  # simulated on the ellipse
    r = run("localize", bag, "--shape", KIDNEY, "--shape", ELLIPSE, "--topics", str(trials["map"]))
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["kind"] == "recognition"
    assert doc["log"] == bag
    assert "ellipse" in doc["fitting"]
    assert doc["recognized"] in ("ellipse", None)
    assert doc["recognized"] != "kidney"
