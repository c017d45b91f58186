"""A seed's Levenberg-Marquardt runs (:func:`tactloc.localize.fit._solve` with a limit):
when a run stalls far above the limit, no further run is given."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from tactloc.localize import fit


def test_stalled_is_a_second_half_that_fell_by_less_than_the_fraction() -> None:
    assert fit._stalled([10.0, 9.0, 8.0, 7.99, 7.99, 7.99])
    assert not fit._stalled([10.0, 9.0, 8.0, 7.0, 6.0, 5.0])
    assert not fit._stalled([])
    assert not fit._stalled([3.0])
    assert not fit._stalled([float("inf"), float("inf"), 5.0])  # nothing finite before
    # rejected trial steps (higher values) do not count: the least value so far does
    assert fit._stalled([10.0, 8.0, 50.0, 7.995, 60.0, 7.999])


def _runs(levels: Iterator[float], limit: float, monkeypatch: pytest.MonkeyPatch) -> int:
    """How many runs ``_solve`` gives a seed whose evaluations' chi2 follow ``levels``
    (ten evaluations a run, none converging)."""
    runs = 0

    def fake_lm(res, jac, x, budget, tol):  # type: ignore[no-untyped-def]
        nonlocal runs
        runs += 1
        z = np.zeros(1)
        for _ in range(10):
            z = res(x)
        return x, z, False

    monkeypatch.setattr(fit, "_lm", fake_lm)

    def res(x: np.ndarray) -> np.ndarray:
        return np.array([np.sqrt(next(levels))])

    fit._solve(res, lambda x: np.ones((1, 1)), np.zeros(1), None, limit=limit)
    return runs


def test_a_run_that_stalls_far_above_the_limit_gets_no_further_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    flat = iter([500.0] * 100)  # 5x the limit, not falling
    assert _runs(flat, 100.0, monkeypatch) == 1
    falling = iter(np.geomspace(4000.0, 300.0, 100))  # still falling 5 % a run's half
    assert _runs(falling, 100.0, monkeypatch) == 1 + fit.FIT_MAX_EVALUATIONS // fit.SEED_EVALUATIONS
    near = iter([150.0] * 100)  # within FAR_FACTOR of the limit: it may still fit
    assert _runs(near, 100.0, monkeypatch) == 1 + fit.FIT_MAX_EVALUATIONS // fit.SEED_EVALUATIONS
    hopeless = iter([1e6] * 100)
    assert _runs(hopeless, 100.0, monkeypatch) == 1
