"""CAD drawings -> shape format 2 (``type: path``): the closed outline of a DXF or SVG, exactly.

DXF is read with ezdxf (the optional extra ``cad``): LINE, ARC, CIRCLE,
LWPOLYLINE and 2-D POLYLINE (bulges are arcs), SPLINE (its own degree, knots, weights and
control points; a spline given by fit points only is ezdxf's interpolation
of them) and ELLIPSE (an exact rational quadratic NURBS) entities of the
model space, optionally of one layer. SVG is read with svgelements (the
optional extra ``svg``): a ``<path>`` (or ``<rect>``, ``<circle>``,
``<ellipse>``, ``<polygon>``), its transforms applied; lines, Beziers and
elliptical arcs are exact pieces (circular arcs as arcs). Either way the
entities are chained end to end into closed loops (ends closer than a
tolerance meet), the loop oriented counterclockwise, sharp corners refused
or rounded (``fillet``), s = 0 moved if asked (``start``), and the outline
written as a format-2 ``path`` document. Lengths are written in metres.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactloc.errors import ShapeError
from tactloc.geometry.path import Nurbs, Piece, corners, fillet_corners, piece_definition, restart

__all__ = ["DXF_UNITS", "LOOP_TOLERANCE", "SVG_UNITS", "dxf_outline", "svg_outline"]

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
#: Metres per unit of an SVG document's width/height (CSS absolute units).
SVG_UNITS = {
    "mm": 0.001,
    "cm": 0.01,
    "q": 0.00025,
    "in": 0.0254,
    "pt": 0.0254 / 72,
    "pc": 0.0254 / 6,
}
#: Metres per CSS pixel (96 per inch): what svgelements' coordinates are in.
SVG_PIXEL = 0.0254 / 96
#: Entity ends closer than this fraction of the drawing's size meet (the issue's default).
LOOP_TOLERANCE = 1e-6
#: Entity types chained into outlines.
ENTITIES = ("LINE", "ARC", "CIRCLE", "LWPOLYLINE", "POLYLINE", "SPLINE", "ELLIPSE")
#: Relative radius difference below which an SVG elliptical arc is a circular arc.
CIRCLE_TOLERANCE = 1e-12


@dataclass(frozen=True)
class _Edge:
    """A line (centre and nurbs None), an arc, or a NURBS, from ``start`` to ``end``, in
    drawing units."""

    start: tuple[float, float]
    end: tuple[float, float]
    centre: tuple[float, float] | None = None
    clockwise: bool = False
    nurbs: Nurbs | None = None

    def reversed(self) -> _Edge:
        nurbs = None if self.nurbs is None else self.nurbs.reversed()
        return _Edge(self.end, self.start, self.centre, not self.clockwise, nurbs)

    def piece(self, scale: float) -> Piece:
        """The edge as a path piece, in metres."""
        end = (scale * self.end[0], scale * self.end[1])
        if self.nurbs is not None:
            return Piece(end, nurbs=self.nurbs.scaled(scale))
        if self.centre is None:
            return Piece(end)
        return Piece(end, (scale * self.centre[0], scale * self.centre[1]), self.clockwise)


def _nurbs_edge(nurbs: Nurbs) -> _Edge:
    return _Edge(nurbs.start, nurbs.end, nurbs=nurbs)


def dxf_outline(
    path: str | Path,
    *,
    layer: str | None = None,
    loop: int | None = None,
    scale: float | None = None,
    fillet: float | None = None,
    start: tuple[float, float] | None = None,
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
    fillet : float, optional
        Round every sharp corner with a tangent arc of this radius (metres);
        without it a sharp corner is refused.
    start : (float, float), optional
        Start the outline (s = 0) at its point nearest this one (metres, in the
        drawing's frame); by default s = 0 is the first entity's start.
    tolerance : float
        Ends closer than this fraction of the drawing's size meet.

    Raises
    ------
    ShapeError
        The file cannot be read as DXF, states no units (and no ``scale``),
        holds no outline entities, does not chain into closed loops (the gap
        is named), holds several loops and no ``loop`` picks one, or has sharp
        corners that no ``fillet`` rounds.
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
    _check_scale(source, scale)
    edges = _edges(drawing.modelspace(), layer, source)
    if not edges:
        where = f" on layer {layer!r}" if layer is not None else ""
        layers = sorted({e.dxf.layer for e in drawing.modelspace() if e.dxftype() in ENTITIES})
        raise ShapeError(
            f"{source}: no LINE, ARC, CIRCLE, LWPOLYLINE, POLYLINE, SPLINE or ELLIPSE "
            f"entities{where} "
            f"(layers with some: {', '.join(layers) or 'none'})"
        )
    return _outline_document(source, edges, scale, loop, fillet, start, tolerance)


def svg_outline(
    path: str | Path,
    *,
    element_id: str | None = None,
    loop: int | None = None,
    scale: float | None = None,
    fillet: float | None = None,
    start: tuple[float, float] | None = None,
    tolerance: float = LOOP_TOLERANCE,
) -> dict[str, Any]:
    """The shape document (format 2, ``type: path``) of an SVG drawing's closed outline.

    The shapes (``<path>``, ``<rect>``, ``<circle>``, ``<ellipse>``, ``<polygon>``)
    are read with svgelements, their transforms applied; the document's own
    scaling (``width``/``height`` against the ``viewBox``) is applied here, in
    exact arithmetic (svgelements rounds its millimetre factor to 7 digits).
    SVG's y axis points down: it is flipped to point up (which mirrors the
    drawing's sense of rotation; the outline is then turned counterclockwise).
    Coordinates (and ``start``) are the drawing's user coordinates, scaled and
    flipped: the viewBox's origin does not move them (a CAD program's origin
    stays the origin).

    Parameters
    ----------
    path : path
        The SVG file.
    element_id : str, optional
        The ``id`` of the element holding the outline; by default every shape.
    loop, scale, fillet, start, tolerance
        As for :func:`dxf_outline`; ``scale`` is metres per user unit, needed
        when ``width``/``height`` state no absolute unit (mm, cm, in, pt, pc, q).

    Raises
    ------
    ShapeError
        The file cannot be read as SVG, states no units (and no ``scale``),
        holds no shape (or none with that ``id``), or its outline is
        refused as in :func:`dxf_outline`.
    """
    try:
        import svgelements as svg
    except ImportError:  # pragma: no cover - the extra is installed with the tests
        raise ShapeError(
            f"{path}: reading SVG needs svgelements: pip install 'tactloc[cad]'"
        ) from None
    from tactloc.io.files import read_text

    source = str(path)
    text = read_text(source, "drawing", ShapeError)
    root = re.search(r"<svg\b[^>]*>", text)
    if root is None:
        raise ShapeError(f"{source}: not an SVG drawing (no <svg> element)")
    attrs = dict(re.findall(r'([A-Za-z_:][-.\w:]*)\s*=\s*["\']([^"\']*)["\']', root.group(0)))
    per_unit = _svg_units(source, attrs)
    if scale is None:
        if per_unit is None:
            raise ShapeError(
                f"{source}: the drawing states no units (width = {attrs.get('width')!r}: "
                "no mm, cm, in, pt, pc or q); give `scale` (metres per user unit, e.g. 0.001 "
                "for millimetres)",
                parameters=("scale",),
            )
        scale = per_unit
    _check_scale(source, scale)
    # svgelements sees the document in user units: the root's own scaling is applied here
    bare = re.sub(r'\s(width|height|viewBox)\s*=\s*("[^"]*"|\'[^\']*\')', "", root.group(0))
    text = text[: root.start()] + bare + text[root.end() :]
    try:
        document = svg.SVG.parse(io.StringIO(text), reify=True)
    except Exception as exc:  # ElementTree's ParseError and svgelements' own
        raise ShapeError(f"{source}: not an SVG drawing ({type(exc).__name__}: {exc})") from None
    shapes = [e for e in document.elements() if isinstance(e, svg.Shape)]
    if element_id is not None:
        ids = sorted(str(e.id) for e in shapes if e.id is not None)
        shapes = [e for e in shapes if e.id == element_id]
        if not shapes:
            raise ShapeError(
                f"{source}: no shape with `element_id` = {element_id!r} "
                f"(ids: {', '.join(ids) or 'none'})",
                parameters=("element_id",),
            )

    def xy(p: Any) -> tuple[float, float]:
        return float(p[0]), -float(p[1])

    edges: list[_Edge] = []
    for shape in shapes:
        edges += _svg_edges(svg, svg.Path(shape), xy)
    if edges:  # lines shorter than the tolerance (a Close onto rounding) are gaps, not edges
        size = _size(edges)
        edges = [
            e for e in edges
            if e.centre is not None or e.nurbs is not None
            or math.hypot(e.end[0] - e.start[0], e.end[1] - e.start[1]) > tolerance * size
        ]  # fmt: skip
    if not edges:
        raise ShapeError(f"{source}: no outline (path, rect, circle, ellipse or polygon)")
    return _outline_document(source, edges, scale, loop, fillet, start, tolerance)


def _svg_units(source: str, attrs: dict[str, str]) -> float | None:
    """Metres per user unit, or None when the document states no absolute unit."""
    box = [float(v) for v in re.split(r"[\s,]+", attrs.get("viewBox", "").strip()) if v]
    if box and (len(box) != 4 or box[2] <= 0 or box[3] <= 0):
        raise ShapeError(
            f"{source}: `viewBox` = {attrs['viewBox']!r} must be four numbers, width and height > 0"
        )
    sizes = []
    for name, extent in (("width", 2), ("height", 3)):
        m = re.fullmatch(
            r"\s*([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s*([A-Za-z%]*)\s*", attrs.get(name, "")
        )
        if m is None or m.group(2).lower() not in SVG_UNITS:
            return None
        metres = float(m.group(1)) * SVG_UNITS[m.group(2).lower()]
        # without a viewBox a user unit is a CSS pixel, whatever the width's unit
        sizes.append(metres / box[extent] if box else SVG_PIXEL)
    # preserveAspectRatio's default (meet): the smaller of the two scales
    return min(sizes)


def _svg_edges(svg: Any, path: Any, xy: Any) -> list[_Edge]:
    """One SVG path's segments as edges (y flipped by ``xy``); zero-length lines dropped."""
    out: list[_Edge] = []
    for seg in path.segments():
        if isinstance(seg, svg.Move) or seg.start is None:
            continue
        p0, p1 = xy(seg.start), xy(seg.end)
        if isinstance(seg, (svg.Line, svg.Close)):
            if p0 != p1:
                out.append(_Edge(p0, p1))
        elif isinstance(seg, svg.CubicBezier):
            out.append(_nurbs_edge(Nurbs.of([p0, xy(seg.control1), xy(seg.control2), p1], 3)))
        elif isinstance(seg, svg.QuadraticBezier):
            out.append(_nurbs_edge(Nurbs.of([p0, xy(seg.control), p1], 2)))
        elif isinstance(seg, svg.Arc):
            out += _svg_arc(seg, xy)
    return out


