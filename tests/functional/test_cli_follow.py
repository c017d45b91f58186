"""``tactloc localize --follow -``: JSON Lines in while the fingers roll, localizations out."""

from __future__ import annotations

import dataclasses
import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tactloc.io.log_file import read_log
from tactloc.io.stream import lines_of
from tactloc.series import TimeSeries
from tests.cli import run
from tests.conftest import ROOT, SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"
ONE = SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"


def _lines(path: Path = ONE, setup: bool = True) -> list[str]:
    return list(lines_of(read_log(path), setup=setup))


def _docs(text: str) -> list[dict]:  # type: ignore[type-arg]
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def test_follow_writes_a_line_per_change_and_ends_where_localize_does() -> None:
    r = run("localize", "--follow", "-", "--shape", KIDNEY, input="\n".join(_lines()) + "\n")
    assert r.returncode == 0, r.stderr
    docs = _docs(r.stdout)
    assert len(docs) >= 3
    assert all(d["kind"] == "localization" and "tactloc_version" in d for d in docs)
    assert [d["final"] for d in docs] == [False] * (len(docs) - 1) + [True]
    assert docs[0]["state"] == "insufficient"
    assert docs[-1]["state"] == "unique"
    ts = [d["t"] for d in docs if d["t"] is not None]
    assert ts == sorted(ts)
    whole = json.loads(run("localize", ONE, "--shape", KIDNEY).stdout)
    (a,) = docs[-1]["candidates"]
    (b,) = whole["candidates"]
    for ka, kb in zip(a["contacts"], b["contacts"], strict=True):
        assert abs(ka["s_end"] - kb["s_end"]) < 1e-3 * kb["sigma_s"]
    assert docs[-1]["t_end"] == pytest.approx(whole["t_end"])


def test_the_setup_may_come_from_a_file(tmp_path: Path) -> None:
    log = read_log(ONE)
    setup = tmp_path / "hand.yaml"
    setup.write_text("\n".join(f"{k}: '{v}'" for k, v in log.setup.metadata.items()) + "\n")
    body = "\n".join(_lines(setup=False)) + "\n"
    r = run("localize", "--follow", "-", "--setup", setup, "--shape", KIDNEY, input=body)
    assert r.returncode == 0, r.stderr
    assert _docs(r.stdout)[-1]["state"] == "unique"
    # then a setup line is one too many
    r = run(
        "localize", "--follow", "-", "--setup", setup, "--shape", KIDNEY,
        input="\n".join(_lines()) + "\n",
    )  # fmt: skip
    assert r.returncode == 1
    assert (
        "<stdin>:1: a second setup line (the setup comes once, first, and was given as a file)"
        in r.stderr
    )


def test_the_pipe_delivers_lines_before_the_input_ends() -> None:
    """A real process, fed line by line: localizations come out while input still flows."""
    lines = _lines()
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tactloc.cli", "localize", "--follow", "-", "--shape", str(KIDNEY)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        bufsize=1,
        env=env,
    )
    assert proc.stdin is not None
    assert proc.stdout is not None
    got: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [got.put(x) for x in proc.stdout], daemon=True)  # type: ignore[union-attr]
    reader.start()
    head = len(lines) * 3 // 4
    for line in lines[:head]:
        proc.stdin.write(line + "\n")
    proc.stdin.flush()
    first = got.get(timeout=60)  # arrives while the rest of the input has not been sent
    assert json.loads(first)["final"] is False
    time.sleep(0.1)
    for line in lines[head:]:
        proc.stdin.write(line + "\n")
    proc.stdin.close()
    assert proc.wait(timeout=120) == 0, proc.stderr.read()  # type: ignore[union-attr]
    reader.join(timeout=10)
    rest = []
    while not got.empty():
        rest.append(json.loads(got.get()))
    assert rest
    assert rest[-1]["final"] is True
    assert rest[-1]["state"] == "unique"


