"""Outlines made of pieces (shape format 2, ``type: path``): lines, circular arcs and NURBS.

A path starts at a point and runs counterclockwise through its pieces, each
from where the last ended, back to the start. Lines and arcs are exact (degree
1 and rational quadratic pieces); a :class:`Nurbs` piece holds a clamped or
unclamped NURBS curve as drawn (a DXF SPLINE, an SVG Bezier, an elliptical
arc), also exact. Everything becomes one :class:`PiecewiseRationalCurve`
whose intervals are the pieces' polynomial segments, so the curvature may
jump at every joint (it does at a line/arc joint) while the tangent must not.

Also here, on the pieces themselves (before any curve is built):
:func:`path_problems` (what keeps pieces from being one smooth closed
outline, sharp corners named), :func:`fillet_corners` (round each sharp
corner with a tangent arc of a given radius) and :func:`restart` (make the
outline point nearest a given point the start).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tactloc._types import FloatArray
from tactloc.errors import ShapeError
from tactloc.geometry.curves import PiecewiseRationalCurve

__all__ = [
    "MAX_ARC_PIECE",
    "MAX_NURBS_DEGREE",
    "Nurbs",
    "Piece",
    "fillet_corners",
    "path_curve",
    "path_extent",
    "path_problems",
    "restart",
]

#: Arcs are split into rational quadratics of at most this angle (a quarter turn:
#: the weights cos(phi / 2) stay far from 0).
MAX_ARC_PIECE = 0.5 * math.pi
#: Highest NURBS degree read (CAD splines are cubic, rarely quintic; the profile's
#: evaluation is exact for any degree, this bounds the power basis' conditioning).
MAX_NURBS_DEGREE = 7
#: Points per polynomial segment used to estimate a NURBS segment's length (its
#: parameter is scaled to about its arc length; any positive scale would be exact).
_LENGTH_SAMPLES = 33

Point = tuple[float, float]


@dataclass(frozen=True)
class Nurbs:
    """A NURBS curve piece: degree, control points, knots and weights, as drawn.

    The piece runs over ``[knots[degree], knots[-degree - 1]]``; clamped knots (the
    first and last ``degree + 1`` equal) make it start and end at the first and
    last control points, as CAD splines and Beziers do.

    Attributes
    ----------
    degree : int
        1 to :data:`MAX_NURBS_DEGREE`.
    control_points : tuple of (float, float)
        n >= degree + 1 points, metres.
    knots : tuple of float
        n + degree + 1 non-decreasing knots, no interior one repeated more
        than ``degree`` times.
    weights : tuple of float
        n positive weights (all 1: a plain B-spline).
    """

    degree: int
    control_points: tuple[Point, ...]
    knots: tuple[float, ...]
    weights: tuple[float, ...]

    @classmethod
    def of(
        cls,
        control_points: Sequence[Sequence[float]],
        degree: int = 3,
        knots: Sequence[float] | None = None,
        weights: Sequence[float] | None = None,
    ) -> Nurbs:
        """A NURBS piece; knots default to clamped uniform (a Bezier when n = degree + 1)."""
        pts = tuple((float(p[0]), float(p[1])) for p in control_points)
        n, k = len(pts), int(degree)
        if knots is None:
            inner = max(n - k - 1, 0)
            knots = (
                [0.0] * (k + 1) + [(i + 1) / (inner + 1) for i in range(inner)] + [1.0] * (k + 1)
            )
        w = (1.0,) * n if weights is None else tuple(float(x) for x in weights)
        return cls(k, pts, tuple(float(x) for x in knots), w)

    def problem(self) -> str | None:
        """Why this is not a usable NURBS piece, or None."""
        n, k = len(self.control_points), self.degree
        if not 1 <= k <= MAX_NURBS_DEGREE:
            return f"degree {k}: valid are 1 to {MAX_NURBS_DEGREE}"
        if n < k + 1:
            return f"{n} control points: a degree-{k} piece needs at least {k + 1}"
        if len(self.weights) != n:
            return f"{len(self.weights)} weights for {n} control points (one each)"
        if not all(math.isfinite(w) and w > 0 for w in self.weights):
            return "weights must be finite and > 0"
        u = np.asarray(self.knots, dtype=float)
        if len(u) != n + k + 1:
            return f"{len(u)} knots: {n} control points of degree {k} need {n + k + 1}"
        if not np.all(np.isfinite(u)) or np.any(np.diff(u) < 0):
            return "knots must be finite and non-decreasing"
        if not u[-k - 1] > u[k]:
            return "the knots leave the piece an empty parameter range"
        inner = u[k + 1 : -k - 1]
        if inner.size:
            _, counts = np.unique(inner, return_counts=True)
            if counts.max() > k:
                return f"an interior knot repeated {counts.max()} times (at most the degree, {k})"
        return None

    def _homogeneous(self) -> FloatArray:
        p = np.asarray(self.control_points, dtype=float)
        w = np.asarray(self.weights, dtype=float)
        return np.column_stack([p * w[:, None], w])

    def blocks(self) -> list[tuple[FloatArray, float]]:
        """The polynomial segments: (coefficients of (w x, w y, w), shape (k + 1, 3),
        highest power first, in the local knot parameter; the segment's knot width)."""
        from scipy.interpolate import BSpline, PPoly

        k = self.degree
        u = np.asarray(self.knots, dtype=float)
        hom = self._homogeneous()
        pp = [PPoly.from_spline(BSpline(u, hom[:, i], k, extrapolate=False)) for i in range(3)]
        x = pp[0].x
        out = []
        for j in range(len(x) - 1):
            a, b = x[j], x[j + 1]
            if b > a and a >= u[k] and b <= u[-k - 1]:
                out.append((np.stack([q.c[:, j] for q in pp], axis=1), float(b - a)))
        return out

    def points(self, params: FloatArray) -> FloatArray:
        """Points at knot parameters ``params`` (within the piece's range), shape (M, 2)."""
        from scipy.interpolate import BSpline

        h = BSpline(np.asarray(self.knots), self._homogeneous(), self.degree)(params)
        return np.asarray(h[:, :2] / h[:, 2:3], dtype=float)

    @property
    def domain(self) -> tuple[float, float]:
        return self.knots[self.degree], self.knots[-self.degree - 1]

    @property
    def start(self) -> Point:
        p = self.points(np.array([self.domain[0]]))[0]
        return float(p[0]), float(p[1])

    @property
    def end(self) -> Point:
        p = self.points(np.array([self.domain[1]]))[0]
        return float(p[0]), float(p[1])

    def scaled(self, factor: float) -> Nurbs:
        """The piece with every control point times ``factor``."""
        return replace(
            self,
            control_points=tuple((factor * x, factor * y) for x, y in self.control_points),
        )

    def reversed(self) -> Nurbs:
        """The same curve run backwards."""
        a, b = self.knots[0], self.knots[-1]
        return Nurbs(
            self.degree,
            self.control_points[::-1],
            tuple(a + b - x for x in self.knots[::-1]),
            self.weights[::-1],
        )

    def split(self, at: float) -> tuple[Nurbs, Nurbs]:
        """The piece cut at knot parameter ``at`` (strictly inside its range), exactly:
        the knot inserted until it is repeated ``degree`` times (Boehm), in
        homogeneous coordinates."""
        k = self.degree
        u = list(self.knots)
        q = [np.asarray(v, dtype=float) for v in self._homogeneous()]
        have = sum(1 for x in u if x == at)
        for _ in range(k - have):
            span = int(np.searchsorted(u, at, side="right")) - 1
            new = []
            for i in range(len(q) + 1):
                if i <= span - k:
                    new.append(q[i])
                elif i > span:
                    new.append(q[i - 1])
                else:
                    alpha = (at - u[i]) / (u[i + k] - u[i])
                    new.append((1 - alpha) * q[i - 1] + alpha * q[i])
            q = new
            u.insert(span + 1, at)
        first = max(i for i, x in enumerate(u) if x <= at) - k + 1  # first knot index == at
        cut = first - 1  # the control point at the cut (shared by both halves)

        def part(hs: list[FloatArray], knots: list[float]) -> Nurbs:
            h = np.asarray(hs)
            return Nurbs(
                k,
                tuple((float(x / w), float(y / w)) for x, y, w in h),
                tuple(float(x) for x in knots),
                tuple(float(w) for w in h[:, 2]),
            )

        left = part(q[: cut + 1], [*u[: first + k], at])
        right = part(q[cut:], [at, *u[first:]])
        return left, right


@dataclass(frozen=True)
class Piece:
    """One piece of a path outline: a straight line, a circular arc, or a NURBS, to ``end``.

    Attributes
    ----------
    end : (float, float)
        Where the piece ends, metres.
    centre : (float, float) or None
        The arc's centre (None: a straight line or a NURBS).
    clockwise : bool
        The arc's sense about its centre (a concave arc of a counterclockwise
        outline turns clockwise).
    nurbs : Nurbs or None
        The NURBS this piece is (its end is ``end``).
    """

    end: Point
    centre: Point | None = None
    clockwise: bool = False
    nurbs: Nurbs | None = None

    @classmethod
    def of_nurbs(cls, nurbs: Nurbs) -> Piece:
        return cls(nurbs.end, nurbs=nurbs)

    @property
    def kind(self) -> str:
        if self.nurbs is not None:
            return "nurbs"
        return "line" if self.centre is None else "arc"


@dataclass(frozen=True)
class _Segment:
    """One polynomial interval of the path: homogeneous coefficients (highest power
    first) in a local parameter running over [0, length], and its piece's index."""

    coefficients: FloatArray
    length: float
    piece: int

    def at(self, tau: float, order: int) -> FloatArray:
        """Derivative ``order`` of (w x, w y, w) at local parameter ``tau``."""
        c = self.coefficients
        for _ in range(order):
            c = _polyder(c)
        acc = np.zeros(3)
        for row in c:
            acc = acc * tau + row
        return acc

    def point(self, tau: float) -> FloatArray:
        h = self.at(tau, 0)
        return np.asarray(h[:2] / h[2], dtype=float)

    def tangent(self, tau: float) -> FloatArray | None:
        """The unit tangent at ``tau`` (None where the speed vanishes)."""
        h, d = self.at(tau, 0), self.at(tau, 1)
        v = d[:2] * h[2] - h[:2] * d[2]
        n = float(np.hypot(v[0], v[1]))
        return None if n == 0.0 else v / n


def _polyder(c: FloatArray) -> FloatArray:
    deg = c.shape[0] - 1
    if deg == 0:
        return np.zeros((1, c.shape[1]))
    return np.asarray(c[:-1] * np.arange(deg, 0, -1)[:, None], dtype=float)


def _line_segment(here: FloatArray, end: FloatArray, index: int) -> _Segment:
    length = float(np.linalg.norm(end - here))
    h0, h2 = np.r_[here, 1.0], np.r_[end, 1.0]
    return _Segment(np.stack([(h2 - h0) / length, h0]), length, index)


def _arc_sweep(here: FloatArray, piece: Piece) -> tuple[float, float, float]:
    """(radius, start angle, signed sweep) of an arc piece from ``here``."""
    assert piece.centre is not None
    centre = np.asarray(piece.centre, dtype=float)
    end = np.asarray(piece.end, dtype=float)
    radius = float(np.linalg.norm(here - centre))
    a0 = math.atan2(here[1] - centre[1], here[0] - centre[0])
    a1 = math.atan2(end[1] - centre[1], end[0] - centre[0])
    sweep = (a1 - a0) % (2.0 * math.pi)
    if sweep == 0.0:
        sweep = 2.0 * math.pi  # back to where it began: a full circle
    if piece.clockwise:
        sweep -= 2.0 * math.pi
    return radius, a0, sweep


def _arc_segments(here: FloatArray, piece: Piece, index: int) -> list[_Segment]:
    centre = np.asarray(piece.centre, dtype=float)
    radius, a0, sweep = _arc_sweep(here, piece)
    parts = max(1, math.ceil(abs(sweep) / MAX_ARC_PIECE - 1e-12))
    step = sweep / parts
    out = []
    for k in range(parts):
        b0, b1 = a0 + k * step, a0 + (k + 1) * step
        p0 = centre + radius * np.array([math.cos(b0), math.sin(b0)])
        p2 = centre + radius * np.array([math.cos(b1), math.sin(b1)])
        mid = 0.5 * (b0 + b1)
        w = math.cos(0.5 * step)
        p1 = centre + (radius / w) * np.array([math.cos(mid), math.sin(mid)])
        h0, h1, h2 = np.r_[p0, 1.0], np.r_[w * p1, w], np.r_[p2, 1.0]
        length = radius * abs(step)
        coef = np.stack([(h0 - 2 * h1 + h2) / length**2, 2 * (h1 - h0) / length, h0])
        out.append(_Segment(coef, length, index))
    return out


def _nurbs_segments(nurbs: Nurbs, index: int) -> list[_Segment]:
    out = []
    for coef, width in nurbs.blocks():
        # the parameter scaled to about the segment's arc length: tau = u * length / width
        taus = np.linspace(0.0, width, _LENGTH_SAMPLES)
        h = np.stack([np.polyval(coef[:, i], taus) for i in range(3)], axis=1)
        pts = h[:, :2] / h[:, 2:3]
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        if length <= 0.0:
            continue
        ratio = width / length
        powers = np.arange(coef.shape[0] - 1, -1, -1, dtype=float)
        out.append(_Segment(coef * (ratio**powers)[:, None], length, index))
    return out


def _segments(start: Point, pieces: Sequence[Piece]) -> list[_Segment]:
    here = np.asarray(start, dtype=float)
    out: list[_Segment] = []
    for i, piece in enumerate(pieces):
        end = np.asarray(piece.end, dtype=float)
        if piece.nurbs is not None:
            out += _nurbs_segments(piece.nurbs, i)
        elif piece.centre is None:
            out.append(_line_segment(here, end, i))
        else:
            out += _arc_segments(here, piece, i)
        here = end
    return out


def path_curve(
    start: Point, pieces: Sequence[Piece], definition: dict[str, Any] | None = None
) -> PiecewiseRationalCurve:
    """An outline of straight lines, circular arcs and NURBS pieces, exactly.

    Each line is a polynomial piece of degree 1, each arc (split into pieces of
    at most :data:`MAX_ARC_PIECE`) the rational quadratic with control points
    its ends and their tangents' intersection and weights ``1, cos(phi/2), 1``,
    each NURBS its own polynomial segments (the homogeneous coordinates'
    power basis, from :meth:`Nurbs.blocks`): points, tangents and curvature
    (0 on lines, ``1 / r`` on arcs) are exact to rounding. Each segment's
    parameter interval is about its length. The caller checks that the
    pieces join, tangentially, and close (:func:`path_problems`).

    Parameters
    ----------
    start : (float, float)
        The outline's start point (s = 0), metres.
    pieces : sequence of Piece
        In order, counterclockwise; the last ends at ``start``.
    """
    segs = _segments(start, pieces)
    degree = max(s.coefficients.shape[0] for s in segs) - 1
    c = np.zeros((degree + 1, len(segs), 3))
    for j, s in enumerate(segs):
        c[degree + 1 - s.coefficients.shape[0] :, j, :] = s.coefficients
    breaks = np.r_[0.0, np.cumsum([s.length for s in segs])]
    if definition is None:
        definition = {
            "type": "path",
            "start": [float(x) for x in start],
            "pieces": [piece_definition(p) for p in pieces],
        }
    return PiecewiseRationalCurve(breaks, c, "path", definition)


def piece_definition(piece: Piece) -> dict[str, Any]:
    """The shape-format-2 form of a piece (``{line: ...}``, ``{arc: ...}`` or ``{nurbs: ...}``)."""
    if piece.nurbs is not None:
        n = piece.nurbs
        return {
            "nurbs": {
                "degree": n.degree,
                "control_points": [[float(x), float(y)] for x, y in n.control_points],
                "knots": [float(x) for x in n.knots],
                "weights": [float(x) for x in n.weights],
            }
        }
    if piece.centre is None:
        return {"line": [float(x) for x in piece.end]}
    out: dict[str, Any] = {
        "arc": [float(x) for x in piece.end],
        "centre": [float(x) for x in piece.centre],
    }
    if piece.clockwise:
        out["clockwise"] = True
    return out


def path_extent(start: Point, pieces: Sequence[Piece]) -> float:
    """The larger side of a box holding the outline (metres): its ends, NURBS control
    points and arc circles' boxes (so that one closed circle or spline has a size)."""
    pts = [np.asarray(start, dtype=float)]
    here = pts[0]
    for piece in pieces:
        end = np.asarray(piece.end, dtype=float)
        pts.append(end)
        if piece.nurbs is not None:
            pts += [np.asarray(p, dtype=float) for p in piece.nurbs.control_points]
        elif piece.centre is not None:
            c = np.asarray(piece.centre, dtype=float)
            r = float(np.linalg.norm(here - c))
            pts += [c - r, c + r]
        here = end
    return float(np.ptp(np.vstack(pts), axis=0).max())


def path_problems(start: Point, pieces: Sequence[Piece], tolerance: float) -> list[tuple[int, str]]:
    """What keeps ``pieces`` from being one smooth closed outline: (piece index, why).

    ``tolerance`` (metres) is how far ends may miss and an arc's two radii differ;
    a tangent may turn by at most ``tolerance / size`` radians at a joint (also
    at the joints inside a NURBS piece whose knots repeat).
    """
    here = np.asarray(start, dtype=float)
    for i, piece in enumerate(pieces):
        end = np.asarray(piece.end, dtype=float)
        if piece.nurbs is not None:
            why = piece.nurbs.problem()
            if why is not None:
                return [(i, f"a NURBS piece with {why}")]
            first = np.asarray(piece.nurbs.start)
            gap = float(np.linalg.norm(first - here))
            if gap > tolerance:
                return [
                    (
                        i,
                        (
                            f"a NURBS piece that starts at ({first[0]:.6g}, {first[1]:.6g}), "
                            f"{gap:.3g} m from where the piece before ends"
                        ),
                    )
                ]
        elif piece.centre is None:
            if float(np.linalg.norm(end - here)) <= tolerance:
                return [(i, "a line of zero length")]
        else:
            centre = np.asarray(piece.centre, dtype=float)
            r0, r1 = float(np.linalg.norm(here - centre)), float(np.linalg.norm(end - centre))
            if r0 <= tolerance:
                return [(i, "an arc of zero radius")]
            if abs(r0 - r1) > tolerance:
                return [(i, f"an arc whose ends lie {r0:.6g} m and {r1:.6g} m from its centre")]
        here = end
    gap = float(np.linalg.norm(here - np.asarray(start, dtype=float)))
    if gap > tolerance:
        return [
            (
                len(pieces) - 1,
                (
                    f"the path ends at ({here[0]:.6g}, {here[1]:.6g}), {gap:.3g} m from its "
                    f"start ({start[0]:.6g}, {start[1]:.6g}): it does not close"
                ),
            )
        ]
    return [(i, why) for i, why, _ in corners(start, pieces, tolerance)]


def corners(
    start: Point, pieces: Sequence[Piece], tolerance: float
) -> list[tuple[int, str, float]]:
    """The joints where the tangent jumps (sharp corners): (index of the piece that ends
    there, why, the turning angle in radians)."""
    segs = _segments(start, pieces)
    extent = max(path_extent(start, pieces), 1e-300)
    limit = tolerance / extent
    out = []
    for j, seg in enumerate(segs):
        nxt = segs[(j + 1) % len(segs)]
        leaving, entering = seg.tangent(seg.length), nxt.tangent(0.0)
        at = seg.point(seg.length)
        at = np.where(np.abs(at) < 1e-12 * extent, 0.0, at)  # rounding's -7e-18 shown as 0
        if leaving is None or entering is None:
            out.append(
                (seg.piece, f"a point ({at[0]:.6g}, {at[1]:.6g}) where the tangent vanishes", 0.0)
            )
            continue
        turn = math.atan2(
            leaving[0] * entering[1] - leaving[1] * entering[0],
            leaving[0] * entering[0] + leaving[1] * entering[1],
        )
        if abs(turn) > limit:
            why = (
                f"a sharp corner at ({at[0]:.6g}, {at[1]:.6g}), where the tangent turns "
                f"by {turn:.4g} rad"
            )
            out.append((seg.piece, why, turn))
    return out


# --- rounding corners -------------------------------------------------------------


@dataclass(frozen=True)
class _Fillet:
    """The arc rounding the corner after piece ``after``: from ``entry`` (on that piece)
    to ``leave`` (on the next), about ``centre``."""

    after: int
    entry: FloatArray
    leave: FloatArray
    centre: FloatArray
    clockwise: bool


def _left_offset(here: FloatArray, piece: Piece, d: float) -> tuple[str, FloatArray, Any]:
    """The piece's curve offset by ``d`` to its left: ('line', point, direction) or
    ('circle', centre, radius)."""
    end = np.asarray(piece.end, dtype=float)
    if piece.centre is None:
        t = (end - here) / np.linalg.norm(end - here)
        return "line", here + d * np.array([-t[1], t[0]]), t
    centre = np.asarray(piece.centre, dtype=float)
    r = float(np.linalg.norm(here - centre))
    return "circle", centre, r + d if piece.clockwise else r - d


def _meet(
    a: tuple[str, FloatArray, Any], b: tuple[str, FloatArray, Any], near: FloatArray
) -> FloatArray | None:
    """The intersection of two offset curves nearest ``near`` (None if they miss)."""
    if a[0] == "circle" and b[0] == "line":
        a, b = b, a
    if a[0] == "line" and b[0] == "line":
        p, t, q, v = a[1], a[2], b[1], b[2]
        det = t[0] * (-v[1]) - t[1] * (-v[0])
        if abs(det) < 1e-15:
            return None
        rhs = q - p
        lam = (rhs[0] * (-v[1]) - rhs[1] * (-v[0])) / det
        return np.asarray(p + lam * t, dtype=float)
    if a[0] == "line":
        p, t, c, r = a[1], a[2], b[1], float(b[2])
        if r <= 0:
            return None
        f = p - c
        bq, cq = float(f @ t), float(f @ f) - r * r
        disc = bq * bq - cq
        if disc < 0:
            return None
        cands = [p + (-bq + sg * math.sqrt(disc)) * t for sg in (-1.0, 1.0)]
    else:
        c0, r0, c1, r1 = a[1], float(a[2]), b[1], float(b[2])
        if r0 <= 0 or r1 <= 0:
            return None
        dvec = c1 - c0
        dist = float(np.linalg.norm(dvec))
        if dist == 0.0 or dist > r0 + r1 or dist < abs(r0 - r1):
            return None
        x = (dist * dist + r0 * r0 - r1 * r1) / (2 * dist)
        h = math.sqrt(max(r0 * r0 - x * x, 0.0))
        base, perp = c0 + x * dvec / dist, np.array([-dvec[1], dvec[0]]) / dist
        cands = [base + h * perp, base - h * perp]
    return np.asarray(min(cands, key=lambda z: float(np.linalg.norm(z - near))), dtype=float)


def _foot(here: FloatArray, piece: Piece, q: FloatArray) -> FloatArray:
    """The point of the piece's (extended) curve nearest ``q``."""
    end = np.asarray(piece.end, dtype=float)
    if piece.centre is None:
        t = (end - here) / np.linalg.norm(end - here)
        return np.asarray(here + float((q - here) @ t) * t, dtype=float)
    c = np.asarray(piece.centre, dtype=float)
    r = float(np.linalg.norm(here - c))
    return np.asarray(c + r * (q - c) / np.linalg.norm(q - c), dtype=float)


def _position(here: FloatArray, piece: Piece, p: FloatArray) -> float:
    """How far along the piece (0 at its start, 1 at its end) point ``p`` of its curve lies."""
    end = np.asarray(piece.end, dtype=float)
    if piece.centre is None:
        d = end - here
        return float((p - here) @ d / (d @ d))
    turn, sweep = _arc_turn(here, piece, p)
    if abs(abs(turn) - 2 * math.pi) < 1e-9:  # the arc's start, reached a full turn round
        turn = 0.0
    return turn / sweep


def _arc_turn(here: FloatArray, piece: Piece, p: FloatArray) -> tuple[float, float]:
    """(the angle from the arc's start to point ``p`` about its centre, in the arc's own
    sense, in [0, 2 pi) or (-2 pi, 0]; the arc's signed sweep)."""
    c = np.asarray(piece.centre, dtype=float)
    _, a0, sweep = _arc_sweep(here, piece)
    a = math.atan2(p[1] - c[1], p[0] - c[0])
    turn = (a - a0) % (2 * math.pi) if sweep > 0 else -((a0 - a) % (2 * math.pi))
    return turn, sweep


def fillet_corners(
    start: Point, pieces: Sequence[Piece], radius: float, tolerance: float
) -> tuple[Point, list[Piece]]:
    """Round every sharp corner between lines and arcs with a tangent arc of ``radius``.

    The fillet's centre lies ``radius`` from both pieces, on the inside of the
    turn (left of both for a convex corner, right for a concave one, where the
    fillet runs clockwise); each piece is trimmed to the fillet's tangent
    points. A corner at the start moves the start to where its fillet ends
    (the first piece's new start).

    Raises
    ------
    ShapeError
        A corner joins a NURBS piece, or the fillet does not fit (its tangent
        points would fall off a piece, or two fillets overlap on one piece).
    """
    n = len(pieces)
    starts = [np.asarray(start, dtype=float)] + [
        np.asarray(p.end, dtype=float) for p in pieces[:-1]
    ]
    fillets: dict[int, _Fillet] = {}
    for i, _why, turn in corners(start, pieces, tolerance):
        j = (i + 1) % n
        a, b = pieces[i], pieces[j]
        at = np.asarray(a.end, dtype=float)
        where = f"({at[0]:.6g}, {at[1]:.6g})"
        if a.nurbs is not None or b.nurbs is not None:
            raise ShapeError(
                f"the corner at {where} joins a spline: only corners between lines and arcs "
                "are filleted"
            )
        d = radius if turn > 0 else -radius
        q = _meet(_left_offset(starts[i], a, d), _left_offset(starts[j], b, d), at)
        if q is None:
            raise ShapeError(
                f"no arc of radius {radius:.6g} m is tangent to both pieces at the corner "
                f"at {where}"
            )
        entry, leave = _foot(starts[i], a, q), _foot(starts[j], b, q)
        ta, tb = _position(starts[i], a, entry), _position(starts[j], b, leave)
        if not (0.0 < ta < 1.0 and 0.0 < tb < 1.0):
            raise ShapeError(
                f"a fillet of radius {radius:.6g} m does not fit the corner at {where}: "
                "its tangent points fall beyond the pieces that meet there"
            )
        fillets[i] = _Fillet(i, entry, leave, q, turn < 0)
    for i in range(n):
        before, after = fillets.get((i - 1) % n), fillets.get(i)
        if before is not None and after is not None:
            lo = _position(starts[i], pieces[i], before.leave)
            hi = _position(starts[i], pieces[i], after.entry)
            if not lo < hi:
                end = pieces[i].end
                raise ShapeError(
                    f"fillets of radius {radius:.6g} m overlap on the piece ending at "
                    f"({end[0]:.6g}, {end[1]:.6g}): it is too short for them"
                )
    out: list[Piece] = []
    for i, piece in enumerate(pieces):
        f = fillets.get(i)
        if f is None:
            out.append(piece)
            continue
        out.append(replace(piece, end=(float(f.entry[0]), float(f.entry[1]))))
        out.append(
            Piece(
                (float(f.leave[0]), float(f.leave[1])),
                (float(f.centre[0]), float(f.centre[1])),
                f.clockwise,
            )
        )
    new_start = start
    if n - 1 in fillets:
        lv = fillets[n - 1].leave
        new_start = (float(lv[0]), float(lv[1]))
    return new_start, out


# --- moving the start -------------------------------------------------------------


def _nearest_on(here: FloatArray, piece: Piece, target: FloatArray) -> tuple[float, FloatArray]:
    """(where on the piece: 0 to 1, a knot parameter for NURBS; the point) nearest ``target``."""
    if piece.nurbs is not None:
        from scipy.optimize import minimize_scalar

        nb = piece.nurbs
        lo, hi = nb.domain
        grid = np.linspace(lo, hi, 512)
        pts = nb.points(grid)
        k = int(np.argmin(np.linalg.norm(pts - target, axis=1)))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        res = minimize_scalar(
            lambda u: float(np.sum((nb.points(np.array([u]))[0] - target) ** 2)),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-14 * max(abs(hi - lo), 1.0)},
        )
        u = float(res.x)
        return u, nb.points(np.array([u]))[0]
    end = np.asarray(piece.end, dtype=float)
    if piece.centre is None:
        d = end - here
        t = float(np.clip((target - here) @ d / (d @ d), 0.0, 1.0))
        return t, here + t * d
    c = np.asarray(piece.centre, dtype=float)
    r, a0, _ = _arc_sweep(here, piece)
    turn, sweep = _arc_turn(here, piece, target)
    frac = turn / sweep
    if frac > 1.0:  # outside the arc's sweep: the nearer end
        ends = [here, end]
        dist = [float(np.linalg.norm(e - target)) for e in ends]
        frac = 0.0 if dist[0] <= dist[1] else 1.0
    ang = a0 + frac * sweep
    return frac, c + r * np.array([math.cos(ang), math.sin(ang)])


