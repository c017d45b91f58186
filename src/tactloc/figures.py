"""``tactloc plot``'s facade: what to draw, loaded and localized; :mod:`tactloc.plot` draws it.

It stands on :mod:`tactloc.api` (a log given to draw is localized first).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tactloc.api import localize
from tactloc.geometry.features import features
from tactloc.io.profile_cache import cached_profile
from tactloc.io.shape_file import load_shape
from tactloc.reports import AdvisedRolls, LocalizationReport, PlanReport

__all__ = ["plot"]


def plot(
    source: str | Path,
    output: str | Path,
    *,
    results: list[str] | None = None,
    shape: str | Path | None = None,
    at: list[float] | None = None,
    topics: Any = None,
) -> None:
    """Draw a shape with results (or logs, localized first), or a log's recording.

    ``source`` is a shape file (drawn with ``results``: localization or plan
    JSON files, or logs) or a log: without ``shape`` its recording is drawn
    (u and angle over time, instants ``at`` marked); with ``shape`` it is
    localized on that shape and drawn there. ``topics`` (a topic map) reads ROS 2
    bags and other MCAP recordings (``docs/ros2.md``).
    """
    from tactloc.errors import ResultError
    from tactloc.io.bags import is_log_path
    from tactloc.io.files import read_text
    from tactloc.io.results import (
        advised_rolls,
        json_document,
        localization_from_json,
        plan_from_json,
    )

    if is_log_path(source):
        if shape is None:  # the recording itself
            from tactloc.io.recording import read_recording
            from tactloc.localize.readings import readings_at
            from tactloc.plot import plot_log

            log = read_recording(source, topics)
            plot_log(log, readings_at(log, at).t, output)
            return
        # a log on a shape: localize it and draw its candidates on the outline
        source, results = shape, [str(source), *(results or [])]
    elif shape is not None:
        raise ResultError(
            f"{source}: `shape` goes with a log; for a shape give it as the first argument",
            parameters=("shape",),
        )
    from tactloc.plot import plot_results

    loaded = load_shape(source)
    profile = cached_profile(loaded.curve)
    drawn: list[LocalizationReport | PlanReport | AdvisedRolls] = []
    for path in results or []:
        if is_log_path(path):  # a log: localize it on this shape
            drawn.append(localize(path, source, at=at, topics=topics, profile=profile))
            continue
        doc = json_document(read_text(path, "result", ResultError), path)
        kind = doc.get("kind") if isinstance(doc, dict) else None
        item: LocalizationReport | PlanReport
        if kind == "grasp_plan":
            item = plan_from_json(doc, str(path))
        elif kind in ("localization", "next_roll"):
            if kind == "localization":
                item = localization_from_json(doc, str(path))
            sha = doc.get("shape_sha256")
            if sha != loaded.sha256:
                raise ResultError(
                    f"{path}: computed on outline {doc.get('shape')!r}, not on {loaded.name!r}"
                )
            if kind == "localization":
                drawn.append(item)
            if kind == "next_roll" or "advice" in doc:
                drawn.append(advised_rolls(doc, str(path)))
            continue
        else:
            raise ResultError(
                f"{path}: cannot plot a result of kind {kind!r} (localization, next_roll, "
                "grasp_plan)"
            )
        if item.shape_sha256 != loaded.sha256:
            raise ResultError(f"{path}: computed on outline {item.shape!r}, not on {loaded.name!r}")
        drawn.append(item)
    plot_results(profile, features(profile), loaded.name, drawn, output)
