"""docs/errors.md lists every error and warning tactloc raises: a guard against drift.

Each message raised as a TactlocError (or noted as a warning while reading a
log) is taken from the source; its longest literal piece must appear in the
catalogue as the command line prints it: the parameters the raise names
(``parameters=(...)``, in backticks in the message) written as flags.
"""

from __future__ import annotations

import ast

import pytest

from tests.conftest import ROOT

CATALOGUE = (ROOT / "docs" / "errors.md").read_text()
ERRORS = {
    "TactlocError",
    "ShapeError",
    "LogError",
    "ScenarioError",
    "ResultError",
    "NoSolutionError",
    "InsufficientDataError",
    "TopicMapError",
    "ParameterError",
    "YAMLError",
}
#: pieces too generic to identify a message on their own
MIN_PIECE = 14


def _parameters(node: ast.Call) -> tuple[str, ...]:
    for kw in node.keywords:
        if kw.arg == "parameters" and isinstance(kw.value, ast.Tuple):
            return tuple(
                e.value
                for e in kw.value.elts
                if isinstance(e, ast.Constant) and isinstance(e.value, str)
            )
    return ()


def _messages() -> list[tuple[str, str]]:
    from tactloc.cli import for_cli

    out = []
    for path in sorted((ROOT / "src" / "tactloc").rglob("*.py")):
        text = path.read_text()
        for node in ast.walk(ast.parse(text)):
            if not isinstance(node, ast.Call) or not node.args:
                continue
            f = node.func
            name = (
                f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            )
            note = name == "append" and "source" in (
                ast.get_source_segment(text, node.args[0]) or ""
            )
            if name not in ERRORS and not note and name != "error":
                continue
            pieces: list[str] = []
            for arg in ast.walk(node.args[0]):
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    pieces.append(arg.value)
            if pieces:
                where = f"{path.relative_to(ROOT)}:{node.lineno}"
                piece = for_cli(max(pieces, key=len), _parameters(node) if not note else None)
                out.append((where, piece.strip(" :;,.")))
    return out


MESSAGES = [m for m in _messages() if len(m[1]) >= MIN_PIECE]


def test_the_scan_finds_the_messages() -> None:
    assert len(MESSAGES) > 60


@pytest.mark.parametrize(("where", "piece"), MESSAGES, ids=[m[0] for m in MESSAGES])
def test_every_message_is_in_the_catalogue(where: str, piece: str) -> None:
    assert piece in CATALOGUE, f"{where}: {piece!r} is not in docs/errors.md"
