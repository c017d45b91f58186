"""The CLI on damaged, irregular and uninformative logs: one line on stderr and the right exit status."""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pty
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

from tactloc.cli import ProgressBar
from tactloc.io.log_file import read_log, write_log
from tactloc.series import TimeSeries
from tests.cli import Result, run
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = str(SHAPES / "kidney.yaml")
ONE = SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"
TWO = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"


def _one_line_error(r: Result, status: int, start: str) -> str:
    assert r.returncode == status, r.stderr
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"Error: {start}"), r.stderr
    assert "Traceback" not in r.stderr
    return lines[0]


def test_another_object_two_fingers_exits_3_with_the_best_residual() -> None:
    r = run("localize", str(TWO), "--shape", str(SHAPES / "ellipse.yaml"))
    line = _one_line_error(r, 3, "no pair of locations fits the readings: the best chi2 is ")
    assert "with 296 degrees of freedom" in line
    assert "less than the 20% taken for a slip" in line


def test_too_little_information_exits_1_and_says_how_far_to_roll() -> None:
    r = run("localize", str(ONE), "--shape", KIDNEY, "--at", "0.02,0.04")
    line = _one_line_error(
        r, 1, "the readings carry too little information: finger 0 rolled 0.29 mm"
    )
    assert "to tell them apart (--advise says more)" in line
    r = run("localize", str(ONE), "--shape", KIDNEY, "--at", "0.02,0.04", "--max-candidates", "0")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["kind"] == "localization"


def test_a_slip_is_reported_with_consistent_until(tmp_path: Path) -> None:
    log = read_log(ONE)
    f = log.fingers[0]
    t = (f.u.t_ns - log.t_ref_ns) / 1e9
    u = TimeSeries(f.u.t_ns, f.u.value + np.where(t > 2.0, 0.3, 0.0))
    path = tmp_path / "slip.mcap"
    write_log(dataclasses.replace(log, fingers=(dataclasses.replace(f, u=u),)), path)
    r = run("localize", str(path), "--shape", KIDNEY)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert 1.97 <= doc["consistent_until"] <= 2.0
    assert "Warning: the readings stop fitting from t = 2.0" in r.stderr
    # demanding the whole log be consistent turns the slip into "no fit"
    r = run("localize", str(path), "--shape", KIDNEY, "--min-consistent", "0.9")
    _one_line_error(r, 3, "no location fits the readings")


def test_lost_contact_uses_the_spans_and_says_so(tmp_path: Path) -> None:
    log = read_log(ONE)
    f = log.fingers[0]
    t = (f.u.t_ns - log.t_ref_ns) / 1e9
    keep = (t < 1.0) | (t > 1.3)  # the contact stream falls silent for 0.3 s
    u = TimeSeries(f.u.t_ns[keep], f.u.value[keep])
    path = tmp_path / "gap.mcap"
    write_log(dataclasses.replace(log, fingers=(dataclasses.replace(f, u=u),)), path)
    r = run("localize", str(path), "--shape", KIDNEY)
    assert r.returncode == 0, r.stderr
    assert "Warning: " in r.stderr
    assert "contact was lost 1 times" in r.stderr
    doc = json.loads(r.stdout)
    assert doc["t_start"] > 1.3  # the later span rolls farther
    assert any("localized on [" in n for n in doc["notes"])
    r = run("localize", str(path), "--shape", KIDNEY, "--at", "0.5,1.5")
    _one_line_error(r, 1, f"{path}: the instants from 0.5 to 1.5 s reach into the loss of contact")


def test_a_corrupt_chunk_is_a_warning_not_an_error(tmp_path: Path) -> None:
    data = bytearray(ONE.read_bytes())
    pos = 8
    while data[pos] != 0x06:  # the first chunk record
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    (length,) = struct.unpack_from("<Q", data, pos + 1)
    pos += 9 + length
    while data[pos] != 0x06:  # the second
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    (length,) = struct.unpack_from("<Q", data, pos + 1)
    data[pos + 9 + length - 10] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    r = run("localize", str(bad), "--shape", KIDNEY)
    assert r.returncode == 0, r.stderr
    assert f"Warning: {bad}: " in r.stderr
    assert "its messages were skipped" in r.stderr


def test_the_progress_bar_draws_only_on_a_terminal() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = Tty()
    bar = ProgressBar("reading", out)
    bar._start -= 10  # past the delay
    for done in (0, 50, 100):
        bar(done, 100)
    bar.close()
    text = out.getvalue()
    assert "\rreading [---" in text
    assert "] 100%" in text
    assert text.endswith("\r\033[K")
    quiet = io.StringIO()  # a pipe or file: nothing drawn
    bar = ProgressBar("reading", quiet)
    bar._start -= 10
    bar(50, 100)
    bar.close()
    assert quiet.getvalue() == ""
    fresh = ProgressBar("reading", Tty())
    fresh(50, 100)  # within the first half second: nothing
    assert not fresh._drawn


def test_no_progress_bar_in_a_pipe_but_one_on_a_terminal(tmp_path: Path) -> None:
    # a pipe: stderr has only the result's warnings
    r = run("localize", str(ONE), "--shape", KIDNEY)
    assert r.returncode == 0
    assert "reading [" not in r.stderr
    # a terminal: run under a pseudo-terminal with a log big enough to take a moment
    big = tmp_path / "long.mcap"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "tactloc.cli",
            "simulate",
            str(SAMPLE_LOGS / "scenarios" / "one-finger-kidney-noisy.yaml"),
            "--shape",
            KIDNEY,
            "--duration",
            "12",
            "-o",
            str(big),
        ],
        check=True,
        capture_output=True,
    )
    env = {**os.environ, "TACTLOC_PROGRESS_DELAY": "0"}
    leader, follower = pty.openpty()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tactloc.cli",
            "localize",
            str(big),
            "--shape",
            KIDNEY,
            "-o",
            str(tmp_path / "r.json"),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=follower,
        env=env,
    )
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:
            break
        if not chunk:
            break
        chunks.append(chunk)
    assert proc.wait(timeout=300) == 0
    os.close(leader)
    text = b"".join(chunks).decode(errors="replace")
    assert "reading [" in text
    assert "%" in text
