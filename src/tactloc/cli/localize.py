"""tactloc localize: every location consistent with each log."""

from __future__ import annotations

import dataclasses
import os
import sys
from typing import Any

import click

from tactloc import defaults
from tactloc.cli._common import (
    calibration_option,
    floats,
    for_cli,
    handle_errors,
    notes,
    progress_bar,
    result_output,
    topics_option,
)
from tactloc.cli.advice import FINGER_CHOICES, advice_options
from tactloc.localize.methods import Method


@click.command()
@click.argument("logs", metavar="LOG...", nargs=-1, required=True, type=click.Path())
@click.option(
    "--shape",
    "shape_paths",
    multiple=True,
    type=click.Path(dir_okay=False),
    help="Shape file of the object; several (repeat --shape) to tell which part it is "
    "(kind recognition).",
)
@click.option(
    "--shapes",
    "shape_dirs",
    multiple=True,
    type=click.Path(file_okay=False),
    help="A part library: every shape file (*.yaml) in this folder (kind recognition).",
)
@click.option(
    "--allow-flipped",
    is_flag=True,
    help="With several shapes: also try each one mirrored (a part placed upside down).",
)
@click.option(
    "--at",
    "at",
    help="Instants T0,T1,... in seconds after the first finger timestamp (default: the whole log).",
)
@click.option(
    "--method",
    type=click.Choice([m.value for m in Method]),
    default="search",
    show_default=True,
    help="search (complete, default); marching (one finger, the later paper); global (two "
    "fingers, the later paper); lm (two fingers, the earlier paper's multi-start baseline).",
)
@click.option(
    "--starts",
    type=click.IntRange(min=1),
    default=defaults.LM_STARTS,
    show_default=True,
    help="Random starts for --method lm.",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Seed of the random starts of --method lm.",
)
@click.option(
    "--calibrated/--no-calibrated",
    default=None,
    help="Use the absolute relation of the two fingers' angles (default: the log's "
    "angles_calibrated metadata).",
)
@click.option(
    "--resolution",
    type=click.IntRange(min=64),
    default=None,
    help=f"Grid samples over the perimeter (default {defaults.RESOLUTION}).",
)
@click.option(
    "--noise-u",
    type=float,
    help=f"1-sigma noise of u (rad); default: the log's metadata, else {defaults.NOISE_U}.",
)
@click.option(
    "--noise-angle",
    type=float,
    help="1-sigma noise of the finger angle (rad); default: the log's, else "
    f"{defaults.NOISE_ANGLE}.",
)
@click.option(
    "--radius-sigma",
    type=float,
    help="Relative 1-sigma of the fingertips' effective radius, fitted with the locations; "
    f"default: the log's finger{{i}}_radius_sigma, else {defaults.RADIUS_SIGMA}; 0: the radii "
    "as stated (the papers' exact model).",
)
@click.option(
    "--latency-sigma",
    type=float,
    help="1-sigma (s) of each contact stream's latency behind its finger angles, fitted with "
    "the locations; default: the log's finger{i}_contact_latency_sigma, else 0 when the log "
    f"states a latency, else {defaults.LATENCY_SIGMA}; 0: the streams as in step.",
)
@click.option(
    "--gain-sigma",
    type=float,
    help="Relative 1-sigma of each contact angle's gain (u recorded as (1 + g) u), fitted with "
    f"the locations; default {defaults.GAIN_SIGMA}; 0: u's scale as exact.",
)
@click.option(
    "--max-candidates",
    type=click.IntRange(min=0),
    default=defaults.MAX_CANDIDATES,
    show_default=True,
    help="Refuse (too little information, exit 1) when the candidates are as ambiguous as "
    "this many distinct ones; 0: no limit.",
)
@click.option(
    "--min-consistent",
    type=click.FloatRange(0.0, 1.0),
    default=defaults.MIN_CONSISTENT,
    show_default=True,
    help="Fraction of the log that must fit for a slip to be reported (consistent_until) "
    "rather than no fit (exit 3).",
)
@click.option(
    "--with-input",
    is_flag=True,
    help="With --format mcap: copy the input log's channels and metadata into the output.",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes for many logs (default: the number of CPUs).",
)
@click.option(
    "--advise",
    is_flag=True,
    help="Add the roll that would tell the candidates apart (an `advice` block, as tactloc "
    "next-roll); on a too-little-information refusal write that advice (kind next_roll) "
    "before exiting 1.",
)
@click.option(
    "--prior",
    "prior",
    type=click.Path(dir_okay=False),
    help="A localization (JSON) this LOG continues: the same fingers rolling on from where it "
    "ended; its candidates are followed into LOG, no search (docs/online.md).",
)
@click.option(
    "--max-gap",
    type=click.FloatRange(min=0.0),
    default=1.0,
    show_default=True,
    help="With --prior: the most seconds between its last reading and LOG's first.",
)
@click.option(
    "--follow",
    is_flag=True,
    help="Localize while the readings arrive: LOG is - (JSON Lines on stdin, docs/online.md) or "
    "an MCAP file (or ROS 2 bag directory) a logger is still writing; writes a JSON Lines "
    "localization each time the "
    "candidates change, and a final one.",
)
@click.option(
    "--idle-timeout",
    type=click.FloatRange(min=0.0, min_open=True),
    default=10.0,
    show_default=True,
    help="With --follow LOG.mcap: end when the file has not grown (a bag directory: no new "
    "file came) for this many seconds (it ends by itself at the recording's end).",
)
@click.option(
    "--setup",
    "setup_path",
    type=click.Path(dir_okay=False),
    help="With --follow: the setup (the tactloc metadata record's keys, YAML) instead of a "
    "first setup line.",
)
@advice_options
@topics_option
@calibration_option
@result_output
@handle_errors
def localize(
    logs: tuple[str, ...],
    shape_paths: tuple[str, ...],
    shape_dirs: tuple[str, ...],
    allow_flipped: bool,
    at: str | None,
    method: str,
    resolution: int | None,
    noise_u: float | None,
    noise_angle: float | None,
    radius_sigma: float | None,
    latency_sigma: float | None,
    gain_sigma: float | None,
    output: str,
    fmt: str,
    starts: int,
    seed: int,
    calibrated: bool | None,
    with_input: bool,
    max_candidates: int,
    min_consistent: float,
    jobs: int | None,
    topics: str | None,
    calibration: str | None,
    advise: bool,
    separation: float,
    finger: str,
    max_roll: float | None,
    disk_gap: float | None,
    prior: str | None,
    max_gap: float,
    follow: bool,
    idle_timeout: float,
    setup_path: str | None,
) -> None:
    """Find every location of the fingers on the shape consistent with each LOG.

    A LOG is a format-1 log, or with --topics any MCAP file or ROS 2 bag (a
    directory holding metadata.yaml). One log: prints a JSON localization
    (docs/results.md); exit status 3 when no location fits. Several logs, or a
    folder of them: JSON Lines, one result (or error) per log in order, exit
    status the highest of the logs'.

    With --follow, LOG is - and the readings come as JSON Lines on stdin while
    the fingers roll (docs/online.md): one localization a line, each time the
    candidates change; exit status that of the final one.
    """
    from tactloc.api import localize as run_localize
    from tactloc.api import write_localization_mcap
    from tactloc.errors import InsufficientDataError
    from tactloc.geometry.profile import DEFAULT_RESOLUTION
    from tactloc.io.bags import is_bag
    from tactloc.io.output import atomic_output, dumps
    from tactloc.io.results import advice_to_json, localization_to_json
    from tactloc.reports import AdviceReport

    options: dict[str, Any] = {
        "at": floats(at, "--at"),
        "method": method,
        "resolution": resolution or DEFAULT_RESOLUTION,
        "noise_u": noise_u,
        "noise_angle": noise_angle,
        "radius_sigma": radius_sigma,
        "latency_sigma": latency_sigma,
        "gain_sigma": gain_sigma,
        "calibrated": calibrated,
        "starts": starts,
        "seed": seed,
        "max_candidates": max_candidates if max_candidates > 0 else None,
        "min_consistent": min_consistent,
        "topics": topics,
        "calibration": calibration,
        **(
            {
                "advise": True,
                "separation": separation,
                "advise_fingers": FINGER_CHOICES[finger],
                "max_roll": max_roll,
                "disk_gap": disk_gap,
            }
            if advise
            else {}
        ),
    }
    if not shape_paths and not shape_dirs:
        raise click.UsageError("Missing option '--shape' (or '--shapes DIR')")
    if follow or setup_path:
        options["idle_timeout"] = idle_timeout
        if prior:
            options.update(prior=prior, max_gap=max_gap)
        _follow(logs, shape_paths, shape_dirs, setup_path, follow, fmt, output, options)
        return
    if prior:
        if len(logs) != 1 or len(shape_paths) != 1 or shape_dirs or allow_flipped:
            raise click.UsageError("--prior takes one LOG and one --shape")
        if advise:
            raise click.UsageError("--advise does not go with --prior")
        options.update(prior=prior, max_gap=max_gap)
    if len(shape_paths) + len(shape_dirs) > 1 or shape_dirs or allow_flipped:
        if fmt == "mcap" or with_input:
            raise click.UsageError("--format mcap and --with-input take one shape, not a library")
        drop = ("advise", "advise_fingers", "separation", "max_roll", "disk_gap")
        rec_options = {k: v for k, v in options.items() if k not in drop}
        rec_options.update(separation=separation, max_roll=max_roll)
        _recognize(logs, [*shape_paths, *shape_dirs], allow_flipped, jobs, output, rec_options)
        return
    shape_path = shape_paths[0]
    if len(logs) > 1 or any(os.path.isdir(x) and not is_bag(x) for x in logs):
        if fmt == "mcap" or with_input:
            raise click.UsageError("--format mcap and --with-input take one log, not many")
        _localize_many(logs, shape_path, jobs, output, options)
        return
    with progress_bar() as bar:
        try:
            report = run_localize(logs[0], shape_path, progress=bar, **options)
        except InsufficientDataError as exc:
            if isinstance(exc.report, AdviceReport) and fmt == "json":
                refusal = for_cli(str(exc), exc.parameters)
                doc = advice_to_json(dataclasses.replace(exc.report, refusal=refusal))
                with atomic_output(output) as fh:  # the advice is needed most here
                    fh.write(dumps(doc) + "\n")
            raise
    notes(report.notes)
    doc = localization_to_json(report)
    if doc["ambiguous"]:
        click.echo(f"Warning: ambiguous: {report.result.ambiguity()}", err=True)
    if fmt == "mcap":
        write_localization_mcap(report, output, with_input=with_input)
        return
    if with_input:
        raise click.UsageError("--with-input goes with --format mcap")
    with atomic_output(output) as fh:
        fh.write(dumps(doc) + "\n")