def test_a_slip_ends_lost_with_status_3(tmp_path: Path) -> None:
    log = read_log(ONE)
    f = log.fingers[0]
    t = (f.u.t_ns - log.t_ref_ns) / 1e9
    t_slip = 0.8 * float(t[-1])
    u = TimeSeries(f.u.t_ns, f.u.value + np.where(t > t_slip, 0.3, 0.0))
    slipped = dataclasses.replace(log, fingers=(dataclasses.replace(f, u=u),))
    r = run(
        "localize", "--follow", "-", "--shape", KIDNEY,
        input="\n".join(lines_of(slipped)) + "\n",
    )  # fmt: skip
    assert r.returncode == 3
    last = _docs(r.stdout)[-1]
    assert last["state"] == "lost"
    assert last["final"]
    assert last["candidates"] == []
    assert abs(last["lost_at"] - t_slip) < 0.05
    assert "Error: " in r.stderr
    assert "stop fitting" in r.stderr


def test_too_little_rolling_ends_insufficient_with_status_1() -> None:
    lines = _lines()
    r = run("localize", "--follow", "-", "--shape", KIDNEY, input="\n".join(lines[:120]) + "\n")
    assert r.returncode == 1
    last = _docs(r.stdout)[-1]
    assert last["state"] == "insufficient"
    assert last["final"]
    assert "roll farther" in r.stderr


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("", r"<stdin>: no input: the first line must be the setup"),
        (
            '{"t": 0, "finger": 0, "u": 0}\n',
            r"<stdin>:1: the first line must be the setup \(.*\), or pass --setup",
        ),
        ("SETUP\nnot json\n", r"<stdin>:2: not JSON \("),
        ("SETUP\n[1, 2]\n", r"<stdin>:2: a line is a JSON object, not '\[1, 2\]'"),
        ('SETUP\n{"finger": 0, "u": 0}\n', r"<stdin>:2: a sample line lacks `t`"),
        ('SETUP\n{"t": "x", "finger": 0, "u": 0}\n', r"<stdin>:2: `t` = 'x': must be \{\"sec\""),
        (
            'SETUP\n{"t": 0, "finger": 3, "u": 0}\n',
            r"<stdin>:2: `finger` = 3: must be an integer in \[0, 0\] \(the setup has 1\)",
        ),
        (
            'SETUP\n{"t": 0, "finger": 0, "u": "a"}\n',
            r"<stdin>:2: `u` = 'a': must be a finite number \(radians\)",
        ),
        (
            'SETUP\n{"t": 0, "finger": 0}\n',
            r"<stdin>:2: a sample line carries `u` or `angle` \(or both\)",
        ),
        ('SETUP\n{"t": 0, "finger": 0, "u": 0, "x": 1}\n', r"<stdin>:2: unknown keys \['x'\]"),
        (
            'SETUP\n{"t": 0, "finger": 0, "in_contact": 1}\n',
            r"<stdin>:2: `in_contact` = 1: must be true or false",
        ),
        (
            '{"kind": "setup", "fingers": [1]}\n',
            r"<stdin>:1: setup `fingers` = \[1\]: must be a string or a number",
        ),
        (
            '{"kind": "setup", "fingers": 3}\n',
            r"<stdin>:1: metadata `tactloc`: `fingers` = '3': must be '1' or '2'",
        ),
        (
            '{"kind": "setup", "fingers": 1, "finger0_radius": 0.006, "object_free": true}\n',
            r"the setup: one finger on a free object cannot be localized",
        ),
    ],
)
def test_bad_input_is_one_line_and_status_1(body: str, message: str) -> None:
    import re

    setup = _lines()[0]
    r = run("localize", "--follow", "-", "--shape", KIDNEY, input=body.replace("SETUP", setup))
    assert r.returncode == 1, r.stderr
    assert re.search(message, r.stderr), r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_bad_setup_file(tmp_path: Path) -> None:
    bad = tmp_path / "setup.yaml"
    bad.write_text("- 1\n")
    r = run("localize", "--follow", "-", "--setup", bad, "--shape", KIDNEY, input="")
    assert r.returncode == 1
    assert "a setup file is a mapping of the `tactloc` metadata record's keys" in r.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("localize", "--follow", "a.mcap", "b.mcap", "--shape", KIDNEY),
            r"--follow takes one LOG: - \(JSON Lines on stdin\), an MCAP file or a ROS 2 bag "
            "directory",
        ),
        (
            ("localize", "--follow", "-", "--topics", "map.yaml", "--shape", KIDNEY),
            "--topics goes with --follow LOG.mcap, not with stdin",
        ),
        (
            ("localize", "--follow", "a.mcap", "--setup", "x.yaml", "--shape", KIDNEY),
            r"--setup goes with --follow - \(a recording states its setup\)",
        ),
        (("localize", "-", "--setup", "x.yaml", "--shape", KIDNEY), "--setup goes with --follow"),
        (
            ("localize", "--follow", "-", "--shape", KIDNEY, "--shape", KIDNEY),
            "--follow takes one --shape",
        ),
        (
            ("localize", "--follow", "-", "--shape", KIDNEY, "--format", "mcap"),
            r"--follow writes JSON Lines \(--format json\)",
        ),
        (
            ("localize", "--follow", "-", "--shape", KIDNEY, "--advise"),
            "--advise goes with a whole log, not --follow",
        ),
        (
            ("localize", "--follow", "-", "--shape", KIDNEY, "--at", "0,1"),
            "--at does not go with --follow",
        ),
    ],
)
def test_usage(args: tuple[str, ...], message: str) -> None:
    import re

    r = run(*args, input="")
    assert r.returncode == 2
    assert re.search(message, r.stderr), r.stderr


