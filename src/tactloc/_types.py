"""Array type aliases and small callable types shared by every module."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "FloatArray", "IntArray", "Progress"]

#: float64 array of any shape
FloatArray = NDArray[np.float64]
#: int64 array of any shape
IntArray = NDArray[np.int64]
#: boolean array of any shape
BoolArray = NDArray[np.bool_]
#: ``progress(done, total)``: called while a long job runs (bytes read, logs done, ...)
Progress = Callable[[int, int], None]
