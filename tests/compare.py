"""Comparing documents by structure exactly and by numbers to a stated tolerance.

Used wherever a test compares output with a committed copy (the sample logs,
the golden CLI outputs): library versions and CPUs differ in the last digits,
so floats are never compared byte for byte.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

__all__ = ["Tolerance", "mismatch"]


@dataclass(frozen=True)
class Tolerance:
    """How far a number may be from the committed one: ``|a - b| <= atol + rtol |b|``.

    Numbers printed inside strings (messages, notes) are compared with
    ``text_rtol``: they are printed to a few significant digits, so a last
    digit may round the other way.
    """

    rtol: float
    atol: float
    why: str
    text_rtol: float = 2e-3


#: A number inside a message (``0.05``, ``-1.2e-05``, ``17``).
_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _close(a: float, b: float, rtol: float, atol: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    return abs(a - b) <= atol + rtol * abs(b)


def _text_mismatch(a: str, b: str, tol: Tolerance, where: str) -> str | None:
    if a == b:
        return None
    if _NUMBER.split(a) != _NUMBER.split(b):
        return f"{where}: {a!r} != {b!r}"
    for x, y in zip(_NUMBER.findall(a), _NUMBER.findall(b), strict=True):
        if not _close(float(x), float(y), tol.text_rtol, tol.atol):
            return f"{where}: {a!r} != {b!r} (the number {x} != {y})"
    return None


def mismatch(a: Any, b: Any, tol: Tolerance, where: str = "") -> str | None:
    """Where ``a`` (new) differs from ``b`` (committed) beyond ``tol``, or None.

    Structure (keys and their order, list lengths, types), booleans, integers
    and the words of strings are compared exactly; floats to the tolerance.
    """
    if isinstance(b, bool) or isinstance(a, bool):
        return None if a is b else f"{where}: {a!r} != {b!r}"
    if isinstance(b, float) or isinstance(a, float):
        if not isinstance(a, float) or not isinstance(b, float):
            return f"{where}: {a!r} and {b!r} differ in type"
        if _close(a, b, tol.rtol, tol.atol):
            return None
        return f"{where}: {a!r} != {b!r} (differ by {abs(a - b):.3g})"
    if isinstance(b, str) and isinstance(a, str):
        return _text_mismatch(a, b, tol, where)
    if isinstance(b, dict):
        if not isinstance(a, dict) or list(a) != list(b):
            return f"{where}: fields {list(a) if isinstance(a, dict) else a!r} != {list(b)}"
        for key in b:
            found = mismatch(a[key], b[key], tol, f"{where}.{key}")
            if found:
                return found
        return None
    if isinstance(b, list):
        if not isinstance(a, list) or len(a) != len(b):
            return f"{where}: {a!r} != {b!r}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = mismatch(x, y, tol, f"{where}[{i}]")
            if found:
                return found
        return None
    return None if a == b and type(a) is type(b) else f"{where}: {a!r} != {b!r}"
