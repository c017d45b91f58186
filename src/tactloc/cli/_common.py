"""What every command shares: error handling, parameter names as flags, progress, options.

Exit statuses: 0 success, 1 bad input or data, 2 usage, 3 no consistent answer.
Errors are one ``Error: ...`` line on stderr (``--debug`` shows the traceback).
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import click

from tactloc.errors import EXIT_BAD_INPUT, TactlocError

__all__ = [
    "FLAGS",
    "NOTE_PARAMETERS",
    "ProgressBar",
    "debug_mode",
    "document_source",
    "flag",
    "floats",
    "for_cli",
    "handle_errors",
    "notes",
    "progress_bar",
    "result_output",
    "topics_option",
]

F = TypeVar("F", bound=Callable[..., Any])


#: The flag of each library parameter whose name differs from ``--`` + the name
#: with dashes (the one place that maps parameter names to flags).
FLAGS: dict[str, str] = {
    "shape": "--shape",
    "topics": "--topics",
    "advise_fingers": "--finger",
    "fingers": "--finger",
    "element_id": "--id",
}


def flag(parameter: str) -> str:
    """The command-line flag of a library parameter (``max_omega`` -> ``--max-omega``)."""
    return FLAGS.get(parameter, "--" + parameter.replace("_", "-"))


def for_cli(message: str, parameters: tuple[str, ...] | None = None) -> str:
    """A library message with the parameters it names (in backticks) written as flags.

    ``parameters`` None (notes) maps the parameters a note may name.
    """
    names = NOTE_PARAMETERS if parameters is None else parameters
    for name in names:
        message = message.replace(f"`{name}`", flag(name))
    return message


#: The parameters that notes (warnings) name.
NOTE_PARAMETERS = ("at", "max_candidates", "min_consistent", "resolution", "topics")


def _fail(message: str, status: int, parameters: tuple[str, ...] = ()) -> None:
    click.echo(f"Error: {for_cli(message, parameters)}", err=True)
    sys.exit(status)


def debug_mode() -> bool:
    return bool(click.get_current_context().find_root().params.get("debug"))


def handle_errors(func: F) -> F:
    """Turn TactlocError into one stderr line and its exit status; end quietly on a closed pipe."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = debug_mode()
        try:
            return func(*args, **kwargs)
        except TactlocError as exc:
            if debug:
                raise
            _fail(str(exc), exc.exit_status, exc.parameters)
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


def topics_option(func: F) -> F:
    """The ``--topics MAP.yaml`` option: where the readings are in a ROS 2 bag or any MCAP file."""
    return click.option(
        "--topics",
        "topics",
        type=click.Path(dir_okay=False),
        help="Topic map (YAML) saying where the finger readings are in a ROS 2 bag or any "
        "MCAP file (docs/ros2.md).",
    )(func)


def calibration_option(func: F) -> F:
    """The ``--calibration HAND.yaml`` option: a hand's calibration as the fits' prior."""
    return click.option(
        "--calibration",
        "calibration",
        type=click.Path(dir_okay=False),
        help="A hand's calibration (tactloc calibrate; docs/calibration.md): each finger's "
        "effective radius and latency as the prior, in place of the log's.",
    )(func)


def result_output(func: F) -> F:
    """The ``-o/--output`` and ``--format json|mcap`` options of commands that write a result."""
    func = click.option(
        "--format", "fmt", type=click.Choice(["json", "mcap"]), default="json", show_default=True
    )(func)
    return click.option(
        "-o", "--output", default="-", show_default=True, help="Output file; - for stdout."
    )(func)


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
def progress_bar(label: str = "reading") -> Iterator[ProgressBar | None]:
    """A progress bar for the block when stderr is a terminal (else None), erased after it."""
    bar = ProgressBar(label)
    if not bar.enabled:
        yield None
        return
    try:
        yield bar
    finally:
        bar.close()


def notes(notes: list[str] | tuple[str, ...]) -> None:
    for note in notes:
        click.echo(f"Warning: {for_cli(note)}", err=True)


def document_source(source: str) -> tuple[str, str | None]:
    """A result document argument: ``-`` is stdin (its text read, named ``<stdin>``),
    anything else a path (read by the library)."""
    if source == "-":
        return "<stdin>", sys.stdin.read()
    return source, None


def floats(text: str | None, option: str) -> list[float] | None:
    if text is None:
        return None
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise click.BadParameter(
            f"{text!r} is not a comma-separated list of numbers", param_hint=option
        ) from None
