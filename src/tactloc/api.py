"""The library functions behind each CLI command.

Each command of :mod:`tactloc.cli` parses its arguments, calls one function
here and prints what it returns; the same functions are the Python API.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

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


def log_info(
    path: str | Path, topics: str | Path | None = None, progress: Any = None
) -> dict[str, Any]:
    """What ``tactloc info`` reports on a log, as the ``kind: log_info`` document.

    ``topics`` is a topic map for ROS 2 bags and other MCAP files (``docs/ros2.md``);
    ``progress(bytes_read, bytes_total)`` is called while reading.
    """
    from tactloc.io.topic_map import read_recording

    log = read_recording(path, topics, progress)
    listing = []
    for topic, count, first, last in log.topics:
        span = (last - first) / 1e9
        rate = (count - 1) / span if count > 1 and span > 0 else None
        listing.append({"topic": topic, "messages": count, "rate_hz": rate})
    return {
        "kind": "log_info",
        "log": log.source,
        "fingers": log.setup.fingers,
        "finger_radius": list(log.setup.radii),
        "object_free": log.setup.object_free,
        "shape": log.setup.shape,
        "t_ref_ns": log.t_ref_ns,
        "duration": (log.t_end_ns - log.t_ref_ns) / 1e9,
        "topics": listing,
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
    profile: Any = None  # tactloc.geometry.profile.Profile
    log_data: Any = None  # tactloc.series.TactileLog
    readings: Any = None  # tactloc.localize.readings.Readings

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
            "consistent_until": loc.consistent_until,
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
            "notes": list(self.notes),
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
    max_candidates: int | None = 20,
    min_consistent: float = 0.2,
    progress: Any = None,
    topics: Any = None,
    profile: Profile | None = None,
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
    max_candidates : int or None
        Refuse with :class:`~tactloc.errors.InsufficientDataError` when the
        feasible candidates are as ambiguous as this many distinct ones or more
        (:func:`tactloc.localize.run.equivalent_candidates`; None: never).
    min_consistent : float
        Fraction of the readings' time span that must fit for a slip to be
        reported (``consistent_until``) rather than no fit.
    progress : callable, optional
        ``progress(bytes_read, bytes_total)`` while the log is read.
    topics : path or TopicMap, optional
        Where the readings are in a ROS 2 bag or any MCAP file (``docs/ros2.md``).
    profile : Profile, optional
        The shape's profile at ``resolution``, when already computed (batch runs
        share one); must belong to ``shape_path``.

    Raises
    ------
    LogError, ShapeError
        Bad input.
    InsufficientDataError
        Too many candidates: the fingers did not roll far enough (exit status 1).
    NoSolutionError
        No location fits (exit status 3).
    """
    from tactloc.errors import LogError
    from tactloc.io.topic_map import read_recording
    from tactloc.localize.fit import Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import localize_readings

    shape = load_shape(shape_path)
    log = read_recording(log_path, topics, progress)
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
    if profile is None or profile.resolution != resolution:
        profile = Profile(shape.curve, resolution)
    readings = readings_at(log, at)
    result = localize_readings(
        profile,
        readings,
        noise,
        object_free=setup.object_free,
        method=method,
        calibrated=setup.angles_calibrated if calibrated is None else calibrated,
        starts=starts,
        seed=seed,
        max_candidates=max_candidates,
        min_consistent=min_consistent,
    )
    notes = (*log.notes, *readings.notes, *result.notes)
    return LocalizationReport(
        str(log_path), shape, profile.perimeter, result, notes, profile, log, readings
    )


# --- grasp -------------------------------------------------------------------------


def antipodal_report(
    shape_path: str | Path, friction: float = 0.5, resolution: int = DEFAULT_RESOLUTION
) -> dict[str, Any]:
    """The ``kind: antipodal`` document: every antipodal pair of the shape with its quality."""
    from tactloc.grasp.antipodal import antipodal_pairs

    if not friction > 0 or friction == float("inf"):
        from tactloc.errors import TactlocError

        raise TactlocError(f"--friction = {friction!r} must be a finite number > 0")
    shape = load_shape(shape_path)
    profile = Profile(shape.curve, resolution)
    pairs = []
    for pp in antipodal_pairs(profile, friction):
        q = pp.quality
        item: dict[str, Any] = {
            "s": list(pp.s),
            "points": [list(pp.points[0]), list(pp.points[1])],
            "width": q.width,
            "margin": q.margin,
            "tolerance_s": q.tolerance_s,
            "stability": q.stability,
        }
        if pp.s_range is not None:
            item["s_range"] = [list(pp.s_range[0]), list(pp.s_range[1])]
        pairs.append(item)
    return {
        "kind": "antipodal",
        "shape": shape.name,
        "shape_sha256": shape.sha256,
        "perimeter": profile.perimeter,
        "friction": friction,
        "pairs": pairs,
    }


