"""The one exception hierarchy of tactloc.

Every error a user can cause derives from :class:`TactlocError`; the CLI turns
it into a single ``Error: ...`` line on stderr and the exit status
:attr:`TactlocError.exit_status`. Messages are full sentences that name the
file, the field and the bad value, and say what would be valid.
"""

from __future__ import annotations

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_NO_SOLUTION",
    "EXIT_OK",
    "EXIT_USAGE",
    "InsufficientDataError",
    "LogError",
    "NoSolutionError",
    "ResultError",
    "ScenarioError",
    "ShapeError",
    "TactlocError",
]

EXIT_OK = 0
#: Bad input or data (a file that cannot be used).
EXIT_BAD_INPUT = 1
#: Usage error (click's own convention).
EXIT_USAGE = 2
#: No consistent answer: no location fits, no grasp is reachable.
EXIT_NO_SOLUTION = 3


class TactlocError(Exception):
    """Base class of every error tactloc raises on purpose."""

    exit_status: int = EXIT_BAD_INPUT


class ShapeError(TactlocError):
    """A shape file or curve definition is invalid."""


class LogError(TactlocError):
    """A tactile log cannot be read or is inconsistent."""


class InsufficientDataError(LogError):
    """The readings fit too many locations: the fingers did not roll far enough."""


class ScenarioError(TactlocError):
    """A simulation scenario is invalid or physically impossible."""


class ResultError(TactlocError):
    """A result document (localization, plan) cannot be read or used."""


class NoSolutionError(TactlocError):
    """The data admit no consistent answer (no location fits, no grasp reachable)."""

    exit_status = EXIT_NO_SOLUTION
