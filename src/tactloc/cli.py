"""The ``tactloc`` command line: parse, call one library function, print.

Exit statuses: 0 success, 1 bad input or data, 2 usage, 3 no consistent answer.
Errors are one ``Error: ...`` line on stderr (``--debug`` shows the traceback).
Heavy modules (numpy, scipy, mcap) are imported inside the commands so that
``tactloc --help`` stays fast.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import click

from tactloc import __version__
from tactloc.errors import EXIT_BAD_INPUT, TactlocError

F = TypeVar("F", bound=Callable[..., Any])


def _fail(message: str, status: int) -> None:
    click.echo(f"Error: {message}", err=True)
    sys.exit(status)


def _debug() -> bool:
    return bool(click.get_current_context().find_root().params.get("debug"))


def handle_errors(func: F) -> F:
    """Turn TactlocError into one stderr line and its exit status; end quietly on a closed pipe."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = _debug()
        try:
            return func(*args, **kwargs)
        except TactlocError as exc:
            if debug:
                raise
            _fail(str(exc), exc.exit_status)
        except BrokenPipeError:
            # the reader went away (`| head`): stop quietly, without a second error at exit
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            sys.exit(0)
        except OSError as exc:
            if debug:
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            _fail(f"{where}{exc.strerror or exc}", EXIT_BAD_INPUT)
        except MemoryError:
            if debug:
                raise
            _fail("out of memory (try a smaller --resolution)", EXIT_BAD_INPUT)
        return None

    return wrapper  # type: ignore[return-value]


def _topics_option(func: F) -> F:
    """The ``--topics MAP.yaml`` option: where the readings are in a ROS 2 bag or any MCAP file."""
    return click.option(
        "--topics",
        "topics",
        type=click.Path(dir_okay=False),
        help="Topic map (YAML) saying where the finger readings are in a ROS 2 bag or any "
        "MCAP file (docs/ros2.md).",
    )(func)


def _result_output(func: F) -> F:
    """The ``-o/--output`` and ``--format json|mcap`` options of commands that write a result."""
    func = click.option(
        "--format", "fmt", type=click.Choice(["json", "mcap"]), default="json", show_default=True
    )(func)
    return click.option(
        "-o", "--output", default="-", show_default=True, help="Output file; - for stdout."
    )(func)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="tactloc")
@click.option("--debug", is_flag=True, help="Show the full traceback on errors (for bug reports).")
def main(debug: bool) -> None:
    """Localize tactile rolling fingers on a known planar object, and plan grasps.

    Exit status: 0 success, 1 bad input or data, 2 usage error, 3 no consistent
    answer (no location fits, no grasp reachable).
    """


@main.group()
def shape() -> None:
    """Work with shape files (object outlines in YAML)."""


@shape.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per file (JSON Lines).")
@click.option(
    "--resolution",
    type=click.IntRange(min=64),
    default=None,
    help="Arc-length samples over the perimeter (default 16384).",
)
@handle_errors
def shape_check(files: tuple[str, ...], as_json: bool, resolution: int | None) -> None:
    """Validate shape FILES and summarize each (perimeter, curvature, features).

    Every file is reported; the exit status is 1 if any is invalid.
    """
    from tactloc.api import check_shape
    from tactloc.geometry.profile import DEFAULT_RESOLUTION
    from tactloc.io.results import dumps

    failed = False
    for path in files:
        try:
            report = check_shape(path, resolution or DEFAULT_RESOLUTION)
        except TactlocError as exc:
            if _debug():
                raise
            click.echo(f"Error: {exc}", err=True)
            failed = True
            continue
        click.echo(dumps(report.to_json()) if as_json else report.summary())
    if failed:
        sys.exit(EXIT_BAD_INPUT)


#: A read shorter than this (s) shows no progress bar (environment override:
#: ``TACTLOC_PROGRESS_DELAY``).
PROGRESS_DELAY = 0.5
#: Width of the progress bar, characters.
PROGRESS_WIDTH = 30


