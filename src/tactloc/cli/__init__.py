"""The ``tactloc`` command line: parse, call one library function, print.

One module per command group (:mod:`.shape`, :mod:`.simulate`, :mod:`.info`,
:mod:`.localize`, :mod:`.calibrate`, :mod:`.grasp`, :mod:`.plot`); what they share (errors,
flags, progress) is in :mod:`._common`. Exit statuses: 0 success, 1 bad input
or data, 2 usage, 3 no consistent answer. Heavy modules (numpy, scipy, mcap)
are imported inside the commands so that ``tactloc --help`` stays fast.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
import threading

import click

from tactloc import __version__
from tactloc.cli._common import FLAGS, ProgressBar, flag, for_cli
from tactloc.cli.advice import next_roll
from tactloc.cli.calibrate import calibrate
from tactloc.cli.grasp import antipodal, plan_grasp
from tactloc.cli.info import info
from tactloc.cli.localize import localize
from tactloc.cli.plot import plot_cmd
from tactloc.cli.shape import shape
from tactloc.cli.simulate import simulate

__all__ = ["FLAGS", "ProgressBar", "entry", "flag", "for_cli", "main"]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="tactloc")
@click.option("--debug", is_flag=True, help="Show the full traceback on errors (for bug reports).")
def main(debug: bool) -> None:
    """Localize tactile rolling fingers on a known planar object, and plan grasps.

    Exit status: 0 success, 1 bad input or data, 2 usage error, 3 no consistent
    answer (no location fits, no grasp reachable).
    """


for _command in (
    shape,
    simulate,
    info,
    localize,
    next_roll,
    calibrate,
    antipodal,
    plan_grasp,
    plot_cmd,
):
    main.add_command(_command)


def entry() -> None:
    """The ``tactloc`` executable: :func:`main`, then an exit that skips the interpreter's
    teardown.

    Tearing down numpy, scipy and the rest module by module takes 0.1-0.2 s on a
    small machine (a sample-sized localization takes less). The exit handlers
    still run (temporary files, logging) and the standard streams are flushed;
    only the freeing of every object, which the OS does at once, is skipped.
    When another thread is still alive (a worker pool's manager, say), or the
    interpreter lacks the hook that runs the exit handlers, the exit is the usual
    one. :func:`main` itself (``CliRunner``, ``standalone_mode=False``) ends as a
    function does.
    """
    try:
        main()
    except SystemExit as exc:
        code = exc.code
    else:  # pragma: no cover - click's standalone mode always ends in SystemExit
        code = 0
    if code is None:
        status = 0
    elif isinstance(code, int):
        status = code
    else:  # sys.exit("message"), as the interpreter does it
        print(code, file=sys.stderr)
        status = 1
    run_handlers = getattr(atexit, "_run_exitfuncs", None)
    if run_handlers is None or threading.active_count() > 1:
        sys.exit(status)
    run_handlers()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe: nothing more to say
            stream.flush()
    os._exit(status)
