"""Measured outline points: CSV, whitespace-separated text or NumPy ``.npy`` -> (m, 2) array.

Lengths are metres, like every length in tactloc. Text files hold one point a
line, ``x, y`` or ``x y`` (a first line that is not numbers is a header;
``#`` starts a comment); ``.npy`` files hold one array of shape (m, 2), read
without pickles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactloc._types import FloatArray
from tactloc.errors import ShapeError
from tactloc.io.files import read_text

__all__ = ["MAX_POINTS_FILE_BYTES", "read_points"]

#: Largest points file read (a dense scan is a few megabytes).
MAX_POINTS_FILE_BYTES = 256 * 1024 * 1024


def read_points(path: str | Path) -> FloatArray:
    """The points of ``path`` as an (m, 2) array of metres.

    Raises
    ------
    ShapeError
        The file cannot be read, or a line (or the array) is not pairs of numbers.
    """
    p = Path(path)
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except FileNotFoundError:
            raise ShapeError(f"{p}: no such file") from None
        except (OSError, ValueError) as exc:
            raise ShapeError(f"{p}: not a NumPy array file ({exc})") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or not np.issubdtype(arr.dtype, np.number):
            raise ShapeError(
                f"{p}: the array has shape {arr.shape} and type {arr.dtype}: points are an "
                "(m, 2) array of numbers (x, y in metres)"
            )
        return np.asarray(arr, dtype=float)
    text = read_text(p, "points", ShapeError, MAX_POINTS_FILE_BYTES)
    rows: list[tuple[float, float]] = []
    first = True
    for number, line in enumerate(text.splitlines(), start=1):  # one point a line
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parts = body.replace(",", " ").replace(";", " ").split()
        header, first = first, False
        try:
            values = [float(v) for v in parts]
        except ValueError:
            if header:
                continue  # a header line
            raise ShapeError(f"{p}: line {number}: {body!r} is not two numbers (x, y)") from None
        if len(values) != 2:
            raise ShapeError(
                f"{p}: line {number}: {body!r} has {len(values)} numbers: a point is two (x, y)"
            )
        rows.append((values[0], values[1]))
    if not rows:
        raise ShapeError(f"{p}: no points (one `x, y` or `x y` a line, metres)")
    return np.array(rows, dtype=float)
