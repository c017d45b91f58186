"""`tactloc simulate` and `tactloc info` on real files."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from tests.cli import run
from tests.conftest import SAMPLE_LOGS, SHAPES


def test_simulate_from_options_then_info(tmp_path: Path) -> None:
    out = tmp_path / "trial.mcap"
    result = run(
        "simulate",
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "--duration",
        "1.5",
        "--radius",
        "0.006",
        "--start-fraction",
        "0.1",
        "--omega",
        "2.0",
        "--noise-u",
        "0.004",
        "-o",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    info = run("info", "--json", str(out))
    assert info.returncode == 0, info.stderr
    doc = json.loads(info.stdout)
    assert doc["kind"] == "log_info"
    assert doc["fingers"] == 1
    assert doc["finger_radius"] == [0.006]
    assert doc["object_free"] is False
    assert doc["ground_truth"] is True
    assert abs(doc["duration"] - 1.5) < 0.02
    topics = {t["topic"]: t for t in doc["topics"]}
    assert topics["/finger0/contact"]["messages"] in range(148, 152)
    assert abs(topics["/finger0/angle"]["rate_hz"] - 250) < 1
    assert doc["metadata"]["noise_u"] == "0.004"


def test_info_text_on_a_two_finger_sample() -> None:
    result = run("info", str(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"))
    assert result.returncode == 0, result.stderr
    assert "fingers:      2 (radius 6 mm, 5 mm)" in result.stdout
    assert "object:       free, shape kidney" in result.stdout
    assert "/finger1/angle" in result.stdout
    assert "ground truth: yes" in result.stdout


def test_simulate_scenario_with_overrides(tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    scen = SAMPLE_LOGS / "scenarios" / "two-finger-ellipse-clean.yaml"
    result = run("simulate", str(scen), "--duration", "1.0", "--seed", "9", "-o", str(out))
    assert result.returncode == 0, result.stderr
    doc = json.loads(run("info", "--json", str(out)).stdout)
    assert doc["fingers"] == 2
    assert doc["object_free"] is True
    assert doc["duration"] < 1.01


def test_impossible_scenario_is_one_error_line_and_no_file(tmp_path: Path) -> None:
    out = tmp_path / "never.mcap"
    out.write_bytes(b"keep me")
    result = run(
        "simulate",
        "--shape",
        str(SHAPES / "kidney.yaml"),
        "--duration",
        "3",
        "--radius",
        "0.012",
        "--start",
        "0.17",
        "--omega",
        "2.0",
        "-o",
        str(out),
    )
    assert result.returncode == 1
    assert result.stderr.startswith("Error: impossible scenario: finger 0 (radius 0.012 m)")
    assert len(result.stderr.strip().splitlines()) == 1
    assert out.read_bytes() == b"keep me"  # an existing output is never clobbered by a failure
    assert list(tmp_path.iterdir()) == [out]


def test_simulate_errors(tmp_path: Path) -> None:
    r = run("simulate", "--duration", "1", "-o", str(tmp_path / "x.mcap"))
    assert r.returncode == 1
    assert "no shape: give `shape:` in the scenario or --shape" in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: 1\nfingers: [{radius: 0.006, start: 0.1, omega: 1, spin: 2}]\n")
    r = run(
        "simulate",
        str(bad),
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "-o",
        str(tmp_path / "x.mcap"),
    )
    assert r.returncode == 1
    assert (
        "unknown field `fingers[0].spin`; allowed here: angle, contact_latency, "
        "contact_latency_sigma, omega, radius, radius_sigma, start" in r.stderr
    )
    r = run(
        "simulate",
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "--duration",
        "1",
        "--omega",
        "a,b",
        "--radius",
        "0.006",
        "--start",
        "0",
        "-o",
        str(tmp_path / "x.mcap"),
    )
    assert r.returncode == 2
    assert "is not a comma-separated list of numbers" in r.stderr
    r = run(
        "simulate",
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "--duration",
        "1",
        "--radius",
        "0.006",
        "--start",
        "0",
        "--omega",
        "1",
        "-o",
        str(tmp_path / "missing" / "x.mcap"),
    )
    assert r.returncode == 1
    assert "directory" in r.stderr
    assert "does not exist" in r.stderr


def test_info_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    r = run("info", str(junk))
    assert r.returncode == 1
    assert r.stderr.startswith(f"Error: {junk}: not an MCAP file")
    assert "Traceback" not in r.stderr


def test_info_warns_on_a_truncated_log(tmp_path: Path) -> None:
    data = (SAMPLE_LOGS / "one-finger-kidney-noisy.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    r = run("info", str(cut))
    assert r.returncode == 0, r.stderr
    assert r.stderr.startswith(f"Warning: {cut}: the file is damaged or truncated after")
    assert f"Warning: {cut}: the file has no usable summary" in r.stderr


def test_info_reads_the_summary_and_equals_a_scan(tmp_path: Path) -> None:
    """A log with a summary is described from it (no message decoded); --scan reads every
    message: the same document apart from `read`."""
    for log in ("one-finger-kidney-noisy", "two-finger-kidney-noisy"):
        path = SAMPLE_LOGS / f"{log}.mcap"
        fast = json.loads(run("info", "--json", str(path)).stdout)
        scan = json.loads(run("info", "--json", "--scan", str(path)).stdout)
        assert (fast.pop("read"), scan.pop("read")) == ("summary", "messages")
        assert fast == scan


def test_simulate_to_a_pipe(tmp_path: Path) -> None:
    out = tmp_path / "piped.mcap"
    cmd = (
        f"{sys.executable} -m tactloc.cli simulate --shape {SHAPES / 'ellipse.yaml'} --duration 0.5 "
        f"--radius 0.006 --start 0 --omega 1 -o - | cat > {out}"
    )
    subprocess.run(cmd, shell=True, check=True)
    doc = json.loads(run("info", "--json", str(out)).stdout)
    assert doc["fingers"] == 1


def test_simulate_errors_name_the_scenario_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        f"shape: {SHAPES / 'ellipse.yaml'}\nduration: -1\n"
        "fingers:\n  - {radius: 0.006, start: 0.01, omega: 1.0}\n"
    )
    r = run("simulate", str(bad), "-o", str(tmp_path / "x.mcap"))
    assert r.returncode == 1
    assert r.stderr == f"Error: {bad}: field `duration` = -1: must be > 0\n"
    # an option that overrides a field is checked as part of the same scenario
    r = run(
        "simulate", str(bad), "--duration", "0.5", "--radius", "-2", "-o", str(tmp_path / "x.mcap")
    )
    assert r.returncode == 1
    assert r.stderr.startswith(f"Error: {bad}: field `fingers[0].radius` = -2.0: must be > 0")
    assert not (tmp_path / "x.mcap").exists()


def test_a_batch_error_line_carries_the_message_the_cli_prints(tmp_path: Path) -> None:
    bag = tmp_path / "logs" / "trial"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    shutil.copy(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", tmp_path / "logs" / "a.mcap")
    alone = run("localize", str(bag), "--shape", str(SHAPES / "kidney.yaml"))
    assert alone.returncode == 1
    batch = run(
        "localize", str(tmp_path / "logs"), "--shape", str(SHAPES / "kidney.yaml"), "-j", "1"
    )
    assert batch.returncode == 1
    lines = [json.loads(x) for x in batch.stdout.splitlines()]
    assert [x["kind"] for x in lines] == ["localization", "error"]
    assert alone.stderr == f"Error: {lines[1]['error']}\n"
    assert "--topics" in lines[1]["error"]