def restart(
    start: Point, pieces: Sequence[Piece], near: Point, tolerance: float
) -> tuple[Point, list[Piece]]:
    """The same outline started (s = 0) at its point nearest ``near``.

    The piece holding that point is cut there, exactly (a NURBS by knot
    insertion), and the pieces rotated so the outline begins with its second
    part. A point within ``tolerance`` of a joint starts at the joint.
    """
    target = np.asarray(near, dtype=float)
    starts = [np.asarray(start, dtype=float)] + [
        np.asarray(p.end, dtype=float) for p in pieces[:-1]
    ]
    best = min(
        ((i, *_nearest_on(starts[i], p, target)) for i, p in enumerate(pieces)),
        key=lambda item: float(np.linalg.norm(item[2] - target)),
    )
    i, where, point = best
    piece = pieces[i]
    if float(np.linalg.norm(point - starts[i])) <= tolerance:
        cut = i  # at the piece's start
        return (float(starts[i][0]), float(starts[i][1])), list(pieces[cut:]) + list(pieces[:cut])
    if float(np.linalg.norm(point - np.asarray(piece.end))) <= tolerance:
        cut = (i + 1) % len(pieces)
        p0 = np.asarray(piece.end, dtype=float)
        return (float(p0[0]), float(p0[1])), list(pieces[cut:]) + list(pieces[:cut])
    p = (float(point[0]), float(point[1]))
    if piece.nurbs is not None:
        left, right = piece.nurbs.split(where)
        first, second = Piece(left.end, nurbs=left), Piece.of_nurbs(right)
        p = left.end
    else:
        first, second = replace(piece, end=p), piece
    return p, [second, *pieces[i + 1 :], *pieces[:i], first]
