"""io/fields.py: the validators every YAML loader shares, and their messages."""

from __future__ import annotations

import math

import pytest

from tactloc.errors import ShapeError
from tactloc.io.fields import MAX_SHOWN, Fields

F = Fields("part.yaml", ShapeError)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: F.number("a", "x"), r"^part.yaml: field `a` = 'x': must be a number$"),
        (lambda: F.number("a", True), r"field `a` = True: must be a number"),
        (lambda: F.number("a", math.inf), r"field `a` = inf: must be a finite number"),
        (lambda: F.number("a", -1, 0.0), r"field `a` = -1: must be >= 0$"),
        (lambda: F.number("a", 0, 0.0, strict=True), r"field `a` = 0: must be > 0$"),
        (lambda: F.text("name", " "), r"field `name` = ' ': must be a non-empty string"),
        (lambda: F.flag("free", "yes"), r"field `free` = 'yes': must be true or false"),
        (lambda: F.mapping("noise", [1], {"u"}), r"field `noise` = \[1\]: must be a mapping"),
        (
            lambda: F.mapping("noise", {"u": 1, "w": 2}, {"u", "angle"}),
            r"^part.yaml: unknown field `noise.w`; allowed here: angle, u$",
        ),
    ],
)
def test_each_refusal_names_the_file_the_field_and_the_value(call, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ShapeError, match=message):
        call()


def test_good_values_pass() -> None:
    assert F.number("a", 2) == 2.0
    assert F.number("a", 0, 0.0) == 0.0
    assert F.text("n", "kidney") == "kidney"
    assert F.flag("f", False) is False
    assert F.mapping("m", {"u": 1}, {"u"}) == {"u": 1}


def test_long_values_are_shortened() -> None:
    with pytest.raises(ShapeError) as info:
        F.number("a", "x" * 1000)
    shown = str(info.value).split(" = ", 1)[1].split(": must")[0]
    assert len(shown) == MAX_SHOWN
    assert shown.endswith("...")
