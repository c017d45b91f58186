"""The ``tactloc`` command line: parse, call one library function, print.

Exit statuses: 0 success, 1 bad input or data, 2 usage, 3 no consistent answer.
Errors are one ``Error: ...`` line on stderr (``--debug`` shows the traceback).
Heavy modules (numpy, scipy, mcap) are imported inside the commands so that
``tactloc --help`` stays fast.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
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
        except MemoryError:
            if debug:
                raise
            _fail("out of memory (try a smaller --resolution)", EXIT_BAD_INPUT)
        return None

    return wrapper  # type: ignore[return-value]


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


if __name__ == "__main__":  # pragma: no cover
    main()
