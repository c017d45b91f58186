"""No string of the library outside the CLI names a command-line flag.

The library names parameters (`` `max_omega` ``); the CLI maps them to flags
(``--max-omega``) in one place when it prints. Docstrings are skipped.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGE = ROOT / "src" / "tactloc"
#: A long option: two dashes, then a lower-case word (not ``--`` alone, not a YAML document ``---``).
FLAG = re.compile(r"(?<![-\w])--[a-z][a-z0-9]*(?:-[a-z0-9]+)*")


def _library_files() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "cli" not in p.relative_to(PACKAGE).parts[0])


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
    return ids


def flags_named(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    skip = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip:
            found += [(node.lineno, m) for m in FLAG.findall(node.value)]
    return found


def test_the_scan_sees_library_files() -> None:
    names = {p.name for p in _library_files()}
    assert {"api.py", "plan.py", "run.py"} <= names
    assert not any(p.name == "cli.py" or "cli" in p.parts for p in _library_files())


@pytest.mark.parametrize("path", _library_files(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_library_string_names_a_flag(path: Path) -> None:
    assert flags_named(path) == []


def test_the_scan_finds_a_flag(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text(
        '"""Docstrings may say --max-omega."""\nx = f"raise --max-omega {1}"\ny = "---"\n'
    )
    assert flags_named(bad) == [(2, "--max-omega")]
