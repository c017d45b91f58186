"""The localization methods (light: the command line imports it for its choices)."""

from __future__ import annotations

from enum import Enum

from tactloc.errors import ParameterError

__all__ = ["ONE_FINGER_METHODS", "TWO_FINGER_METHODS", "Method"]


class Method(str, Enum):
    """The algorithms that seed a localization (``method``)."""

    #: complete vectorized search (one finger: all segments; two fingers: all pairs)
    SEARCH = "search"
    #: the later paper's marching algorithm (one finger)
    MARCHING = "marching"
    #: the later paper's global partition + bisection algorithm (two fingers)
    GLOBAL = "global"
    #: the earlier paper's multi-start Levenberg-Marquardt baseline (two fingers)
    LM = "lm"

    @classmethod
    def parse(cls, value: str | Method, valid: tuple[Method, ...], what: str) -> Method:
        """``value`` as a Method among ``valid`` (for ``what``), else :class:`ParameterError`."""
        names = ", ".join(m.value for m in valid)
        try:
            method = cls(value)
        except ValueError:
            raise ParameterError(
                f"`method` = {value!r} is not a method; valid here: {names}",
                parameters=("method",),
            ) from None
        if method not in valid:
            raise ParameterError(
                f"`method` = {method.value} does not apply to {what}; valid here: {names}",
                parameters=("method",),
            )
        return method


#: The methods for one finger (or a stationary object) and for two fingers on a free object.
ONE_FINGER_METHODS = (Method.SEARCH, Method.MARCHING)
TWO_FINGER_METHODS = (Method.SEARCH, Method.GLOBAL, Method.LM)