def _json_document(text: str, source: str | Path) -> Any:
    """Parse a result document; ResultError naming ``source`` and the place when it is not JSON."""
    import json

    from tactloc.errors import ResultError

    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultError(
            f"{source}: not a JSON document ({exc.msg} at line {exc.lineno})"
        ) from None


def read_localization(source: str, text: str) -> dict[str, Any]:
    """Parse and check a ``kind: localization`` JSON document (file text or stdin)."""
    from tactloc.errors import ResultError

    doc = _json_document(text, source)
    if not isinstance(doc, dict) or doc.get("kind") != "localization":
        kind = doc.get("kind") if isinstance(doc, dict) else type(doc).__name__
        raise ResultError(f"{source}: expected a localization (kind: localization), not {kind!r}")
    if doc.get("format", 1) != 1:
        raise ResultError(
            f"{source}: localization format {doc.get('format')!r} is not supported (1 is)"
        )
    for key in ("shape_sha256", "fingers", "candidates", "t_ref_ns", "t_end"):
        if key not in doc:
            raise ResultError(f"{source}: the localization lacks the field `{key}`")
    if not doc["candidates"]:
        raise ResultError(f"{source}: the localization has no candidates")
    return doc


@dataclass(frozen=True)
class PlanReport:
    """A grasp plan with what it was computed from."""

    shape: Shape
    perimeter: float
    plan: Any  # tactloc.grasp.plan.GraspPlan
    localization: dict[str, Any]
    ambiguous: bool

    def to_json(self) -> dict[str, Any]:
        """The ``kind: grasp_plan`` document (``docs/results.md``)."""
        pl = self.plan
        p = self.perimeter

        def wrap(x: Any) -> list[float]:
            import numpy as np

            return [float(v) for v in np.mod(np.asarray(x), p)]

        q = pl.grasp
        return {
            "kind": "grasp_plan",
            "format": 1,
            "shape": self.shape.name,
            "shape_sha256": self.shape.sha256,
            "friction": pl.friction,
            "object_angular_velocity": pl.object_angular_velocity,
            "assumes": "constant object angular velocity",
            "duration": pl.duration,
            "max_omega": pl.max_omega,
            "ambiguous": self.ambiguous,
            "t_ref_ns": self.localization.get("t_ref_ns", 0),
            "t_start": self.localization.get("t_end", 0.0),
            "start": [{"finger": f, "s": s} for f, s in pl.start],
            "targets": [
                {"finger": t.finger, "s": t.s, "point": list(t.point), "ds_domega_B": t.ds_domega_b}
                for t in pl.targets
            ],
            "grasp": {
                "margin": q.margin,
                "tolerance_s": q.tolerance_s,
                "stability": q.stability,
                "width": q.width,
            },
            "controls": [
                {
                    "finger": c.finger,
                    "radius": c.radius,
                    "t": c.t.tolist(),
                    "omega": c.omega.tolist(),
                    "s": wrap(c.s),
                    "centre": c.centre.tolist(),
                }
                for c in pl.controls
            ],
            "alternatives": list(pl.alternatives),
        }


def plan_grasp_from(
    source: str | Path,
    shape_path: str | Path,
    *,
    text: str | None = None,
    friction: float = 0.5,
    max_width: float | None = None,
    max_omega: float = 5.0,
    duration: float | None = None,
    object_omega: float | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    topics: Any = None,
) -> PlanReport:
    """Plan a grasp from a localization (JSON ``text`` or file) or from a log (localized first).

    A log is any MCAP file or ROS 2 bag directory; with ``topics`` (a topic map)
    ROS 2 recordings are read (``docs/ros2.md``).

    Raises
    ------
    ResultError
        When the localization is not one, or was computed on another outline.
    NoSolutionError
        When no force-closure grasp is reachable (exit status 3).
    """
    from tactloc.errors import ResultError
    from tactloc.grasp.plan import plan_grasp

    shape = load_shape(shape_path)
    from tactloc.io.topic_map import is_bag

    if text is None and (str(source).endswith(".mcap") or is_bag(source) or topics is not None):
        doc = localize(source, shape_path, resolution=resolution, topics=topics).to_json()
    else:
        if text is None:
            from tactloc.io.files import read_text

            text = read_text(source, "localization", ResultError)
        doc = read_localization(str(source), text)
    if doc["shape_sha256"] != shape.sha256:
        raise ResultError(
            f"{source}: the localization was computed on outline {doc.get('shape')!r} "
            f"(sha256 {doc['shape_sha256'][:12]}...), not on {shape.name!r} "
            f"(sha256 {shape.sha256[:12]}...); localize again with this shape"
        )
    if doc["fingers"] != 2:
        raise ResultError(
            f"{source}: a grasp needs a two-finger localization, not {doc['fingers']} finger"
        )
    feasible = [c for c in doc["candidates"] if c.get("feasible", True)]
    if not feasible:
        raise ResultError(f"{source}: the localization has no feasible candidate to plan from")
    best = feasible[0]
    contacts = sorted(best["contacts"], key=lambda k: k["finger"])
    omega_b = object_omega
    if omega_b is None:
        omega_b = (
            float(best.get("object_angular_velocity") or 0.0)
            if doc.get("object_free", True)
            else 0.0
        )
    profile = Profile(shape.curve, resolution)
    plan = plan_grasp(
        profile,
        (float(contacts[0]["s_end"]), float(contacts[1]["s_end"])),
        (float(contacts[0]["radius"]), float(contacts[1]["radius"])),
        omega_b,
        friction=friction,
        max_width=max_width,
        max_omega=max_omega,
        duration=duration,
    )
    return PlanReport(shape, profile.perimeter, plan, doc, bool(doc.get("ambiguous", False)))