def test_the_documented_publisher_format(tmp_path: Path) -> None:
    """Seconds as numbers, u and angle on one line (docs/online.md's publisher)."""
    log = read_log(ONE)
    f = log.fingers[0]
    t = (f.u.t_ns - log.t_ref_ns) / 1e9
    angle = np.interp(f.u.t_ns.astype(float), f.angle.t_ns.astype(float), f.angle.value)
    meta = {k: v for k, v in log.setup.metadata.items() if k != "format"}
    body = [json.dumps({"kind": "setup", **meta})] + [
        json.dumps({"t": float(tk), "finger": 0, "angle": float(a), "u": float(u)})
        for tk, a, u in zip(t, angle, f.u.value, strict=True)
    ]
    r = run("localize", "--follow", "-", "--shape", KIDNEY, input="\n".join(body) + "\n")
    assert r.returncode == 0, r.stderr
    last = _docs(r.stdout)[-1]
    assert last["state"] == "unique"
    truth = log.ground_truth
    assert truth is not None
    (c,) = last["candidates"]
    k = c["contacts"][0]
    s_true = truth.contact_at(
        0,
        log.t_ref_ns + last["t_end"] * 1e9,
        json.loads(run("localize", ONE, "--shape", KIDNEY).stdout)["perimeter"],
    )
    assert abs(k["s_end"] - s_true) < 5 * k["sigma_s"]


