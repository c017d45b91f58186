"""CAD drawings -> shape format 2 (``type: path``): the closed outline of a DXF, exactly.

DXF is read with ezdxf (the optional extra ``cad``): LINE, ARC, CIRCLE and
LWPOLYLINE (bulges are arcs) entities of the model space, optionally of one
layer, are chained end to end into closed loops (ends closer than a tolerance
meet), each loop oriented counterclockwise, and the one outline written as a
format-2 ``path`` document (lines and arcs, exact). Units come from the
drawing's ``$INSUNITS`` (``scale`` when it has none); lengths are written in
metres. s = 0 is the start of the first entity of the chain as drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactloc.errors import ShapeError

__all__ = ["DXF_UNITS", "LOOP_TOLERANCE", "dxf_outline"]

#: Metres per drawing unit, by the DXF header's ``$INSUNITS`` code.
DXF_UNITS = {
    1: 0.0254,  # inches
    2: 0.3048,  # feet
    4: 0.001,  # millimetres
    5: 0.01,  # centimetres
    6: 1.0,  # metres
    8: 2.54e-8,  # microinches
    9: 2.54e-5,  # mils
    10: 0.9144,  # yards
    13: 1e-6,  # microns
    14: 0.1,  # decimetres
}
#: Entity ends closer than this fraction of the drawing's size meet (the issue's default).
LOOP_TOLERANCE = 1e-6
#: Entity types chained into outlines.
ENTITIES = ("LINE", "ARC", "CIRCLE", "LWPOLYLINE")


@dataclass(frozen=True)
class _Edge:
    """A line (centre None) or an arc from ``start`` to ``end``, in drawing units."""

    start: tuple[float, float]
    end: tuple[float, float]
    centre: tuple[float, float] | None = None
    clockwise: bool = False

    def reversed(self) -> _Edge:
        return _Edge(self.end, self.start, self.centre, not self.clockwise)


def dxf_outline(
    path: str | Path,
    *,
    layer: str | None = None,
    loop: int | None = None,
    scale: float | None = None,
    tolerance: float = LOOP_TOLERANCE,
) -> dict[str, Any]:
    """The shape document (format 2, ``type: path``) of a DXF drawing's closed outline.

    Parameters
    ----------
    path : path
        The DXF file.
    layer : str, optional
        Only entities of this layer.
    loop : int, optional
        Which closed loop (0-based, in the order listed by the refusal) when
        there are several; holes are not outlines.
    scale : float, optional
        Metres per drawing unit: required when the drawing states no units
        (``$INSUNITS`` 0), and overrides them otherwise.
    tolerance : float
        Ends closer than this fraction of the drawing's size meet.

    Raises
    ------
    ShapeError
        The file cannot be read as DXF, states no units (and no ``scale``),
        holds no outline entities, does not chain into closed loops (the gap
        is named), or holds several loops and no ``loop`` picks one.
    """
    try:
        from ezdxf.filemanagement import readfile
    except ImportError:  # pragma: no cover - the extra is installed with the tests
        raise ShapeError(f"{path}: reading DXF needs ezdxf: pip install 'tactloc[cad]'") from None
    source = str(path)
    try:
        drawing = readfile(source)
    except OSError as exc:
        if exc.errno is None:  # ezdxf's own "is not a DXF file"
            raise ShapeError(f"{source}: not a DXF drawing ({exc})") from None
        raise ShapeError(f"{source}: cannot read the drawing ({exc.strerror or exc})") from None
    except Exception as exc:  # ezdxf's DXFStructureError and friends
        raise ShapeError(f"{source}: not a DXF drawing ({type(exc).__name__}: {exc})") from None
    units = int(drawing.header.get("$INSUNITS", 0) or 0)
    if scale is None:
        if units not in DXF_UNITS:
            raise ShapeError(
                f"{source}: the drawing states no units ($INSUNITS = {units}); give `scale` "
                "(metres per drawing unit, e.g. 0.001 for millimetres)",
                parameters=("scale",),
            )
        scale = DXF_UNITS[units]
    if not (math.isfinite(scale) and scale > 0):
        raise ShapeError(
            f"{source}: `scale` = {scale!r} must be a number > 0", parameters=("scale",)
        )
    edges = _edges(drawing.modelspace(), layer)
    if not edges:
        where = f" on layer {layer!r}" if layer is not None else ""
        layers = sorted({e.dxf.layer for e in drawing.modelspace() if e.dxftype() in ENTITIES})
        raise ShapeError(
            f"{source}: no LINE, ARC, CIRCLE or LWPOLYLINE entities{where} "
            f"(layers with some: {', '.join(layers) or 'none'})"
        )
    xs = [c for e in edges for c in (e.start[0], e.end[0])]
    ys = [c for e in edges for c in (e.start[1], e.end[1])]
    size = max(max(xs) - min(xs), max(ys) - min(ys), 1e-300)
    loops = _chain(edges, tolerance * size, source)
    if len(loops) > 1 and loop is None:
        listing = "; ".join(
            f"{i}: {len(lp)} entities from ({lp[0].start[0]:.6g}, {lp[0].start[1]:.6g})"
            for i, lp in enumerate(loops)
        )
        raise ShapeError(
            f"{source}: the drawing holds {len(loops)} closed loops ({listing}); pick the "
            "outline with `loop` (holes are not outlines)",
            parameters=("loop",),
        )
    if loop is not None and not 0 <= loop < len(loops):
        raise ShapeError(
            f"{source}: `loop` = {loop} but the drawing holds {len(loops)} loop(s) "
            f"(valid: 0 to {len(loops) - 1})",
            parameters=("loop",),
        )
    chosen = loops[loop or 0]
    if _signed_area(chosen) < 0:
        # drawn clockwise: run it backwards; it still starts where the first entity does
        chosen = [e.reversed() for e in reversed(chosen)]
    start = chosen[0].start

    def m(p: tuple[float, float]) -> list[float]:
        return [float(scale * p[0]), float(scale * p[1])]

    pieces: list[dict[str, Any]] = []
    for e in chosen:
        if e.centre is None:
            pieces.append({"line": m(e.end)})
        else:
            piece: dict[str, Any] = {"arc": m(e.end), "centre": m(e.centre)}
            if e.clockwise:
                piece["clockwise"] = True
            pieces.append(piece)
    return {
        "format": 2,
        "name": Path(source).stem,
        "description": f"imported from {Path(source).name}",
        "curve": {"type": "path", "start": m(start), "pieces": pieces},
    }


def _edges(space: Any, layer: str | None) -> list[_Edge]:
    """The drawing's outline entities as edges (a circle is one closed arc)."""
    out: list[_Edge] = []
    for e in space:
        kind = e.dxftype()
        if kind not in ENTITIES or (layer is not None and e.dxf.layer != layer):
            continue
        if kind == "LINE":
            out.append(_Edge(_xy(e.dxf.start), _xy(e.dxf.end)))
        elif kind == "ARC":
            c, r = _xy(e.dxf.center), float(e.dxf.radius)
            a0, a1 = math.radians(e.dxf.start_angle), math.radians(e.dxf.end_angle)
            out.append(_Edge(_polar(c, r, a0), _polar(c, r, a1), c))
        elif kind == "CIRCLE":
            c, r = _xy(e.dxf.center), float(e.dxf.radius)
            p = (c[0] + r, c[1])
            out.append(_Edge(p, p, c))
        else:  # LWPOLYLINE: vertices (x, y, bulge); a bulge is tan(angle / 4) of an arc
            pts = [(float(x), float(y), float(b)) for x, y, _, _, b in e.get_points("xyseb")]
            n = len(pts) if e.closed else len(pts) - 1
            for i in range(n):
                x0, y0, bulge = pts[i]
                x1, y1, _ = pts[(i + 1) % len(pts)]
                out.append(_bulge_edge((x0, y0), (x1, y1), bulge))
    return out


