"""tactloc next-roll: which roll tells the candidates of a localization apart."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TypeVar

import click

from tactloc import defaults
from tactloc.cli._common import document_source, handle_errors

F = TypeVar("F", bound=Callable[..., Any])

#: ``--finger`` values and the fingers each lets roll.
FINGER_CHOICES = {"0": (0,), "1": (1,), "both": None}


def advice_options(func: F) -> F:
    """``--separation``, ``--finger``, ``--max-roll`` and ``--disk-gap`` (next-roll, localize
    --advise)."""
    func = click.option(
        "--disk-gap",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="Two fingers: the disk centres' distance now (m, from the hand's kinematics); the "
        "advised rolls keep the disks apart for the candidates it allows (default: for all).",
    )(func)
    func = click.option(
        "--max-roll",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="Longest roll per finger considered (m, contact arc length); default: the perimeter.",
    )(func)
    func = click.option(
        "--finger",
        "finger",
        type=click.Choice(list(FINGER_CHOICES)),
        default="both",
        show_default=True,
        help="Which finger may roll (two-finger localizations).",
    )(func)
    return click.option(
        "--separation",
        type=click.FloatRange(min=0.0),
        default=defaults.SEPARATION,
        show_default=True,
        help="Margin (sigma) beyond the acceptance limit every other candidate must reach.",
    )(func)


@click.command("next-roll")
@click.argument("source", metavar="LOCALIZATION")
@click.option(
    "--shape", "shape_path", required=True, type=click.Path(dir_okay=False), help="Shape file."
)
@advice_options
@click.option("-o", "--output", default="-", show_default=True, help="Output file; - for stdout.")
@handle_errors
def next_roll(
    source: str,
    shape_path: str,
    separation: float,
    finger: str,
    max_roll: float | None,
    disk_gap: float | None,
    output: str,
) -> None:
    """Say which further roll tells the candidates of a localization apart.

    LOCALIZATION is a localization JSON file, or - for one on stdin (`tactloc
    localize LOG --shape S | tactloc next-roll - --shape S`). Prints a JSON
    next_roll document (docs/active-touch.md). Exit status 3 when a roll is
    needed but none up to --max-roll tells the candidates apart (candidates only
    the outline's symmetry relates are reported, not an error).
    """
    from tactloc.api import next_roll as advise
    from tactloc.io.output import atomic_output, dumps
    from tactloc.io.results import advice_to_json

    name, text = document_source(source)
    report = advise(
        name,
        shape_path,
        text=text,
        separation=separation,
        fingers=FINGER_CHOICES[finger],
        max_roll=max_roll,
        disk_gap=disk_gap,
    )
    doc = advice_to_json(report)
    with atomic_output(output) as fh:
        fh.write(dumps(doc) + "\n")
    click.echo(report.advice.summary(), err=True)
    if report.advice.needed and report.advice.best is None:
        sys.exit(3)