#: Options of one localization that --follow does not take (what they would change
#: is fixed online: the instants, and the methods' random starts).
_NOT_ONLINE = {"at": "--at", "starts": "--starts", "seed": "--seed"}


def _follow(
    logs: tuple[str, ...],
    shape_paths: tuple[str, ...],
    shape_dirs: tuple[str, ...],
    setup_path: str | None,
    follow: bool,
    fmt: str,
    output: str,
    options: dict[str, Any],
) -> None:
    """``--follow -`` (JSON Lines in) or ``--follow LOG.mcap`` (a recording being written):
    JSON Lines out, a line each time the candidates change."""
    from tactloc.api import follow as run_follow
    from tactloc.io.output import atomic_output, dumps
    from tactloc.io.results import follow_to_json

    if not follow:
        raise click.UsageError("--setup goes with --follow")
    if len(logs) != 1:
        raise click.UsageError(
            "--follow takes one LOG: - (JSON Lines on stdin), an MCAP file or a ROS 2 bag directory"
        )
    stdin = logs[0] == "-"
    if stdin and options.get("topics"):
        raise click.UsageError("--topics goes with --follow LOG.mcap, not with stdin")
    if not stdin and setup_path:
        raise click.UsageError("--setup goes with --follow - (a recording states its setup)")
    if len(shape_paths) != 1 or shape_dirs:
        raise click.UsageError("--follow takes one --shape")
    if fmt != "json":
        raise click.UsageError("--follow writes JSON Lines (--format json)")
    if options.get("advise"):
        raise click.UsageError("--advise goes with a whole log, not --follow")
    for key, flag in _NOT_ONLINE.items():
        default = {"starts": defaults.LM_STARTS, "seed": 0}.get(key)
        if options.get(key) is not None and options.get(key) != default:
            raise click.UsageError(f"{flag} does not go with --follow")
    online = {
        k: options[k]
        for k in (
            "method", "resolution", "noise_u", "noise_angle", "radius_sigma", "latency_sigma",
            "gain_sigma", "calibrated", "max_candidates", "min_consistent", "calibration",
        )
    }  # fmt: skip
    if options.get("prior"):
        online.update(prior=options["prior"], max_gap=options["max_gap"])
    if not stdin:
        online.update(topics=options.get("topics"), idle_timeout=options["idle_timeout"])
    status = 0
    with atomic_output(output) as fh:
        for update in run_follow(
            sys.stdin if stdin else logs[0], shape_paths[0], setup=setup_path,
            source="<stdin>", **online,
        ):  # fmt: skip
            fh.write(dumps(follow_to_json(update)) + "\n")
            fh.flush()
            if update.final:
                notes(update.report.notes)
                status = {"lost": 3, "insufficient": 1}.get(update.state, 0)
                if update.reason and status:
                    click.echo(f"Error: {for_cli(update.reason)}", err=True)
    if status:
        sys.exit(status)


