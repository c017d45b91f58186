"""``LOG SHAPE REPEATS``: localize LOG on SHAPE REPEATS times in one process (for
``benchmarks/instructions.sh``); refusals count like answers."""

import contextlib
import sys
from pathlib import Path

from tactloc.api import localize
from tactloc.errors import TactlocError
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape

log, shape, repeats = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
profile = Profile(load_shape(shape).curve)
for _ in range(repeats):
    with contextlib.suppress(TactlocError):
        localize(log, shape, profile=profile)
