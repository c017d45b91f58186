"""Which known part is in the hand: one log localized against several shapes.

:func:`recognize` localizes the log on every shape of a library (each profile
computed once), all with one noise model and the same calibration priors, and
ranks the shapes that fit by a score comparable across them,

    score = chi2_best + k ln N

(the best candidate's chi2, which holds its priors' terms; k its fitted
parameters; N the readings: the Bayesian information criterion, so that a
shape is not preferred for fitting more parameters). A shape is
``recognized`` only when it is the one shape that fits and every other is
rejected by the localization's own acceptance test; otherwise the shapes that
fit are listed, best first. Shapes are compared by their curvature
(:mod:`tactloc.geometry.similarity`): duplicates (the same ``sha256``) count
once, congruent copies (one outline drawn twice, from other start points) can
never be told apart, and scaled copies only with a narrow radius prior (a part
scaled by 1 + a gives the readings of radii r / (1 + a)): the result says so.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tactloc import defaults
from tactloc.errors import InsufficientDataError, NoSolutionError, ShapeError, TactlocError
from tactloc.geometry.curves import MirroredCurve
from tactloc.geometry.profile import DEFAULT_RESOLUTION, Profile
from tactloc.geometry.similarity import Similarity, similarity
from tactloc.io.profile_cache import cached_profile
from tactloc.io.shape_file import Shape, load_shape
from tactloc.reports import LocalizationReport, Recognition, ShapeFit

__all__ = ["Recognition", "ShapeFit", "expand_shapes", "recognize"]


def expand_shapes(paths: Sequence[str | Path]) -> list[str]:
    """Shape files named by ``paths``; a directory stands for its ``*.yaml`` files (sorted).

    Raises
    ------
    ShapeError
        When a path does not exist or a directory holds no shape file.
    """
    out: list[str] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(str(f) for f in p.iterdir() if f.suffix in (".yaml", ".yml"))
            if not found:
                raise ShapeError(f"{p}: the directory holds no shape file (*.yaml)")
            out += found
        elif p.exists():
            out.append(str(p))
        else:
            raise ShapeError(f"{p}: no such shape file or directory")
    return out


def _parameters(report: LocalizationReport) -> int:
    """Fitted parameters of the best candidate: per finger its contact and each fitted
    calibration, and the offset."""
    c = report.result.candidates[0]
    k = 1
    for contact in c.contacts:
        k += 1 + sum(
            x is not None for x in (contact.radius_fitted, contact.latency, contact.u_gain)
        )
    return k


def _score(report: LocalizationReport) -> float:
    feasible = [c for c in report.result.candidates if c.feasible] or list(report.result.candidates)
    n = max(report.result.readings, 1)
    return float(feasible[0].chi2) + _parameters(report) * math.log(n)


def recognize(
    log_path: str | Path,
    shape_paths: Sequence[str | Path],
    *,
    allow_flipped: bool = False,
    resolution: int = DEFAULT_RESOLUTION,
    noise_u: float | None = None,
    noise_angle: float | None = None,
    advise: bool = True,
    separation: float = defaults.SEPARATION,
    max_roll: float | None = None,
    profiles: dict[tuple[str, int], Profile] | None = None,
    **options: Any,
) -> Recognition:
    """Localize ``log_path`` on every shape and say which part it is.

    Parameters
    ----------
    log_path : path
        A log (or with ``topics`` any MCAP recording or ROS 2 bag).
    shape_paths : list of path
        Shape files (directories: see :func:`expand_shapes`).
    allow_flipped : bool
        Also try each shape mirrored (a part placed upside down), reported as
        ``flipped``; a shape that is its own mirror image is tried once.
    resolution, noise_u, noise_angle, **options
        As in :func:`tactloc.api.localize` (one noise model for all shapes:
        when the log states none, the smallest estimate among the shapes that
        fit is used for every shape).
    advise, separation, max_roll
        When several shapes fit: the roll after which only one can
        (:func:`tactloc.localize.advice.next_roll_among`), as ``advice``.
    profiles : dict, optional
        A cache of profiles by (sha256, resolution), filled and reused (a
        batch computes each shape's profile once, not once per log).

    Returns
    -------
    Recognition
    """
    from tactloc.api import localize
    from tactloc.io.recording import read_recording

    files = expand_shapes(list(shape_paths))
    cache: dict[tuple[str, int], Profile] = {} if profiles is None else profiles

    def profile_of(shape: Shape) -> Profile:
        key = (shape.sha256, resolution)
        if key not in cache:
            cache[key] = cached_profile(shape.curve, resolution)
        return cache[key]

    shapes: list[tuple[Shape, bool]] = []
    errors: list[ShapeFit] = []
    seen: dict[str, str] = {}
    duplicates: list[tuple[str, str]] = []
    for path in files:
        try:
            shape = load_shape(path)
        except TactlocError as exc:
            errors.append(
                ShapeFit(
                    Path(path).stem,
                    path,
                    "",
                    False,
                    "error",
                    reason=str(exc),
                    exit_status=exc.exit_status,
                )
            )
            continue
        if shape.sha256 in seen:
            duplicates.append((shape.name, seen[shape.sha256]))
            continue
        seen[shape.sha256] = shape.name
        shapes.append((shape, False))
    notes: list[str] = []
    if allow_flipped:
        for shape, _ in list(shapes):
            mirror = Shape(
                f"{shape.name} (flipped)",
                shape.description,
                MirroredCurve(shape.curve),
                shape.source,
            )
            same = similarity(profile_of(shape), profile_of(mirror))
            if same is not None and same.congruent:
                notes.append(f"{shape.name} is its own mirror image: tried once")
                continue
            shapes.append((mirror, True))
    similar = _similar(shapes, profile_of)
    recording = read_recording(log_path, options.get("topics"))  # once for every shape
    for a, b, sim in similar:
        if sim.congruent:
            notes.append(
                f"{a} and {b} are one outline (congruent; from another start point): no reading "
                "tells them apart"
            )
        else:
            notes.append(
                f"{b} is {a} scaled by {sim.scale:.6g}: a scaled part gives the readings of "
                "radii scaled the other way, so with the radius fitted the two are told apart "
                "only when the scale lies far beyond the radius prior (`radius_sigma`)"
            )

    def run(shape: Shape, flipped: bool, nu: float | None, na: float | None) -> ShapeFit:
        base = ShapeFit(shape.name, shape.source, shape.sha256, flipped, "fits")
        try:
            rep = localize(
                log_path,
                shape,
                resolution=resolution,
                profile=profile_of(shape),
                recording=recording,
                noise_u=nu,
                noise_angle=na,
                **options,
            )
        except (InsufficientDataError, NoSolutionError) as exc:
            status = "refused" if isinstance(exc, InsufficientDataError) else "rejected"
            return dataclasses.replace(
                base,
                status=status,
                reason=str(exc),
                exit_status=exc.exit_status,
                parameters=exc.parameters,
            )
        return dataclasses.replace(base, report=rep, score=_score(rep))

    fits = [run(s, f, noise_u, noise_angle) for s, f in shapes]
    estimated = [
        f.report.result.noise
        for f in fits
        if f.report is not None and f.report.result.noise.source == "estimated"
    ]
    if estimated and noise_u is None and noise_angle is None:
        common = min(estimated, key=lambda n: n.u)
        fits = [run(s, f, common.u, common.angle) for s, f in shapes]
        notes.append(
            f"the log states no noise: every shape localized with the smallest estimate among "
            f"those that fit (u {common.u:.3g}, angle {common.angle:.3g} rad), so that their "
            "chi2 compare"
        )
    fits = _without_needless_slips(fits)
    order = {"fits": 0, "refused": 1, "rejected": 2, "error": 3}
    ranked = sorted(
        [*fits, *errors],
        key=lambda f: (order[f.status], f.score if f.score is not None else math.inf),
    )
    fitting = [f for f in ranked if f.status == "fits"]
    open_ = [f for f in ranked if f.status in ("fits", "refused")]
    recognized = fitting[0] if len(fitting) == 1 and len(open_) == 1 else None
    advice = None
    if advise and recognized is None and len(fitting) > 1:
        from tactloc.localize.advice import next_roll_among

        advice = next_roll_among(
            [(f.report.profile, f.report.result) for f in fitting if f.report and f.report.profile],
            separation=separation,
            max_roll=max_roll,
            between_outlines=True,
        )
    if errors:
        notes.append(f"{len(errors)} shape file(s) could not be read and were left out")
    return Recognition(
        log=str(log_path),
        shapes=tuple(ranked),
        recognized=recognized,
        duplicates=tuple(duplicates),
        similar=tuple((a, b, s.scale) for a, b, s in similar),
        notes=tuple(notes),
        advice=advice,
    )


def _without_needless_slips(fits: list[ShapeFit]) -> list[ShapeFit]:
    """``fits`` with every shape that fits only a prefix of the readings (its localization
    took a finger to have slipped after it) rejected when another shape fits them all:
    a slip is one more hypothesis, which the log does not need.

    A short prefix of one part's log can fit a stretch of another part (the readings of
    a few centimetres of roll are locally alike); the localization on that one shape
    alone can only explain the rest by a slip, and says so. Against a library, the
    shape that explains every reading is the answer."""
    whole = [f for f in fits if f.report is not None and f.report.result.consistent_until is None]
    if not whole:
        return fits
    best = min(whole, key=lambda f: f.score if f.score is not None else math.inf)
    out = []
    for f in fits:
        until = f.report.result.consistent_until if f.report is not None else None
        if until is None:
            out.append(f)
            continue
        out.append(
            dataclasses.replace(
                f,
                status="rejected",
                report=None,
                score=None,
                reason=(
                    f"only the readings up to t = {until:.6g} s fit (a finger would have "
                    f"slipped after them), while {best.name} fits all of them: no slip is "
                    "needed to explain the log"
                ),
                exit_status=NoSolutionError.exit_status,
            )
        )
    return out


def _similar(
    shapes: list[tuple[Shape, bool]], profile_of: Callable[[Shape], Profile]
) -> list[tuple[str, str, Similarity]]:
    """Pairs of the shapes that are scaled or congruent copies of each other."""
    out = []
    for i, (a, _) in enumerate(shapes):  # a library of dozens at most
        for b, _ in shapes[i + 1 :]:
            sim = similarity(profile_of(a), profile_of(b))
            if sim is not None:
                out.append((a.name, b.name, sim))
    return out
