"""Imports only go downward (docs/architecture.md): no module imports one of a higher layer.

Lazy imports inside functions count too: a layer is what a module may use at all.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGE = ROOT / "src" / "tactloc"

#: (module prefix, layer); the longest matching prefix decides.
LAYERS = [
    ("tactloc", 0),  # __init__
    ("tactloc.errors", 0),
    ("tactloc._types", 0),
    ("tactloc.defaults", 0),
    ("tactloc.geometry", 1),
    ("tactloc.kinematics", 2),
    ("tactloc.series", 3),
    ("tactloc.simulate", 4),
    ("tactloc.localize", 5),
    ("tactloc.grasp", 5),
    ("tactloc.reports", 6),
    ("tactloc.io.output", 7),
    ("tactloc.io.files", 7),
    ("tactloc.io.fields", 7),
    ("tactloc.io.bags", 7),
    ("tactloc.views", 8),
    ("tactloc.plot", 8),
    ("tactloc.io", 9),
    ("tactloc.api", 10),
    ("tactloc.batch", 10),
    ("tactloc.recognition", 10),
    ("tactloc.figures", 11),
    ("tactloc.cli", 12),
]
#: Side by side in one layer, never importing each other.
APART = [("tactloc.localize", "tactloc.grasp")]


def layer(module: str) -> int:
    best = max((p for p, _ in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return dict(LAYERS)[best]


def modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((".".join(parts), path))
    return out


def imports(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append(node.module)
        elif isinstance(node, ast.Import):
            found += [a.name for a in node.names]
    return [m for m in found if m == "tactloc" or m.startswith("tactloc.")]


@pytest.mark.parametrize(("module", "path"), modules(), ids=[m for m, _ in modules()])
def test_imports_go_downward(module: str, path: Path) -> None:
    mine = layer(module)
    up = [m for m in imports(path) if layer(m) > mine]
    assert not up, f"{module} (layer {mine}) imports {up} from a higher layer"
    for a, b in APART:
        for x, y in ((a, b), (b, a)):
            if module.startswith(x):
                assert not [m for m in imports(path) if m.startswith(y)], f"{module} imports {y}"


def test_every_module_has_a_layer() -> None:
    assert len(modules()) > 40
    for module, _ in modules():
        layer(module)
