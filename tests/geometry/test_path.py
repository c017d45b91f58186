"""Outlines of lines and arcs (shape format 2, ``type: path``): exact, and refused when not smooth."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tactloc.errors import ShapeError
from tactloc.geometry.path import Piece, path_curve
from tactloc.geometry.profile import PSI_TOLERANCE, Profile
from tactloc.io.shape_file import load_shape, parse_shape

ROUNDED = Path(__file__).resolve().parents[2] / "shapes" / "rounded-rectangle.yaml"


def test_the_rounded_rectangle_is_exact() -> None:
    """60 x 40 mm with 5 mm fillets: perimeter 2 (50 + 30) mm + 2 pi 5 mm to 1e-9 relative
    (the issue's figure), curvature 0 on the edges and 200 /m on the fillets, both in the
    fast evaluation and the curve's own."""
    prof = Profile(load_shape(ROUNDED).curve)
    exact = 2 * (0.05 + 0.03) + 2 * math.pi * 0.005
    assert prof.perimeter == pytest.approx(exact, rel=1e-9)
    assert prof.psi_error <= PSI_TOLERANCE
    # arc lengths of the pieces from the start (right edge, going up): 30 mm edge, quarter arc, ...
    q = 0.5 * math.pi * 0.005
    bounds = np.cumsum([0.0, 0.03, q, 0.05, q, 0.03, q, 0.05, q])
    for i in range(8):
        s = np.linspace(bounds[i], bounds[i + 1], 41)[1:-1]
        want = 0.0 if i % 2 == 0 else 200.0
        for ev in (prof.evaluate(s), prof.evaluate_curve(s)):
            np.testing.assert_allclose(ev.kappa, want, atol=1e-9)
    # the joints are where the pieces end: points there exactly
    ev = prof.evaluate(bounds[:-1])
    corners = [(0.03, -0.015), (0.03, 0.015), (0.025, 0.02), (-0.025, 0.02), (-0.03, 0.015)]
    np.testing.assert_allclose(ev.point[:5], corners, atol=1e-12)
    assert prof.total_turning == pytest.approx(2 * math.pi, abs=1e-12)


def test_a_full_circle_and_a_concave_arc() -> None:
    """One arc back to its start is a circle; a clockwise arc is concave (kappa < 0)."""
    circle = Profile(path_curve((0.01, 0.0), [Piece((0.01, 0.0), (0.0, 0.0))]))
    assert circle.perimeter == pytest.approx(2 * math.pi * 0.01, rel=1e-12)
    np.testing.assert_allclose(circle.kappa, 100.0, rtol=1e-10)
    # a peanut: two lobes (r 10 mm about (+-12, 0) mm) joined by concave arcs (r 5 mm)
    text = """
format: 2
curve:
  type: path
  start: [0.004, -0.006]
  pieces:
    - {arc: [0.004, 0.006], centre: [0.012, 0.0]}
    - {arc: [-0.004, 0.006], centre: [0.0, 0.009], clockwise: true}
    - {arc: [-0.004, -0.006], centre: [-0.012, 0.0]}
    - {arc: [0.004, -0.006], centre: [0.0, -0.009], clockwise: true}
"""
    prof = Profile(parse_shape(text).curve)
    lobe, waist = 2 * math.pi - 2 * math.atan2(3, 4), math.pi - 2 * math.atan2(3, 4)
    assert prof.perimeter == pytest.approx(2 * 0.01 * lobe + 2 * 0.005 * waist, rel=1e-9)
    assert {round(float(k)) for k in prof.kappa} == {100, -200}
    assert prof.total_turning == pytest.approx(2 * math.pi, abs=1e-12)


@pytest.mark.parametrize(
    ("pieces", "message"),
    [
        (
            "- line: [0.02, 0.0]\n    - line: [0.0, 0.02]\n",
            r"field `curve.pieces\[1\]` = .*: the path ends at \(0, 0.02\), 0.02 m from its "
            r"start \(0, 0\): it does not close",
        ),
        (
            "- line: [0.02, 0.0]\n    - line: [0.0, 0.02]\n    - line: [0.0, 0.0]\n",
            r"the outline has 3 sharp corner\(s\): a sharp corner at \(0.02, 0\), where the "
            r"tangent turns by 2.356 rad; .*round each with a tangent arc \(a fillet\)",
        ),
        (
            "- {arc: [0.0, 0.03], centre: [0.0, 0.01]}\n",
            r"field `curve.pieces\[0\]` = .*: an arc whose ends lie 0.01 m and 0.02 m from its "
            r"centre",
        ),
        ("- line: [0.0, 0.0]\n", r"field `curve.pieces\[0\]` = .*: a line of zero length"),
        (
            "- {arc: [0.01, 0.0]}\n",
            r"missing field `curve.pieces\[0\].centre` \(an arc needs its centre\)",
        ),
        (
            "- {arc: [0.01, 0.0], centre: [0, 0], clockwise: 1}\n",
            r"field `curve.pieces\[0\].clockwise` = 1: must be true or false",
        ),
        (
            "- {line: [0.01, 0.0], arc: [0.01, 0.0]}\n",
            r"field `curve.pieces\[0\]` = .*: must be one of \{line: \[x, y\]\}, \{arc: \[x, y\], "
            r"centre: \[x, y\]\}",
        ),
        (
            "- {line: [0.01, 0.0], radius: 2}\n",
            r"unknown field `curve.pieces\[0\].radius`",
        ),
    ],
)
def test_bad_paths_are_refused(pieces: str, message: str) -> None:
    text = f"format: 2\ncurve:\n  type: path\n  start: [0.0, 0.0]\n  pieces:\n    {pieces}"
    with pytest.raises(ShapeError, match=message):
        parse_shape(text)


def test_a_path_needs_format_2_and_pieces() -> None:
    text = "curve: {type: path, start: [0, 0], pieces: [{line: [0.01, 0]}]}\n"
    with pytest.raises(ShapeError, match=r"field `curve.type` = 'path': is a type of shape "
                       r"format 2: add `format: 2`"):  # fmt: skip
        parse_shape(text)
    with pytest.raises(ShapeError, match=r"field `curve.pieces` = \[\]: must be a list of"):
        parse_shape("format: 2\ncurve: {type: path, start: [0, 0], pieces: []}\n")


@pytest.mark.parametrize(
    ("fraction", "omega", "on_edge"),
    [(0.05, 1.0, True), (0.3, 2.0, True), (0.14, 2.0, False)],
    ids=["right-edge", "top-edge", "onto-a-fillet"],
)
def test_one_finger_on_the_rounded_rectangle(
    tmp_path: Path, fraction: float, omega: float, on_edge: bool
) -> None:
    """Rolling along a straight edge says nothing of where on it: every candidate is a
    continuum, the truth's start in one (no point candidate settles at the edge's end);
    rolling onto a fillet locates the finger (the truth within 3 sigma of a candidate;
    a 30 mm and a 50 mm edge look alike before the fillet, and the plate is symmetric)."""
    from tactloc.api import localize, simulate_log

    doc = {
        "shape": str(ROUNDED),
        "duration": 2.0,
        "rates": {"contact": 100, "angle": 250},
        "noise": {"u": 0.004, "angle": 0.0005},
        "seed": 1,
        "fingers": [{"radius": 0.004, "start": {"fraction": fraction}, "omega": omega}],
    }
    sim = simulate_log(doc, tmp_path / "log.mcap")
    rep = localize(tmp_path / "log.mcap", ROUNDED, max_candidates=None)
    loc, p = rep.result, rep.perimeter
    assert rep.readings is not None
    assert sim.log.ground_truth is not None
    t_ns = rep.readings.t_ref_ns + loc.t_end * 1e9
    s_end = sim.log.ground_truth.contact_at(0, t_ns, p)
    ranges = [c.contacts[0].s_start_range for c in loc.candidates]
    if on_edge:
        assert all(r is not None for r in ranges)
        t0_ns = rep.readings.t_ref_ns + float(rep.readings.t[0]) * 1e9
        start = sim.log.ground_truth.contact_at(0, t0_ns, p)
        assert any((start - r[0]) % p <= (r[1] - r[0]) + 1e-6 for r in ranges if r is not None)
    else:
        assert all(r is None for r in ranges)
        z = min(
            abs((c.contacts[0].s_end - s_end + p / 2) % p - p / 2) / c.contacts[0].sigma_s
            for c in loc.candidates
        )
        assert z <= 3.0


def test_shape_check_lists_the_edges_arcs_and_curvature_jumps() -> None:
    """The plate's four edges and four fillets, at their exact arc lengths, and the eight
    joints where the curvature jumps between 0 and 1 / (5 mm); smooth outlines have none."""
    from tactloc.geometry.features import features

    f = features(Profile(load_shape(ROUNDED).curve))
    q = 0.5 * math.pi * 0.005
    ends = np.cumsum([0.0, 0.03, q, 0.05, q, 0.03, q, 0.05, q])
    np.testing.assert_allclose(
        list(f.edges), [(ends[i], ends[i + 1]) for i in (0, 2, 4, 6)], atol=1e-9
    )
    np.testing.assert_allclose(
        list(f.arcs), [(ends[i], ends[i + 1], 200.0) for i in (1, 3, 5, 7)], atol=1e-7
    )
    jumps = sorted(f.curvature_jumps)
    np.testing.assert_allclose([j[0] for j in jumps], ends[:-1], atol=1e-9)
    np.testing.assert_allclose([abs(j[2] - j[1]) for j in jumps], 200.0, rtol=1e-9)
    smooth = features(
        Profile(load_shape(Path(__file__).resolve().parents[2] / "shapes" / "kidney.yaml").curve)
    )
    assert (smooth.edges, smooth.arcs, smooth.curvature_jumps) == ((), (), ())


ELLIPSE_NURBS = """
format: 2
curve:
  type: path
  start: [0.05, 0.0]
  pieces:
    - nurbs:
        degree: 2
        control_points: [[0.05, 0], [0.05, 0.03], [0, 0.03], [-0.05, 0.03], [-0.05, 0],
                         [-0.05, -0.03], [0, -0.03], [0.05, -0.03], [0.05, 0]]
        knots: [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4]
        weights: [1, W, 1, W, 1, W, 1, W, 1]
"""


def test_a_nurbs_piece_is_exact() -> None:
    """An ellipse written as one rational quadratic NURBS piece (knots repeated at the
    quarter points) is the ellipse: perimeter to 1e-12, curvature to 1e-9."""
    from tactloc.geometry.curves import ellipse_curve

    text = ELLIPSE_NURBS.replace("W", repr(math.cos(math.pi / 4)))
    got, want = Profile(parse_shape(text).curve), Profile(ellipse_curve(0.05, 0.03))
    assert got.perimeter == pytest.approx(want.perimeter, rel=1e-12)
    assert got.psi_error <= PSI_TOLERANCE
    s = np.linspace(0.0, want.perimeter, 401, endpoint=False)
    np.testing.assert_allclose(got.evaluate(s).kappa, want.evaluate(s).kappa, rtol=1e-9)
    np.testing.assert_allclose(got.evaluate(s).point, want.evaluate(s).point, atol=1e-12)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("degree: 2", "degree: 9"), r"`curve.pieces\[0\].nurbs.degree` = 9: must be an integer "
         r"from 1 to 7"),
        (("[0, 0, 0, 1, 1,", "[0, 0, 1, 1,"), r"is not a NURBS piece: 11 knots: 9 control points "
         r"of degree 2 need 12"),
        (("[1, W, 1, W, 1, W, 1, W, 1]", "[1, W, 1]"), r"3 weights for 9 control points"),
        (("[1, W, 1, W, 1, W, 1, W, 1]", "[1, -1, 1, W, 1, W, 1, W, 1]"), r"weights must be "
         r"finite and > 0"),
        (("2, 2, 3, 3", "2, 2, 2, 3"), r"an interior knot repeated 3 times"),
        (("start: [0.05, 0.0]", "start: [0.05, 0.001]"), r"`curve.pieces\[0\]`.*a NURBS piece "
         r"that starts at \(0.05, 0\), 0.001 m from where the piece before ends"),
        (("[-0.05, 0.03], [-0.05, 0],", "[-0.05, 0.04], [-0.05, 0],"),
         r"1 sharp corner\(s\): a sharp corner at \(0, 0.03\)"),
        (("nurbs:", "nurbs: 3\n    - bogus:"), r"`curve.pieces\[0\].nurbs` = 3: must be a mapping "
         r"with `control_points`"),
    ],
)  # fmt: skip
def test_nurbs_piece_refusals(change: tuple[str, str], message: str) -> None:
    text = ELLIPSE_NURBS.replace(*change).replace("W", repr(math.cos(math.pi / 4)))
    with pytest.raises(ShapeError, match=message):
        parse_shape(text)


