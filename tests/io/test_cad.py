"""DXF drawings -> shape format 2: exact outlines, chaining, orientation, units, refusals."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tactloc.errors import ShapeError
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tests.cli import run

ezdxf = pytest.importorskip("ezdxf")

ROUNDED = Path(__file__).resolve().parents[2] / "shapes" / "rounded-rectangle.yaml"


def _plate(path: Path, *, units: int = 4, reverse: bool = False, corner: bool = False) -> Path:
    """The 60 x 40 mm plate with 5 mm fillets, in millimetres, as LINEs and ARCs in an
    unhelpful order (and, with ``reverse``, drawn clockwise entity by entity)."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = units
    msp = doc.modelspace()
    r = 5.0
    lines = [((30, -15), (30, 15)), ((25, 20), (-25, 20)), ((-30, 15), (-30, -15)),
             ((-25, -20), (25, -20))]  # fmt: skip
    if corner:  # a plain rectangle: sharp corners
        lines = [((30, -20), (30, 20)), ((30, 20), (-30, 20)), ((-30, 20), (-30, -20)),
                 ((-30, -20), (30, -20))]  # fmt: skip
    order = [0, 2, 1, 3]
    for i in order:
        a, b = lines[i]
        msp.add_line(b if reverse else a, a if reverse else b)
    if not corner:
        for cx, cy, a0 in ((25, 15, 0), (-25, 15, 90), (-25, -15, 180), (25, -15, 270)):
            msp.add_arc((cx, cy), r, a0, a0 + 90)
    msp.add_circle((100, 100), 1.0, dxfattribs={"layer": "holes"})
    doc.saveas(path)
    return path


def test_a_dxf_imports_to_the_exact_outline(tmp_path: Path) -> None:
    """The drawing's outline equals the hand-written format-2 plate: same start (the first
    LINE's start), perimeter to 1e-9, the same points (Hausdorff <= 1e-9 of the size)."""
    dxf = _plate(tmp_path / "plate.dxf")
    out = tmp_path / "plate.yaml"
    r = run("shape", "import", str(dxf), "-o", str(out), "--layer", "0")
    assert r.returncode == 0, r.stderr
    got, want = Profile(load_shape(out).curve), Profile(load_shape(ROUNDED).curve)
    assert got.perimeter == pytest.approx(want.perimeter, rel=1e-9)
    s = np.linspace(0.0, want.perimeter, 997, endpoint=False)
    np.testing.assert_allclose(got.evaluate(s).point, want.evaluate(s).point, atol=1e-9 * 0.06)


def test_a_clockwise_drawing_in_inches_is_turned_and_scaled(tmp_path: Path) -> None:
    dxf = _plate(tmp_path / "cw.dxf", units=1, reverse=True)
    out = tmp_path / "cw.yaml"
    assert run("shape", "import", str(dxf), "-o", str(out), "--layer", "0").returncode == 0
    prof = Profile(load_shape(out).curve)
    exact = (2 * (50 + 30) + 2 * math.pi * 5) * 0.0254
    assert prof.perimeter == pytest.approx(exact, rel=1e-9)
    assert prof.total_turning == pytest.approx(2 * math.pi, abs=1e-9)


def test_a_polyline_with_bulges_is_the_same_outline(tmp_path: Path) -> None:
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    b = math.tan(math.pi / 8)  # a quarter arc
    pts = [(30, -15, 0), (30, 15, b), (25, 20, 0), (-25, 20, b), (-30, 15, 0), (-30, -15, b),
           (-25, -20, 0), (25, -20, b)]  # fmt: skip
    doc.modelspace().add_lwpolyline(pts, format="xyb", close=True)
    doc.saveas(tmp_path / "poly.dxf")
    out = tmp_path / "poly.yaml"
    r = run("shape", "import", str(tmp_path / "poly.dxf"), "-o", str(out))
    assert r.returncode == 0, r.stderr
    got, want = Profile(load_shape(out).curve), Profile(load_shape(ROUNDED).curve)
    assert got.perimeter == pytest.approx(want.perimeter, rel=1e-9)
    s = np.linspace(0.0, want.perimeter, 501, endpoint=False)
    np.testing.assert_allclose(got.evaluate(s).point, want.evaluate(s).point, atol=1e-10)
    # the same as an old-style 2-D POLYLINE (vertices with bulges)
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    heavy = doc.modelspace().add_polyline2d([p[:2] for p in pts], close=True)
    for v, p in zip(heavy.vertices, pts, strict=True):
        v.dxf.bulge = p[2]
    doc.saveas(tmp_path / "heavy.dxf")
    r = run("shape", "import", str(tmp_path / "heavy.dxf"), "-o", str(out))
    assert r.returncode == 0, r.stderr
    got = Profile(load_shape(out).curve)
    np.testing.assert_allclose(got.evaluate(s).point, want.evaluate(s).point, atol=1e-10)


