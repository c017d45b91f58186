"""tactloc info: summarize a log."""

from __future__ import annotations

import click

from tactloc.cli._common import (
    handle_errors,
    notes,
    progress_bar,
    topics_option,
)


@click.command()
@click.argument("log", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@click.option(
    "--scan",
    is_flag=True,
    help="Read (and check) every message instead of the file's summary and indexes.",
)
@topics_option
@handle_errors
def info(log: str, as_json: bool, scan: bool, topics: str | None) -> None:
    """Summarize a tactile log: fingers, radii, duration, topics and rates, metadata.

    LOG is a format-1 log, or with --topics any MCAP file or ROS 2 bag directory.
    A format-1 log with a summary is described from it (no message is read);
    --scan reads the messages, as for files without one.
    """
    from tactloc.api import log_info
    from tactloc.io.output import dumps

    with progress_bar() as bar:
        doc = log_info(log, topics, bar, scan=scan)
    notes(doc["notes"])
    if as_json:
        click.echo(dumps(doc))
        return
    radii = ", ".join(f"{r * 1000:g} mm" for r in doc["finger_radius"])
    lines = [
        f"log:          {doc['log']}",
        f"fingers:      {doc['fingers']} (radius {radii})",
        f"object:       {'free' if doc['object_free'] else 'stationary'}"
        + (f", shape {doc['shape']}" if doc["shape"] else ""),
        f"duration:     {doc['duration']:.3f} s",
        f"ground truth: {'yes' if doc['ground_truth'] else 'no'}",
        "topics:",
    ]
    width = max(len(t["topic"]) for t in doc["topics"])
    for t in doc["topics"]:
        rate = f"{t['rate_hz']:.1f} Hz" if t["rate_hz"] is not None else "-"
        lines.append(f"  {t['topic']:<{width}}  {t['messages']:>8} msgs  {rate:>10}")
    lines.append("metadata:")
    lines += [f"  {k} = {v}" for k, v in sorted(doc["metadata"].items())]
    click.echo("\n".join(lines))
