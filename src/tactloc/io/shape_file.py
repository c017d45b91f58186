"""Shape files (format 1): YAML -> :class:`~tactloc.geometry.curves.Curve`.

See ``docs/shape-format.md``. Every refusal is a :class:`~tactloc.errors.ShapeError`
whose message names the file, the field and the value, and says what is valid.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tactloc import defaults
from tactloc.errors import ShapeError
from tactloc.geometry.curves import (
    Curve,
    bspline_curve,
    ellipse_curve,
    limacon_curve,
    polar_curve,
    spline_curve,
)
from tactloc.io.fields import Fields
from tactloc.io.files import read_text

__all__ = [
    "MAX_SHAPE_FILE_BYTES",
    "SHAPE_FORMAT",
    "Shape",
    "load_shape",
    "parse_shape",
    "safe_yaml_load",
]

#: The only shape format so far.
SHAPE_FORMAT = 1
#: Largest shape file read: an outline needs kilobytes; this bounds memory.
MAX_SHAPE_FILE_BYTES = 4 * 1024 * 1024
#: Deepest YAML nesting accepted (a shape needs 4 levels).
MAX_YAML_DEPTH = 32
#: Most control/interpolation points accepted.
MAX_POINTS = 100_000
#: Relative size (to the outline's extent) below which two points are "the same".
POINT_TOLERANCE = 1e-9

_TOP_FIELDS = {"format", "name", "description", "curve", "uncertainty"}
#: Fields of the optional ``uncertainty`` mapping (the outline's own, e.g. from a fit).
_UNCERTAINTY_FIELDS = {"psi_sigma", "position_sigma", "psi_sigma_along", "source"}
_CURVE_FIELDS = {
    "spline": ({"points"}, {"parameterization", "scale"}),
    "bspline": ({"control_points"}, {"degree", "weights", "knots", "scale"}),
    "ellipse": ({"a", "b"}, {"center", "rotation", "scale"}),
    "limacon": ({"a", "b"}, {"scale"}),
    "polar": ({"r"}, {"scale"}),
    "path": ({"start", "pieces"}, {"scale"}),
}
#: Curve types of shape format 2 only (format 1 cannot hold them: its knots must
#: be strictly increasing, a path's curvature jumps).
_FORMAT2_TYPES = {"path"}
#: Shape formats read.
SHAPE_FORMATS = (1, 2)


@dataclass(frozen=True)
class Shape:
    """A loaded shape: its name, description, source and curve.

    Attributes
    ----------
    name : str
    description : str or None
    curve : Curve
    source : str
        Where it came from (a path, or ``<string>``).
    psi_sigma, position_sigma : float
        The outline's own uncertainty (see below).
    """

    name: str
    description: str | None
    curve: Curve
    source: str
    #: the outline's own uncertainty (``uncertainty`` in the file, e.g. written by
    #: ``tactloc shape fit``): 1-sigma of its tangent angle psi (rad) and of its
    #: normal position (m); 0 for an exact outline
    psi_sigma: float = 0.0
    position_sigma: float = 0.0
    #: the psi uncertainty along the outline, ``(s, sigma)`` rows (from a fit)
    psi_sigma_along: tuple[tuple[float, float], ...] = ()

    @property
    def sha256(self) -> str:
        """SHA-256 of the canonical curve definition."""
        return self.curve.sha256()


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses aliases (billion-laughs bombs) and deep nesting."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()  # type: ignore[no-untyped-call]
            line = event.start_mark.line + 1
            raise yaml.YAMLError(f"line {line}: YAML aliases (*name) are not accepted")
        depth = getattr(self, "_depth", 0) + 1
        if depth > MAX_YAML_DEPTH:
            event = self.peek_event()  # type: ignore[no-untyped-call]
            raise yaml.YAMLError(
                f"line {event.start_mark.line + 1}: nested deeper than {MAX_YAML_DEPTH} levels"
            )
        self._depth = depth
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth = depth - 1


def safe_yaml_load(text: str, source: str, error: type[Exception] = ShapeError) -> Any:
    """Parse YAML text safely, turning every YAML problem into ``error`` naming ``source``."""
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown place"
        raise error(f"{source}: invalid YAML at {where}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise error(f"{source}: invalid YAML: {exc}") from None


def load_shape(path: str | Path) -> Shape:
    """Read and validate a shape file.

    Raises
    ------
    ShapeError
        When the file cannot be read or is not a valid format-1 shape.
    """
    p = Path(path)
    text = read_text(p, "shape", ShapeError, MAX_SHAPE_FILE_BYTES)
    return parse_shape(text, str(p))


#: Shape documents kept parsed (by text and source): a batch or a warm process
#: localizes many logs on one shape, and validating an outline builds a profile.
PARSED_SHAPES_KEPT = 32


def parse_shape(text: str, source: str = "<string>") -> Shape:
    """Validate a shape document given as YAML text (see :func:`load_shape`).

    The last :data:`PARSED_SHAPES_KEPT` documents are kept: the same text from
    the same source gives the same (immutable) :class:`Shape` again.
    """
    return _parse_shape(text, source)


@functools.lru_cache(maxsize=PARSED_SHAPES_KEPT)
def _parse_shape(text: str, source: str) -> Shape:
    doc = safe_yaml_load(text, source)
    if not isinstance(doc, dict):
        raise ShapeError(f"{source}: a shape file must be a YAML mapping with a `curve` field")
    ctx = _Context(source)
    ctx.unknown(doc, _TOP_FIELDS, "")
    fmt = doc.get("format", SHAPE_FORMAT)
    if fmt not in SHAPE_FORMATS or isinstance(fmt, bool):
        raise ctx.error("format", fmt, "must be 1 or 2 (the shape formats)")
    name = doc.get("name", Path(source).stem if source != "<string>" else "shape")
    if not isinstance(name, str) or not name:
        raise ctx.error("name", name, "must be a non-empty string")
    desc = doc.get("description")
    if desc is not None and not isinstance(desc, str):
        raise ctx.error("description", desc, "must be a string")
    if "curve" not in doc:
        raise ShapeError(f"{source}: missing field `curve`")
    spec = doc["curve"]
    if isinstance(spec, dict) and spec.get("type") in _FORMAT2_TYPES and fmt != 2:
        raise ctx.error("curve.type", spec["type"], "is a type of shape format 2: add `format: 2`")
    curve = _curve(ctx, spec)
    _check_outline(ctx, curve)
    unc = doc.get("uncertainty", {})
    if not isinstance(unc, dict):
        raise ctx.error(
            "uncertainty", unc, "must be a mapping: {psi_sigma: RAD, position_sigma: M}"
        )
    ctx.unknown(unc, _UNCERTAINTY_FIELDS, "uncertainty.")
    if "source" in unc:
        ctx.text("uncertainty.source", unc["source"])
    along: list[tuple[float, float]] = []
    if "psi_sigma_along" in unc:
        rows = ctx.points("uncertainty.psi_sigma_along", unc["psi_sigma_along"])
        for i, (a, b) in enumerate(rows):
            if a < 0 or b < 0 or (i and a <= along[-1][0]):
                raise ctx.error(
                    f"uncertainty.psi_sigma_along[{i}]", [a, b],
                    "must be [s, sigma], both >= 0, s increasing",
                )  # fmt: skip
            along.append((a, b))
    sigmas = [
        ctx.number(f"uncertainty.{k}", unc.get(k, 0.0), 0.0)
        for k in ("psi_sigma", "position_sigma")
    ]
    return Shape(
        name=name, description=desc, curve=curve, source=source,
        psi_sigma=sigmas[0], position_sigma=sigmas[1], psi_sigma_along=tuple(along),
    )  # fmt: skip


class _Context(Fields):
    def __init__(self, source: str) -> None:
        super().__init__(source, ShapeError)

    def points(self, field: str, value: Any) -> list[list[float]]:
        if not isinstance(value, list) or not value:
            raise self.error(field, value, "must be a list of [x, y] pairs")
        if len(value) > MAX_POINTS:
            raise self.error(field, f"<{len(value)} points>", f"at most {MAX_POINTS} points")
        out = []
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 2:
                raise self.error(f"{field}[{i}]", p, "must be a pair [x, y]")
            out.append([self.number(f"{field}[{i}]", c) for c in p])
        return out


def _curve(ctx: _Context, spec: Any) -> Curve:
    if not isinstance(spec, dict):
        raise ctx.error("curve", spec, "must be a mapping with a `type` field")
    kind = spec.get("type")
    if kind not in _CURVE_FIELDS:
        raise ctx.error(
            "curve.type", kind, f"unknown curve type; valid types: {', '.join(_CURVE_FIELDS)}"
        )
    required, optional = _CURVE_FIELDS[kind]
    ctx.unknown(spec, required | optional | {"type"}, "curve.")
    for f in sorted(required):
        if f not in spec:
            raise ShapeError(f"{ctx.source}: missing field `curve.{f}` (required by type {kind})")
    scale = ctx.number("curve.scale", spec.get("scale", 1.0), 0.0, strict=True)
    return _BUILDERS[kind](ctx, spec, scale)


def _distinct_points(ctx: _Context, field: str, pts: list[list[float]], minimum: int) -> None:
    import numpy as np

    arr = np.asarray(pts)
    extent = float(np.ptp(arr, axis=0).max()) if len(arr) else 0.0
    tol = POINT_TOLERANCE * max(extent, 1e-300)
    gaps = np.linalg.norm(np.diff(np.vstack([arr, arr[:1]]), axis=0), axis=1)
    if len(arr) >= 2:
        for i in range(len(arr) - 1):  # a short list of user points, not a grid
            if gaps[i] <= tol:
                raise ctx.error(
                    f"{field}[{i + 1}]",
                    pts[i + 1],
                    f"repeats the point before it ({field}[{i}]); consecutive points must differ",
                )
    distinct = len({(round(x / tol), round(y / tol)) for x, y in pts}) if tol > 0 else 1
    if distinct < minimum:
        raise ctx.error(field, pts, f"needs at least {minimum} distinct points, not {distinct}")


def _build_spline(ctx: _Context, spec: dict[str, Any], scale: float) -> Curve:
    pts = ctx.points("curve.points", spec["points"])
    if len(pts) >= 2 and pts[-1] == pts[0]:
        pts = pts[:-1]  # the outline closes by itself; a repeated first point is dropped
    _distinct_points(ctx, "curve.points", pts, 4)
    par = spec.get("parameterization", "chord")
    if par not in ("chord", "centripetal", "uniform"):
        raise ctx.error("curve.parameterization", par, "must be one of chord, centripetal, uniform")
    scaled = [[scale * x, scale * y] for x, y in pts]
    return spline_curve(scaled, par)


def _build_bspline(ctx: _Context, spec: dict[str, Any], scale: float) -> Curve:
    import numpy as np

    pts = ctx.points("curve.control_points", spec["control_points"])
    deg = spec.get("degree", 3)
    if isinstance(deg, bool) or not isinstance(deg, int) or not 2 <= deg <= 5:
        raise ctx.error("curve.degree", deg, "must be an integer from 2 to 5")
    _distinct_points(ctx, "curve.control_points", pts, max(4, deg + 1))
    n = len(pts)
    weights = spec.get("weights")
    if weights is not None:
        if not isinstance(weights, list) or len(weights) != n:
            raise ctx.error(
                "curve.weights", weights, f"must be a list of {n} numbers (one per control point)"
            )
        weights = [
            ctx.number(f"curve.weights[{i}]", w, 0.0, strict=True) for i, w in enumerate(weights)
        ]
    knots = spec.get("knots")
    if knots is not None:
        if not isinstance(knots, list) or len(knots) != n + 1:
            raise ctx.error(
                "curve.knots",
                knots,
                f"must be a list of {n + 1} increasing numbers (one period: control points + 1)",
            )
        values = [ctx.number(f"curve.knots[{i}]", k) for i, k in enumerate(knots)]
        if np.any(np.diff(values) <= 0):
            raise ctx.error("curve.knots", knots, "must be strictly increasing")
        knots = values
    scaled = [[scale * x, scale * y] for x, y in pts]
    return bspline_curve(scaled, deg, weights, knots)


def _build_ellipse(ctx: _Context, spec: dict[str, Any], scale: float) -> Curve:
    a = ctx.number("curve.a", spec["a"], 0.0, strict=True)
    b = ctx.number("curve.b", spec["b"], 0.0, strict=True)
    center = spec.get("center", [0.0, 0.0])
    if not isinstance(center, list) or len(center) != 2:
        raise ctx.error("curve.center", center, "must be a pair [x, y]")
    cx, cy = (ctx.number("curve.center", c) for c in center)
    rot = ctx.number("curve.rotation", spec.get("rotation", 0.0))
    return ellipse_curve(scale * a, scale * b, (scale * cx, scale * cy), rot)


def _build_limacon(ctx: _Context, spec: dict[str, Any], scale: float) -> Curve:
    a = ctx.number("curve.a", spec["a"], 0.0, strict=True)
    b = ctx.number("curve.b", spec["b"], 0.0, strict=True)
    if b <= a:
        raise ctx.error(
            "curve.b", spec["b"], f"must be greater than `a` = {a!r} (else the limacon has a loop)"
        )
    return limacon_curve(scale * a, scale * b)


def _build_polar(ctx: _Context, spec: dict[str, Any], scale: float) -> Curve:
    text = spec["r"]
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        text = repr(float(text))
    if not isinstance(text, str):
        raise ctx.error("curve.r", text, "must be an expression in phi (a string)")
    try:
        curve = polar_curve(text, scale)
    except ShapeError as exc:
        raise ShapeError(f"{ctx.source}: field `curve.r`: {exc}") from None
    import numpy as np

    phi = np.linspace(0.0, 2.0 * math.pi, 4096, endpoint=False)
    r = curve.radius(phi)[0]
    bad = ~np.isfinite(r) | (r <= 0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ctx.error(
            "curve.r",
            text,
            f"r(phi) must be finite and positive for every phi, but r({phi[i]:.4g}) = {r[i]:.4g}",
        )
    return curve


def _build_path(ctx: _Context, spec: dict[str, Any], scale: float) -> Curve:
    """Lines, circular arcs and NURBS pieces (shape format 2), joined tangentially and closed."""

    from tactloc.geometry.path import Piece, path_curve, path_extent, path_problems

    start = ctx.points("curve.start", [spec["start"]])[0]
    raw = spec["pieces"]
    valid = "{line: [x, y]}, {arc: [x, y], centre: [x, y]} or {nurbs: {control_points: ...}}"
    if not isinstance(raw, list) or not raw:
        raise ctx.error("curve.pieces", raw, f"must be a list of {valid}")
    if len(raw) > MAX_POINTS:
        raise ctx.error("curve.pieces", f"<{len(raw)} pieces>", f"at most {MAX_POINTS} pieces")
    pieces = []
    for i, item in enumerate(raw):
        field = f"curve.pieces[{i}]"
        if not isinstance(item, dict) or sum(k in item for k in ("line", "arc", "nurbs")) != 1:
            raise ctx.error(field, item, f"must be one of {valid}")
        if "nurbs" in item:
            ctx.unknown(item, {"nurbs"}, f"{field}.")
            pieces.append(Piece.of_nurbs(_nurbs_piece(ctx, f"{field}.nurbs", item["nurbs"], scale)))
            continue
        if "line" in item:
            ctx.unknown(item, {"line"}, f"{field}.")
            end = ctx.points(f"{field}.line", [item["line"]])[0]
            pieces.append(Piece((scale * end[0], scale * end[1])))
            continue
        ctx.unknown(item, {"arc", "centre", "clockwise"}, f"{field}.")
        if "centre" not in item:
            raise ShapeError(
                f"{ctx.source}: missing field `{field}.centre` (an arc needs its centre)"
            )
        end = ctx.points(f"{field}.arc", [item["arc"]])[0]
        centre = ctx.points(f"{field}.centre", [item["centre"]])[0]
        cw = item.get("clockwise", False)
        if not isinstance(cw, bool):
            raise ctx.error(f"{field}.clockwise", cw, "must be true or false")
        pieces.append(
            Piece((scale * end[0], scale * end[1]), (scale * centre[0], scale * centre[1]), cw)
        )
    first = (scale * start[0], scale * start[1])
    tol = POINT_TOLERANCE * max(path_extent(first, pieces), 1e-300)
    problems = path_problems(first, pieces, tol)
    corners = [why for _, why in problems if why.startswith("a sharp corner")]
    if corners:
        raise ctx.error(
            "curve.pieces",
            f"<{len(pieces)} pieces>",
            f"the outline has {len(corners)} sharp corner(s): {'; '.join(corners)}; a finger "
            "cannot roll over a corner: round each with a tangent arc (a fillet)",
        )
    if problems:
        i, why = problems[0]
        raise ctx.error(f"curve.pieces[{i}]", raw[i], why)
    return path_curve(first, pieces)


def _nurbs_piece(ctx: _Context, field: str, spec: Any, scale: float) -> Any:
    """A ``nurbs`` piece: ``degree`` (3), ``control_points``, ``knots`` (clamped uniform),
    ``weights`` (all 1)."""
    from tactloc.geometry.path import MAX_NURBS_DEGREE, Nurbs

    if not isinstance(spec, dict) or "control_points" not in spec:
        raise ctx.error(
            field,
            spec,
            "must be a mapping with `control_points` (and optionally `degree`, `knots`, `weights`)",
        )
    ctx.unknown(spec, {"control_points", "degree", "knots", "weights"}, f"{field}.")
    pts = ctx.points(f"{field}.control_points", spec["control_points"])
    deg = spec.get("degree", 3)
    if isinstance(deg, bool) or not isinstance(deg, int) or not 1 <= deg <= MAX_NURBS_DEGREE:
        raise ctx.error(f"{field}.degree", deg, f"must be an integer from 1 to {MAX_NURBS_DEGREE}")
    lists = {}
    for name in ("knots", "weights"):
        value = spec.get(name)
        if value is None:
            continue
        if not isinstance(value, list):
            raise ctx.error(f"{field}.{name}", value, "must be a list of numbers")
        lists[name] = [ctx.number(f"{field}.{name}[{j}]", x) for j, x in enumerate(value)]
    nurbs = Nurbs.of(
        [(scale * x, scale * y) for x, y in pts], deg, lists.get("knots"), lists.get("weights")
    )
    why = nurbs.problem()
    if why is not None:
        raise ctx.error(field, f"<{len(pts)} control points>", f"is not a NURBS piece: {why}")
    return nurbs


_BUILDERS: dict[str, Callable[[_Context, dict[str, Any], float], Curve]] = {
    "spline": _build_spline,
    "bspline": _build_bspline,
    "ellipse": _build_ellipse,
    "limacon": _build_limacon,
    "polar": _build_polar,
    "path": _build_path,
}


#: Resolution of the profile used to validate an outline (orientation, simplicity):
#: the one a localization uses by default, so that a command reads or builds one
#: profile, not two (self_intersection samples at most SIMPLE_TEST_SAMPLES of it).
CHECK_RESOLUTION = defaults.RESOLUTION


def _check_outline(ctx: _Context, curve: Curve) -> None:
    """Refuse curves that are clockwise, self-intersecting or not regular."""
    import numpy as np

    from tactloc.geometry.features import self_intersection
    from tactloc.io.profile_cache import cached_profile

    try:
        prof = cached_profile(curve, CHECK_RESOLUTION)
    except ShapeError as exc:
        raise ShapeError(f"{ctx.source}: field `curve`: {exc}") from None
    pts = np.asarray(prof.points)
    area = 0.5 * float(
        np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    )
    field = {"spline": "curve.points", "bspline": "curve.control_points"}.get(curve.kind, "curve")
    crossing = self_intersection(prof)
    turning = prof.total_turning
    if crossing is not None or abs(abs(turning) - 2 * math.pi) > 1e-6:
        where = (
            f" near arc lengths {crossing[0]:.6g} m and {crossing[1]:.6g} m"
            if crossing is not None
            else f" (its tangent turns by {turning:.4g} rad, not 2 pi)"
        )
        raise ShapeError(
            f"{ctx.source}: field `{field}`: the outline intersects itself{where}; "
            "a shape must be a simple closed curve"
        )
    if area < 0 or turning < 0:
        raise ShapeError(
            f"{ctx.source}: field `{field}`: points run clockwise; list them counterclockwise"
        )
