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


# --- localization ----------------------------------------------------------------

#: Sensor noise assumed when neither the log nor the options give it (rad, 1 sigma).
DEFAULT_NOISE_U = 0.005
DEFAULT_NOISE_ANGLE = 0.001


@dataclass(frozen=True)
class LocalizationReport:
    """A localization with what it was computed from."""

    log: str
    shape: Shape
    perimeter: float
    result: Any  # tactloc.localize.candidates.Localization
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The ``kind: localization`` document (``docs/results.md``)."""
        loc = self.result
        return {
            "kind": "localization",
            "format": 1,
            "log": self.log,
            "shape": self.shape.name,
            "shape_sha256": self.shape.sha256,
            "perimeter": self.perimeter,
            "fingers": loc.fingers,
            "object_free": loc.object_free,
            "t_ref_ns": loc.t_ref_ns,
            "t_start": loc.t_start,
            "t_end": loc.t_end,
            "readings": loc.readings,
            "method": loc.method,
            "noise": {"u": loc.noise.u, "angle": loc.noise.angle, "source": loc.noise.source},
            "ambiguous": loc.ambiguous,
            "candidates": [
                {
                    "residual": c.residual,
                    "chi2": c.chi2,
                    "dof": c.dof,
                    "feasible": c.feasible,
                    **({"reason": c.reason} if c.reason else {}),
                    **({"covariance": [list(r) for r in c.covariance]} if c.covariance else {}),
                    "object_angular_velocity": c.object_angular_velocity,
                    "object_angular_velocity_stderr": c.object_angular_velocity_stderr,
                    "contacts": [
                        {
                            "finger": k.finger,
                            "radius": k.radius,
                            "s_start": k.s_start,
                            "s_end": k.s_end,
                            "sigma_s": k.sigma_s,
                            "point_start": list(k.point_start),
                            "point_end": list(k.point_end),
                            **(
                                {
                                    "s_start_range": list(k.s_start_range),
                                    "s_end_range": list(k.s_end_range or ()),
                                }
                                if k.s_start_range is not None
                                else {}
                            ),
                        }
                        for k in c.contacts
                    ],
                }
                for c in loc.candidates
            ],
        }


def localize(
    log_path: str | Path,
    shape_path: str | Path,
    *,
    at: list[float] | None = None,
    method: str = "search",
    resolution: int = DEFAULT_RESOLUTION,
    noise_u: float | None = None,
    noise_angle: float | None = None,
    calibrated: bool | None = None,
    starts: int = 100,
    seed: int | None = 0,
) -> LocalizationReport:
    """Localize the fingers of a log on a shape.

    Parameters
    ----------
    log_path, shape_path : path
    at : list of float, optional
        Instants (seconds after the first finger timestamp); default: the whole log.
    method : {"search", "marching"}
        The all-segment method that seeds the fit.
    resolution : int
        Grid samples over the perimeter.
    noise_u, noise_angle : float, optional
        1-sigma noise (rad); default: the log's metadata, else
        :data:`DEFAULT_NOISE_U`, :data:`DEFAULT_NOISE_ANGLE`.
    calibrated : bool, optional
        Use the absolute relation between the two fingers' angles (default: the
        log's ``angles_calibrated``).
    starts, seed : int
        Random starts and their seed for ``method="lm"`` (two fingers).

    Raises
    ------
    LogError, ShapeError
        Bad input.
    NoSolutionError
        No location fits (exit status 3).
    """
    from tactloc.errors import LogError
    from tactloc.io.log_file import read_log
    from tactloc.localize.candidates import (
        localize_one_finger,
        localize_stationary_pair,
        localize_two_fingers,
    )
    from tactloc.localize.fit import Noise
    from tactloc.localize.readings import readings_at

    shape = load_shape(shape_path)
    log = read_log(log_path)
    setup = log.setup
    if setup.fingers == 1 and setup.object_free:
        raise LogError(
            f"{log.source}: one finger on a free object cannot be localized: the object's "
            "unknown rotation hides the finger's turning; roll two fingers"
        )
    one_finger_methods = ("search", "marching")
    two_finger_methods = ("search", "global", "lm")
    single = setup.fingers == 1 or not setup.object_free
    valid = one_finger_methods if single else two_finger_methods
    if method not in valid:
        what = "one finger (or a stationary object)" if single else "two fingers on a free object"
        raise LogError(
            f"--method {method} does not apply to {what}; valid here: {', '.join(valid)}"
        )
    for name, value in (("--noise-u", noise_u), ("--noise-angle", noise_angle)):
        if value is not None and (not value >= 0 or value == float("inf")):
            raise LogError(f"{name} = {value!r} must be a finite number >= 0 (radians)")
    if noise_u is not None or noise_angle is not None:
        source = "options"
    elif setup.noise_u is not None or setup.noise_angle is not None:
        source = "log"
    else:
        source = "default"
    noise = Noise(
        u=noise_u
        if noise_u is not None
        else (setup.noise_u if setup.noise_u is not None else DEFAULT_NOISE_U),
        angle=noise_angle
        if noise_angle is not None
        else (setup.noise_angle if setup.noise_angle is not None else DEFAULT_NOISE_ANGLE),
        source=source,
    )
    profile = Profile(shape.curve, resolution)
    readings = readings_at(log, at)
    if setup.fingers == 1:
        result = localize_one_finger(profile, readings, noise, method=method)
    elif not setup.object_free:
        result = localize_stationary_pair(profile, readings, noise, method=method)
    else:
        cal = setup.angles_calibrated if calibrated is None else calibrated
        result = localize_two_fingers(
            profile, readings, noise, method=method, calibrated=cal, starts=starts, seed=seed
        )
    return LocalizationReport(str(log_path), shape, profile.perimeter, result, log.notes)


def write_result_mcap(doc: dict[str, Any], output: str | Path | None, topic: str) -> None:
    """Write a result document as one message on a JSON channel of a new MCAP file."""
    import json

    from mcap.writer import Writer

    from tactloc.io.results import atomic_output, dumps

    t = int(doc.get("t_ref_ns", 0) + round(doc.get("t_end", 0.0) * 1e9))
    with atomic_output(output, binary=True) as fh:
        w = Writer(fh)
        w.start(profile="", library="tactloc")
        schema = {
            "type": "object",
            "title": f"tactloc.{doc['kind']}",
            "properties": {"kind": {"type": "string"}, "tactloc_version": {"type": "string"}},
            "required": ["kind", "tactloc_version"],
        }
        sid = w.register_schema(f"tactloc.{doc['kind']}", "jsonschema", json.dumps(schema).encode())
        cid = w.register_channel(topic, "json", sid)
        w.add_message(cid, log_time=t, publish_time=t, data=dumps(doc).encode())
        w.finish()  # type: ignore[no-untyped-call]