def test_the_documented_shell_example() -> None:
    """docs/online.md's `lines_of` one-liner, through a real shell pipe."""
    cmd = (
        f'{sys.executable} -c "import sys; from tactloc.io.log_file import read_log; '
        "from tactloc.io.stream import lines_of\nprint('\\n'.join(lines_of(read_log(sys.argv[1]))))\" "
        f"{ONE} | {sys.executable} -m tactloc.cli localize --follow - --shape {KIDNEY}"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    out = subprocess.run(cmd, shell=True, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert _docs(out.stdout)[-1]["final"] is True


def _grow(
    src: Path, dst: Path, step: int = 4096, pause: float = 0.01, stop: int | None = None
) -> threading.Thread:
    """Copy ``src`` into ``dst`` a piece at a time, as a logger writes (up to ``stop`` bytes)."""
    data = src.read_bytes()[:stop]

    def write() -> None:
        with dst.open("wb") as fh:
            for k in range(0, len(data), step):
                fh.write(data[k : k + step])
                fh.flush()
                time.sleep(pause)

    th = threading.Thread(target=write, daemon=True)
    th.start()
    return th


def test_follow_a_recording_being_written(tmp_path: Path) -> None:
    from tactloc.api import follow
    from tactloc.io.log_file import write_log

    src = tmp_path / "full.mcap"
    write_log(read_log(ONE), src)
    dst = tmp_path / "growing.mcap"
    writer = _grow(src, dst)
    updates = list(follow(dst, KIDNEY, idle_timeout=5.0))
    writer.join()
    assert updates[-1].final
    assert updates[-1].state == "unique"
    assert len(updates) >= 2
    whole = json.loads(run("localize", src, "--shape", KIDNEY).stdout)
    (c,) = updates[-1].report.result.candidates
    kw = whole["candidates"][0]["contacts"][0]
    assert abs(c.contacts[0].s_end - kw["s_end"]) < 1e-3 * kw["sigma_s"]
    assert not any("did not grow" in n for n in updates[-1].report.notes)


def test_follow_ends_when_the_file_stops_growing(tmp_path: Path) -> None:
    from tactloc.io.log_file import write_log

    src = tmp_path / "full.mcap"
    write_log(read_log(ONE), src)
    dst = tmp_path / "cut.mcap"
    writer = _grow(src, dst, stop=src.stat().st_size * 2 // 3)
    r = run("localize", "--follow", dst, "--shape", KIDNEY, "--idle-timeout", "0.5")
    writer.join()
    assert r.returncode in (0, 1), r.stderr
    last = _docs(r.stdout)[-1]
    assert last["final"] is True
    assert any("did not grow for 0.5 s" in n for n in last["notes"])
    assert "did not grow for 0.5 s" in r.stderr


def test_follow_a_file_that_never_comes(tmp_path: Path) -> None:
    r = run(
        "localize", "--follow", tmp_path / "none.mcap", "--shape", KIDNEY, "--idle-timeout", "0.2"
    )
    assert r.returncode == 1
    assert (
        "none.mcap: no such file after waiting 0.2 s (--idle-timeout) for the logger to create it"
        in r.stderr
    )


def test_follow_a_ros2_recording_being_written_through_a_topic_map(tmp_path: Path) -> None:
    from tests.ros2_helpers import map_text, write_ros2

    log = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    src = tmp_path / "ros2.mcap"
    write_ros2(log, src)
    tmap = tmp_path / "map.yaml"
    tmap.write_text(map_text(log))
    dst = tmp_path / "growing.mcap"
    writer = _grow(src, dst)
    r = run("localize", "--follow", dst, "--topics", tmap, "--shape", KIDNEY, "--idle-timeout", "5")
    writer.join()
    assert r.returncode == 0, r.stderr
    last = _docs(r.stdout)[-1]
    assert last["final"] is True
    assert last["state"] == "unique"
    whole = json.loads(run("localize", src, "--topics", tmap, "--shape", KIDNEY).stdout)
    kw = whole["candidates"][0]["contacts"][0]
    (c,) = last["candidates"]
    assert abs(c["contacts"][0]["s_end"] - kw["s_end"]) < 1e-3 * kw["sigma_s"]


def test_an_input_with_no_samples_says_so() -> None:
    r = run("localize", "--follow", "-", "--shape", KIDNEY, input=_lines()[0] + "\n")
    assert r.returncode == 1
    assert (
        "Error: the input ended before a localization could be tried: finger 0: 0 contact"
        in r.stderr
    )
    (last,) = _docs(r.stdout)
    assert last["final"] is True
    assert last["state"] == "insufficient"
    assert last["candidates"] == []


def _split_ros2(log, folder: Path, cuts: list[int]) -> list[Path]:  # type: ignore[no-untyped-def]
    """The log as a bag's split files ``trial_K.mcap`` (cut at ``cuts``, ns), as
    ``ros2 bag record --max-bag-duration`` leaves them."""
    from tactloc.series import FingerSeries
    from tests.ros2_helpers import write_ros2

    def cut(ts: TimeSeries, lo: int, hi: int) -> TimeSeries:
        keep = (ts.t_ns >= lo) & (ts.t_ns < hi)
        return TimeSeries(ts.t_ns[keep], ts.value[keep])

    edges = [-1, *cuts, 10**15]
    parts = []
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        fingers = tuple(FingerSeries(cut(f.u, lo, hi), cut(f.angle, lo, hi)) for f in log.fingers)
        path = folder / f"trial_{k}.mcap"
        write_ros2(dataclasses.replace(log, fingers=fingers, ground_truth=None), path)
        parts.append(path)
    return parts


def test_follow_a_ros2_bag_directory_being_recorded(tmp_path: Path) -> None:
    """The recorder splits the bag into files one after the other and writes metadata.yaml
    when it stops: each file is followed as it grows, the next one waited for, and the
    end is the localization of the whole bag."""
    from tests.ros2_helpers import map_text

    log = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    made = tmp_path / "made"
    made.mkdir()
    t0 = int(log.fingers[0].u.t_ns[0])
    parts = _split_ros2(log, made, [t0 + 1_500_000_000, t0 + 3_000_000_000])
    tmap = tmp_path / "map.yaml"
    tmap.write_text(map_text(log))
    bag = tmp_path / "bag"

    def record() -> None:
        time.sleep(0.3)  # the follower waits for the directory
        bag.mkdir()
        for part in parts:
            data = part.read_bytes()
            with (bag / part.name).open("wb") as fh:
                for k in range(0, len(data), 8192):
                    fh.write(data[k : k + 8192])
                    fh.flush()
                    time.sleep(0.005)
            time.sleep(0.2)  # the recorder opens the next file a little later
        (bag / "metadata.yaml").write_text(
            "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"
            f"  relative_file_paths: [{', '.join(p.name for p in parts)}]\n"
        )

    th = threading.Thread(target=record, daemon=True)
    th.start()
    r = run("localize", "--follow", bag, "--topics", tmap, "--shape", KIDNEY, "--idle-timeout", "5")
    th.join()
    assert r.returncode == 0, r.stderr
    docs = _docs(r.stdout)
    assert len(docs) >= 2
    last = docs[-1]
    assert last["final"] is True
    assert last["state"] == "unique"
    assert last["notes"] == []
    whole = json.loads(run("localize", bag, "--topics", tmap, "--shape", KIDNEY).stdout)
    kw = whole["candidates"][0]["contacts"][0]
    (c,) = last["candidates"]
    assert abs(c["contacts"][0]["s_end"] - kw["s_end"]) < 1e-3 * kw["sigma_s"]


def test_following_a_bag_that_stops_without_metadata_ends_at_the_idle_timeout(
    tmp_path: Path,
) -> None:
    from tactloc.io.follow import follow_recording
    from tactloc.io.topic_map import load_topic_map
    from tests.ros2_helpers import map_text

    log = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    bag = tmp_path / "bag"
    bag.mkdir()
    t0 = int(log.fingers[0].u.t_ns[0])
    parts = _split_ros2(log, bag, [t0 + 1_000_000_000])
    (tmp_path / "map.yaml").write_text(map_text(log))
    rec = follow_recording(bag, load_topic_map(tmp_path / "map.yaml"), idle_timeout=0.2)
    samples = [s for batch in rec.batches() for s in batch]
    n = sum(len(f.u) + len(f.angle) for f in log.fingers)
    assert len(samples) == n
    assert rec.notes == [
        f"{bag}: no new file came into the bag directory for 0.2 s (the idle timeout) and it "
        "has no metadata.yaml yet (the recorder writes it when it stops): followed up to there"
    ]
    assert [p.name for p in parts] == ["trial_0.mcap", "trial_1.mcap"]


def test_following_a_bag_needs_a_topic_map(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    r = run("localize", "--follow", tmp_path / "bag", "--shape", KIDNEY, "--idle-timeout", "0.2")
    assert r.returncode == 1
    assert "bag: a ROS 2 bag directory; say where the finger readings are with a topic map" in (
        r.stderr
    )