def _svg_arc(arc: Any, xy: Any) -> list[_Edge]:
    """An elliptical arc: a circular arc piece when it is one, else exact rational
    quadratics of at most a quarter turn (the affine image of a circle's).

    The ellipse is ``c + a cos t + b sin t`` with ``a``, ``b`` the images of its axes'
    ends (svgelements' ``prx``, ``pry``: conjugate semi-diameters under any transform,
    a skew included); the ends' parameters are solved from it, and the sense is the one
    that passes through the arc's own middle point."""
    c = xy(arc.center)
    a = (xy(arc.prx)[0] - c[0], xy(arc.prx)[1] - c[1])
    b = (xy(arc.pry)[0] - c[0], xy(arc.pry)[1] - c[1])
    p0, p1 = xy(arc.start), xy(arc.end)
    ra, rb = math.hypot(*a), math.hypot(*b)

    def at(t: float, k: float = 1.0) -> tuple[float, float]:
        return c[0] + k * (a[0] * math.cos(t) + b[0] * math.sin(t)), c[1] + k * (
            a[1] * math.cos(t) + b[1] * math.sin(t)
        )

    det = a[0] * b[1] - a[1] * b[0]

    def param(p: tuple[float, float]) -> float:
        dx, dy = p[0] - c[0], p[1] - c[1]
        return math.atan2((a[0] * dy - a[1] * dx) / det, (b[1] * dx - b[0] * dy) / det)

    t0, t1 = param(p0), param(p1)
    mid = xy(arc.point(0.5))
    turn = (t1 - t0) % (2.0 * math.pi)
    if turn <= 1e-12:  # back to its start: a full ellipse
        turn = 2.0 * math.pi
    sweep = min(
        (turn, turn - 2.0 * math.pi),
        key=lambda d: math.hypot(at(t0 + 0.5 * d)[0] - mid[0], at(t0 + 0.5 * d)[1] - mid[1]),
    )
    if abs(ra - rb) <= CIRCLE_TOLERANCE * max(ra, rb) and abs(a[0] * b[0] + a[1] * b[1]) <= (
        CIRCLE_TOLERANCE * ra * rb
    ):
        # a circle: counterclockwise here when the parameter turns the way a -> b does
        ccw = (sweep > 0) == (det > 0)
        return [_Edge(p0, p1, c, not ccw)]
    parts = max(1, math.ceil(abs(sweep) / (0.5 * math.pi) - 1e-12))
    step = sweep / parts
    out = []
    for i in range(parts):
        ta, tb = t0 + i * step, t0 + (i + 1) * step
        w = math.cos(0.5 * step)
        q0 = p0 if i == 0 else at(ta)
        q2 = p1 if i == parts - 1 else at(tb)
        out.append(
            _nurbs_edge(Nurbs.of([q0, at(0.5 * (ta + tb), 1.0 / w), q2], 2, None, [1.0, w, 1.0]))
        )
    return out