def _bulge_edge(p0: tuple[float, float], p1: tuple[float, float], bulge: float) -> _Edge:
    """The line, or the arc of included angle 4 atan(bulge) (counterclockwise when > 0)."""
    if bulge == 0.0:
        return _Edge(p0, p1)
    theta = 4.0 * math.atan(bulge)
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    chord = math.hypot(dx, dy)
    radius = chord / (2.0 * math.sin(abs(theta) / 2.0))
    # the centre lies on the chord's bisector, to the left for a counterclockwise arc
    mid = (0.5 * (p0[0] + p1[0]), 0.5 * (p0[1] + p1[1]))
    off = math.sqrt(max(radius * radius - 0.25 * chord * chord, 0.0))
    sign = 1.0 if (theta > 0) == (abs(theta) < math.pi) else -1.0
    centre = (mid[0] - sign * off * dy / chord, mid[1] + sign * off * dx / chord)
    return _Edge(p0, p1, centre, theta < 0)


def _xy(v: Any) -> tuple[float, float]:
    return float(v[0]), float(v[1])


def _polar(c: tuple[float, float], r: float, a: float) -> tuple[float, float]:
    return c[0] + r * math.cos(a), c[1] + r * math.sin(a)


def _chain(edges: list[_Edge], tol: float, source: str) -> list[list[_Edge]]:
    """The edges chained end to end into closed loops (each edge once, reversed as needed)."""

    def close(a: tuple[float, float], b: tuple[float, float]) -> bool:
        return math.hypot(a[0] - b[0], a[1] - b[1]) <= tol

    left = list(edges)
    loops = []
    while left:  # entities of one drawing: dozens, not grid points
        chain = [left.pop(0)]
        while not close(chain[-1].end, chain[0].start):
            here = chain[-1].end
            nxt = None
            for i, e in enumerate(left):
                if close(e.start, here):
                    nxt = left.pop(i)
                    break
                if close(e.end, here):
                    nxt = left.pop(i).reversed()
                    break
            if nxt is None:
                ends = [p for e in left for p in (e.start, e.end)] + [chain[0].start]
                gap = min(math.hypot(p[0] - here[0], p[1] - here[1]) for p in ends)
                raise ShapeError(
                    f"{source}: the outline does not close: the chain of {len(chain)} "
                    f"entities from ({chain[0].start[0]:.6g}, {chain[0].start[1]:.6g}) ends "
                    f"at ({here[0]:.6g}, {here[1]:.6g}), {gap:.3g} drawing units from the "
                    f"nearest other end (ends meet within {tol:.3g})"
                )
            chain.append(nxt)
        loops.append(chain)
    return loops


def _signed_area(loop: list[_Edge]) -> float:
    """The signed area of a loop of lines and arcs (> 0 counterclockwise): the shoelace
    over the ends plus each arc's circular segment."""
    area = 0.0
    for e in loop:
        (x0, y0), (x1, y1) = e.start, e.end
        area += 0.5 * (x0 * y1 - x1 * y0)
        if e.centre is not None:
            cx, cy = e.centre
            r = math.hypot(x0 - cx, y0 - cy)
            a0, a1 = math.atan2(y0 - cy, x0 - cx), math.atan2(y1 - cy, x1 - cx)
            sweep = (a1 - a0) % (2 * math.pi) or 2 * math.pi
            if e.clockwise:
                sweep -= 2 * math.pi
            # the circular segment between the chord and the arc, signed by the sweep
            area += 0.5 * r * r * (sweep - math.sin(sweep))
    return area