def test_refusals_name_the_problem(tmp_path: Path) -> None:
    from tactloc.api import import_shape

    plate = _plate(tmp_path / "plate.dxf")
    with pytest.raises(ShapeError, match=r"the drawing holds 2 closed loops \(0: 8 entities "
                       r"from \(30, -15\); 1: 1 entities from \(101, 100\)\); pick the outline "
                       r"with `loop`"):  # fmt: skip
        import_shape(plate, tmp_path / "x.yaml")
    assert not (tmp_path / "x.yaml").exists()
    with pytest.raises(ShapeError, match=r"`loop` = 5 but the drawing holds 2 loop\(s\)"):
        import_shape(plate, tmp_path / "x.yaml", loop=5)
    with pytest.raises(ShapeError, match=r"no LINE, ARC, CIRCLE, LWPOLYLINE, POLYLINE, SPLINE or ELLIPSE "
                       r"entities on layer 'nope' \(layers with some: 0, holes\)"):  # fmt: skip
        import_shape(plate, tmp_path / "x.yaml", layer="nope")
    sharp = _plate(tmp_path / "sharp.dxf", corner=True)
    with pytest.raises(ShapeError, match=r"the outline has 4 sharp corner\(s\): a sharp corner "
                       r"at \(0.03, 0.02\), where the tangent turns by 1.571 rad.*give `fillet` "
                       r"\(a radius in metres\)"):  # fmt: skip
        import_shape(sharp, tmp_path / "x.yaml", layer="0")
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_line((0, 0), (10, 0))
    doc.modelspace().add_line((10, 0), (10, 10))
    doc.saveas(tmp_path / "open.dxf")
    with pytest.raises(ShapeError, match=r"the outline does not close: the chain of 2 entities "
                       r"from \(0, 0\) ends at \(10, 10\)"):  # fmt: skip
        import_shape(tmp_path / "open.dxf", None)
    doc.header["$INSUNITS"] = 0
    doc.saveas(tmp_path / "unitless.dxf")
    with pytest.raises(ShapeError, match=r"the drawing states no units \(\$INSUNITS = 0\); give "
                       r"`scale`"):  # fmt: skip
        import_shape(tmp_path / "unitless.dxf", None)
    (tmp_path / "junk.dxf").write_text("not a drawing\n")
    with pytest.raises(ShapeError, match=r"junk.dxf: not a DXF drawing"):
        import_shape(tmp_path / "junk.dxf", None)
    with pytest.raises(ShapeError, match=r"plate.svgz: tactloc shape import reads DXF \(.dxf\) "
                       r"and SVG \(.svg\) drawings"):  # fmt: skip
        import_shape(tmp_path / "plate.svgz", None)
    with pytest.raises(ShapeError, match=r"`element_id` picks an SVG element; a DXF takes `layer`"):
        import_shape(plate, None, element_id="e")
    r = run("shape", "import", str(sharp), "-o", str(tmp_path / "y.yaml"), "--layer", "0")
    assert r.returncode == 1
    assert r.stderr.startswith("Error: ")
    assert "Traceback" not in r.stderr
    assert "give --fillet (a radius in metres)" in r.stderr
    assert not (tmp_path / "y.yaml").exists()


def _same_outline(got_path: Path, want: Profile, size: float = 0.06) -> None:
    """Same start, perimeter to 1e-9 relative, points within 1e-9 of the size."""
    got = Profile(load_shape(got_path).curve)
    assert got.perimeter == pytest.approx(want.perimeter, rel=1e-9)
    s = np.linspace(0.0, want.perimeter, 997, endpoint=False)
    np.testing.assert_allclose(got.evaluate(s).point, want.evaluate(s).point, atol=1e-9 * size)


