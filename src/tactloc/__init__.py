"""tactloc: where tactile rolling fingers are on a known planar curved object.

The package is layered: :mod:`tactloc.geometry` (and the other numerical modules)
never touch files; :mod:`tactloc.io` turns documents into core types;
:mod:`tactloc.cli` parses arguments, calls one library function and prints.

Importing :mod:`tactloc` itself is cheap (no numpy/scipy import).
"""

from tactloc.errors import (
    LogError,
    NoSolutionError,
    ResultError,
    ScenarioError,
    ShapeError,
    TactlocError,
)

__version__ = "0.1.0"

#: The Python API's names at the top level, imported when first used (so that
#: ``import tactloc`` stays cheap): name -> module.
_LAZY = {"Localizer": "tactloc.localize.online", "Sample": "tactloc.localize.online"}

__all__ = [
    "Localizer",
    "LogError",
    "NoSolutionError",
    "ResultError",
    "Sample",
    "ScenarioError",
    "ShapeError",
    "TactlocError",
    "__version__",
]


def __getattr__(name: str) -> object:
    """``tactloc.Localizer`` and ``tactloc.Sample`` (:mod:`tactloc.localize.online`)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'tactloc' has no attribute {name!r}")
