"""The one exception hierarchy of tactloc.

Every error a user can cause derives from :class:`TactlocError`; the CLI turns
it into a single ``Error: ...`` line on stderr and the exit status
:attr:`TactlocError.exit_status`. Messages are full sentences that name the
file, the field and the bad value, and say what would be valid.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_NO_SOLUTION",
    "EXIT_OK",
    "EXIT_USAGE",
    "CalibrationError",
    "InsufficientDataError",
    "LogError",
    "NoSolutionError",
    "ParameterError",
    "ResultError",
    "ScenarioError",
    "ShapeError",
    "TactlocError",
    "TopicMapError",
    "check_positive",
]

EXIT_OK = 0
#: Bad input or data (a file that cannot be used).
EXIT_BAD_INPUT = 1
#: Usage error (click's own convention).
EXIT_USAGE = 2
#: No consistent answer: no location fits, no grasp is reachable.
EXIT_NO_SOLUTION = 3


class TactlocError(Exception):
    """Base class of every error tactloc raises on purpose.

    ``parameters`` names the library parameters that the message mentions,
    each written in backticks (`` `max_omega` ``): a Python caller reads the
    parameter's name, and the command line replaces it with its flag
    (``--max-omega``) when it prints the message.
    """

    exit_status: int = EXIT_BAD_INPUT

    def __init__(self, message: str, *, parameters: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.parameters = parameters


class ParameterError(TactlocError, ValueError):
    """A function was given an argument outside what it accepts (a ``ValueError`` too).

    ``parameters`` holds the offending parameter's name first.
    """

    exit_status = EXIT_USAGE


class ShapeError(TactlocError):
    """A shape file or curve definition is invalid."""


class LogError(TactlocError):
    """A tactile log cannot be read or is inconsistent."""


class InsufficientDataError(LogError):
    """The readings fit too many locations: the fingers did not roll far enough.

    ``localization`` holds the candidates that fit (a
    :class:`~tactloc.localize.result.Localization`) and ``advice`` the roll that
    would tell them apart (:class:`~tactloc.localize.advice.Advice`), when known;
    ``report`` the whole :class:`~tactloc.reports.AdviceReport` when it was asked
    for (``localize(..., advise=True)``).
    """

    localization: object | None = None
    advice: object | None = None
    report: object | None = None


class ScenarioError(TactlocError):
    """A simulation scenario is invalid or physically impossible."""


class TopicMapError(TactlocError):
    """A topic map is invalid, or does not fit the recording it is applied to."""


class CalibrationError(TactlocError):
    """A calibration file is invalid, or no log could calibrate the hand."""


class ResultError(TactlocError):
    """A result document (localization, plan) cannot be read or used."""


class NoSolutionError(TactlocError):
    """The data admit no consistent answer (no location fits, no grasp reachable).

    A localization's refusal carries its best fit's ``chi2`` (of the readings,
    without any prior's term) and ``dof``, whether that fit's residuals looked
    like sensor noise (``noise_like``), and its ``cause``, so that a caller can
    tell a misstated noise or radius from a misfit; a two-finger search's also
    ``fits_under(noise)``: whether one of its best minima, refitted from where it
    is, fits the same readings under another noise (a necessary condition for a
    search under that noise to find anything, at a tenth of its cost).
    """

    exit_status = EXIT_NO_SOLUTION

    def __init__(
        self,
        message: str,
        *,
        parameters: tuple[str, ...] = (),
        chi2: float | None = None,
        dof: int | None = None,
        noise_like: bool = False,
        cause: str = "misfit",
    ) -> None:
        super().__init__(message, parameters=parameters)
        self.chi2 = chi2
        self.dof = dof
        self.noise_like = noise_like
        #: ``misfit`` (another object, a slip, a noise too small) or ``calibration``
        #: (the readings fit, but only with a radius far outside its prior)
        self.cause = cause
        #: ``fits_under(noise) -> bool``, when the search kept its minima (else None)
        self.fits_under: Callable[[Any], bool] | None = None

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled (to a batch's or the online localizer's parent process) without
        ``fits_under``: a closure over the search's own state, of no use elsewhere."""
        state = {k: v for k, v in self.__dict__.items() if k != "fits_under"}
        return (type(self), self.args, state)


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """Raise :class:`ParameterError` unless ``value`` is finite and > 0 (>= 0 with ``allow_zero``).

    ``name`` is the parameter's name; the message reads
    ``\\`name\\` = value must be a finite number > 0``.
    """
    import math

    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(
            f"`{name}` = {value!r} must be a finite number {bound}", parameters=(name,)
        )