def write_plan_mcap(report: PlanReport, output: str | Path | None) -> None:
    """The plan on ``/tactloc/grasp_plan``, its controls on ``/tactloc/controls/finger{i}`` and a
    Foxglove scene on ``/tactloc/scene`` (outline, targets, chord, rolling paths, moving disks)."""
    from tactloc.io.foxglove import SCENE_TOPIC, McapOutput, Scene, foxglove_schema, scene_update
    from tactloc.io.results import atomic_output, dumps
    from tactloc.views import VIEW_RATE_HZ, outline_points

    doc = report.to_json()
    prof = Profile(report.shape.curve)
    t0 = int(doc.get("t_ref_ns", 0) + round(doc.get("t_start", 0.0) * 1e9))
    scene_schema = foxglove_schema("SceneUpdate")
    plan_schema = {
        "type": "object",
        "title": "tactloc.grasp_plan",
        "properties": {"kind": {"type": "string"}},
        "required": ["kind"],
    }
    ctrl_schema = {
        "type": "object",
        "title": "tactloc.FingerControl",
        "properties": {
            "timestamp": {"type": "object"},
            "omega": {"type": "number"},
            "s": {"type": "number"},
        },
        "required": ["timestamp", "omega", "s"],
    }
    colors = [(0.9, 0.2, 0.2), (0.2, 0.4, 0.95)]
    with atomic_output(output, binary=True) as fh:
        out = McapOutput(fh)
        out.message("/tactloc/grasp_plan", "tactloc.grasp_plan", plan_schema, t0, dumps(doc))
        for c in doc["controls"]:
            topic = f"/tactloc/controls/finger{c['finger']}"
            for tt, om, s in zip(c["t"], c["omega"], c["s"], strict=True):
                t = t0 + round(tt * 1e9)
                body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, "omega": om, "s": s}
                out.message(topic, "tactloc.FingerControl", ctrl_schema, t, body)
        static = Scene("plan", t0).line(
            outline_points(prof), (0.85, 0.85, 0.85, 1.0), 0.0008, loop=True
        )
        tp = np.array([tg["point"] for tg in sorted(doc["targets"], key=lambda x: x["finger"])])
        static.line(tp, (0.2, 0.8, 0.3, 1.0), 0.0015)
        for tg in doc["targets"]:
            static.sphere(tg["point"], (0.2, 0.8, 0.3, 1.0), 0.005)
            static.text(tg["point"], f"target {tg['finger']}")
        for c in doc["controls"]:
            rgb = colors[c["finger"] % 2]
            s = np.unwrap(np.asarray(c["s"]), period=prof.perimeter)
            static.line(prof.point(s), (*rgb, 1.0), 0.003)
            static.line(np.asarray(c["centre"]), (*rgb, 0.5), 0.001)
        out.message(SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, t0, scene_update([static]))
        circle = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
        times = np.asarray(doc["controls"][0]["t"])
        steps = np.unique(
            np.linspace(0, times.size - 1, max(2, int(times[-1] * VIEW_RATE_HZ) + 1)).astype(int)
        )
        for j in steps:  # the disks moving along the plan
            sc = Scene("disks", t0 + round(times[j] * 1e9))
            for c in doc["controls"]:
                rgb = colors[c["finger"] % 2]
                cx, cy = c["centre"][j]
                r = c["radius"]
                sc.line(
                    np.column_stack([cx + r * np.cos(circle), cy + r * np.sin(circle)]),
                    (*rgb, 0.9),
                    0.001,
                    loop=True,
                )
            out.message(
                SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, sc.t_ns, scene_update([sc])
            )
        out.finish()


# --- figures -----------------------------------------------------------------------


