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

__all__ = [
    "LogError",
    "NoSolutionError",
    "ResultError",
    "ScenarioError",
    "ShapeError",
    "TactlocError",
    "__version__",
]