def _localize_many(
    logs: tuple[str, ...],
    shape_path: str,
    jobs: int | None,
    output: str,
    options: dict[str, Any],
) -> None:
    """JSON Lines, one document per log; exits with the highest status of the logs."""
    from tactloc.batch import expand_logs, localize_many
    from tactloc.io.output import atomic_output, dumps

    paths = expand_logs(logs)
    worst = 0
    with progress_bar("logs") as bar, atomic_output(output) as fh:
        for item in localize_many(paths, shape_path, jobs=jobs, progress=bar, **options):
            doc = item.doc
            if doc["kind"] == "error":  # the message the CLI prints for this log alone
                doc = {**doc, "error": for_cli(doc["error"], item.parameters)}
            elif doc["kind"] == "next_roll":  # --advise on a refusal
                doc = {**doc, "refusal": for_cli(doc["refusal"], item.parameters)}
            fh.write(dumps(doc) + "\n")
            fh.flush()
            worst = max(worst, item.exit_status)
    if worst:
        sys.exit(worst)


def _recognize(
    logs: tuple[str, ...],
    shapes: list[str],
    allow_flipped: bool,
    jobs: int | None,
    output: str,
    options: dict[str, Any],
) -> None:
    """``kind: recognition`` per log (JSON Lines for many); exit 3 when no shape fits."""
    from tactloc.batch import expand_logs, recognition_status, recognize_many
    from tactloc.io.bags import is_bag
    from tactloc.io.output import atomic_output, dumps
    from tactloc.io.results import recognition_to_json
    from tactloc.recognition import recognize

    def said(doc: dict[str, Any]) -> dict[str, Any]:
        for entry in doc.get("shapes", ()):
            names = tuple(entry.pop("_parameters", ()))
            if entry.get("reason"):
                entry["reason"] = for_cli(entry["reason"], names)
        return doc

    if len(logs) == 1 and not (os.path.isdir(logs[0]) and not is_bag(logs[0])):
        with progress_bar():
            rec = recognize(logs[0], shapes, allow_flipped=allow_flipped, **options)
        notes(rec.notes)
        with atomic_output(output) as fh:
            fh.write(dumps(said(recognition_to_json(rec))) + "\n")
        status = recognition_status(rec)
        if status:
            sys.exit(status)
        return
    paths = expand_logs(logs)
    worst = 0
    with progress_bar("logs") as bar, atomic_output(output) as fh:
        for item in recognize_many(
            paths, shapes, allow_flipped=allow_flipped, jobs=jobs, progress=bar, **options
        ):
            doc = item.doc
            if doc["kind"] == "error":
                doc = {**doc, "error": for_cli(doc["error"], item.parameters)}
            fh.write(dumps(said(doc)) + "\n")
            fh.flush()
            worst = max(worst, item.exit_status)
    if worst:
        sys.exit(worst)