def plot(
    source: str | Path,
    output: str | Path,
    *,
    results: list[str] | None = None,
    shape: str | Path | None = None,
    at: list[float] | None = None,
    topics: Any = None,
) -> None:
    """Draw a shape with result documents (or logs, localized first), or a log's recording.

    ``topics`` (a topic map) reads ROS 2 bags and other MCAP recordings (``docs/ros2.md``).
    """

    from tactloc.errors import ResultError, TactlocError
    from tactloc.io.files import read_text
    from tactloc.io.topic_map import is_bag

    if str(source).endswith(".mcap") or is_bag(source):
        from tactloc.io.topic_map import read_recording
        from tactloc.localize.readings import readings_at
        from tactloc.plot import plot_log

        log = read_recording(source, topics)
        plot_log(log, readings_at(log, at).t, output)
        return
    if shape is not None:
        raise TactlocError("--shape goes with a log; for a shape give it as the first argument")
    from tactloc.plot import plot_results

    loaded = load_shape(source)
    profile = Profile(loaded.curve)
    docs = []
    for path in results or []:
        if str(path).endswith(".mcap") or is_bag(path):  # a log: localize it on this shape
            docs.append(localize(path, source, topics=topics).to_json())
            continue
        doc = _json_document(read_text(path, "result", ResultError), path)
        if isinstance(doc, dict) and doc.get("shape_sha256") not in (None, loaded.sha256):
            raise ResultError(
                f"{path}: computed on outline {doc.get('shape')!r}, not on {loaded.name!r}"
            )
        docs.append(doc)
    plot_results(profile, features(profile), loaded.name, docs, output)


def write_localization_mcap(
    report: LocalizationReport, output: str | Path | None, with_input: bool = False
) -> None:
    """The localization as MCAP: the JSON result, a Foxglove scene over the recording and,
    when the log has finger positions, the object's frame transform; optionally the input."""
    from tactloc.io.foxglove import (
        SCENE_TOPIC,
        TRANSFORM_TOPIC,
        McapOutput,
        Scene,
        foxglove_schema,
        frame_transform,
        scene_update,
    )
    from tactloc.io.results import atomic_output, dumps
    from tactloc.views import motion_view, outline_points, segment_points

    doc = report.to_json()
    prof = report.profile
    loc = report.result
    t0 = int(doc["t_ref_ns"] + round(doc["t_start"] * 1e9))
    t1 = int(doc["t_ref_ns"] + round(doc["t_end"] * 1e9))
    scene_schema = foxglove_schema("SceneUpdate")
    tf_schema = foxglove_schema("FrameTransform")
    colors = [(0.9, 0.2, 0.2), (0.2, 0.4, 0.95)]
    with atomic_output(output, binary=True) as fh:
        out = McapOutput(fh)
        if with_input:
            out.copy_input(report.log)
        result_schema = {
            "type": "object",
            "title": "tactloc.localization",
            "properties": {"kind": {"type": "string"}},
            "required": ["kind"],
        }
        out.message("/tactloc/localization", "tactloc.localization", result_schema, t1, dumps(doc))
        static = [
            Scene("outline", t0).line(
                outline_points(prof), (0.85, 0.85, 0.85, 1.0), 0.0008, loop=True
            )
        ]
        for rank, cand in enumerate(loc.candidates):
            sc = Scene(f"candidate/{rank + 1}", t0)
            alpha = 1.0 if rank == 0 else 0.3
            for k in cand.contacts:
                rgb = colors[k.finger % 2]
                seg = segment_points(prof, k.s_start, k.s_end)
                sc.line(seg, (*rgb, alpha), 0.003 if rank == 0 else 0.0015)
                sc.sphere(seg[0], (*rgb, alpha), 0.003).sphere(seg[-1], (*rgb, alpha), 0.004)
                sc.text(seg[-1], f"#{rank + 1} chi2 {cand.chi2:.1f}", (1, 1, 1, alpha))
            static.append(sc)
        out.message(SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, t0, scene_update(static))
        view = motion_view(prof, report.log_data, report.readings, loc)
        circle = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
        for j, t in enumerate(view.t_ns):
            sc = Scene("contacts", int(t))
            for f in range(view.contacts.shape[0]):
                rgb = colors[f % 2]
                c = view.centres[f, j]
                r = view.radii[f]
                sc.sphere(view.contacts[f, j], (*rgb, 1.0), 0.004)
                sc.line(
                    np.column_stack([c[0] + r * np.cos(circle), c[1] + r * np.sin(circle)]),
                    (*rgb, 0.8),
                    0.001,
                    loop=True,
                )
            out.message(
                SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, int(t), scene_update([sc])
            )
        for t, (x, y, th) in zip(view.pose_t_ns, view.pose, strict=True):
            out.message(
                TRANSFORM_TOPIC,
                "foxglove.FrameTransform",
                tf_schema,
                int(t),
                frame_transform(int(t), (x, y), th),
            )
        out.finish()
