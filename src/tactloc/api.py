"""The library functions behind each CLI command.

Each command of :mod:`tactloc.cli` parses its arguments, calls one function
here and prints what it returns; the same functions are the Python API.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactloc.geometry.features import Features, features
from tactloc.geometry.profile import DEFAULT_RESOLUTION, Profile
from tactloc.io.shape_file import Shape, load_shape

__all__ = ["ShapeReport", "check_shape"]


@dataclass(frozen=True)
class ShapeReport:
    """What ``tactloc shape check`` reports on one shape file.

    Attributes
    ----------
    shape : Shape
    profile : Profile
    features : Features
    """

    shape: Shape
    profile: Profile
    features: Features

    def to_json(self) -> dict[str, Any]:
        """The ``kind: shape`` document (see ``docs/results.md``)."""
        f = self.features
        return {
            "kind": "shape",
            "name": self.shape.name,
            "type": self.shape.curve.kind,
            "file": self.shape.source,
            "sha256": self.shape.sha256,
            "perimeter": f.perimeter,
            "curvature_min": f.curvature_min,
            "curvature_max": f.curvature_max,
            "min_concave_radius": f.min_concave_radius,
            "max_finger_radius": f.max_finger_radius,
            "inflections": f.inflections.tolist(),
            "vertices": f.vertices.tolist(),
        }

    def summary(self) -> str:
        """A short human summary (several lines)."""
        f = self.features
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
            f"{self.shape.source}: {self.shape.name} ({self.shape.curve.kind})\n"
            f"  perimeter {f.perimeter * 1000:.6f} mm, curvature {f.curvature_min:.4g} .. "
            f"{f.curvature_max:.4g} 1/m\n"
            f"  {concave}; {finger}\n"
            f"  {f.inflections.size} inflections, {f.vertices.size} vertices\n"
            f"  sha256 {self.shape.sha256}"
        )


def check_shape(path: str | Path, resolution: int = DEFAULT_RESOLUTION) -> ShapeReport:
    """Load and validate a shape file and compute its features.

    Raises
    ------
    ShapeError
        When the file is not a valid shape.
    """
    shape = load_shape(path)
    profile = Profile(shape.curve, resolution)
    return ShapeReport(shape, profile, features(profile))