def _size(edges: list[_Edge]) -> float:
    """The larger side of a box holding every edge, in drawing units."""
    pts = [p for e in edges for p in _extent(e)]
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    return max(max(xs) - min(xs), max(ys) - min(ys), 1e-300)


def _extent(e: _Edge) -> list[tuple[float, float]]:
    """Points whose bounding box holds the edge (a closed circle or spline too)."""
    if e.nurbs is not None:
        return [e.start, e.end, *e.nurbs.control_points]
    if e.centre is not None:
        r = math.hypot(e.start[0] - e.centre[0], e.start[1] - e.centre[1])
        cx, cy = e.centre
        return [e.start, e.end, (cx - r, cy - r), (cx + r, cy + r)]
    return [e.start, e.end]


def _check_scale(source: str, scale: float) -> None:
    if not (math.isfinite(scale) and scale > 0):
        raise ShapeError(
            f"{source}: `scale` = {scale!r} must be a number > 0", parameters=("scale",)
        )


def _outline_document(
    source: str,
    edges: list[_Edge],
    scale: float,
    loop: int | None,
    fillet: float | None,
    start: tuple[float, float] | None,
    tolerance: float,
) -> dict[str, Any]:
    """Chain, pick and orient the loop, round or refuse its corners, move its start:
    the format-2 document."""
    size = _size(edges)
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
    chosen = _snapped(chosen)
    first = (scale * chosen[0].start[0], scale * chosen[0].start[1])
    pieces = [e.piece(scale) for e in chosen]
    tol = tolerance * size * scale
    sharp = corners(first, pieces, tol)
    if sharp and fillet is None:
        listing = "; ".join(why for _, why, _ in sharp)
        raise ShapeError(
            f"{source}: the outline has {len(sharp)} sharp corner(s): {listing}; a finger "
            "cannot roll over a corner: give `fillet` (a radius in metres) to round each "
            "with a tangent arc",
            parameters=("fillet",),
        )
    if sharp and fillet is not None:
        if not (math.isfinite(fillet) and fillet > 0):
            raise ShapeError(
                f"{source}: `fillet` = {fillet!r} must be a radius > 0 (metres)",
                parameters=("fillet",),
            )
        try:
            first, pieces = fillet_corners(first, pieces, fillet, tol)
        except ShapeError as exc:
            raise ShapeError(f"{source}: `fillet`: {exc}", parameters=("fillet",)) from None
    if start is not None:
        first, pieces = restart(first, pieces, start, tol)
    return {
        "format": 2,
        "name": Path(source).stem,
        "description": f"imported from {Path(source).name}",
        "curve": {
            "type": "path",
            "start": [float(first[0]), float(first[1])],
            "pieces": [piece_definition(p) for p in pieces],
        },
    }


