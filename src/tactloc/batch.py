"""Localizing many logs: expanding folders, parallel workers sharing one profile, one result each.

:func:`expand_logs` turns paths into logs (a directory holding
``metadata.yaml`` is one ROS 2 bag; another directory contributes the
``*.mcap`` files and bags beneath it, sorted). :func:`localize_many` localizes
them in input order, in ``jobs`` worker processes; the shape's profile is
computed once in the parent and inherited by the workers (``fork``), or, where
processes cannot fork, computed once per worker. A log that fails yields an
error document instead of stopping the run.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactloc.errors import (
    EXIT_BAD_INPUT,
    EXIT_NO_SOLUTION,
    EXIT_OK,
    InsufficientDataError,
    LogError,
    TactlocError,
)
from tactloc.io.bags import is_bag
from tactloc.reports import AdviceReport

__all__ = [
    "BatchItem",
    "default_jobs",
    "expand_logs",
    "localize_many",
    "recognition_status",
    "recognize_many",
]


@dataclass(frozen=True)
class BatchItem:
    """The outcome for one log: a result document, or an error document.

    Attributes
    ----------
    log : str
    doc : dict
        ``kind: localization``, ``kind: error`` with ``error`` and ``exit_status``, or (with
        ``advise``, on a too-little-information refusal) ``kind: next_roll``.
    exit_status : int
        0 for a result, else the error's exit status.
    notes : tuple of str
        Warnings (also in a result's ``notes``).
    parameters : tuple of str
        The parameters an error's message names (:attr:`TactlocError.parameters`).
    """

    log: str
    doc: dict[str, Any]
    exit_status: int
    notes: tuple[str, ...] = ()
    parameters: tuple[str, ...] = ()


def default_jobs() -> int:
    """The number of CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def expand_logs(paths: Sequence[str | Path]) -> list[str]:
    """The logs named by ``paths``, in order; directories are searched (sorted, recursively).

    Raises
    ------
    LogError
        When a path does not exist, or a directory holds no log.
    """
    out: list[str] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise LogError(f"{p}: no such log file or directory")
        if not p.is_dir() or is_bag(p):
            out.append(str(p))
            continue
        found: list[str] = []
        for root, dirs, files in os.walk(p):
            here = Path(root)
            bags = sorted(d for d in dirs if is_bag(here / d))
            found += [str(here / d) for d in bags]
            dirs[:] = sorted(d for d in dirs if d not in bags and not d.startswith("."))
            found += [str(here / f) for f in sorted(files) if f.endswith(".mcap")]
        if not found:
            raise LogError(f"{p}: the directory holds no .mcap log and no ROS 2 bag")
        out += sorted(found)
    return out


# --- workers ----------------------------------------------------------------------------

#: what each worker localizes with: (shape path, options, profile or None)
_STATE: dict[str, Any] = {}


def _init(shape_path: str, options: dict[str, Any], profile: Any) -> None:
    _STATE.update(shape_path=shape_path, options=options, profile=profile)


def _one(log: str) -> BatchItem:
    from tactloc.api import localize
    from tactloc.io.profile_cache import cached_profile
    from tactloc.io.results import localization_to_json
    from tactloc.io.shape_file import load_shape

    opts = _STATE["options"]
    try:
        if _STATE.get("profile") is None:
            shape = load_shape(_STATE["shape_path"])
            _STATE["profile"] = cached_profile(shape.curve, opts["resolution"])
        report = localize(log, _STATE["shape_path"], profile=_STATE["profile"], **opts)
        doc = {**localization_to_json(report), "log": log}
        return BatchItem(log, doc, EXIT_OK, tuple(report.notes))
    except InsufficientDataError as exc:
        if not isinstance(exc.report, AdviceReport):
            return _error(log, str(exc), exc.exit_status, exc.parameters)
        from tactloc.io.results import advice_to_json

        # with `advise`, the advice (kind next_roll, its `refusal` the message) stands for the log
        item = _error(log, str(exc), exc.exit_status, exc.parameters)
        return dataclasses.replace(item, doc={**advice_to_json(exc.report), "log": log})
    except TactlocError as exc:
        return _error(log, str(exc), exc.exit_status, exc.parameters)
    except MemoryError:
        return _error(
            log, "out of memory (try a smaller `resolution`)", EXIT_BAD_INPUT, ("resolution",)
        )


def _error(log: str, message: str, status: int, parameters: tuple[str, ...] = ()) -> BatchItem:
    doc = {"kind": "error", "log": log, "error": message, "exit_status": status}
    return BatchItem(log, doc, status, parameters=parameters)


def localize_many(
    logs: Sequence[str],
    shape_path: str | Path,
    *,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    **options: Any,
) -> Iterator[BatchItem]:
    """Localize every log on one shape; yields one :class:`BatchItem` per log, in order.

    Parameters
    ----------
    logs : sequence of str
        Paths (see :func:`expand_logs`).
    shape_path : path
    jobs : int, optional
        Worker processes (default :func:`default_jobs`; 1 runs in this process).
    progress : callable, optional
        ``progress(done, total)`` after each log.
    **options
        Keyword arguments of :func:`tactloc.api.localize` (``resolution``,
        ``method``, ``topics``, ...).

    Raises
    ------
    ShapeError
        When the shape itself is invalid (before any log is read).
    """
    from tactloc.io.profile_cache import cached_profile
    from tactloc.io.shape_file import load_shape

    options = _loaded(options)
    shape = load_shape(shape_path)
    profile = cached_profile(shape.curve, options["resolution"])
    n = len(logs)
    jobs = _job_count(jobs, n)
    if jobs == 1:
        _init(str(shape_path), options, profile)
        yield from _in_order(map(_one, logs), n, progress)
        return
    if "fork" in multiprocessing.get_all_start_methods():
        # set before the workers start: each inherits the profile, computed once, not pickled
        _init(str(shape_path), options, profile)
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork"))
    else:  # pragma: no cover - Windows, macOS: each worker computes the profile once
        pool = ProcessPoolExecutor(
            max_workers=jobs,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init,
            initargs=(str(shape_path), options, None),
        )
    with pool:
        yield from _in_order(pool.map(_one, logs), n, progress)


def _recognize_one(log: str) -> BatchItem:
    from tactloc.io.results import recognition_to_json
    from tactloc.recognition import recognize

    opts = _STATE["options"]
    try:
        rec = recognize(
            log,
            _STATE["shapes"],
            allow_flipped=_STATE["allow_flipped"],
            profiles=_STATE["profiles"],
            **opts,
        )
    except TactlocError as exc:
        return _error(log, str(exc), exc.exit_status, exc.parameters)
    except MemoryError:
        return _error(
            log, "out of memory (try a smaller `resolution`)", EXIT_BAD_INPUT, ("resolution",)
        )
    return BatchItem(log, recognition_to_json(rec), recognition_status(rec))


def recognition_status(rec: Any) -> int:
    """Exit status of a recognition: 0 when a shape fits, 1 when the fitting ones only
    refused (too little information), 3 when every shape is rejected."""
    if rec.fitting:
        return EXIT_OK
    if any(f.status == "refused" for f in rec.shapes):
        return EXIT_BAD_INPUT
    return EXIT_NO_SOLUTION


def recognize_many(
    logs: Sequence[str],
    shapes: Sequence[str | Path],
    *,
    allow_flipped: bool = False,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    **options: Any,
) -> Iterator[BatchItem]:
    """:func:`tactloc.recognition.recognize` for every log; one :class:`BatchItem` per log
    (``kind: recognition``, or ``error``), in order; exit status 3 when no shape fits.
    """
    from tactloc.recognition import expand_shapes

    files = expand_shapes(list(shapes))  # errors up front
    options = _loaded({k: v for k, v in options.items() if k != "advise"})
    # each process keeps the shapes' profiles across its logs
    _STATE.update(shapes=files, allow_flipped=allow_flipped, options=options, profiles={})
    n = len(logs)
    jobs = _job_count(jobs, n)
    if jobs == 1 or "fork" not in multiprocessing.get_all_start_methods():
        yield from _in_order(map(_recognize_one, logs), n, progress)
        return
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork"))
    with pool:
        yield from _in_order(pool.map(_recognize_one, logs), n, progress)


def _loaded(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` with the resolution defaulted and the topic map and calibration read once
    (their errors up front, before any log)."""
    from tactloc.geometry.profile import DEFAULT_RESOLUTION

    options = dict(options)
    options.setdefault("resolution", DEFAULT_RESOLUTION)
    if options.get("topics") is not None:
        from tactloc.io.topic_map import TopicMap, load_topic_map

        if not isinstance(options["topics"], TopicMap):
            options["topics"] = load_topic_map(options["topics"])
    if options.get("calibration") is not None:
        from tactloc.io.calibration_file import load_calibration
        from tactloc.localize.calibration import HandCalibration

        if not isinstance(options["calibration"], HandCalibration):
            options["calibration"] = load_calibration(options["calibration"])
    return options


def _job_count(jobs: int | None, n: int) -> int:
    """Worker processes for ``n`` logs (default :func:`default_jobs`), at least 1."""
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    return min(jobs, n) if n else 1


def _in_order(
    items: Iterator[BatchItem], n: int, progress: Callable[[int, int], None] | None
) -> Iterator[BatchItem]:
    """``items`` as they come (in input order), reporting ``progress(done, n)`` after each."""
    for k, item in enumerate(items):
        if progress is not None:
            progress(k + 1, n)
        yield item
