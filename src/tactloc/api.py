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


# --- logs ----------------------------------------------------------------------


def simulate_log(
    scenario: str | Path | dict[str, Any],
    output: str | Path | None,
    shape: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    compression: str = "zstd",
) -> Any:
    """Simulate a scenario and write the log (``output`` None or ``-``: stdout).

    Parameters
    ----------
    scenario : path or mapping
        A scenario file, or the scenario as a mapping (``docs/scenario-format.md``).
    output : path or None
    shape : path, optional
        Overrides the scenario's ``shape``.
    overrides : dict, optional
        Top-level scenario fields to replace (as in the file: ``duration``,
        ``seed``, ``noise``, ...), applied before validation.

    Returns
    -------
    tactloc.simulate.Simulation
    """
    from tactloc.errors import ScenarioError
    from tactloc.io.log_file import write_log
    from tactloc.io.results import atomic_output
    from tactloc.io.scenario_file import load_scenario, scenario_from_mapping
    from tactloc.simulate import simulate

    spec = (
        scenario_from_mapping(dict(scenario))
        if isinstance(scenario, dict)
        else load_scenario(scenario)
    )
    if overrides:
        spec.doc.update(overrides)
    shape_path = str(shape) if shape is not None else spec.shape
    if shape_path is None:
        raise ScenarioError(f"{spec.source}: no shape: give `shape:` in the scenario or --shape")
    loaded = load_shape(shape_path)
    profile = Profile(loaded.curve, resolution)
    sim = simulate(spec.build(profile.perimeter, loaded.name), profile)
    with atomic_output(output, binary=True) as fh:
        write_log(sim.log, fh, compression=compression)
    return sim


def log_info(path: str | Path) -> dict[str, Any]:
    """What ``tactloc info`` reports on a log, as the ``kind: log_info`` document."""
    from tactloc.io.log_file import read_log

    log = read_log(path)
    topics = []
    for topic, count, first, last in log.topics:
        span = (last - first) / 1e9
        rate = (count - 1) / span if count > 1 and span > 0 else None
        topics.append({"topic": topic, "messages": count, "rate_hz": rate})
    return {
        "kind": "log_info",
        "log": log.source,
        "fingers": log.setup.fingers,
        "finger_radius": list(log.setup.radii),
        "object_free": log.setup.object_free,
        "shape": log.setup.shape,
        "t_ref_ns": log.t_ref_ns,
        "duration": (log.t_end_ns - log.t_ref_ns) / 1e9,
        "topics": topics,
        "metadata": dict(log.setup.metadata),
        "ground_truth": log.ground_truth is not None,
        "notes": list(log.notes),
    }
