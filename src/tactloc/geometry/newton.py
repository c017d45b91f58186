"""Vectorized Newton's method for two equations in two unknowns, with a step limit."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tactloc._types import FloatArray

__all__ = ["System2", "newton_2x2"]

#: residuals (f1, f2) and Jacobian entries (j11, j12, j21, j22) at (x, y), all shape (M,)
System2 = Callable[[FloatArray, FloatArray], tuple[FloatArray, ...]]


def newton_2x2(
    system: System2,
    x: FloatArray,
    y: FloatArray,
    max_step: float,
    iterations: int,
    converged: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Run up to ``iterations`` Newton steps from every (x, y); steps longer than
    ``max_step`` are shortened to it (a start that far from a root was not in its
    basin). Singular Jacobians leave the point where it is. Stops early once every
    step is at most ``converged``. Returns the final points (the caller checks the
    residuals)."""
    x = np.asarray(x, dtype=float).copy()
    y = np.asarray(y, dtype=float).copy()
    for _ in range(iterations):
        f1, f2, j11, j12, j21, j22 = system(x, y)
        det = j11 * j22 - j12 * j21
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (j22 * f1 - j12 * f2) / det
            dy = (-j21 * f1 + j11 * f2) / det
        step = np.hypot(dx, dy)
        ok = np.isfinite(step)
        scale = np.where(ok & (step > max_step), max_step / np.where(step > 0, step, 1.0), 1.0)
        x = x - np.where(ok, dx * scale, 0.0)
        y = y - np.where(ok, dy * scale, 0.0)
        if converged > 0 and not np.any(np.where(ok, step, 0.0) > converged):
            break
    return x, y