PLATE_SVG = """<?xml version="1.0"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="-30 -20 60 40">
  <g transform="translate(10, 5)">
    <path id="plate" d="M 20 -20 L 20 -50 A 5 5 0 0 0 15 -55 L -35 -55 A 5 5 0 0 0 -40 -50
             L -40 -20 A 5 5 0 0 0 -35 -15 L 15 -15 A 5 5 0 0 0 20 -20 Z"
          transform="translate(0, 30)"/>
    <circle id="hole" cx="30" cy="30" r="2"/>
  </g>
</svg>
"""


def test_an_svg_and_a_dxf_of_one_part_import_to_the_same_outline(tmp_path: Path) -> None:
    """The issue's done-when: the plate drawn in an SVG (y down, nested transforms, a
    viewBox in millimetres) and in a DXF: same start, same points to 1e-9 of the size,
    perimeters equal to 1e-9; circular SVG arcs become arcs (curvature exactly 1/r)."""
    svg = tmp_path / "plate.svg"
    svg.write_text(PLATE_SVG.format(w="60mm", h="40mm"))
    dxf = _plate(tmp_path / "plate.dxf")
    r = run("shape", "import", str(svg), "--id", "plate", "-o", str(tmp_path / "svg.yaml"))
    assert r.returncode == 0, r.stderr
    assert (
        run(
            "shape", "import", str(dxf), "--layer", "0", "-o", str(tmp_path / "dxf.yaml")
        ).returncode
        == 0
    )
    want = Profile(load_shape(tmp_path / "dxf.yaml").curve)
    _same_outline(tmp_path / "svg.yaml", want)
    pieces = load_shape(tmp_path / "svg.yaml").curve.canonical()["pieces"]
    assert [next(iter(p)) for p in pieces] == ["line", "arc"] * 4
    # the document in inches, or unitless with --scale: the same part
    svg.write_text(PLATE_SVG.format(w=f"{60 / 25.4!r}in", h=f"{40 / 25.4!r}in"))
    assert (
        run(
            "shape", "import", str(svg), "--id", "plate", "-o", str(tmp_path / "in.yaml")
        ).returncode
        == 0
    )
    _same_outline(tmp_path / "in.yaml", want)
    svg.write_text(PLATE_SVG.format(w="600", h="400"))
    r = run(
        "shape",
        "import",
        str(svg),
        "--id",
        "plate",
        "--scale",
        "0.001",
        "-o",
        str(tmp_path / "u.yaml"),
    )
    assert r.returncode == 0, r.stderr
    _same_outline(tmp_path / "u.yaml", want)


def test_svg_refusals_name_the_problem(tmp_path: Path) -> None:
    from tactloc.api import import_shape

    svg = tmp_path / "plate.svg"
    svg.write_text(PLATE_SVG.format(w="600", h="400"))
    with pytest.raises(ShapeError, match=r"plate.svg: the drawing states no units \(width = "
                       r"'600': no mm, cm, in, pt, pc or q\); give `scale`"):  # fmt: skip
        import_shape(svg, None, element_id="plate")
    svg.write_text(PLATE_SVG.format(w="60mm", h="40mm"))
    with pytest.raises(
        ShapeError, match=r"no shape with `element_id` = 'nope' \(ids: hole, plate\)"
    ):
        import_shape(svg, None, element_id="nope")
    with pytest.raises(ShapeError, match=r"the drawing holds 2 closed loops"):
        import_shape(svg, None)
    with pytest.raises(ShapeError, match=r"`layer` picks DXF entities; an SVG takes `element_id`"):
        import_shape(svg, None, layer="0")
    (tmp_path / "junk.svg").write_text("<html>no drawing</html>")
    with pytest.raises(ShapeError, match=r"junk.svg: not an SVG drawing \(no <svg> element\)"):
        import_shape(tmp_path / "junk.svg", None)
    (tmp_path / "bad.svg").write_text('<svg viewBox="0 0 -1 2" width="1mm" height="2mm"></svg>')
    with pytest.raises(ShapeError, match=r"`viewBox` = '0 0 -1 2' must be four numbers"):
        import_shape(tmp_path / "bad.svg", None)
    (tmp_path / "empty.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg" width="1mm" '
                                        'height="1mm" viewBox="0 0 1 1"></svg>')  # fmt: skip
    with pytest.raises(ShapeError, match=r"empty.svg: no outline \(path, rect, circle"):
        import_shape(tmp_path / "empty.svg", None)
    r = run("shape", "import", str(svg), "--id", "nope")
    assert r.returncode == 1
    assert "no shape with --id = 'nope'" in r.stderr


