"""Periodic quantities: angles, arc lengths on a closed outline, cyclic runs.

One convention everywhere: a wrapped angle lies in [-pi, pi), a wrapped
arc-length difference in [-P/2, P/2).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from tactloc._types import BoolArray, FloatArray

__all__ = ["cyclic_difference", "runs", "wrap_angle"]


def wrap_angle(x: ArrayLike) -> FloatArray:
    """Angles (rad) wrapped to [-pi, pi); same shape as ``x``."""
    return np.asarray(np.mod(np.asarray(x, dtype=float) + math.pi, 2 * math.pi) - math.pi)


def cyclic_difference(a: ArrayLike, b: ArrayLike, period: float) -> FloatArray:
    """``a - b`` wrapped to [-period/2, period/2): the signed shortest way from b to a."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return np.asarray(np.mod(d + period / 2, period) - period / 2)


def runs(mask: BoolArray, min_len: int) -> list[tuple[int, int]]:
    """Cyclic runs of True of at least ``min_len`` samples, as (first, last) indices.

    A run that wraps past the end has ``last >= mask.size`` (take it modulo the
    size); an all-True mask is the one run ``(0, n)``.
    """
    n = mask.size
    if mask.all():
        return [(0, n)]
    if not mask.any():
        return []
    # rotate so that index 0 is False, find runs, rotate back
    shift = int(np.flatnonzero(~mask)[0])
    m = np.roll(mask, -shift).astype(np.int8)
    d = np.diff(np.r_[0, m, 0])
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    out = []
    for a, b in zip(starts, ends, strict=True):  # runs, not samples
        if b - a + 1 >= min_len:
            out.append((int(a + shift), int(b + shift)))
    return out
