"""tactloc plot: figures of shapes, results and recordings."""

from __future__ import annotations

import click

from tactloc.cli._common import (
    floats,
    handle_errors,
    topics_option,
)


@click.command("plot")
@click.argument("source", metavar="SHAPE|LOG")
@click.argument("results", nargs=-1, metavar="[RESULT.json ...]")
@click.option("-o", "--output", required=True, help="Figure file: .png, .svg or .pdf.")
@click.option(
    "--shape",
    "shape_path",
    type=click.Path(dir_okay=False),
    help="With a LOG: localize it on this shape and draw the candidates on the outline "
    "(without: draw the recording).",
)
@click.option("--at", "at", help="Instants to mark on a log (default: the readings localize uses).")
@topics_option
@handle_errors
def plot_cmd(
    source: str,
    results: tuple[str, ...],
    output: str,
    shape_path: str | None,
    at: str | None,
    topics: str | None,
) -> None:
    """Draw a shape with localizations and grasp plans, or a log's recording (needs tactloc[plot]).

    `tactloc plot SHAPE [RESULT.json ...] -o FILE.png` draws the outline, the
    candidates and plans, and the curvature profile; `tactloc plot LOG -o FILE.png`
    draws u and the finger angle over time with the readings marked; `tactloc plot
    LOG --shape SHAPE -o FILE.png` localizes the log and draws it on the outline.
    """
    from tactloc.figures import plot

    plot(
        source,
        output,
        results=list(results),
        shape=shape_path,
        at=floats(at, "--at"),
        topics=topics,
    )
