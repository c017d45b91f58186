"""The ``tactloc`` command line: parse, call one library function, print.

One module per command group (:mod:`.shape`, :mod:`.simulate`, :mod:`.info`,
:mod:`.localize`, :mod:`.calibrate`, :mod:`.grasp`, :mod:`.plot`); what they share (errors,
flags, progress) is in :mod:`._common`. Exit statuses: 0 success, 1 bad input
or data, 2 usage, 3 no consistent answer. Heavy modules (numpy, scipy, mcap)
are imported inside the commands so that ``tactloc --help`` stays fast.
"""

from __future__ import annotations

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

__all__ = ["FLAGS", "ProgressBar", "flag", "for_cli", "main"]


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
