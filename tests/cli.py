"""The one way tests drive the ``tactloc`` command line.

:func:`run` calls the CLI in-process through click's ``CliRunner`` (fast: no
interpreter start, no re-import of numpy and scipy); :func:`run_process` starts
a real ``python -m tactloc.cli`` only where the process boundary itself is
what a test checks (pipes between processes, exit statuses of the process,
terminals, signals). Both return the same fields.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["EXACT_MODEL", "Result", "run", "run_process"]

#: The flags of the papers' exact model: radius, latency and contact-angle gain as stated.
EXACT_MODEL = ("--radius-sigma", "0", "--latency-sigma", "0", "--gain-sigma", "0")


@dataclass(frozen=True)
class Result:
    """What a command did: exit status and its two output streams."""

    returncode: int
    stdout: str
    stderr: str
    stdout_bytes: bytes


def _runner():  # type: ignore[no-untyped-def]
    from click.testing import CliRunner

    try:  # click < 8.2 mixes stderr into stdout unless told not to
        return CliRunner(mix_stderr=False)  # type: ignore[call-arg]
    except TypeError:
        return CliRunner()


def run(*args: str | Path, input: str | bytes | None = None, cwd: Path | None = None) -> Result:
    """Run ``tactloc ARGS`` in this process; an unexpected exception is raised, not hidden."""
    from tactloc.cli import main

    old = Path.cwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        r = _runner().invoke(main, [str(a) for a in args], input=input, catch_exceptions=True)
    finally:
        os.chdir(old)
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return Result(r.exit_code, r.stdout, r.stderr, r.stdout_bytes)


def run_process(
    *args: str | Path,
    input: str | bytes | None = None,
    cwd: Path | None = None,
    env: dict[str, str] | None = None,
) -> Result:
    """Run ``python -m tactloc.cli ARGS`` as a real process."""
    p = subprocess.run(
        [sys.executable, "-m", "tactloc.cli", *[str(a) for a in args]],
        input=input.encode() if isinstance(input, str) else input,
        capture_output=True,
        cwd=cwd,
        env=env,
        check=False,
    )
    return Result(
        p.returncode,
        p.stdout.decode(errors="replace"),
        p.stderr.decode(errors="replace"),
        p.stdout,
    )