def test_split_restart_and_fillet_are_exact() -> None:
    """Cutting a NURBS (knot insertion) keeps every point; restarting an outline keeps its
    perimeter; fillets round convex and concave corners with tangent arcs (an L-shaped
    plate: 5 convex corners and 1 concave, perimeter 160 - 60 + 15 pi mm)."""
    from tactloc.geometry.path import Nurbs, fillet_corners, path_problems, restart

    w = math.cos(math.pi / 4)
    cp = [(0.05, 0), (0.05, 0.03), (0, 0.03), (-0.05, 0.03), (-0.05, 0), (-0.05, -0.03),
          (0, -0.03), (0.05, -0.03), (0.05, 0)]  # fmt: skip
    ell = Nurbs.of(cp, 2, [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], [1, w, 1, w, 1, w, 1, w, 1])
    for at in (0.3, 1.0, 2.7):
        left, right = ell.split(at)
        u = np.linspace(0.0, at, 9)
        np.testing.assert_allclose(left.points(u), ell.points(u), atol=1e-15)
        u = np.linspace(at, 4.0, 9)
        np.testing.assert_allclose(right.points(u), ell.points(u), atol=1e-15)
    whole = Profile(path_curve(ell.start, [Piece.of_nurbs(ell)]))
    start, pieces = restart(ell.start, [Piece.of_nurbs(ell)], (-0.1, 0.05), 1e-12)
    moved = Profile(path_curve(start, pieces))
    assert moved.perimeter == pytest.approx(whole.perimeter, rel=1e-13)
    assert float(np.hypot(*(np.asarray(start) - (-0.1, 0.05)))) == pytest.approx(
        float(np.min(np.linalg.norm(whole.points - (-0.1, 0.05), axis=1))), abs=1e-6
    )
    mm = 0.001
    corners = [(40, 0), (40, 20), (20, 20), (20, 40), (0, 40), (0, 0), (10, 0)]
    ell_pieces = [Piece((mm * x, mm * y)) for x, y in corners]
    start, pieces = fillet_corners((0.01, 0.0), ell_pieces, 0.005, 1e-12)
    assert path_problems(start, pieces, 1e-12) == []
    prof = Profile(path_curve(start, pieces))
    assert prof.perimeter == pytest.approx(mm * (160 - 60 + 15 * math.pi), rel=1e-12)
    assert prof.total_turning == pytest.approx(2 * math.pi, abs=1e-12)
    assert sorted({round(float(k), 6) for k in prof.kappa}) == [-200.0, 0.0, 200.0]


