"""The ``tactloc`` process's exit: statuses, flushed output, a reader that leaves early."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from typing import Any

import pytest

import tactloc.cli as cli
from tests.cli import run, run_process
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = str(SHAPES / "kidney.yaml")
TWO = str(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")


def test_the_process_writes_all_of_its_output_and_its_status() -> None:
    inside = run("localize", TWO, "--shape", KIDNEY)
    process = run_process("localize", TWO, "--shape", KIDNEY)
    assert process.returncode == inside.returncode == 0
    a, b = json.loads(process.stdout), json.loads(inside.stdout)
    assert len(a["candidates"]) == len(b["candidates"])
    for x, y in zip(a["candidates"], b["candidates"], strict=True):
        for cx, cy in zip(x["contacts"], y["contacts"], strict=True):
            assert cx["s_end"] == pytest.approx(cy["s_end"], abs=1e-9)
    wrong = run_process("localize", TWO, "--shape", str(SHAPES / "ellipse.yaml"))
    assert wrong.returncode == 3
    assert wrong.stderr.startswith("Error: no pair of locations fits")
    assert wrong.stderr.count("\n") == 1
    assert run_process("localize", "--no-such-flag").returncode == 2


def test_a_reader_that_leaves_early_ends_the_command_quietly() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "tactloc.cli", "localize", TWO, "--shape", KIDNEY],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None
    assert proc.stdout.read(10)
    proc.stdout.close()  # as `| head -c 10` does
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0
    assert b"Exception" not in err
    assert b"Traceback" not in err


class _ExitedError(Exception):
    pass


def _entry_with(monkeypatch: pytest.MonkeyPatch, code: Any) -> dict[str, Any]:
    """Run :func:`cli.entry` with ``main`` ending in ``SystemExit(code)``; how it exited."""
    seen: dict[str, Any] = {}

    def main() -> None:
        raise SystemExit(code)

    def fast(status: int) -> None:
        seen["fast"] = status
        raise _ExitedError

    monkeypatch.setattr(cli, "main", main)
    monkeypatch.setattr(cli.os, "_exit", fast)
    with pytest.raises((_ExitedError, SystemExit)) as info:
        cli.entry()
    if info.type is SystemExit:
        seen["usual"] = info.value.code
    return seen


@pytest.mark.parametrize(("code", "status"), [(None, 0), (0, 0), (3, 3), ("bad", 1)])
def test_the_exit_status_is_the_commands(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], code: Any, status: int
) -> None:
    assert _entry_with(monkeypatch, code) == {"fast": status}
    if isinstance(code, str):
        assert capsys.readouterr().err == "bad\n"


def test_with_another_thread_alive_the_exit_is_the_usual_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        assert _entry_with(monkeypatch, 3) == {"usual": 3}
    finally:
        stop.set()
        worker.join()
