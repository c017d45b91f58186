"""Shared fixtures: paths to the bundled shapes and sample logs."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHAPES = ROOT / "shapes"
SAMPLE_LOGS = ROOT / "sample_logs"


@pytest.fixture(scope="session")
def shapes_dir() -> Path:
    return SHAPES


def shape_paths() -> list[Path]:
    return sorted(SHAPES.glob("*.yaml"))