def test_fillets_between_lines_and_arcs_and_between_arcs() -> None:
    """A D (a semicircle of 20 mm closed by its diameter) and a lens (two 30 mm arcs
    crossing) with 3 mm fillets: smooth, and the D's perimeter as computed by hand (the
    fillet's centre 3 mm inside the line and 17 mm from the arc's centre)."""
    from tactloc.geometry.path import fillet_corners, path_problems

    start, pieces = fillet_corners(
        (0.0, -0.02), [Piece((0.0, 0.02), (0.0, 0.0)), Piece((0.0, -0.02))], 0.003, 1e-12
    )
    assert path_problems(start, pieces, 1e-12) == []
    y = math.sqrt(0.017**2 - 0.003**2)  # the fillet's centre (3 mm, y)
    arc = 2 * math.atan2(y, 0.003) * 0.02  # the semicircle's trimmed arc, radius 20 mm
    turn = (2 * math.pi - 2 * math.atan2(y, 0.003)) / 2  # each fillet's share of the turn
    prof = Profile(path_curve(start, pieces))
    assert prof.perimeter == pytest.approx(arc + 2 * y + 2 * turn * 0.003, rel=1e-12)
    h = math.sqrt(0.03**2 - 0.015**2)
    start, pieces = fillet_corners(
        (0.0, -h), [Piece((0.0, h), (-0.015, 0.0)), Piece((0.0, -h), (0.015, 0.0))], 0.003, 1e-12
    )
    assert path_problems(start, pieces, 1e-12) == []
    lens = Profile(path_curve(start, pieces))
    assert lens.total_turning == pytest.approx(2 * math.pi, abs=1e-12)
    assert sorted({round(float(k), 6) for k in lens.kappa}) == [33.333333, 333.333333]
