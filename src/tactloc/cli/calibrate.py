"""tactloc calibrate: a hand's effective radii and latencies from many logs on a known part."""

from __future__ import annotations

import click

from tactloc.cli._common import handle_errors, progress_bar, topics_option


@click.command()
@click.argument("logs", nargs=-1, required=True, type=click.Path())
@click.option("--shape", "shape_path", required=True, type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    default="-",
    show_default=True,
    help="Calibration file (YAML, docs/calibration.md); - prints it as JSON on stdout.",
)
@click.option(
    "--radius-sigma",
    type=float,
    default=0.1,
    show_default=True,
    help="Relative 1-sigma prior of each log's fitted radius (divided out afterwards).",
)
@click.option(
    "--latency-sigma",
    type=float,
    default=0.02,
    show_default=True,
    help="1-sigma prior (s) of each log's fitted latency (divided out afterwards).",
)
@click.option("--resolution", type=int, default=None, help="Grid samples over the perimeter.")
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes (default: the number of CPUs).",
)
@topics_option
@handle_errors
def calibrate(
    logs: tuple[str, ...],
    shape_path: str,
    output: str,
    radius_sigma: float,
    latency_sigma: float,
    resolution: int | None,
    jobs: int | None,
    topics: str | None,
) -> None:
    """Fit each finger's effective radius (and contact latency, where the speeds vary)
    jointly over many LOGs of one hand on the known part SHAPE.

    Use the result with --calibration on localize and plan-grasp, or a topic
    map's calibration: (docs/calibration.md). Logs that are refused or stay
    ambiguous are skipped and listed.
    """
    from tactloc.api import calibrate as run_calibrate
    from tactloc.geometry.profile import DEFAULT_RESOLUTION
    from tactloc.io.calibration_file import calibration_to_doc, write_calibration
    from tactloc.io.output import dumps

    with progress_bar("localizing") as bar:
        cal = run_calibrate(
            list(logs),
            shape_path,
            radius_sigma=radius_sigma,
            latency_sigma=latency_sigma,
            resolution=resolution or DEFAULT_RESOLUTION,
            topics=topics,
            jobs=jobs,
            progress=bar,
        )
    for log, reason in cal.skipped:
        click.echo(f"Warning: {log}: skipped: {reason}", err=True)
    if output == "-":
        click.echo(dumps(calibration_to_doc(cal)))
    else:
        write_calibration(cal, output)
