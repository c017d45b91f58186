"""tactloc antipodal and tactloc plan-grasp."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from tactloc import defaults
from tactloc.cli._common import (
    calibration_option,
    document_source,
    handle_errors,
    notes,
    result_output,
    topics_option,
)

F = TypeVar("F", bound=Callable[..., Any])


def friction_option(func: F) -> F:
    """The ``--friction`` option of the grasp commands."""
    return click.option(
        "--friction",
        type=float,
        default=defaults.FRICTION,
        show_default=True,
        help="Friction coefficient mu.",
    )(func)


@click.command()
@click.argument("shape_path", metavar="SHAPE", type=click.Path(dir_okay=False))
@friction_option
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@handle_errors
def antipodal(shape_path: str, friction: float, as_json: bool) -> None:
    """List every antipodal pair of SHAPE with its grasp quality."""
    from tactloc.api import antipodal_report
    from tactloc.io.output import dumps

    doc = antipodal_report(shape_path, friction)
    if as_json:
        click.echo(dumps(doc))
        return
    click.echo(f"{doc['shape']}: {len(doc['pairs'])} antipodal pairs (friction {friction:g})")
    for pp in doc["pairs"]:
        click.echo(
            f"  s = {pp['s'][0]:.6f}, {pp['s'][1]:.6f} m  width {pp['width'] * 1000:.3f} mm  "
            f"tolerance {pp['tolerance_s'] * 1000:.3f} mm  stability {pp['stability']:.4g} m"
        )


@click.command("plan-grasp")
@click.argument("source", metavar="LOCALIZATION|LOG", required=False)
@click.option(
    "--replan",
    "replan_log",
    type=click.Path(),
    help="Replan: the log of the execution so far of --plan (localized with the plan's start "
    "as the prior); writes a plan from the current contacts to the same targets.",
)
@click.option(
    "--plan",
    "plan_path",
    type=click.Path(dir_okay=False),
    help="With --replan: the plan being executed (JSON, - for stdin).",
)
@click.option(
    "--max-gap",
    type=click.FloatRange(min=0.0),
    default=1.0,
    show_default=True,
    help="With --replan: the most seconds between the plan's start and the log's first sample.",
)
@click.option(
    "--lead",
    type=click.FloatRange(min=0.0),
    default=0.0,
    show_default=True,
    help="The seconds from the log's last reading to when the plan takes effect (the time to "
    "plan and send it); the contacts are predicted to then, along --plan with --replan, else "
    "at the fingers' last angular velocities.",
)
@click.option(
    "--shape", "shape_path", required=True, type=click.Path(dir_okay=False), help="Shape file."
)
@friction_option
@click.option("--max-width", type=float, help="Widest grasp allowed (m).")
@click.option(
    "--max-omega",
    type=float,
    default=defaults.MAX_OMEGA,
    show_default=True,
    help="Fastest finger turn (rad/s).",
)
@click.option(
    "--duration",
    type=float,
    help="Time to reach the grasp (s); default: the shortest within --max-omega.",
)
@click.option(
    "--object-omega",
    type=float,
    help="Object angular velocity (rad/s) instead of the localization's estimate.",
)
@topics_option
@calibration_option
@result_output
@handle_errors
def plan_grasp(
    source: str | None,
    shape_path: str,
    friction: float,
    max_width: float | None,
    max_omega: float,
    duration: float | None,
    object_omega: float | None,
    output: str,
    fmt: str,
    topics: str | None,
    calibration: str | None,
    replan_log: str | None,
    plan_path: str | None,
    max_gap: float,
    lead: float,
) -> None:
    """Plan the rolling of both fingers to a force-closure grasp.

    SOURCE is a localization JSON file, - for one on stdin (so that `tactloc
    localize LOG --shape S | tactloc plan-grasp --shape S -` works), or a log
    (.mcap, or with --topics a ROS 2 bag), localized first. Exit status 3 when
    no grasp is reachable.

    With --replan EXEC.mcap --plan plan.json (no SOURCE): a new plan from where
    the partly executed plan has brought the contacts, to the same targets in
    the time that remains (docs/grasp.md, "Replanning").
    """
    from tactloc.api import plan_grasp_from, replan

    if replan_log is not None or plan_path is not None:
        if replan_log is None or plan_path is None:
            raise click.UsageError("--replan EXEC.mcap and --plan plan.json go together")
        if source is not None:
            raise click.UsageError(
                "--replan takes no LOCALIZATION|LOG: the plan says where it started"
            )
        if (
            max_width is not None
            or duration is not None
            or object_omega is not None
            or friction != defaults.FRICTION
            or max_omega != defaults.MAX_OMEGA
        ):
            raise click.UsageError(
                "--max-width, --duration, --object-omega, --friction and --max-omega do not go "
                "with --replan: the targets, friction and speed limit are the plan's, the time "
                "what remains of it, the object's rotation measured anew"
            )
        name, text = document_source(plan_path)
        report = replan(
            replan_log, name, shape_path, text=text, max_gap=max_gap, lead=lead, topics=topics,
            calibration=calibration,
        )  # fmt: skip
        notes(report.notes)
        _write_plan(report, output, fmt)
        return
    if source is None:
        raise click.UsageError("Missing argument 'LOCALIZATION|LOG' (or --replan and --plan)")
    name, text = document_source(source)
    report = plan_grasp_from(
        name,
        shape_path,
        text=text,
        friction=friction,
        max_width=max_width,
        max_omega=max_omega,
        duration=duration,
        object_omega=object_omega,
        lead=lead,
        topics=topics,
        calibration=calibration,
    )
    if report.ambiguous:
        click.echo(
            "Warning: the localization is ambiguous; planning for its best candidate", err=True
        )
    _write_plan(report, output, fmt)


def _write_plan(report: Any, output: str, fmt: str) -> None:
    from tactloc.api import write_plan_mcap
    from tactloc.io.output import atomic_output, dumps
    from tactloc.io.results import plan_to_json

    if fmt == "mcap":
        write_plan_mcap(report, output)
        return
    with atomic_output(output) as fh:
        fh.write(dumps(plan_to_json(report)) + "\n")
