"""tactloc simulate: write a simulated log with ground truth."""

from __future__ import annotations

from typing import Any

import click

from tactloc.cli._common import (
    floats,
    handle_errors,
    notes,
)


@click.command()
@click.argument("scenario", required=False, type=click.Path(dir_okay=False))
@click.option(
    "--shape",
    "shape_path",
    type=click.Path(dir_okay=False),
    help="Shape file (overrides the scenario's).",
)
@click.option(
    "-o", "--output", default="-", show_default=True, help="Output MCAP file; - for stdout."
)
@click.option("--duration", type=float, help="Seconds.")
@click.option("--seed", type=click.IntRange(min=0), help="Random seed (noise, jitter, phases).")
@click.option("--radius", help="Finger radius in metres; one value, or one per finger (r0,r1).")
@click.option("--start", help="Start contacts as arc lengths (m): s0 or s0,s1.")
@click.option("--start-fraction", help="Start contacts as fractions of the perimeter: f0 or f0,f1.")
@click.option("--omega", help="Constant finger angular velocities (rad/s): w0 or w0,w1.")
@click.option(
    "--object-omega",
    type=float,
    help="Constant object angular velocity (rad/s); implies a free object.",
)
@click.option("--noise-u", type=float, help="1-sigma noise on u (rad).")
@click.option("--noise-angle", type=float, help="1-sigma noise on the finger angle (rad).")
@click.option("--jitter", type=float, help="1-sigma timing jitter (s).")
@click.option("--contact-rate", type=float, help="Contact stream rate (Hz).")
@click.option("--angle-rate", type=float, help="Angle stream rate (Hz).")
@click.option(
    "--compression", type=click.Choice(["zstd", "lz4", "none"]), default="zstd", show_default=True
)
@handle_errors
def simulate(
    scenario: str | None, shape_path: str | None, output: str, compression: str, **opts: Any
) -> None:
    """Simulate fingers rolling on a shape and write a format-1 log with ground truth.

    SCENARIO is a scenario YAML file (docs/scenario-format.md); the options
    override its fields, or describe the whole scenario without a file.
    """
    from tactloc.api import simulate_log

    for key in ("radius", "start", "start_fraction", "omega"):
        opts[key] = floats(opts[key], "--" + key.replace("_", "-"))
    sim = simulate_log(
        scenario if scenario is not None else {},
        output,
        shape=shape_path,
        options=opts,
        compression=compression,
    )
    notes(sim.log.notes)
