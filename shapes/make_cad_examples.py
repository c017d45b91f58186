"""Draw the bundled CAD examples as DXF drawings and import them as shapes.

Run from anywhere (needs the ``cad`` extra: ``pip install 'tactloc[cad]'``)::

    python shapes/make_cad_examples.py

It writes, next to this script,

* ``rounded-rectangle.dxf`` -> ``rounded-rectangle.yaml``: a 60 x 40 mm plate with
  5 mm fillets, drawn as LINEs and ARCs (straight edges: zero curvature; curvature
  jumps at the eight tangent joints);
* ``slotted-cam.dxf`` -> ``slotted-cam.yaml``: a 30 mm disc with a U-shaped slot
  (8 mm wide, a semicircular bottom), drawn with sharp corners where the slot
  meets the rim and imported with ``--fillet 0.002``.

The YAML files are what ``tactloc shape import`` makes of the drawings; the
drawings are kept beside them so that the import can be checked and rerun.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import ezdxf

HERE = Path(__file__).resolve().parent
MM = 4  # $INSUNITS: millimetres


def rounded_rectangle(path: Path) -> None:
    """60 x 40 mm, 5 mm fillets; the first entity is the right edge, drawn upward."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = MM
    msp = doc.modelspace()
    msp.add_line((30, -15), (30, 15), dxfattribs={"layer": "OUTLINE"})
    msp.add_arc((25, 15), 5, 0, 90, dxfattribs={"layer": "OUTLINE"})
    msp.add_line((25, 20), (-25, 20), dxfattribs={"layer": "OUTLINE"})
    msp.add_arc((-25, 15), 5, 90, 180, dxfattribs={"layer": "OUTLINE"})
    msp.add_line((-30, 15), (-30, -15), dxfattribs={"layer": "OUTLINE"})
    msp.add_arc((-25, -15), 5, 180, 270, dxfattribs={"layer": "OUTLINE"})
    msp.add_line((-25, -20), (25, -20), dxfattribs={"layer": "OUTLINE"})
    msp.add_arc((25, -15), 5, 270, 360, dxfattribs={"layer": "OUTLINE"})
    # a mounting hole: a second loop on its own layer, not part of the outline
    msp.add_circle((0, 0), 3, dxfattribs={"layer": "HOLES"})
    doc.saveas(path)


def slotted_cam(path: Path) -> None:
    """A 30 mm disc with a slot at the top: walls at x = +-4 mm down to y = 18 mm, a
    semicircular bottom of radius 4 mm; the rim corners are left sharp (the import
    fillets them)."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = MM
    msp = doc.modelspace()
    r, w, depth = 30.0, 4.0, 18.0
    top = math.sqrt(r * r - w * w)  # where the walls meet the rim
    rim = math.degrees(math.atan2(top, w))  # the rim's angle at the right wall
    msp.add_arc((0, 0), r, 180 - rim, rim)  # the rim, counterclockwise, the long way round
    msp.add_line((w, top), (w, depth))
    msp.add_arc((0, depth), w, 180, 360)  # the slot's bottom (as drawn: counterclockwise)
    msp.add_line((-w, depth), (-w, top))
    doc.saveas(path)


def main() -> int:
    rounded_rectangle(HERE / "rounded-rectangle.dxf")
    slotted_cam(HERE / "slotted-cam.dxf")
    runs = [
        ["rounded-rectangle.dxf", "--layer", "OUTLINE", "-o", "rounded-rectangle.yaml"],
        ["slotted-cam.dxf", "--fillet", "0.002", "-o", "slotted-cam.yaml"],
    ]
    for args in runs:
        cmd = [sys.executable, "-m", "tactloc.cli", "shape", "import", *args]
        done = subprocess.run(cmd, cwd=HERE, check=False)
        if done.returncode:
            return done.returncode
    return 0


if __name__ == "__main__":
    sys.exit(main())
