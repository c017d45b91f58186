"""Ground truth helpers for localization tests."""

from __future__ import annotations

from tactloc.series import TactileLog


def true_s(log: TactileLog, finger: int, t_ref_ns: int, t: float, perimeter: float) -> float:
    """The simulated contact arc length of ``finger`` at ``t`` seconds after ``t_ref_ns``."""
    gt = log.ground_truth
    assert gt is not None
    return gt.contact_at(finger, t_ref_ns + t * 1e9, perimeter)


def arc_distance(a: float, b: float, perimeter: float) -> float:
    d = (a - b) % perimeter
    return min(d, perimeter - d)