def _snapped(loop: list[_Edge]) -> list[_Edge]:
    """The loop with each line ending exactly where the next entity starts (ends met
    within the chaining tolerance; an arc or spline keeps its own ends, exact on its
    curve, and a line absorbs the gap); a loop ending on a curve starts where it ends."""
    out = []
    n = len(loop)
    for i, e in enumerate(loop):
        nxt = loop[(i + 1) % n]
        if e.centre is None and e.nurbs is None:
            e = _Edge(e.start, nxt.start)
        out.append(e)
    last = out[-1]
    if last.centre is not None or last.nurbs is not None:
        first = out[0]
        out[0] = _Edge(last.end, first.end, first.centre, first.clockwise, first.nurbs)
    return out


def _edges(space: Any, layer: str | None, source: str) -> list[_Edge]:
    """The drawing's outline entities as edges (a circle is one closed arc), in the
    world frame (entities drawn with their normal along -Z are mirrored into it)."""
    from ezdxf.math import rational_bspline_from_ellipse

    out: list[_Edge] = []
    for e in space:
        kind = e.dxftype()
        if kind not in ENTITIES or (layer is not None and e.dxf.layer != layer):
            continue
        normal = e.dxf.get("extrusion", (0.0, 0.0, 1.0))
        if abs(normal[0]) > 1e-12 or abs(normal[1]) > 1e-12:
            raise ShapeError(
                f"{source}: a {kind} entity (handle {e.dxf.handle}) is not in the drawing's "
                f"XY plane (its normal is {tuple(round(float(c), 6) for c in normal)})"
            )
        flip = normal[2] < 0  # OCS x = -WCS x: arcs run the other way
        if kind == "LINE":
            out.append(_Edge(_xy(e.dxf.start), _xy(e.dxf.end)))
        elif kind in ("ARC", "CIRCLE"):
            c, r = _xy(e.ocs().to_wcs(e.dxf.center)), float(e.dxf.radius)
            if kind == "CIRCLE":
                p = (c[0] + r, c[1])
                out.append(_Edge(p, p, c, flip))
            else:
                out.append(_Edge(_xy(e.start_point), _xy(e.end_point), c, flip))
        elif kind in ("LWPOLYLINE", "POLYLINE"):  # vertices with bulges: tan(angle / 4)
            ocs = e.ocs()
            if kind == "LWPOLYLINE":
                raw = [(float(x), float(y), float(b)) for x, y, _, _, b in e.get_points("xyseb")]
                closed = bool(e.closed)
            else:
                if not e.is_2d_polyline:
                    raise ShapeError(
                        f"{source}: a POLYLINE entity (handle {e.dxf.handle}) is a "
                        f"{e.get_mode()}, not a 2-D polyline"
                    )
                raw = [
                    (float(v.dxf.location[0]), float(v.dxf.location[1]), float(v.dxf.bulge))
                    for v in e.vertices
                ]
                closed = bool(e.is_closed)
            pts = [(*_xy(ocs.to_wcs((x, y, 0.0))), -b if flip else b) for x, y, b in raw]
            n = len(pts) if closed else len(pts) - 1
            for i in range(n):
                x0, y0, bulge = pts[i]
                x1, y1, _ = pts[(i + 1) % len(pts)]
                if (x0, y0) != (x1, y1):
                    out.append(_bulge_edge((x0, y0), (x1, y1), bulge))
        elif kind == "ELLIPSE":
            out.append(_nurbs_edge(_as_nurbs(rational_bspline_from_ellipse(e.construction_tool()))))
        else:  # SPLINE
            try:
                tool = e.construction_tool()
            except Exception as exc:  # ezdxf refuses splines it cannot build
                raise ShapeError(
                    f"{source}: SPLINE (handle {e.dxf.handle}) cannot be read ({exc})"
                ) from None
            nurbs = _as_nurbs(tool)
            why = nurbs.problem()
            if why is not None:
                raise ShapeError(f"{source}: SPLINE (handle {e.dxf.handle}) has {why}")
            out.append(_nurbs_edge(nurbs))
    return out


def _as_nurbs(tool: Any) -> Nurbs:
    """An ezdxf ``BSpline`` as a :class:`Nurbs` (its control points' x and y)."""
    pts = [_xy(p) for p in tool.control_points]
    weights = list(tool.weights()) or None
    return Nurbs.of(pts, int(tool.degree), list(tool.knots()), weights)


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
    import numpy as np

    area = 0.0
    for e in loop:
        if e.nurbs is not None:  # the shoelace over a fine polyline of the piece
            lo, hi = e.nurbs.domain
            pts = e.nurbs.points(np.linspace(lo, hi, 257))
            x, y = pts[:, 0], pts[:, 1]
            area += 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))
            continue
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