def test_sharp_corners_are_rounded_with_fillet(tmp_path: Path) -> None:
    """A plain 60 x 40 mm rectangle with --fillet 0.005 is the filleted plate, exactly (its
    first line's start, a corner, moves to where the fillet leaves it: (30, -15) mm)."""
    sharp = _plate(tmp_path / "sharp.dxf", corner=True)
    out = tmp_path / "f.yaml"
    r = run("shape", "import", str(sharp), "--layer", "0", "--fillet", "0.005", "-o", str(out))
    assert r.returncode == 0, r.stderr
    _same_outline(out, Profile(load_shape(ROUNDED).curve))
    from tactloc.api import import_shape

    with pytest.raises(ShapeError, match=r"`fillet`: fillets of radius 0.025 m overlap on the "
                       r"piece ending at \(0.03, 0.02\): it is too short for them"):  # fmt: skip
        import_shape(sharp, None, layer="0", fillet=0.025)
    r = run("shape", "import", str(sharp), "--layer", "0", "--fillet", "0.025")
    assert r.returncode == 1
    assert "Error: " in r.stderr
    assert "--fillet: fillets" in r.stderr


def test_start_moves_s0_to_the_nearest_outline_point(tmp_path: Path) -> None:
    """--start X,Y: s = 0 where the outline comes nearest (on the top edge here, and inside a
    fillet); the outline is the same closed curve, shifted in s."""
    dxf = _plate(tmp_path / "plate.dxf")
    want = Profile(load_shape(ROUNDED).curve)
    for near, at in (((0.001, 0.05), (0.001, 0.02)),
                     ((0.1, 0.09), (0.025 + 0.005 / math.sqrt(2), 0.015 + 0.005 / math.sqrt(2)))):  # fmt: skip
        out = tmp_path / "s.yaml"
        r = run("shape", "import", str(dxf), "--layer", "0", "--start", f"{near[0]},{near[1]}",
                "-o", str(out))  # fmt: skip
        assert r.returncode == 0, r.stderr
        got = Profile(load_shape(out).curve)
        assert got.perimeter == pytest.approx(want.perimeter, rel=1e-9)
        np.testing.assert_allclose(got.evaluate(np.array([0.0])).point[0], at, atol=1e-12)
        # the same points: each of the old outline's lies on the new one
        s = np.linspace(0.0, want.perimeter, 301, endpoint=False)
        d = np.linalg.norm(want.evaluate(s).point[:, None, :] - got.points[None, :, :], axis=2)
        assert d.min(axis=1).max() < got.perimeter / len(got.points)
    r = run("shape", "import", str(dxf), "--layer", "0", "--start", "1,2,3")
    assert r.returncode == 2
    assert "is not X,Y" in r.stderr


