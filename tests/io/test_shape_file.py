"""Shape files: every bundled shape loads; every bad file is refused with a pinned message."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tactloc.errors import ShapeError
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape, parse_shape
from tests.conftest import shape_paths

KIDNEY_PTS = ("[[0.05, 0.0], [0.04, 0.03], [0.0, 0.04], [-0.035, 0.03], "
              "[-0.05, 0.0], [-0.03, -0.03], [0.0, -0.012], [0.03, -0.035]]")  # fmt: skip


def spline_doc(points: str, extra: str = "") -> str:
    return f"name: t\ncurve:\n  type: spline\n  points: {points}\n{extra}"


@pytest.mark.parametrize("path", shape_paths(), ids=lambda p: p.stem)
def test_every_bundled_shape_loads(path: Path) -> None:
    shape = load_shape(path)
    assert shape.name == path.stem
    assert len(shape.sha256) == 64


def test_library_covers_the_required_types() -> None:
    kinds = {load_shape(p).curve.kind for p in shape_paths()}
    assert {"ellipse", "spline", "limacon", "polar", "bspline"} <= kinds
    assert any(
        load_shape(p).curve.canonical().get("weights", [1])[0:8] != [1.0] * 8
        for p in shape_paths()
        if load_shape(p).curve.kind == "bspline"
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: [unclosed\n", r"<string>: invalid YAML at line 2, column 1: "),
        ("curve: {type: ellipse, a: 1, b: 2}\n  bad: indent\n", r"invalid YAML at line 2"),
        ("- 1\n- 2\n", r"a shape file must be a YAML mapping with a `curve` field"),
        ("name: x\n", r"<string>: missing field `curve`"),
        ("format: 3\ncurve: {type: ellipse, a: 1, b: 2}\n", r"field `format` = 3: must be 1 or 2"),
        (
            "colour: red\ncurve: {type: ellipse, a: 1, b: 2}\n",
            r"unknown field `colour`; allowed here: curve, description, format, name",
        ),
        (
            "curve: {type: circle, r: 1}\n",
            r"field `curve.type` = 'circle': unknown curve type; valid types: spline, bspline, "
            r"ellipse, limacon, polar",
        ),
        ("curve: {type: ellipse, a: 1}\n", r"missing field `curve.b` \(required by type ellipse\)"),
        (
            "curve: {type: ellipse, a: 1, b: 2, radius: 3}\n",
            r"unknown field `curve.radius`; allowed here: a, b, center, rotation, scale, type",
        ),
        (
            "curve: {type: ellipse, a: .nan, b: 2}\n",
            r"field `curve.a` = nan: must be a finite number",
        ),
        (
            "curve: {type: ellipse, a: .inf, b: 2}\n",
            r"field `curve.a` = inf: must be a finite number",
        ),
        ("curve: {type: ellipse, a: -1, b: 2}\n", r"field `curve.a` = -1: must be > 0"),
        ("curve: {type: ellipse, a: '1', b: 2}\n", r"field `curve.a` = '1': must be a number"),
        (
            "curve: {type: ellipse, a: 1, b: 2, scale: 0}\n",
            r"`curve.scale` = 0: must be > 0",
        ),
        (
            spline_doc("[[0, 0], [1, 0], [1, 1]]"),
            r"`curve.points` = .*: needs at least 4 distinct points, not 3",
        ),
        (
            spline_doc("[[0, 0], [1, 0], [1, 0], [1, 1], [0, 1]]"),
            r"field `curve.points\[2\]` = \[1.0, 0.0\]: repeats the point before it \(curve.points\[1\]\)",
        ),
        (
            spline_doc("[[0, 0], [1, 0], [1, .nan], [0, 1]]"),
            r"`curve.points\[2\]` = nan: must be a finite number",
        ),
        (
            spline_doc("[[0, 0], [1, 0, 2], [1, 1], [0, 1]]"),
            r"`curve.points\[1\]` = \[1, 0, 2\]: must be a pair",
        ),
        (
            spline_doc("[[0, 0], [0, 1], [1, 1], [1, 0]]"),
            r"field `curve.points`: points run clockwise; list them counterclockwise",
        ),
        (
            spline_doc("[[0, 0], [1, 1], [1, 0], [0, 1]]"),
            r"field `curve.points`: the outline intersects itself near arc lengths .* m and .* m; "
            r"a shape must be a simple closed curve",
        ),
        (
            spline_doc(KIDNEY_PTS, "  parameterization: arc\n"),
            r"`curve.parameterization` = 'arc': must be one of chord, centripetal, uniform",
        ),
        (
            "curve: {type: limacon, a: 2, b: 1}\n",
            r"field `curve.b` = 1: must be greater than `a` = 2.0 \(else the limacon has a loop\)",
        ),
        (
            "curve: {type: polar, r: '1 - 2*cos(phi)'}\n",
            r"field `curve.r` = '1 - 2\*cos\(phi\)': r\(phi\) must be finite and positive for every "
            r"phi, but r\(0\) = -1",
        ),
        ("curve: {type: polar, r: 'log(phi)'}\n", r"r\(phi\) must be finite and positive"),
        (
            "curve: {type: polar, r: '2 + rho'}\n",
            r"field `curve.r`: expression '2 \+ rho': unknown name 'rho' at position 4",
        ),
        (
            "curve: {type: polar, r: '2 +* phi'}\n",
            r"field `curve.r`: expression '2 \+\* phi': unexpected '\*'",
        ),
        (
            "curve: {type: polar, r: \"__import__('os').system('x')\"}\n",
            r"field `curve.r`: expression .*: unexpected character",
        ),
        ("curve: {type: polar, r: [1]}\n", r"`curve.r` = \[1\]: must be an expression in phi"),
        (
            "curve: {type: bspline, control_points: [[0,0],[1,0],[1,1],[0,1]], degree: 7}\n",
            r"`curve.degree` = 7: must be an integer from 2 to 5",
        ),
        (
            "curve: {type: bspline, control_points: [[0,0],[1,0],[1,1],[0,1]], weights: [1, 1]}\n",
            r"`curve.weights` = \[1, 1\]: must be a list of 4 numbers",
        ),
        (
            "curve: {type: bspline, control_points: [[0,0],[1,0],[1,1],[0,1]], weights: [1,1,0,1]}\n",
            r"`curve.weights\[2\]` = 0: must be > 0",
        ),
        (
            "curve: {type: bspline, control_points: [[0,0],[1,0],[1,1],[0,1]], knots: [0,1,1,2,3]}\n",
            r"`curve.knots` = \[0, 1, 1, 2, 3\]: must be strictly increasing",
        ),
        (
            "curve: {type: bspline, control_points: [[0,0],[1,0],[1,1],[0,1]], knots: [0,1]}\n",
            r"`curve.knots` = \[0, 1\]: must be a list of 5 increasing numbers",
        ),
        (
            "a: &x [1, 2]\nb: *x\ncurve: {type: ellipse, a: 1, b: 2}\n",
            r"invalid YAML: line 2: YAML aliases \(\*name\) are not accepted",
        ),
        ("curve: " + "[" * 40 + "]" * 40 + "\n", r"nested deeper than 32 levels"),
    ],
)
def test_bad_documents_are_refused(text: str, message: str) -> None:
    with pytest.raises(ShapeError, match=message):
        parse_shape(text)


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ShapeError, match=r"nope.yaml: no such shape file"):
        load_shape(tmp_path / "nope.yaml")
    with pytest.raises(ShapeError, match=r"is a directory, not a shape file"):
        load_shape(tmp_path)
    bad = tmp_path / "bin.yaml"
    bad.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ShapeError, match=r"bin.yaml: not a text \(UTF-8\) file"):
        load_shape(bad)
    syntax = tmp_path / "syntax.yaml"
    syntax.write_text("curve: {type: ellipse, a: 1, b: 2\n")
    with pytest.raises(ShapeError, match=r"syntax.yaml: invalid YAML at line 2, column 1"):
        load_shape(syntax)


def test_huge_file_is_refused(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * (5 * 1024 * 1024))
    with pytest.raises(
        ShapeError,
        match=r"big.yaml: the file is larger than 4194304 bytes, the most a shape file may be",
    ):
        load_shape(big)


def test_sha256_is_of_the_outline_not_the_wording() -> None:
    a = parse_shape("name: one\ncurve: {type: ellipse, a: 0.05, b: 0.03}\n")
    b = parse_shape(
        "name: two\ndescription: d\nformat: 1\n"
        "curve: {type: ellipse, a: 5, b: 3, scale: 0.01, center: [0, 0], rotation: 0}\n"
    )
    c = parse_shape("curve: {type: ellipse, a: 0.05, b: 0.031}\n")
    assert a.sha256 == b.sha256
    assert a.sha256 != c.sha256
    pts = "[[0.05, 0.0], [0.0, 0.04], [-0.05, 0.0], [0.0, -0.04]]"
    s1 = parse_shape(spline_doc(pts))
    s2 = parse_shape(spline_doc("[[5, 0], [0, 4], [-5, 0], [0, -4], [5, 0]]", "  scale: 0.01\n"))
    assert s1.sha256 == s2.sha256  # scale applied; a repeated first point is dropped


def test_spline_starts_at_first_point_and_interpolates_all() -> None:
    shape = parse_shape(spline_doc(KIDNEY_PTS))
    prof = Profile(shape.curve)
    np.testing.assert_allclose(prof.point(0.0)[0], [0.05, 0.0], atol=1e-15)
    pts = np.array(json.loads(KIDNEY_PTS))
    d = np.linalg.norm(prof.points[:, None, :] - pts[None, :, :], axis=2).min(axis=0)
    assert d.max() < prof.h


@pytest.mark.parametrize("par", ["chord", "centripetal", "uniform"])
def test_parameterizations_all_give_valid_outlines(par: str) -> None:
    shape = parse_shape(spline_doc(KIDNEY_PTS, f"  parameterization: {par}\n"))
    assert Profile(shape.curve).total_turning == pytest.approx(2 * math.pi)


def test_bspline_starts_where_the_knot_convention_says() -> None:
    text = (
        "curve: {type: bspline, control_points: [[0.04,0],[0,0.03],[-0.04,0],[-0.01,-0.03],"
        "[0.02,-0.03]]}\n"
    )
    shape = parse_shape(text)
    p = np.array([[0.04, 0], [0, 0.03], [-0.04, 0], [-0.01, -0.03], [0.02, -0.03]])
    start = (p[2] + 4 * p[3] + p[4]) / 6  # (P_{n-3} + 4 P_{n-2} + P_{n-1}) / 6
    np.testing.assert_allclose(Profile(shape.curve).point(0.0)[0], start, atol=1e-15)


def test_nurbs_with_unit_weights_equals_the_bspline() -> None:
    base = "curve: {type: bspline, control_points: [[0.04,0],[0,0.03],[-0.04,0],[0,-0.03]]"
    plain = Profile(parse_shape(base + "}\n").curve)
    weighted = Profile(parse_shape(base + ", weights: [2, 2, 2, 2]}\n").curve)
    assert weighted.perimeter == pytest.approx(plain.perimeter, rel=1e-13)
    np.testing.assert_allclose(weighted.points, plain.points, atol=1e-15)


def test_nurbs_weight_pulls_the_curve_to_its_control_point() -> None:
    cps = "[[0.04,0],[0,0.03],[-0.04,0],[0,-0.03]]"
    plain = Profile(parse_shape(f"curve: {{type: bspline, control_points: {cps}}}\n").curve)
    heavy = Profile(
        parse_shape(
            f"curve: {{type: bspline, control_points: {cps}, weights: [1, 4, 1, 1]}}\n"
        ).curve
    )
    target = np.array([0.0, 0.03])
    gap_plain = np.linalg.norm(plain.points - target, axis=1).min()
    gap_heavy = np.linalg.norm(heavy.points - target, axis=1).min()
    assert gap_heavy < 0.5 * gap_plain
