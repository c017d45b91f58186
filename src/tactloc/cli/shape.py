"""tactloc shape check: validate shape files and summarize them."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

import click

from tactloc.cli._common import (
    debug_mode,
    for_cli,
    handle_errors,
)

if TYPE_CHECKING:
    from tactloc.api import ShapeReport
from tactloc import defaults
from tactloc.errors import EXIT_BAD_INPUT, TactlocError


@click.group()
def shape() -> None:
    """Work with shape files (object outlines in YAML)."""


@click.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per file (JSON Lines).")
@click.option(
    "--resolution",
    type=click.IntRange(min=64),
    default=None,
    help=f"Arc-length samples over the perimeter (default {defaults.RESOLUTION}).",
)
@handle_errors
def shape_check(files: tuple[str, ...], as_json: bool, resolution: int | None) -> None:
    """Validate shape FILES and summarize each (perimeter, curvature, features).

    Every file is reported; the exit status is 1 if any is invalid.
    """
    from tactloc.api import check_shape
    from tactloc.geometry.profile import DEFAULT_RESOLUTION
    from tactloc.io.output import dumps
    from tactloc.io.results import shape_to_json

    failed = False
    for path in files:
        try:
            report = check_shape(path, resolution or DEFAULT_RESOLUTION)
        except TactlocError as exc:
            if debug_mode():
                raise
            click.echo(f"Error: {for_cli(str(exc), exc.parameters)}", err=True)
            failed = True
            continue
        doc = shape_to_json(report.shape, report.features)
        click.echo(dumps(doc) if as_json else _summary(report))
    if failed:
        sys.exit(EXIT_BAD_INPUT)


shape.add_command(shape_check)


def _summary(report: ShapeReport) -> str:
    """A short human summary of a ShapeReport (several lines)."""
    f = report.features
    concave = (
        "convex"
        if f.min_concave_radius is None
        else f"smallest concave radius {f.min_concave_radius * 1000:.3f} mm"
    )
    finger = (
        "any finger radius"
        if f.max_finger_radius is None
        else f"finger radius up to {f.max_finger_radius * 1000:.3f} mm"
    )
    return (
        f"{report.shape.source}: {report.shape.name} ({report.shape.curve.kind})\n"
        f"  perimeter {f.perimeter * 1000:.6f} mm, curvature {f.curvature_min:.4g} .. "
        f"{f.curvature_max:.4g} 1/m\n"
        f"  {concave}; {finger}\n"
        f"  {f.inflections.size} inflections, {f.vertices.size} vertices\n"
        f"{_pieces(report)}"
        f"  sha256 {report.shape.sha256}"
    )


def _pieces(report: ShapeReport) -> str:
    """The straight edges, arcs and curvature jumps, a line each (none on smooth outlines)."""
    f = report.features

    def mm(r: tuple[float, ...]) -> str:
        return f"{r[0] * 1000:.3f}-{r[1] * 1000:.3f}"

    lines = []
    if f.edges:
        lines.append(
            f"  {len(f.edges)} straight edges at s = " + ", ".join(map(mm, f.edges)) + " mm"
        )
    if f.arcs:
        arcs = ", ".join(f"{mm(a)} (r {1000 / abs(a[2]):.3f})" for a in f.arcs)
        lines.append(f"  {len(f.arcs)} arcs at s = {arcs} mm")
    if f.curvature_jumps:
        at = ", ".join(f"{j[0] * 1000:.3f}" for j in f.curvature_jumps)
        lines.append(f"  {len(f.curvature_jumps)} curvature jumps at s = {at} mm")
    return "".join(line + "\n" for line in lines)


def _point(_ctx: click.Context, _param: click.Parameter, value: str | None) -> Any:
    if value is None:
        return None
    parts = value.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise click.BadParameter(f"{value!r} is not X,Y (two numbers, metres)") from None
    return (x, y)


@click.command("import")
@click.argument("drawing", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--output", default="-", show_default=True, help="Shape file to write; - for stdout."
)
@click.option("--layer", default=None, help="DXF: only the entities of this layer.")
@click.option("--id", "element_id", default=None, help="SVG: the id of the element to import.")
@click.option(
    "--loop",
    type=click.IntRange(min=0),
    default=None,
    help="Which closed loop (0, 1, ...), when there are several.",
)
@click.option(
    "--scale",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    help="Metres per drawing unit (needed when the drawing states no units).",
)
@click.option(
    "--fillet",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    metavar="R",
    help="Round every sharp corner with a tangent arc of radius R (metres).",
)
@click.option(
    "--start",
    callback=_point,
    default=None,
    metavar="X,Y",
    help="Start the outline (s = 0) at its point nearest X,Y (metres).",
)
@handle_errors
def shape_import(
    drawing: str,
    output: str,
    layer: str | None,
    element_id: str | None,
    loop: int | None,
    scale: float | None,
    fillet: float | None,
    start: tuple[float, float] | None,
) -> None:
    """Import the closed outline of a CAD DRAWING (DXF or SVG) as a shape file, exactly.

    DXF lines, arcs, circles, polylines (with bulges), splines and ellipses, or
    SVG paths and shapes (transforms applied, y flipped up), are chained into
    one closed counterclockwise outline and written as shape format 2 (type
    path); units from the drawing, lengths in metres; s = 0 at the start of the
    first entity (or --start). A sharp corner is refused, naming it, unless
    --fillet rounds it.
    """
    from tactloc.api import import_shape

    import_shape(
        drawing,
        output,
        layer=layer,
        element_id=element_id,
        loop=loop,
        scale=scale,
        fillet=fillet,
        start=start,
    )


shape.add_command(shape_import)


@click.command("fit")
@click.argument("points", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--output", default="-", show_default=True, help="Shape file to write; - for stdout."
)
@click.option(
    "--noise",
    type=click.FloatRange(min=0.0, min_open=True),
    required=True,
    help="The points' 1-sigma noise per coordinate (m), e.g. 5e-5.",
)
@click.option("--name", default=None, help="The shape's name (default: the file's stem).")
@handle_errors
def shape_fit(points: str, output: str, noise: float, name: str | None) -> None:
    """Fit measured POINTS of a closed outline (CSV, text or .npy; metres) as a shape file.

    The points (ordered or not) are put in order, turned counterclockwise and
    fitted with a periodic cubic smoothing B-spline whose residuals match
    --noise; the shape file carries the fit's own uncertainty, which
    localization accounts for. The RMS and largest deviation, the knots and
    the uncertainty are printed on stderr.
    """
    from tactloc.api import fit_shape

    done = fit_shape(points, output, noise=noise, name=name)
    f = done.fit
    click.echo(
        f"{points}: {f.points} points (order: {f.order}) -> {len(f.knots) - 1} knots; "
        f"deviation RMS {f.rms * 1e3:.4f} mm, max {f.max_deviation * 1e3:.4f} mm; "
        f"uncertainty psi {f.psi_sigma:.3g} rad, position {f.position_sigma * 1e3:.4f} mm",
        err=True,
    )


shape.add_command(shape_fit)
