"""Checking the fields of a YAML document; messages name the file, the field and the value.

One helper for the shape, scenario and topic-map loaders, so that the same
mistake reads the same everywhere: ``FILE: field `F` = VALUE: must be ...``
and ``FILE: unknown field `F`; allowed here: ...``.
"""

from __future__ import annotations

import math
from typing import Any

from tactloc.errors import TactlocError

__all__ = ["MAX_SHOWN", "Fields"]

#: Longest value representation quoted in a message (longer ones are cut with "...").
MAX_SHOWN = 80


class Fields:
    """Validators for the fields of one document from ``source``; errors are ``error_type``."""

    def __init__(self, source: str, error_type: type[TactlocError]) -> None:
        self.source = source
        self.error_type = error_type

    def error(self, field: str, value: Any, what: str) -> TactlocError:
        """``SOURCE: field `FIELD` = VALUE: WHAT`` (VALUE shortened past :data:`MAX_SHOWN`)."""
        shown = repr(value)
        if len(shown) > MAX_SHOWN:
            shown = shown[: MAX_SHOWN - 3] + "..."
        return self.error_type(f"{self.source}: field `{field}` = {shown}: {what}")

    def unknown(self, mapping: dict[Any, Any], allowed: set[str], prefix: str = "") -> None:
        """Refuse a key of ``mapping`` outside ``allowed`` (``prefix`` is its parent path + '.')."""
        extra = sorted(str(k) for k in mapping if str(k) not in allowed)
        if extra:
            raise self.error_type(
                f"{self.source}: unknown field `{prefix}{extra[0]}`; "
                f"allowed here: {', '.join(sorted(allowed))}"
            )

    def require(self, field: str, mapping: dict[str, Any], keys: tuple[str, ...]) -> None:
        """Refuse ``mapping`` (the value of ``field``) when it lacks one of ``keys``."""
        for key in keys:
            if key not in mapping:
                where = f"{field}.{key}" if field else key
                raise self.error_type(f"{self.source}: missing field `{where}`")

    def mapping(self, field: str, value: Any, allowed: set[str]) -> dict[str, Any]:
        """``value`` as a mapping whose keys are all in ``allowed``."""
        if not isinstance(value, dict):
            raise self.error(field, value, "must be a mapping")
        self.unknown(value, allowed, f"{field}." if field else "")
        return value

    def number(
        self, field: str, value: Any, minimum: float | None = None, strict: bool = False
    ) -> float:
        """A finite number (not a boolean), at least ``minimum`` (above it when ``strict``)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(field, value, "must be a number")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(field, value, "must be a finite number")
        if minimum is not None and (x < minimum or (strict and x == minimum)):
            raise self.error(field, value, f"must be {'>' if strict else '>='} {minimum:g}")
        return x

    def text(self, field: str, value: Any) -> str:
        """A non-empty string."""
        if not isinstance(value, str) or not value.strip():
            raise self.error(field, value, "must be a non-empty string")
        return value

    def flag(self, field: str, value: Any) -> bool:
        """A boolean."""
        if not isinstance(value, bool):
            raise self.error(field, value, "must be true or false")
        return value
