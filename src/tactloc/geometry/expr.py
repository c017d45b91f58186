"""A whitelist parser for polar radius expressions ``r(phi)``.

The grammar is tiny and is parsed by hand into an immutable tree; nothing is
ever handed to Python's ``eval``. Accepted:

* numbers (``2``, ``0.5``, ``1e-3``), the constant ``pi`` and the variable ``phi``;
* the binary operators ``+ - * / **`` (``**`` binds tighter than unary minus and
  is right-associative, as in Python) and unary ``+``/``-``;
* parentheses and the functions ``sin cos tan exp log sqrt abs`` of one argument.

The tree is evaluated on truncated Taylor series ("jets"), so one evaluation
gives ``r`` and its first derivatives with respect to ``phi`` exactly (to
rounding), which the curve geometry needs for curvature and its derivative.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactloc.errors import ShapeError

__all__ = [
    "MAX_DEPTH",
    "MAX_LENGTH",
    "Expression",
    "parse_expression",
]

#: Longest expression accepted (characters): a radius formula is short; a longer
#: string is refused before it is tokenized.
MAX_LENGTH = 2000
#: Deepest nesting accepted (parentheses, unary signs, powers): bounds recursion.
MAX_DEPTH = 60

FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "abs")
CONSTANTS = {"pi": math.pi}
VARIABLE = "phi"

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/()])|(?P<bad>\S))"
)


@dataclass(frozen=True)
class _Num:
    value: float


@dataclass(frozen=True)
class _Var:
    pass


@dataclass(frozen=True)
class _Unary:
    op: str
    arg: _Node


@dataclass(frozen=True)
class _Binary:
    op: str
    left: _Node
    right: _Node


@dataclass(frozen=True)
class _Call:
    func: str
    arg: _Node


_Node = _Num | _Var | _Unary | _Binary | _Call


class _Parser:
    """Recursive-descent parser over a token list (position-tracking for messages)."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if m is None:  # only trailing white space is left
                break
            kind = m.lastgroup
            assert kind is not None
            value = m.group(kind)
            start = m.start(kind)
            if kind == "bad":
                hint = " (use ** for powers)" if value == "^" else ""
                raise self.error(f"unexpected character {value!r} at position {start}{hint}")
            self.tokens.append((kind, value, start))
            pos = m.end()
        self.i = 0
        self.depth = 0

    def error(self, what: str) -> ShapeError:
        return ShapeError(f"expression {self.text!r}: {what}")

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self) -> tuple[str, str, int]:
        tok = self.peek()
        if tok is None:
            raise self.error("unexpected end of expression")
        self.i += 1
        return tok

    def expect(self, value: str) -> None:
        tok = self.peek()
        if tok is None or tok[1] != value:
            where = "the end" if tok is None else f"{tok[1]!r} at position {tok[2]}"
            raise self.error(f"expected {value!r} but found {where}")
        self.i += 1

    def nest(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.error(f"nested more than {MAX_DEPTH} levels deep")

    def parse(self) -> _Node:
        if not self.tokens:
            raise self.error("the expression is empty")
        node = self.expr()
        tok = self.peek()
        if tok is not None:
            raise self.error(f"unexpected {tok[1]!r} at position {tok[2]}")
        return node

    def expr(self) -> _Node:
        node = self.term()
        while (tok := self.peek()) is not None and tok[1] in "+-" and tok[0] == "op":
            self.take()
            node = _Binary(tok[1], node, self.term())
        return node

    def term(self) -> _Node:
        node = self.unary()
        while (tok := self.peek()) is not None and tok[1] in ("*", "/"):
            self.take()
            node = _Binary(tok[1], node, self.unary())
        return node

    def unary(self) -> _Node:
        tok = self.peek()
        if tok is not None and tok[1] in ("+", "-"):
            self.take()
            self.nest()
            node: _Node = _Unary(tok[1], self.unary())
            self.depth -= 1
            return node
        return self.power()

    def power(self) -> _Node:
        base = self.atom()
        tok = self.peek()
        if tok is not None and tok[1] == "**":
            self.take()
            self.nest()
            node: _Node = _Binary("**", base, self.unary())
            self.depth -= 1
            return node
        return base

    def atom(self) -> _Node:
        kind, value, pos = self.take()
        if kind == "num":
            return _Num(float(value))
        if kind == "name":
            if value == VARIABLE:
                return _Var()
            if value in CONSTANTS:
                return _Num(CONSTANTS[value])
            if value in FUNCTIONS:
                self.expect("(")
                self.nest()
                arg = self.expr()
                self.depth -= 1
                self.expect(")")
                return _Call(value, arg)
            allowed = ", ".join((VARIABLE, *CONSTANTS, *FUNCTIONS))
            raise self.error(f"unknown name {value!r} at position {pos}; allowed names: {allowed}")
        if value == "(":
            self.nest()
            node = self.expr()
            self.depth -= 1
            self.expect(")")
            return node
        raise self.error(f"unexpected {value!r} at position {pos}")


# --- jets: arrays c of shape (K + 1, M), c[k] = f^(k) / k! --------------------


def _mul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.zeros_like(a)
    for n in range(a.shape[0]):
        for i in range(n + 1):
            out[n] += a[i] * b[n - i]
    return out


def _div(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.zeros_like(a)
    for n in range(a.shape[0]):
        acc = a[n].copy()
        for i in range(1, n + 1):
            acc -= b[i] * out[n - i]
        out[n] = acc / b[0]
    return out


def _compose(derivs: list[NDArray[np.float64]], g: NDArray[np.float64]) -> NDArray[np.float64]:
    """f(g) from f's derivatives f^(k)(g0), k = 0..K, by the Taylor series of f about g0."""
    d = g.copy()
    d[0] = 0.0
    out = np.zeros_like(g)
    out[0] = derivs[0]
    power = d
    fact = 1.0
    for k in range(1, g.shape[0]):
        fact *= k
        out += derivs[k] / fact * power
        power = _mul(power, d)
    return out


def _func_derivs(name: str, x: NDArray[np.float64], order: int) -> list[NDArray[np.float64]]:
    """f^(k)(x) for k = 0..order (order <= 3 supported; higher ones are zero-padded)."""
    if name == "sin":
        ds = [np.sin(x), np.cos(x), -np.sin(x), -np.cos(x)]
    elif name == "cos":
        ds = [np.cos(x), -np.sin(x), -np.cos(x), np.sin(x)]
    elif name == "exp":
        e = np.exp(x)
        ds = [e, e, e, e]
    elif name == "log":
        ds = [np.log(x), 1.0 / x, -1.0 / x**2, 2.0 / x**3]
    elif name == "sqrt":
        r = np.sqrt(x)
        ds = [r, 0.5 / r, -0.25 / (r * x), 0.375 / (r * x * x)]
    elif name == "tan":
        t = np.tan(x)
        t2 = 1.0 + t * t
        ds = [t, t2, 2.0 * t * t2, 2.0 * t2 * (1.0 + 3.0 * t * t)]
    else:  # abs
        ds = [np.abs(x), np.sign(x), np.zeros_like(x), np.zeros_like(x)]
    return ds[: order + 1]


def _pow_const(x: NDArray[np.float64], p: float, order: int) -> list[NDArray[np.float64]]:
    out = []
    coef = 1.0
    for k in range(order + 1):
        out.append(coef * x ** (p - k) if coef != 0.0 else np.zeros_like(x))
        coef *= p - k
    return out


def _eval(node: _Node, phi: NDArray[np.float64], order: int) -> NDArray[np.float64]:
    m = phi.shape[0]
    if isinstance(node, _Num):
        out = np.zeros((order + 1, m))
        out[0] = node.value
        return out
    if isinstance(node, _Var):
        out = np.zeros((order + 1, m))
        out[0] = phi
        if order >= 1:
            out[1] = 1.0
        return out
    if isinstance(node, _Unary):
        arg = _eval(node.arg, phi, order)
        return -arg if node.op == "-" else arg
    if isinstance(node, _Call):
        g = _eval(node.arg, phi, order)
        return _compose(_func_derivs(node.func, g[0], order), g)
    left = _eval(node.left, phi, order)
    if node.op == "**" and isinstance(node.right, (_Num, _Unary)) and _is_constant(node.right):
        p = float(_eval(node.right, phi[:1], 0)[0, 0])
        return _compose(_pow_const(left[0], p, order), left)
    right = _eval(node.right, phi, order)
    if node.op == "+":
        return left + right
    if node.op == "-":
        return left - right
    if node.op == "*":
        return _mul(left, right)
    if node.op == "/":
        return _div(left, right)
    # general power a ** b = exp(b log a)
    log_a = _compose(_func_derivs("log", left[0], order), left)
    prod = _mul(right, log_a)
    return _compose(_func_derivs("exp", prod[0], order), prod)


def _is_constant(node: _Node) -> bool:
    if isinstance(node, _Num):
        return True
    if isinstance(node, _Unary):
        return _is_constant(node.arg)
    return False


@dataclass(frozen=True)
class Expression:
    """A parsed ``r(phi)`` expression.

    Attributes
    ----------
    text : str
        The source text, as given.
    """

    text: str
    _tree: _Node

    def jet(self, phi: ArrayLike, order: int = 3) -> NDArray[np.float64]:
        """Value and derivatives of the expression at ``phi``.

        Parameters
        ----------
        phi : array_like, shape (M,)
            Angles in radians.
        order : int
            Highest derivative wanted.

        Returns
        -------
        ndarray, shape (order + 1, M)
            Row k holds d^k r / d phi^k. Domain errors (log of a negative
            number, division by zero) give non-finite values, which callers check.
        """
        x = np.atleast_1d(np.asarray(phi, dtype=float))
        with np.errstate(all="ignore"):
            taylor = _eval(self._tree, x, order)
        fact = np.cumprod(np.r_[1.0, np.arange(1, order + 1)])
        return taylor * fact[:, None]

    def __call__(self, phi: ArrayLike) -> NDArray[np.float64]:
        """The value r(phi), shape like ``phi`` (at least 1-D)."""
        return np.asarray(self.jet(phi, 0)[0], dtype=float)


def parse_expression(text: str) -> Expression:
    """Parse ``text`` into an :class:`Expression`, refusing anything outside the grammar.

    Raises
    ------
    ShapeError
        On an empty, too long or too deeply nested expression, an unknown name,
        a character outside the grammar, or a syntax error; the message quotes
        the expression and says where.
    """
    if not isinstance(text, str):
        raise ShapeError(f"expression {text!r}: must be a string")
    if len(text) > MAX_LENGTH:
        raise ShapeError(f"expression of {len(text)} characters is too long (at most {MAX_LENGTH})")
    return Expression(text, _Parser(text).parse())
