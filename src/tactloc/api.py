"""The library functions behind each CLI command.

Each command of :mod:`tactloc.cli` parses its arguments, calls one function
here and prints what it returns; the same functions are the Python API.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tactloc import defaults
from tactloc._types import Progress
from tactloc.geometry.features import Features, features
from tactloc.geometry.profile import DEFAULT_RESOLUTION, Profile
from tactloc.io.profile_cache import cached_profile
from tactloc.io.results import read_localization
from tactloc.io.scene import write_localization_mcap, write_plan_mcap
from tactloc.io.shape_file import Shape, load_shape
from tactloc.localize.run import MAX_CANDIDATES, MIN_CONSISTENT
from tactloc.reports import AdviceReport, FollowUpdate, LocalizationReport, PlanReport

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator, Sequence

    import numpy as np
    from numpy.typing import NDArray

    from tactloc.geometry.fit import OutlineFit
    from tactloc.io.topic_map import TopicMap
    from tactloc.localize.advice import Advice
    from tactloc.localize.calibration import HandCalibration
    from tactloc.localize.result import Candidate, Contact, Localization
    from tactloc.series import LogSetup, TactileLog
    from tactloc.simulate import Simulation

__all__ = [
    "AdviceReport",
    "FittedShape",
    "FollowUpdate",
    "LocalizationReport",
    "PlanReport",
    "ShapeReport",
    "antipodal_report",
    "calibrate",
    "check_shape",
    "fit_shape",
    "follow",
    "import_shape",
    "localize",
    "log_info",
    "next_roll",
    "plan_grasp_from",
    "read_localization",
    "replan",
    "simulate_log",
    "write_localization_mcap",
    "write_plan_mcap",
]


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


@dataclass(frozen=True)
class FittedShape:
    """What ``tactloc shape fit`` made: the shape written and the fit behind it.

    Attributes
    ----------
    shape : Shape
        The validated shape (its ``psi_sigma``/``position_sigma`` the fit's).
    fit : OutlineFit
        Points, order, RMS and largest deviation, knots, the fit's uncertainty.
    """

    shape: Shape
    fit: OutlineFit


def check_shape(path: str | Path, resolution: int = DEFAULT_RESOLUTION) -> ShapeReport:
    """Load and validate a shape file and compute its features.

    Raises
    ------
    ShapeError
        When the file is not a valid shape.
    """
    shape = load_shape(path)
    profile = cached_profile(shape.curve, resolution)
    return ShapeReport(shape, profile, features(profile))


# --- logs ---


def import_shape(
    path: str | Path,
    output: str | Path | None,
    *,
    layer: str | None = None,
    element_id: str | None = None,
    loop: int | None = None,
    scale: float | None = None,
    fillet: float | None = None,
    start: tuple[float, float] | None = None,
    tolerance: float | None = None,
) -> Shape:
    """``tactloc shape import``: a CAD drawing's outline as a shape file (format 2, exact).

    Reads a DXF (:func:`tactloc.io.cad.dxf_outline`: lines, arcs, circles,
    polylines with bulges, splines and ellipses) or an SVG
    (:func:`tactloc.io.cad.svg_outline`: paths and basic shapes, transforms
    applied), chained into one closed counterclockwise loop, its sharp
    corners refused or rounded with ``fillet``, s = 0 at the first entity's
    start or at the outline point nearest ``start``; validates it as a shape
    and writes the YAML to ``output`` (``-`` or None: stdout) atomically.

    Parameters
    ----------
    layer : str, optional
        DXF only: the entities of this layer.
    element_id : str, optional
        SVG only: the ``id`` of the element holding the outline.
    loop, scale, fillet, start, tolerance
        As for :func:`tactloc.io.cad.dxf_outline` (lengths in metres; ``tolerance``
        a fraction of the drawing's size, within which entity ends meet; None:
        :data:`tactloc.io.cad.LOOP_TOLERANCE`).

    Raises
    ------
    ShapeError
        The drawing cannot be read, has no single closed outline, or the outline
        is not a valid shape (the message names the drawing).
    """

    from tactloc.errors import ShapeError
    from tactloc.io.cad import LOOP_TOLERANCE, dxf_outline, svg_outline

    tolerance = LOOP_TOLERANCE if tolerance is None else tolerance
    suffix = Path(path).suffix.lower()
    if suffix not in (".dxf", ".svg"):
        raise ShapeError(f"{path}: tactloc shape import reads DXF (.dxf) and SVG (.svg) drawings")
    common: dict[str, Any] = {"loop": loop, "scale": scale, "fillet": fillet, "start": start,
              "tolerance": tolerance}  # fmt: skip
    if suffix == ".dxf":
        if element_id is not None:
            raise ShapeError(
                f"{path}: `element_id` picks an SVG element; a DXF takes `layer`",
                parameters=("element_id", "layer"),
            )
        doc = dxf_outline(path, layer=layer, **common)
    else:
        if layer is not None:
            raise ShapeError(
                f"{path}: `layer` picks DXF entities; an SVG takes `element_id`",
                parameters=("layer", "element_id"),
            )
        doc = svg_outline(path, element_id=element_id, **common)
    return _write_shape(doc, path, output)


def _write_shape(doc: dict[str, Any], source: str | Path, output: str | Path | None) -> Shape:
    """Validate a shape document as a shape (errors name ``source``), then write its YAML
    to ``output`` (``-`` or None: stdout) atomically: never a file that does not load."""
    import yaml

    from tactloc.io.output import atomic_output
    from tactloc.io.shape_file import parse_shape

    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    shape = parse_shape(text, str(source))
    with atomic_output(output) as fh:
        fh.write(text)
    return shape


def fit_shape(
    points: str | Path,
    output: str | Path | None,
    *,
    noise: float,
    name: str | None = None,
) -> FittedShape:
    """``tactloc shape fit``: measured outline points as a shape file (a closed B-spline).

    Reads the points (:func:`tactloc.io.points.read_points`: CSV, text or
    ``.npy``, metres), fits them (:func:`tactloc.geometry.fit.fit_outline`:
    ordered, turned counterclockwise, a periodic cubic smoothing spline whose
    residuals match ``noise``), and writes shape format 1 (``bspline``) with the
    fit's own ``uncertainty`` to ``output`` (``-`` or None: stdout) atomically,
    after validating it as a shape. Localizing against the shape accounts for
    that uncertainty (:func:`localize`).

    Parameters
    ----------
    noise : float
        The points' 1-sigma noise per coordinate, metres.
    name : str, optional
        The shape's name (default: the points file's stem).

    Raises
    ------
    ShapeError
        The points cannot be read, do not form one closed simple outline (the
        reason is named), or cannot be fitted.
    """

    from tactloc.errors import ShapeError
    from tactloc.geometry.fit import fit_outline
    from tactloc.io.points import read_points

    pts = read_points(points)
    try:
        fit = fit_outline(pts, noise)
    except ShapeError as exc:
        raise ShapeError(f"{points}: {exc}", parameters=exc.parameters) from None
    doc = {
        "format": 1,
        "name": name or Path(points).stem,
        "description": (
            f"fitted to {fit.points} points of {Path(points).name} (noise {noise:g} m): "
            f"RMS deviation {fit.rms:.3g} m, max {fit.max_deviation:.3g} m"
        ),
        "curve": {
            "type": "bspline",
            "degree": 3,
            "control_points": fit.control_points.tolist(),
            "knots": fit.knots.tolist(),
        },
        "uncertainty": {
            "psi_sigma": fit.psi_sigma,
            "position_sigma": fit.position_sigma,
            "psi_sigma_along": [[float(a), float(b)] for a, b in fit.psi_sigma_along],
            "source": f"tactloc shape fit, {fit.points} points, noise {noise:g} m",
        },
    }
    return FittedShape(_write_shape(doc, points, output), fit)


def simulate_log(
    scenario: str | Path | dict[str, Any],
    output: str | Path | None,
    shape: str | Path | None = None,
    options: dict[str, Any] | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    compression: str = "zstd",
) -> Simulation:
    """Simulate a scenario and write the log (``output`` None or ``-``: stdout).

    Parameters
    ----------
    scenario : path or mapping
        A scenario file, or the scenario as a mapping (``docs/scenario-format.md``).
    output : path or None
    shape : path, optional
        Overrides the scenario's ``shape``.
    options : dict, optional
        Simulation options applied to the scenario before validation
        (:func:`tactloc.io.scenario_file.with_options`: ``duration``, ``seed``,
        ``noise_u``, ``radius`` as a list, ...); errors still name the scenario file.

    Returns
    -------
    tactloc.simulate.Simulation
    """
    from tactloc.errors import ScenarioError
    from tactloc.io.log_file import write_log
    from tactloc.io.output import atomic_output
    from tactloc.io.scenario_file import load_scenario, scenario_from_mapping, with_options
    from tactloc.simulate import simulate

    spec = (
        scenario_from_mapping(dict(scenario))
        if isinstance(scenario, dict)
        else load_scenario(scenario)
    )
    if options:
        spec = with_options(spec, options)
    shape_path = str(shape) if shape is not None else spec.shape
    if shape_path is None:
        raise ScenarioError(
            f"{spec.source}: no shape: give `shape:` in the scenario or `shape`",
            parameters=("shape",),
        )
    loaded = load_shape(shape_path)
    profile = cached_profile(loaded.curve, resolution)
    sim = simulate(spec.build(profile.perimeter, loaded.name), profile)
    with atomic_output(output, binary=True) as fh:
        write_log(sim.log, fh, compression=compression)
    return sim


def log_info(
    path: str | Path,
    topics: str | Path | TopicMap | None = None,
    progress: Progress | None = None,
    scan: bool = False,
) -> dict[str, Any]:
    """What ``tactloc info`` reports on a log, as the ``kind: log_info`` document.

    ``topics`` is a topic map for ROS 2 bags and other MCAP files (``docs/ros2.md``);
    ``progress(bytes_read, bytes_total)`` is called while reading. A format-1 log
    with a usable summary is described from it without reading the messages
    (:func:`tactloc.io.log_file.summarize_log`; ``read: "summary"``); ``scan``
    reads every message (and checks the CRCs) instead, as is done, with a note,
    for files without a usable summary (``read: "messages"``).
    """
    from tactloc.io.bags import is_bag
    from tactloc.io.log_file import summarize_log
    from tactloc.io.recording import read_recording
    from tactloc.io.results import log_info_to_json

    fallback = not scan and topics is None and not is_bag(path)
    if fallback:
        doc = summarize_log(path)
        if doc is not None:
            return doc
    doc = log_info_to_json(read_recording(path, topics, progress))
    if fallback:
        doc["notes"].append(
            f"{path}: the file has no usable summary (statistics, chunk and metadata "
            "indexes): every message was read"
        )
    return doc


# --- localization ---


def localize(
    log_path: str | Path,
    shape_path: str | Path | Shape,
    *,
    at: list[float] | None = None,
    method: str = "search",
    resolution: int = DEFAULT_RESOLUTION,
    noise_u: float | None = None,
    noise_angle: float | None = None,
    calibrated: bool | None = None,
    starts: int = defaults.LM_STARTS,
    seed: int | None = 0,
    max_candidates: int | None = MAX_CANDIDATES,
    min_consistent: float = MIN_CONSISTENT,
    progress: Progress | None = None,
    topics: str | Path | TopicMap | None = None,
    profile: Profile | None = None,
    radius_sigma: float | None = None,
    latency_sigma: float | None = None,
    calibration: str | Path | HandCalibration | None = None,
    gain_sigma: float | None = None,
    advise: bool = False,
    separation: float = defaults.SEPARATION,
    advise_fingers: tuple[int, ...] | None = None,
    max_roll: float | None = None,
    disk_gap: float | None = None,
    recording: TactileLog | None = None,
    prior: str | Path | LocalizationReport | None = None,
    max_gap: float = 1.0,
) -> LocalizationReport:
    """Localize the fingers of a log on a shape.

    Parameters
    ----------
    log_path : path
    shape_path : path or Shape
        The shape file, or a shape already loaded (e.g. a mirrored one).
    at : list of float, optional
        Instants (seconds after the first finger timestamp); default: the whole log.
    method : {"search", "marching"}
        The all-segment method that seeds the fit.
    resolution : int
        Grid samples over the perimeter.
    noise_u, noise_angle : float, optional
        1-sigma noise (rad); default: the log's metadata, else
        :data:`tactloc.localize.noise.DEFAULT_NOISE_U`, ``DEFAULT_NOISE_ANGLE``.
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
    radius_sigma : float, optional
        Relative 1-sigma of every finger's effective radius, fitted with the
        locations (``docs/results.md``); default: the log's
        ``finger{i}_radius_sigma``, else :data:`tactloc.defaults.RADIUS_SIGMA`;
        0 takes the radii as stated (the papers' exact model).
    latency_sigma : float, optional
        1-sigma (s) of every finger's contact-stream latency behind its angle
        stream, fitted with the locations (``docs/results.md``); the latency's
        mean is the log's ``finger{i}_contact_latency`` (else 0); default: the
        log's ``finger{i}_contact_latency_sigma``, else 0 when the log states a
        latency, else :data:`tactloc.defaults.LATENCY_SIGMA`; 0 takes the
        streams as in step (after the stated latency).
    calibration : path or HandCalibration, optional
        A hand's calibration (``tactloc calibrate``, ``docs/calibration.md``):
        each finger's radius prior centred on its effective radius and its
        latency prior, in place of the log's; a topic map's ``calibration:``
        applies when this is not given. ``radius_sigma`` and ``latency_sigma``
        still override the widths.
    gain_sigma : float, optional
        Relative 1-sigma of every finger's contact-angle gain (u recorded as
        (1 + g) u), fitted with the locations; default
        :data:`tactloc.defaults.GAIN_SIGMA`; 0 takes u's scale as exact.
    advise : bool
        Also say which roll would tell the candidates apart
        (:func:`next_roll`; the report's ``advice``), and on a
        too-little-information refusal attach it to the error as ``report``
        (an :class:`AdviceReport`).
    separation, advise_fingers, max_roll, disk_gap
        As ``separation``, ``fingers``, ``max_roll`` and ``disk_gap`` of :func:`next_roll`.
    recording : TactileLog, optional
        ``log_path``'s recording, already read (one log localized on many
        shapes is read once).
    prior : path or LocalizationReport, optional
        An earlier localization this log continues (the same fingers rolling on
        from where its log ended, at most ``max_gap`` seconds later): its
        candidates are followed into this log with everything the earlier
        readings said (``docs/online.md``, "Continuing"), no search. Refused
        (:class:`~tactloc.errors.LogError`) when the log does not continue it.
    max_gap : float
        Seconds between the prior's last reading and this log's first.

    Raises
    ------
    LogError, ShapeError
        Bad input.
    InsufficientDataError
        Too many candidates: the fingers did not roll far enough (exit status 1);
        its ``advice`` says how far to roll.
    NoSolutionError
        No location fits (exit status 3).
    """
    from tactloc.errors import InsufficientDataError, LogError
    from tactloc.io.recording import read_recording
    from tactloc.localize.noise import resolve_noise, resolve_priors
    from tactloc.localize.readings import readings_at
    from tactloc.localize.result import Localization
    from tactloc.localize.run import localize_readings

    shape = shape_path if isinstance(shape_path, Shape) else load_shape(shape_path)
    topics, cal = _calibration_of(topics, calibration)
    log = recording if recording is not None else read_recording(log_path, topics, progress)
    setup = log.setup
    if setup.fingers == 1 and setup.object_free:
        raise LogError(
            f"{log.source}: one finger on a free object cannot be localized: the object's "
            "unknown rotation hides the finger's turning; roll two fingers"
        )
    noise = resolve_noise(noise_u, noise_angle, setup.noise_u, setup.noise_angle)
    outline_note = []
    if shape.psi_sigma > 0:  # the outline's own psi error (a fitted shape)
        widened = noise.with_outline(shape.psi_sigma)
        outline_note.append(
            f"the shape's own uncertainty (psi_sigma {shape.psi_sigma:.3g} rad) widens the "
            f"angle noise from {noise.angle:.3g} to {widened.angle:.3g} rad"
        )
        noise = widened
    priors = resolve_priors(radius_sigma, latency_sigma, setup, cal, gain_sigma)
    if profile is None or profile.resolution != resolution:
        profile = cached_profile(shape.curve, resolution)
    if prior is not None:
        return _continued(
            log_path, log, shape, profile, prior, max_gap, at,
            noise_u=noise_u, noise_angle=noise_angle, radius_sigma=radius_sigma,
            latency_sigma=latency_sigma, gain_sigma=gain_sigma, calibration=cal,
            calibrated=calibrated, max_candidates=max_candidates,
        )  # fmt: skip
    readings = readings_at(log.realigned(priors.latency), at)

    def sourced(result: Localization) -> Localization:
        return dataclasses.replace(
            result,
            radius_sigma_source=priors.radius_source,
            latency_source=priors.latency_source if result.latency_sigma else "none",
            gain_source=priors.gain_source if result.gain_sigma else "none",
            notes=(*outline_note, *result.notes),
        )

    def report_of(result: Localization, advice: Advice | None = None) -> LocalizationReport:
        return LocalizationReport(
            log=str(log_path),
            shape=shape.name,
            shape_sha256=shape.sha256,
            perimeter=profile.perimeter,
            result=result,
            notes=(*log.notes, *readings.notes, *result.notes),
            profile=profile,
            log_data=log,
            readings=readings,
            advice=advice,
        )

    def advice_on(result: Localization) -> Advice:
        from tactloc.localize.advice import next_roll as advise_roll

        return advise_roll(
            profile, result, separation=separation, fingers=advise_fingers, max_roll=max_roll,
            disk_gap=disk_gap,
        )  # fmt: skip

    try:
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
            priors=priors.fingers,
        )
    except InsufficientDataError as exc:
        if advise and isinstance(exc.localization, Localization):
            refused = sourced(exc.localization)
            exc.report = AdviceReport(report_of(refused), advice_on(refused), str(exc))
        raise
    result = sourced(result)
    return report_of(result, advice_on(result) if advise else None)


def _continued(
    log_path: str | Path,
    log: TactileLog,
    shape: Shape,
    profile: Profile,
    prior: str | Path | LocalizationReport,
    max_gap: float,
    at: list[float] | None,
    **options: Any,
) -> LocalizationReport:
    """:func:`localize` with a ``prior``: the log replayed through a
    :class:`~tactloc.localize.online.Localizer` continuing it."""
    from tactloc.errors import NoSolutionError, ParameterError
    from tactloc.localize.online import Localizer, samples_of

    if at is not None:
        raise ParameterError(
            "`at` does not go with `prior`: a continuation starts where the prior ended",
            parameters=("at", "prior"),
        )
    earlier, where = _localization_of(prior, None)
    earlier.check_shape(shape.name, shape.sha256, where)
    online = Localizer(
        profile, log.setup, prior=earlier.result, max_gap=max_gap, prior_source=where, **options
    )
    online.update(samples_of(log))
    result = online.finish()
    if online.lost or result is None:
        raise NoSolutionError(f"{log.source}: {online.reason}")
    said = (
        f"continued from {where}: its {len(earlier.result.candidates)} candidate(s) followed "
        f"into this log, no search; {len(result.candidates)} fit both"
    )
    return LocalizationReport(
        log=str(log_path),
        shape=shape.name,
        shape_sha256=shape.sha256,
        perimeter=profile.perimeter,
        result=dataclasses.replace(result, notes=(*result.notes, said)),
        notes=(*log.notes, *online.notes, *result.notes, said),
        profile=profile,
        log_data=log,
        readings=online.readings(),
    )


def _calibration_of(
    topics: str | Path | TopicMap | None, calibration: str | Path | HandCalibration | None
) -> tuple[str | Path | TopicMap | None, HandCalibration | None]:
    """The topic map (loaded, when it names a calibration) and the calibration that applies."""
    from tactloc.io.calibration_file import load_calibration
    from tactloc.localize.calibration import HandCalibration

    if isinstance(calibration, HandCalibration):
        return topics, calibration
    if calibration is not None:
        return topics, load_calibration(calibration)
    if topics is None:
        return None, None
    from tactloc.io.topic_map import TopicMap, load_topic_map

    tmap = topics if isinstance(topics, TopicMap) else load_topic_map(topics)
    if tmap.calibration is None:
        return tmap, None
    return tmap, load_calibration(tmap.calibration)


#: Prior widths of the per-log fits of ``tactloc calibrate``: wide, so that the
#: searches stay complete for a radius 30 % off (3 sigmas) and a lag of 60 ms;
#: their influence is divided out of each log's estimate
#: (:func:`tactloc.localize.calibration.likelihood`).
CALIBRATION_RADIUS_SIGMA = 0.1
CALIBRATION_LATENCY_SIGMA = 0.02


def calibrate(
    logs: list[str],
    shape_path: str | Path,
    *,
    radius_sigma: float = CALIBRATION_RADIUS_SIGMA,
    latency_sigma: float = CALIBRATION_LATENCY_SIGMA,
    resolution: int = DEFAULT_RESOLUTION,
    topics: str | Path | TopicMap | None = None,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> HandCalibration:
    """Calibrate a hand from many logs on a known part: each finger's effective radius
    and contact latency, with sigmas (``docs/calibration.md``).

    Each log is localized with wide priors (``radius_sigma``, ``latency_sigma``);
    a log that is refused or stays ambiguous is skipped (and listed); the
    others' fitted radius errors and latencies, with each log's prior divided
    out, are combined by inverse variance, the sigma scaled by the logs' scatter
    when they disagree (:func:`tactloc.localize.calibration.combine`).

    Raises
    ------
    CalibrationError
        When no log calibrates the hand, or the logs disagree on the fingers.
    """
    from tactloc.batch import expand_logs, localize_many
    from tactloc.errors import CalibrationError
    from tactloc.localize.calibration import (
        Estimate,
        FingerCalibration,
        HandCalibration,
        combine,
    )

    paths = expand_logs(logs)
    shape = load_shape(shape_path)
    used: list[str] = []
    skipped: list[tuple[str, str]] = []
    radius: dict[int, list[Estimate]] = {}
    latency: dict[int, list[Estimate]] = {}
    stated: dict[int, float] = {}
    for item in localize_many(
        paths,
        shape_path,
        jobs=jobs,
        progress=progress,
        resolution=resolution,
        topics=topics,
        radius_sigma=radius_sigma,
        latency_sigma=latency_sigma,
        gain_sigma=0.0,  # the radius in the sensor's units is what a calibration needs
        max_candidates=None,
    ):
        doc = item.doc
        if doc.get("kind") != "localization":
            skipped.append((item.log, str(doc.get("error", "not localized"))))
            continue
        feasible = [c for c in doc["candidates"] if c.get("feasible", True)]
        if len(feasible) != 1 or any("s_start_range" in k for k in feasible[0]["contacts"]):
            skipped.append((item.log, f"ambiguous: {len(feasible)} feasible candidates"))
            continue
        lag_prior = doc.get("latency_prior") or {}
        for k in feasible[0]["contacts"]:
            i, r = int(k["finger"]), float(k["radius"])
            if stated.setdefault(i, r) != r:
                raise CalibrationError(
                    f"{item.log}: finger {i}'s radius is stated as {r:g} m, another log's "
                    f"{stated[i]:g} m; calibrate one hand (one set of fingers) at a time"
                )
            if k.get("radius_fitted") is not None:
                radius.setdefault(i, []).append(
                    Estimate(k["radius_fitted"] / r - 1.0, k["radius_sigma"] / r, 0.0, radius_sigma)
                )
            if k.get("latency") is not None:
                means = lag_prior.get("mean") or [0.0] * (i + 1)
                latency.setdefault(i, []).append(
                    Estimate(k["latency"], k["latency_sigma"], means[i], latency_sigma)
                )
        used.append(item.log)
    fingers = []
    for i in sorted(stated):
        rad = combine(radius.get(i, []))
        if rad is None:
            raise CalibrationError(
                f"no log tells finger {i}'s effective radius ({len(used)} localized, "
                f"{len(skipped)} skipped); roll farther, over varying curvature"
            )
        lat = combine(latency.get(i, []))
        fingers.append(
            FingerCalibration(
                radius=stated[i],
                radius_error=rad[0],
                radius_error_sigma=rad[1],
                latency=lat[0] if lat else None,
                latency_sigma=lat[1] if lat else None,
                logs=rad[3],
                scatter=rad[2],
            )
        )
    if not fingers:
        reasons = "; ".join(f"{a}: {b}" for a, b in skipped[:3])
        raise CalibrationError(
            f"no log could be localized to calibrate the hand ({len(paths)} given): {reasons}"
        )
    return HandCalibration(
        tuple(fingers), shape=shape.name, logs=tuple(used), skipped=tuple(skipped)
    )


# --- grasp ---


def antipodal_report(
    shape_path: str | Path,
    friction: float = defaults.FRICTION,
    resolution: int = DEFAULT_RESOLUTION,
) -> dict[str, Any]:
    """The ``kind: antipodal`` document: every antipodal pair of the shape with its quality."""
    from tactloc.errors import check_positive
    from tactloc.grasp.antipodal import antipodal_pairs

    check_positive("friction", friction)
    from tactloc.io.results import antipodal_to_json

    shape = load_shape(shape_path)
    profile = cached_profile(shape.curve, resolution)
    return antipodal_to_json(
        shape.name, shape.sha256, profile.perimeter, friction, antipodal_pairs(profile, friction)
    )


def _localization_of(
    source: str | Path | LocalizationReport, text: str | None
) -> tuple[LocalizationReport, str]:
    """A localization given as a report, JSON ``text`` or a file, and what names it."""
    if isinstance(source, LocalizationReport):
        return source, source.log
    if text is None:
        from tactloc.errors import ResultError
        from tactloc.io.files import read_text

        text = read_text(source, "localization", ResultError)
    return read_localization(str(source), text), str(source)


def plan_grasp_from(
    source: str | Path | LocalizationReport,
    shape_path: str | Path,
    *,
    text: str | None = None,
    friction: float = defaults.FRICTION,
    max_width: float | None = None,
    max_omega: float = defaults.MAX_OMEGA,
    duration: float | None = None,
    object_omega: float | None = None,
    lead: float = 0.0,
    start_ns: int | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    topics: str | Path | TopicMap | None = None,
    calibration: str | Path | HandCalibration | None = None,
) -> PlanReport:
    """Plan a grasp from a localization (a report, JSON ``text`` or a file) or from a log.

    A log is localized first (with ``calibration``, as in :func:`localize`).
    A log is any MCAP file or ROS 2 bag directory; with ``topics`` (a topic map)
    ROS 2 recordings are read (``docs/ros2.md``).

    The plan takes effect ``lead`` seconds after the localization's last reading,
    or at ``start_ns`` (the log's clock, ns); until then the fingers are taken to
    keep turning at their last angular velocities (the localization's
    ``last_reading``), and the plan starts from the contacts predicted to then
    (:func:`~tactloc.grasp.plan.predict_contacts`).

    Raises
    ------
    ResultError
        When the localization is not one, or was computed on another outline.
    NoSolutionError
        When no force-closure grasp is reachable (exit status 3).
    """
    from tactloc.errors import ResultError
    from tactloc.grasp.plan import plan_grasp, predict_contacts
    from tactloc.io.bags import is_log_path
    from tactloc.kinematics.rolling import PiecewiseLinear

    _check_lead(lead, start_ns)
    shape = load_shape(shape_path)
    if (
        not isinstance(source, LocalizationReport)
        and text is None
        and (is_log_path(source) or topics is not None)
    ):
        report = localize(
            source, shape_path, resolution=resolution, topics=topics, calibration=calibration
        )
        where = str(source)
    else:
        report, where = _localization_of(source, text)
    loc = report.result
    best = report.grasp_start(shape.name, shape.sha256, where)
    contacts = sorted(best.contacts, key=lambda k: k.finger)
    omega_b = object_omega
    if omega_b is None:
        omega_b = (best.object_angular_velocity or 0.0) if loc.object_free else 0.0
    if report.profile is not None and report.profile.resolution == resolution:
        profile = report.profile
    else:
        profile = cached_profile(shape.curve, resolution)
    radii = _effective_radii(contacts)
    here = (contacts[0].s_end, contacts[1].s_end)
    last = loc.t_ref_ns + round(loc.t_end * 1e9)
    at = _start_instant(last, lead, start_ns)
    jacobian = None
    if at > last:
        if loc.last is None:
            raise ResultError(
                f"{where}: the localization lacks its `last_reading` (written by an earlier "
                "tactloc), which a plan that starts later (`lead`) rolls on from; localize again",
                parameters=("lead",),
            )
        rates = tuple(PiecewiseLinear.constant(w) for w in loc.last.angle_rate)
        here, jacobian = predict_contacts(
            profile, (rates[0], rates[1]), here, radii, omega_b, 0.0, (at - last) / 1e9
        )
    plan = plan_grasp(
        profile,
        here,
        radii,
        omega_b,
        friction=friction,
        max_width=max_width,
        max_omega=max_omega,
        duration=duration,
    )
    return PlanReport(
        shape=shape.name,
        shape_sha256=shape.sha256,
        perimeter=profile.perimeter,
        plan=plan,
        t_ref_ns=loc.t_ref_ns,
        t_start=(at - loc.t_ref_ns) / 1e9,
        ambiguous=loc.ambiguous,
        resolution=resolution,
        profile=profile,
        start_covariance=_start_covariance(best, jacobian),
        start_localization=_planned_from(report, best),
    )


def _planned_from(report: LocalizationReport, best: Candidate) -> LocalizationReport:
    """The localization planned from, with the planned-from candidate alone (the rest are
    not where the plan assumes the contacts are)."""
    return dataclasses.replace(
        report,
        result=dataclasses.replace(report.result, candidates=(best,)),
        profile=None,
        log_data=None,
        readings=None,
        advice=None,
    )


def replan(
    log_path: str | Path,
    plan_source: str | Path | PlanReport,
    shape_path: str | Path,
    *,
    text: str | None = None,
    max_gap: float = 1.0,
    lead: float = 0.0,
    start_ns: int | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    **options: Any,
) -> PlanReport:
    """A new plan from where a partly executed plan has brought the contacts
    (``tactloc plan-grasp --replan``, ``docs/grasp.md``).

    ``log_path`` is the log of the execution so far (the fingers driven by the
    plan's controls, on from where its localization ended): it is localized with
    the plan's start as the prior (:func:`localize` with ``prior``), the object's
    angular velocity measured anew over its last second, and the same targets
    planned for in the time that remains. When they cannot be reached in it, the
    plan takes as long as ``max_omega`` allows (a note says so); when they cannot
    be reached at all (the object's rotation moved them out of reach), new
    targets are chosen.

    The new plan takes effect ``lead`` seconds after the log's last reading (the
    time it takes to plan and send it), or at ``start_ns`` (the log's clock,
    nanoseconds); until then the fingers keep following the executed plan, and
    the contacts it starts from are predicted to that instant along its controls
    (:func:`~tactloc.grasp.plan.predict_contacts`). A finger that keeps rolling
    at 20 mm/s moves 0.2 mm in 10 ms: a plan that starts from where the contacts
    *were* starts that far off.

    Raises
    ------
    ResultError
        The plan lacks its start localization (written by an earlier tactloc).
    LogError
        The log does not continue the plan's start (as for ``prior``).
    NoSolutionError
        Nothing of the plan's start fits the log, or no grasp is reachable.
    """
    import numpy as np

    from tactloc.errors import NoSolutionError, ResultError, TactlocError
    from tactloc.grasp.plan import plan_grasp, predict_contacts
    from tactloc.io.results import read_plan

    shape = load_shape(shape_path)
    if isinstance(plan_source, PlanReport):
        plan_report, where = plan_source, "the plan"
    else:
        from tactloc.io.files import read_text

        where = str(plan_source)
        body = text if text is not None else read_text(plan_source, "plan", ResultError)
        plan_report = read_plan(where, body)
    if plan_report.shape_sha256 != shape.sha256:
        raise ResultError(
            f"{where}: the plan was made on outline {plan_report.shape!r} (sha256 "
            f"{plan_report.shape_sha256[:12]}...), not on {shape.name!r}; replan with its shape"
        )
    start = plan_report.start_localization
    if start is None:
        raise ResultError(
            f"{where}: the plan lacks its `start_localization` (written by an earlier "
            "tactloc): plan again from a localization, then replan"
        )
    _check_lead(lead, start_ns)
    profile = cached_profile(shape.curve, resolution)
    now = localize(
        log_path, shape, prior=start, max_gap=max_gap, profile=profile, resolution=resolution,
        **options,
    )  # fmt: skip
    best = now.grasp_start(shape.name, shape.sha256, str(log_path))
    contacts = sorted(best.contacts, key=lambda k: k.finger)
    old = plan_report.plan
    began = plan_report.t_ref_ns + round(plan_report.t_start * 1e9)
    last = now.result.t_ref_ns + round(now.result.t_end * 1e9)
    at = _start_instant(last, lead, start_ns)
    remaining = old.duration - (at - began) / 1e9
    omega_b = best.object_angular_velocity if now.result.object_free else 0.0
    here = (contacts[0].s_end, contacts[1].s_end)
    radii = _effective_radii(contacts)
    jacobian = np.eye(2)
    if at > last:
        here, jacobian = predict_contacts(
            profile, old.commands, here, radii, omega_b, (last - began) / 1e9, (at - began) / 1e9
        )
    goal = (old.targets[0].s, old.targets[1].s)
    notes: list[str] = []
    mu, top = old.friction, old.max_omega
    try:
        if remaining <= 0:
            raise TactlocError("no time left")
        plan = plan_grasp(
            profile, here, radii, omega_b, friction=mu, max_omega=top, duration=remaining,
            targets=goal,
        )  # fmt: skip
    except NoSolutionError:
        notes.append(
            f"the targets ({goal[0]:.4g}, {goal[1]:.4g}) m are out of reach from ({here[0]:.4g}, "
            f"{here[1]:.4g}) m: planned to new ones"
        )
        plan = plan_grasp(profile, here, radii, omega_b, friction=mu, max_omega=top)
    except TactlocError:
        plan = plan_grasp(profile, here, radii, omega_b, friction=mu, max_omega=top, targets=goal)
        notes.append(
            f"the targets cannot be reached in the {max(remaining, 0.0):.3g} s that remain at "
            f"the plan's fastest finger turn ({old.max_omega:g} rad/s): planned in "
            f"{plan.duration:.3g} s"
        )
    return PlanReport(
        shape=shape.name,
        shape_sha256=shape.sha256,
        perimeter=profile.perimeter,
        plan=plan,
        t_ref_ns=now.result.t_ref_ns,
        t_start=(at - now.result.t_ref_ns) / 1e9,
        ambiguous=now.result.ambiguous,
        resolution=resolution,
        profile=profile,
        start_covariance=_start_covariance(best, jacobian),
        start_localization=_planned_from(now, best),
        notes=tuple(notes),
    )


def _check_lead(lead: float, start_ns: int | None) -> None:
    """``lead`` and ``start_ns`` of a plan: at most one, and a lead finite and >= 0."""
    import math

    from tactloc.errors import ParameterError

    if start_ns is not None and lead:
        raise ParameterError(
            f"`lead` = {lead:g} s and `start_ns` = {start_ns} both say when the plan "
            "starts: give one"
        )
    if not (math.isfinite(lead) and lead >= 0.0):
        raise ParameterError(
            f"`lead` = {lead!r} s must be a finite number >= 0 (the seconds from the log's last "
            "reading to when the plan takes effect)",
            parameters=("lead",),
        )


def _start_instant(last: int, lead: float, start_ns: int | None) -> int:
    """When a plan takes effect (ns, the log's clock): ``start_ns``, else ``lead`` seconds
    after the log's last reading ``last``; never before it."""
    from tactloc.errors import ParameterError

    at = last + round(lead * 1e9) if start_ns is None else int(start_ns)
    if at < last:
        raise ParameterError(
            f"`start_ns` = {at} is {(last - at) / 1e9:.6g} s before the log's last reading "
            f"({last}): a plan starts from what the log has seen, at or after it"
        )
    return at


def _effective_radii(contacts: Sequence[Contact]) -> tuple[float, float]:
    """The radii a plan rolls with: each finger's effective radius where the localization
    fitted one (a compliant fingertip rolls on it, not on the stated one), else the stated."""
    r = [k.radius_fitted if k.radius_fitted is not None else k.radius for k in contacts]
    return (float(r[0]), float(r[1]))


def _start_covariance(
    best: Candidate, jacobian: NDArray[np.float64] | None = None
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The covariance of the two fingers' current contacts (s0, s1), from the candidate's
    fitted parameters (else its 2x2 ``covariance``); with ``jacobian`` (d s_new / d s, 2x2)
    carried to contacts predicted from them, J C J^T."""
    f = best.fitted
    i, j = (f.index("s0"), f.index("s1")) if f is not None else (None, None)
    cov: tuple[tuple[float, float], tuple[float, float]] | None = best.covariance
    if f is not None and i is not None and j is not None:
        c = f.covariance
        cov = ((c[i][i], c[i][j]), (c[j][i], c[j][j]))
    if cov is None or jacobian is None:
        return cov
    import numpy as np

    m = jacobian @ np.array(cov) @ jacobian.T
    return ((float(m[0, 0]), float(m[0, 1])), (float(m[1, 0]), float(m[1, 1])))


# --- active touch ---


def next_roll(
    source: str | Path | LocalizationReport,
    shape_path: str | Path,
    *,
    text: str | None = None,
    separation: float = defaults.SEPARATION,
    fingers: tuple[int, ...] | None = None,
    max_roll: float | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    disk_gap: float | None = None,
) -> AdviceReport:
    """Which further roll tells the candidates of a localization apart (``tactloc next-roll``).

    ``source`` is a localization (a report, JSON ``text``, or a file);
    ``docs/active-touch.md`` explains the computation
    (:func:`tactloc.localize.advice.next_roll`).

    Parameters
    ----------
    separation : float
        Margin in sigma beyond the acceptance limit every pair must reach.
    fingers : tuple of int, optional
        The fingers that may roll (default: all).
    max_roll : float, optional
        Longest roll per finger considered, metres (default: the perimeter).
    disk_gap : float, optional
        Two fingers: the disk centres' distance now (m, from the hand's
        kinematics): the rolls are kept from making the disks meet only for
        the candidates it allows (``docs/active-touch.md``).

    Raises
    ------
    ResultError
        When the localization is not one, or was computed on another outline.
    ParameterError
        A separation, finger or length out of range.
    """
    from tactloc.localize.advice import next_roll as advise_roll

    shape = load_shape(shape_path)
    report, where = _localization_of(source, text)
    report.check_shape(shape.name, shape.sha256, where)
    if report.profile is not None and report.profile.resolution == resolution:
        profile = report.profile
    else:
        profile = cached_profile(shape.curve, resolution)
    advice = advise_roll(
        profile, report.result, separation=separation, fingers=fingers, max_roll=max_roll,
        disk_gap=disk_gap,
    )  # fmt: skip
    return AdviceReport(report, advice)


# --- online ---


#: ``follow`` reports the candidates again when a sigma_s has shrunk to this
#: fraction of what it was at the last report (the issue's "halves").
FOLLOW_SIGMA_FRACTION = 0.5


def follow(
    lines: Iterable[str] | str | Path,
    shape_path: str | Path | Shape,
    *,
    setup: str | Path | LogSetup | None = None,
    source: str = "<stdin>",
    resolution: int = DEFAULT_RESOLUTION,
    calibration: str | Path | HandCalibration | None = None,
    topics: str | Path | TopicMap | None = None,
    idle_timeout: float = 10.0,
    background: bool = False,
    prior: str | Path | LocalizationReport | None = None,
    **options: Any,
) -> Iterator[FollowUpdate]:
    """Localize readings as they arrive (``tactloc localize --follow``, ``docs/online.md``).

    ``lines`` are JSON Lines (:mod:`tactloc.io.stream`): the setup first (unless
    ``setup`` gives it, as a file or a :class:`~tactloc.series.LogSetup`), then
    one sample a line. Or ``lines`` is the path of an MCAP file a logger is still
    writing (format 1, or any recording with ``topics``): its new complete
    chunks are read as they appear, until its end or ``idle_timeout`` seconds
    without growth; or of a ROS 2 bag directory being recorded (with
    ``topics``): its split files one after the other, until ``metadata.yaml``
    says the recording stopped (:mod:`tactloc.io.follow`). Yields an update
    every time the candidate set changes (their number or order, the state, or
    a candidate's sigma_s falling to :data:`FOLLOW_SIGMA_FRACTION` of what it
    was at the last update), and a final one at the end of the input
    (``final``: the localization of the whole input, as :func:`localize` gives
    it on the same readings).

    Parameters
    ----------
    prior : path or LocalizationReport, optional
        An earlier localization the input continues (as for :func:`localize`).
    options
        Those of :class:`~tactloc.localize.online.Localizer` (``noise_u``,
        ``radius_sigma``, ``max_candidates``, ``max_gap``, ...).

    Raises
    ------
    LogError
        A line that is not a setup or a sample (the message names the line), or a
        recording that is not one.
    ParameterError
        ``setup`` given for a recording (its metadata or topic map states it).
    """
    from tactloc.errors import ParameterError
    from tactloc.localize.online import Localizer

    shape = shape_path if isinstance(shape_path, Shape) else load_shape(shape_path)
    tmap, cal = _calibration_of(topics, calibration)
    batches: Iterator[list[Any]]
    if isinstance(lines, str | Path):
        from tactloc.io.follow import follow_recording
        from tactloc.io.topic_map import TopicMap

        if setup is not None:
            raise ParameterError(
                "`setup` goes with JSON Lines: a recording's metadata (or its topic map) "
                "states the setup",
                parameters=("setup",),
            )
        recording = follow_recording(
            lines, tmap if isinstance(tmap, TopicMap) else None, idle_timeout
        )
        known = recording.setup
        source = recording.source
        batches = recording.batches()
        notes: list[str] = recording.notes
    else:
        from tactloc.io.stream import SampleLines, read_setup_file

        given = read_setup_file(setup) if isinstance(setup, str | Path) else setup
        samples = SampleLines(lines, source, given)
        known = samples.read_setup()
        batches = ([s] for s in samples)
        notes = []
    profile = cached_profile(shape.curve, resolution)
    if prior is not None:
        earlier, where = _localization_of(prior, None)
        earlier.check_shape(shape.name, shape.sha256, where)
        options.update(prior=earlier.result, prior_source=where)
    online = Localizer(profile, known, calibration=cal, background=background, **options)

    def update(final: bool = False) -> FollowUpdate:
        loc = online.localization
        if loc is None:
            loc = _nothing_yet(online)
        elif online.state == "lost":
            loc = dataclasses.replace(loc, candidates=())
        report = LocalizationReport(
            log=source,
            shape=shape.name,
            shape_sha256=shape.sha256,
            perimeter=profile.perimeter,
            result=loc,
            notes=(*notes, *online.notes, *loc.notes),
            profile=profile,
        )
        return FollowUpdate(report, online.state, online.t, final, online.reason, online.lost_at)

    last = online.digest()
    for batch in batches:
        online.update(batch)
        now = online.digest()
        if _changed(last, now):
            last = now
            yield update()
    online.finish()
    yield update(final=True)


def _changed(
    before: tuple[str, tuple[int, ...], tuple[float, ...]],
    now: tuple[str, tuple[int, ...], tuple[float, ...]],
) -> bool:
    """Whether the candidate set changed enough to report (:func:`follow`)."""
    if before[0] != now[0] or before[1] != now[1]:
        return True
    pairs = zip(before[2], now[2], strict=False)
    return any(b > 0 and n <= FOLLOW_SIGMA_FRACTION * b for b, n in pairs)


def _nothing_yet(online: Any) -> Localization:
    """The localization of no candidates yet (``insufficient`` before the first search)."""
    from tactloc.localize.result import Localization

    return Localization(
        fingers=online.setup.fingers,
        object_free=online.setup.object_free,
        t_ref_ns=online.t_ref_ns or 0,
        t_start=0.0,
        t_end=0.0,
        readings=0,
        method=online.method,
        noise=online.noise,
        candidates=(),
    )