class ProgressBar:
    """A one-line progress bar on stderr for long reads; silent unless stderr is a terminal.

    Called as ``bar(done, total)``; :meth:`close` clears the line. Nothing is
    drawn during the first :data:`PROGRESS_DELAY` seconds, so short reads stay quiet.
    """

    def __init__(self, label: str, stream: Any = None) -> None:
        import time

        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self._clock = time.monotonic
        self._start = self._clock()
        try:
            self.delay = float(os.environ.get("TACTLOC_PROGRESS_DELAY", PROGRESS_DELAY))
        except ValueError:
            self.delay = PROGRESS_DELAY
        self._drawn = False
        self._last = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0 or self._clock() - self._start < self.delay:
            return
        percent = min(100, int(100 * done / total))
        if percent == self._last:
            return
        self._last = percent
        filled = PROGRESS_WIDTH * percent // 100
        bar = "#" * filled + "-" * (PROGRESS_WIDTH - filled)
        self.stream.write(f"\r{self.label} [{bar}] {percent:3d}%")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Erase the bar (if one was drawn)."""
        if self._drawn:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self._drawn = False


@contextlib.contextmanager
def _progress_bar(label: str = "reading") -> Iterator[ProgressBar | None]:
    """A progress bar for the block when stderr is a terminal (else None), erased after it."""
    bar = ProgressBar(label)
    if not bar.enabled:
        yield None
        return
    try:
        yield bar
    finally:
        bar.close()


def _notes(notes: list[str] | tuple[str, ...]) -> None:
    for note in notes:
        click.echo(f"Warning: {note}", err=True)


def _floats(text: str | None, option: str) -> list[float] | None:
    if text is None:
        return None
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise click.BadParameter(
            f"{text!r} is not a comma-separated list of numbers", param_hint=option
        ) from None


@main.command()
@click.argument("scenario", required=False, type=click.Path(dir_okay=False))
@click.option(
    "--shape",
    "shape_path",
    type=click.Path(dir_okay=False),
    help="Shape file (overrides the scenario's).",
)
@click.option(
    "-o", "--output", default="-", show_default=True, help="Output MCAP file; - for stdout."
)
@click.option("--duration", type=float, help="Seconds.")
@click.option("--seed", type=click.IntRange(min=0), help="Random seed (noise, jitter, phases).")
@click.option("--radius", help="Finger radius in metres; one value, or one per finger (r0,r1).")
@click.option("--start", help="Start contacts as arc lengths (m): s0 or s0,s1.")
@click.option("--start-fraction", help="Start contacts as fractions of the perimeter: f0 or f0,f1.")
@click.option("--omega", help="Constant finger angular velocities (rad/s): w0 or w0,w1.")
@click.option(
    "--object-omega",
    type=float,
    help="Constant object angular velocity (rad/s); implies a free object.",
)
@click.option("--noise-u", type=float, help="1-sigma noise on u (rad).")
@click.option("--noise-angle", type=float, help="1-sigma noise on the finger angle (rad).")
@click.option("--jitter", type=float, help="1-sigma timing jitter (s).")
@click.option("--contact-rate", type=float, help="Contact stream rate (Hz).")
@click.option("--angle-rate", type=float, help="Angle stream rate (Hz).")
@click.option(
    "--compression", type=click.Choice(["zstd", "lz4", "none"]), default="zstd", show_default=True
)
@handle_errors
def simulate(
    scenario: str | None, shape_path: str | None, output: str, compression: str, **opts: Any
) -> None:
    """Simulate fingers rolling on a shape and write a format-1 log with ground truth.

    SCENARIO is a scenario YAML file (docs/scenario-format.md); the options
    override its fields, or describe the whole scenario without a file.
    """
    from tactloc.api import simulate_log

    doc: dict[str, Any] = {}
    if scenario is not None:
        from tactloc.io.scenario_file import load_scenario

        spec = load_scenario(scenario)
        doc = dict(spec.doc)
        if shape_path is None and spec.shape is not None:
            shape_path = spec.shape
        doc.pop("shape", None)
    for key in ("duration", "seed", "jitter"):
        if opts[key] is not None:
            doc[key] = opts[key]
    # options that override one key of a nested mapping of the scenario
    nested = {
        "noise": (("noise_u", "u"), ("noise_angle", "angle")),
        "rates": (("contact_rate", "contact"), ("angle_rate", "angle")),
    }
    for section, pairs in nested.items():
        values = dict(doc.get(section) or {})
        values.update({key: opts[opt] for opt, key in pairs if opts[opt] is not None})
        if values:
            doc[section] = values
    if opts["object_omega"] is not None:
        doc["object"] = {"free": True, "omega": opts["object_omega"]}
    radius = _floats(opts["radius"], "--radius")
    start = _floats(opts["start"], "--start")
    frac = _floats(opts["start_fraction"], "--start-fraction")
    omega = _floats(opts["omega"], "--omega")
    given = [x for x in (radius, start, frac, omega) if x is not None]
    if given:
        n = max(len(x) for x in given) if not doc.get("fingers") else len(doc["fingers"])
        fingers = [dict(f) for f in doc.get("fingers") or [{} for _ in range(n)]]
        if len(fingers) < n:
            fingers += [{} for _ in range(n - len(fingers))]
        for key, vals in (("radius", radius), ("start", start), ("omega", omega)):
            if vals is not None:
                for i, f in enumerate(fingers):
                    f[key] = vals[min(i, len(vals) - 1)]
        if frac is not None:
            for i, f in enumerate(fingers):
                f["start"] = {"fraction": frac[min(i, len(frac) - 1)]}
        doc["fingers"] = fingers
    sim = simulate_log(doc, output, shape=shape_path, compression=compression)
    _notes(sim.log.notes)


@main.command()
@click.argument("log", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@_topics_option
@handle_errors
def info(log: str, as_json: bool, topics: str | None) -> None:
    """Summarize a tactile log: fingers, radii, duration, topics and rates, metadata.

    LOG is a format-1 log, or with --topics any MCAP file or ROS 2 bag directory.
    """
    from tactloc.api import log_info
    from tactloc.io.results import dumps

    with _progress_bar() as bar:
        doc = log_info(log, topics, bar)
    _notes(doc["notes"])
    if as_json:
        click.echo(dumps(doc))
        return
    radii = ", ".join(f"{r * 1000:g} mm" for r in doc["finger_radius"])
    lines = [
        f"log:          {doc['log']}",
        f"fingers:      {doc['fingers']} (radius {radii})",
        f"object:       {'free' if doc['object_free'] else 'stationary'}"
        + (f", shape {doc['shape']}" if doc["shape"] else ""),
        f"duration:     {doc['duration']:.3f} s",
        f"ground truth: {'yes' if doc['ground_truth'] else 'no'}",
        "topics:",
    ]
    width = max(len(t["topic"]) for t in doc["topics"])
    for t in doc["topics"]:
        rate = f"{t['rate_hz']:.1f} Hz" if t["rate_hz"] is not None else "-"
        lines.append(f"  {t['topic']:<{width}}  {t['messages']:>8} msgs  {rate:>10}")
    lines.append("metadata:")
    lines += [f"  {k} = {v}" for k, v in sorted(doc["metadata"].items())]
    click.echo("\n".join(lines))


@main.command()
@click.argument("logs", metavar="LOG...", nargs=-1, required=True, type=click.Path())
@click.option(
    "--shape",
    "shape_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="Shape file of the object.",
)
@click.option(
    "--at",
    "at",
    help="Instants T0,T1,... in seconds after the first finger timestamp (default: the whole log).",
)
@click.option(
    "--method",
    type=click.Choice(["search", "marching", "global", "lm"]),
    default="search",
    show_default=True,
    help="search (complete, default); marching (one finger, the later paper); global (two "
    "fingers, the later paper); lm (two fingers, the earlier paper's multi-start baseline).",
)
@click.option(
    "--starts",
    type=click.IntRange(min=1),
    default=100,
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
    help="Grid samples over the perimeter (default 16384).",
)
@click.option(
    "--noise-u",
    type=float,
    help="1-sigma noise of u (rad); default: the log's metadata, else 0.005.",
)
@click.option(
    "--noise-angle",
    type=float,
    help="1-sigma noise of the finger angle (rad); default: the log's, else 0.001.",
)
@click.option(
    "--max-candidates",
    type=click.IntRange(min=0),
    default=20,
    show_default=True,
    help="Refuse (too little information, exit 1) when the candidates are as ambiguous as "
    "this many distinct ones; 0: no limit.",
)
@click.option(
    "--min-consistent",
    type=click.FloatRange(0.0, 1.0),
    default=0.2,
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
@_topics_option
@_result_output
@handle_errors
def localize(
    logs: tuple[str, ...],
    shape_path: str,
    at: str | None,
    method: str,
    resolution: int | None,
    noise_u: float | None,
    noise_angle: float | None,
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
) -> None:
    """Find every location of the fingers on the shape consistent with each LOG.

    A LOG is a format-1 log, or with --topics any MCAP file or ROS 2 bag (a
    directory holding metadata.yaml). One log: prints a JSON localization
    (docs/results.md); exit status 3 when no location fits. Several logs, or a
    folder of them: JSON Lines, one result (or error) per log in order, exit
    status the highest of the logs'.
    """
    from tactloc.api import localize as run_localize
    from tactloc.api import write_localization_mcap
    from tactloc.geometry.profile import DEFAULT_RESOLUTION
    from tactloc.io.results import atomic_output, dumps
    from tactloc.io.topic_map import is_bag

    options: dict[str, Any] = {
        "at": _floats(at, "--at"),
        "method": method,
        "resolution": resolution or DEFAULT_RESOLUTION,
        "noise_u": noise_u,
        "noise_angle": noise_angle,
        "calibrated": calibrated,
        "starts": starts,
        "seed": seed,
        "max_candidates": max_candidates if max_candidates > 0 else None,
        "min_consistent": min_consistent,
        "topics": topics,
    }
    if len(logs) > 1 or any(os.path.isdir(x) and not is_bag(x) for x in logs):
        if fmt == "mcap" or with_input:
            raise click.UsageError("--format mcap and --with-input take one log, not many")
        _localize_many(logs, shape_path, jobs, output, options)
        return
    with _progress_bar() as bar:
        report = run_localize(logs[0], shape_path, progress=bar, **options)
    _notes(report.notes)
    doc = report.to_json()
    if doc["ambiguous"]:
        feasible = sum(c["feasible"] for c in doc["candidates"])
        click.echo(f"Warning: ambiguous: {feasible} feasible candidates fit the readings", err=True)
    if fmt == "mcap":
        write_localization_mcap(report, output, with_input=with_input)
        return
    if with_input:
        raise click.UsageError("--with-input goes with --format mcap")
    with atomic_output(output) as fh:
        fh.write(dumps(doc) + "\n")


def _localize_many(
    logs: tuple[str, ...],
    shape_path: str,
    jobs: int | None,
    output: str,
    options: dict[str, Any],
) -> None:
    """JSON Lines, one document per log; exits with the highest status of the logs."""
    from tactloc.batch import expand_logs, localize_many
    from tactloc.io.results import atomic_output, dumps

    paths = expand_logs(logs)
    worst = 0
    with _progress_bar("logs") as bar, atomic_output(output) as fh:
        for item in localize_many(paths, shape_path, jobs=jobs, progress=bar, **options):
            fh.write(dumps(item.doc) + "\n")
            fh.flush()
            worst = max(worst, item.exit_status)
    if worst:
        sys.exit(worst)


@main.command()
@click.argument("shape_path", metavar="SHAPE", type=click.Path(dir_okay=False))
@click.option(
    "--friction", type=float, default=0.5, show_default=True, help="Friction coefficient mu."
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@handle_errors
def antipodal(shape_path: str, friction: float, as_json: bool) -> None:
    """List every antipodal pair of SHAPE with its grasp quality."""
    from tactloc.api import antipodal_report
    from tactloc.io.results import dumps

    doc = antipodal_report(shape_path, friction)
    if as_json:
        click.echo(dumps(doc))
        return
    click.echo(f"{doc['shape']}: {len(doc['pairs'])} antipodal pairs (friction {friction:g})")
    for pp in doc["pairs"]:
        click.echo(
            f"  s = {pp['s'][0]:.6f}, {pp['s'][1]:.6f} m  width {pp['width'] * 1000:.3f} mm  "
            f"tolerance {pp['tolerance_s'] * 1000:.3f} mm  stability {pp['stability']:.4g} m"
        )


@main.command("plan-grasp")
@click.argument("source", metavar="LOCALIZATION|LOG")
@click.option(
    "--shape", "shape_path", required=True, type=click.Path(dir_okay=False), help="Shape file."
)
@click.option(
    "--friction", type=float, default=0.5, show_default=True, help="Friction coefficient mu."
)
@click.option("--max-width", type=float, help="Widest grasp allowed (m).")
@click.option(
    "--max-omega", type=float, default=5.0, show_default=True, help="Fastest finger turn (rad/s)."
)
@click.option(
    "--duration",
    type=float,
    help="Time to reach the grasp (s); default: the shortest within --max-omega.",
)
@click.option(
    "--object-omega",
    type=float,
    help="Object angular velocity (rad/s) instead of the localization's estimate.",
)
@_topics_option
@_result_output
@handle_errors
def plan_grasp(
    source: str,
    shape_path: str,
    friction: float,
    max_width: float | None,
    max_omega: float,
    duration: float | None,
    object_omega: float | None,
    output: str,
    fmt: str,
    topics: str | None,
) -> None:
    """Plan the rolling of both fingers to a force-closure grasp.

    SOURCE is a localization JSON file, - for one on stdin (so that `tactloc
    localize LOG --shape S | tactloc plan-grasp --shape S -` works), or a log
    (.mcap, or with --topics a ROS 2 bag), localized first. Exit status 3 when
    no grasp is reachable.
    """
    from tactloc.api import plan_grasp_from, write_plan_mcap
    from tactloc.io.results import atomic_output, dumps

    text = sys.stdin.read() if source == "-" else None
    report = plan_grasp_from(
        "<stdin>" if source == "-" else source,
        shape_path,
        text=text,
        friction=friction,
        max_width=max_width,
        max_omega=max_omega,
        duration=duration,
        object_omega=object_omega,
        topics=topics,
    )
    if report.ambiguous:
        click.echo(
            "Warning: the localization is ambiguous; planning for its best candidate", err=True
        )
    doc = report.to_json()
    if fmt == "mcap":
        write_plan_mcap(report, output)
        return
    with atomic_output(output) as fh:
        fh.write(dumps(doc) + "\n")


@main.command("plot")
@click.argument("source", metavar="SHAPE|LOG")
@click.argument("results", nargs=-1, metavar="[RESULT.json ...]")
@click.option("-o", "--output", required=True, help="Figure file: .png, .svg or .pdf.")
@click.option(
    "--shape",
    "shape_path",
    type=click.Path(dir_okay=False),
    help="The shape, when SOURCE is a log (not needed to draw the recording).",
)
@click.option("--at", "at", help="Instants to mark on a log (default: the readings localize uses).")
@_topics_option
@handle_errors
def plot_cmd(
    source: str,
    results: tuple[str, ...],
    output: str,
    shape_path: str | None,
    at: str | None,
    topics: str | None,
) -> None:
    """Draw a shape with localizations and grasp plans, or a log's recording (needs tactloc[plot]).

    `tactloc plot SHAPE [RESULT.json ...] -o FILE.png` draws the outline, the
    candidates and plans, and the curvature profile; `tactloc plot LOG -o FILE.png`
    draws u and the finger angle over time with the readings marked.
    """
    from tactloc.api import plot

    del shape_path  # accepted for symmetry with the other commands; a log is drawn on its own
    plot(source, output, results=list(results), at=_floats(at, "--at"), topics=topics)


if __name__ == "__main__":  # pragma: no cover
    main()
