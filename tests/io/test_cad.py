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

ROUNDED = Path(__file__).resolve().parents[1] / "shapes" / "rounded-rectangle.yaml"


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
    with pytest.raises(ShapeError, match=r"no LINE, ARC, CIRCLE or LWPOLYLINE entities on "
                       r"layer 'nope' \(layers with some: 0, holes\)"):  # fmt: skip
        import_shape(plate, tmp_path / "x.yaml", layer="nope")
    sharp = _plate(tmp_path / "sharp.dxf", corner=True)
    with pytest.raises(ShapeError, match=r"the outline has 4 sharp corner\(s\): a sharp corner "
                       r"at \(0.03, 0.02\), where the tangent turns by 1.571 rad"):  # fmt: skip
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
    with pytest.raises(ShapeError, match=r"plate.svg: tactloc shape import reads DXF"):
        import_shape(tmp_path / "plate.svg", None)
    r = run("shape", "import", str(sharp), "-o", str(tmp_path / "y.yaml"), "--layer", "0")
    assert r.returncode == 1
    assert r.stderr.startswith("Error: ")
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "y.yaml").exists()
