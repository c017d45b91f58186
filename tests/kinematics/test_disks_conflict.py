"""The one overlap/crossing check (simulate, localize and grasp all use it)."""

from __future__ import annotations

import numpy as np
import pytest

from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import disks_conflict
from tests.conftest import SHAPES


@pytest.fixture(scope="module")
def ellipse() -> Profile:
    return Profile(load_shape(SHAPES / "ellipse.yaml").curve, 2048)


def test_far_apart_disks_have_no_conflict(ellipse: Profile) -> None:
    p = ellipse.perimeter
    s0 = np.linspace(0.0, 0.05, 30)
    assert disks_conflict(ellipse, s0, s0 + p / 2, (0.005, 0.005)) is None


def test_contacts_that_cross_are_named_at_the_first_crossing(ellipse: Profile) -> None:
    s0 = np.linspace(0.0, 0.1, 101)
    s1 = np.linspace(0.05, 0.0, 101)  # finger 1 runs back through finger 0
    bad = disks_conflict(ellipse, s0, s1, (1e-4, 1e-4))
    assert bad is not None
    assert bad.kind == "cross"
    assert s1[bad.index] - s0[bad.index] < 0 <= s1[bad.index - 1] - s0[bad.index - 1]


def test_disks_that_overlap_before_crossing_are_named_when_they_first_touch(
    ellipse: Profile,
) -> None:
    s0 = np.linspace(0.0, 0.038, 381)
    s1 = np.full(381, 0.04)
    bad = disks_conflict(ellipse, s0, s1, (0.005, 0.005))
    assert bad is not None
    assert bad.kind == "overlap"
    assert bad.gap < 0.01
    d_before = disks_conflict(ellipse, s0[: bad.index], s1[: bad.index], (0.005, 0.005))
    assert d_before is None
