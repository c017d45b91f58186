"""The whitelist expression parser: values, derivatives, and refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactloc.errors import ShapeError
from tactloc.geometry.expr import MAX_DEPTH, MAX_LENGTH, parse_expression

PHI = np.linspace(0.1, 6.0, 13)


@pytest.mark.parametrize(
    ("text", "func"),
    [
        ("4.5/(1 + 0.2*cos(4*phi))", lambda p: 4.5 / (1 + 0.2 * np.cos(4 * p))),
        ("2 + sin(phi)**2", lambda p: 2 + np.sin(p) ** 2),
        ("-phi**2 + 40", lambda p: -(p**2) + 40),
        ("2**-1 + phi", lambda p: 0.5 + p),
        ("exp(0.1*phi) * sqrt(phi + 1)", lambda p: np.exp(0.1 * p) * np.sqrt(p + 1)),
        (
            "log(phi + 2) + abs(cos(phi)) + tan(phi/10)",
            lambda p: np.log(p + 2) + np.abs(np.cos(p)) + np.tan(p / 10),
        ),
        ("(phi + 1) ** (0.5 * phi)", lambda p: (p + 1) ** (0.5 * p)),
        ("pi - 3 + 1e-3*phi", lambda p: math.pi - 3 + 1e-3 * p),
        ("2 ** 3 ** 0.5", lambda p: 2 ** (3**0.5) + 0 * p),
    ],
)
def test_values_and_derivatives_match_finite_differences(text: str, func: object) -> None:
    expr = parse_expression(text)
    jet = expr.jet(PHI, 3)
    f = func  # type: ignore[assignment]
    np.testing.assert_allclose(jet[0], f(PHI), rtol=1e-13)  # type: ignore[operator]
    h = 1e-3
    # central differences of order h^4 for first, second and third derivatives
    v = {k: f(PHI + k * h) for k in (-3, -2, -1, 1, 2, 3)}  # type: ignore[operator]
    v[0] = f(PHI)  # type: ignore[operator]
    d1 = (v[-2] - 8 * v[-1] + 8 * v[1] - v[2]) / (12 * h)
    d2 = (-v[-2] + 16 * v[-1] - 30 * v[0] + 16 * v[1] - v[2]) / (12 * h * h)
    d3 = (v[-3] - 8 * v[-2] + 13 * v[-1] - 13 * v[1] + 8 * v[2] - v[3]) / (8 * h**3)
    np.testing.assert_allclose(jet[1], d1, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(jet[2], d2, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(jet[3], d3, rtol=1e-3, atol=1e-4)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "the expression is empty"),
        ("   ", "the expression is empty"),
        ("2 +", "unexpected end of expression"),
        ("(1 + phi", "expected '\\)' but found the end"),
        ("1 + phi)", "unexpected '\\)' at position 7"),
        ("2 phi", "unexpected 'phi' at position 2"),
        ("phi^2", "unexpected character '\\^' at position 3 \\(use \\*\\* for powers\\)"),
        ("theta + 1", "unknown name 'theta' at position 0; allowed names: phi, pi, sin"),
        ("__import__('os')", 'unexpected character "\'" at position 11'),
        ("__import__(phi)", "unknown name '__import__' at position 0"),
        ("phi.real", "unexpected character '\\.' at position 3"),
        ("lambda: 1", "unexpected character ':' at position 6"),
        ("lambda + phi", "unknown name 'lambda'"),
        ("sin", "expected '\\(' but found the end"),
        ("1; 2", "unexpected character ';'"),
        ("'a'", 'unexpected character "\'"'),
        ("cos(phi, 2)", "unexpected character ',' at position 7"),
        ("cos(phi) (2)", "unexpected '\\(' at position 9"),
    ],
)
def test_refusals_name_the_problem(text: str, message: str) -> None:
    with pytest.raises(ShapeError, match=message):
        parse_expression(text)


def test_deep_nesting_is_refused() -> None:
    text = "(" * (MAX_DEPTH + 1) + "phi" + ")" * (MAX_DEPTH + 1)
    with pytest.raises(ShapeError, match=f"nested more than {MAX_DEPTH} levels deep"):
        parse_expression(text)
    with pytest.raises(ShapeError, match="nested more than"):
        parse_expression("-" * 500 + "phi")


def test_long_expression_is_refused_before_parsing() -> None:
    with pytest.raises(ShapeError, match=f"too long \\(at most {MAX_LENGTH}\\)"):
        parse_expression("1+" * MAX_LENGTH + "1")


def test_moderate_nesting_is_fine() -> None:
    depth = MAX_DEPTH // 2
    expr = parse_expression("(" * depth + "phi + 1" + ")" * depth)
    assert expr(np.array([1.0]))[0] == 2.0


def test_domain_errors_give_non_finite_values() -> None:
    expr = parse_expression("log(phi - 3)")
    assert not np.isfinite(expr(np.array([1.0]))[0])
