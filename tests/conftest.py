"""Shared fixtures: paths to the bundled shapes and sample logs."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests draw the same examples on every run (and every xdist worker): a CI
# run is repeatable, and exploring new examples is a deliberate local run
# (HYPOTHESIS_PROFILE=explore). Exploring found, on 2026-12-19, a random spline
# with two inflections 9 um apart (curvature dipping to -5e-5 /m between them),
# closer than the profile's grid step (28 um): the grid-based finder sees neither.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# Profiles are kept on disk between processes (tactloc.io.profile_cache): the suite
# (and the CLI it starts) uses a cache of its own, fresh for each test process, so
# that no run reads a user's cache and every profile read back is one this run built.
os.environ["TACTLOC_CACHE_DIR"] = _CACHE = tempfile.mkdtemp(prefix="tactloc-test-cache-")
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)

ROOT = Path(__file__).resolve().parents[1]
SHAPES = ROOT / "shapes"
SAMPLE_LOGS = ROOT / "sample_logs"


@pytest.fixture(scope="session")
def shapes_dir() -> Path:
    return SHAPES


def shape_paths() -> list[Path]:
    return sorted(SHAPES.glob("*.yaml"))