def test_splines_and_ellipses_import_exactly(tmp_path: Path) -> None:
    """An ELLIPSE entity is the ellipse (an exact rational NURBS); a closed SPLINE with the
    cam's control points is the bundled cam (a periodic uniform cubic B-spline); an SVG
    <ellipse> rotated by its transform is the same ellipse."""
    from tactloc.geometry.curves import ellipse_curve

    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_ellipse((0, 0), major_axis=(50, 0), ratio=0.6)
    doc.saveas(tmp_path / "ell.dxf")
    out = tmp_path / "ell.yaml"
    assert run("shape", "import", str(tmp_path / "ell.dxf"), "-o", str(out)).returncode == 0
    want = Profile(ellipse_curve(0.05, 0.03))
    got = Profile(load_shape(out).curve)
    assert got.perimeter == pytest.approx(want.perimeter, rel=1e-12)
    s = np.linspace(0.0, want.perimeter, 499, endpoint=False)
    np.testing.assert_allclose(got.evaluate(s).kappa, want.evaluate(s).kappa, rtol=1e-9)
    (tmp_path / "ell.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="100mm" '
        'viewBox="-50 -50 100 100"><ellipse cx="0" cy="0" rx="30" ry="50" '
        'transform="rotate(90)"/></svg>'
    )
    out = tmp_path / "svg-ell.yaml"
    r = run("shape", "import", str(tmp_path / "ell.svg"), "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert Profile(load_shape(out).curve).perimeter == pytest.approx(want.perimeter, rel=1e-12)
    cam = load_shape(Path(__file__).resolve().parents[2] / "shapes" / "cam.yaml")
    spec = cam.curve.canonical()
    cp = np.asarray(spec["control_points"]) * 1000.0
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_open_spline(
        np.vstack([cp, cp[:3]]).tolist(), degree=3, knots=list(range(len(cp) + 3 + 4))
    )
    doc.saveas(tmp_path / "cam.dxf")
    out = tmp_path / "cam.yaml"
    r = run("shape", "import", str(tmp_path / "cam.dxf"), "-o", str(out))
    assert r.returncode == 0, r.stderr
    got, want = Profile(load_shape(out).curve), Profile(cam.curve)
    assert got.perimeter == pytest.approx(want.perimeter, rel=1e-12)
    assert "nurbs" in load_shape(out).curve.canonical()["pieces"][0]


def test_ends_that_nearly_meet_are_joined_exactly(tmp_path: Path) -> None:
    """Line ends off by 1e-5 mm (a CAD export's rounding: within the 1e-6-of-the-size
    chaining tolerance, far beyond the shape's 1e-9) still import: each line ends where
    the next entity starts, and the outline is the plate to 1e-9."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    e = 1e-5
    for a, b in (((30, -15 + e), (30, 15 - e)), ((25 + e, 20), (-25 - e, 20)),
                 ((-30, 15 + e), (-30, -15 - e)), ((-25 + e, -20), (25 - e, -20))):  # fmt: skip
        msp.add_line(a, b)
    for cx, cy, a0 in ((25, 15, 0), (-25, 15, 90), (-25, -15, 180), (25, -15, 270)):
        msp.add_arc((cx, cy), 5.0, a0, a0 + 90)
    doc.saveas(tmp_path / "near.dxf")
    out = tmp_path / "near.yaml"
    r = run("shape", "import", str(tmp_path / "near.dxf"), "-o", str(out))
    assert r.returncode == 0, r.stderr
    _same_outline(out, Profile(load_shape(ROUNDED).curve))


def test_svg_shapes_transforms_and_fillets(tmp_path: Path) -> None:
    """A rounded <rect> in a rotated group is the plate (its corners arcs, exactly); a
    circle under a skew is an exact ellipse (area pi r^2, the skew's determinant being
    1); an L-shaped <polygon> with --fillet 0.003 has its 5 convex and 1 concave corners
    rounded (perimeter 160 - 36 + 9 pi mm)."""
    svg = '<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="100mm" viewBox="0 0 100 100">{}</svg>'
    (tmp_path / "rect.svg").write_text(svg.format(
        '<g transform="translate(20,30) rotate(15)"><rect x="0" y="0" width="60" height="40" '
        'rx="5" ry="5"/></g>'))  # fmt: skip
    (tmp_path / "skew.svg").write_text(svg.format(
        '<circle cx="50" cy="50" r="20" transform="matrix(1 0 0.3 1 0 0)"/>'))  # fmt: skip
    (tmp_path / "l.svg").write_text(
        svg.format('<polygon points="0,0 40,0 40,20 20,20 20,40 0,40"/>')
    )
    for name, extra in (("rect", ()), ("skew", ()), ("l", ("--fillet", "0.003"))):
        r = run(
            "shape",
            "import",
            str(tmp_path / f"{name}.svg"),
            *extra,
            "-o",
            str(tmp_path / f"{name}.yaml"),
        )
        assert r.returncode == 0, (name, r.stderr)
    rect = load_shape(tmp_path / "rect.yaml")
    assert Profile(rect.curve).perimeter == pytest.approx(
        Profile(load_shape(ROUNDED).curve).perimeter, rel=1e-9
    )
    assert sorted({next(iter(p)) for p in rect.curve.canonical()["pieces"]}) == ["arc", "line"]
    pts = Profile(load_shape(tmp_path / "skew.yaml").curve, 8192).points
    area = 0.5 * float(
        np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    )
    assert area == pytest.approx(math.pi * 0.02**2, rel=1e-6)
    ell = Profile(load_shape(tmp_path / "l.yaml").curve)
    assert ell.perimeter == pytest.approx(0.001 * (160 - 36 + 9 * math.pi), rel=1e-12)
    assert float(np.min(ell.kappa)) == pytest.approx(-1 / 0.003, rel=1e-9)
