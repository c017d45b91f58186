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


def test_the_batched_runs_follow_the_same_rules_seed_by_seed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``fit._batched_solve`` (the search's seeds, all at once) gives each seed the runs
    ``_solve`` gives it alone: one for a seed stalled far above the limit or hopeless,
    the whole budget for one still falling or near the limit; and hands the seeds still
    going to MINPACK once fewer than BATCH_MIN_SEEDS are."""
    limit = 100.0
    # per seed: (level every run, stalled every run)
    behaviour = {0: (500.0, True), 1: (3000.0, False), 2: (150.0, True), 3: (1e6, False)}
    behaviour.update({4: (3000.0, False), 5: (150.0, False)})
    runs = dict.fromkeys(behaviour, 0)

    def fake_lm(pm, x, w, tol):  # type: ignore[no-untyped-def]
        ids = x[:, 0].astype(int)
        for i in ids:
            runs[int(i)] += 1
        level = np.array([behaviour[int(i)][0] for i in ids])
        stalled = np.array([behaviour[int(i)][1] for i in ids])
        return x, np.zeros(ids.size, dtype=bool), level, stalled

    monkeypatch.setattr(fit, "_batched_lm", fake_lm)
    x = np.array([[float(k), 0.0] for k in behaviour])
    _, hopeless, alone = fit._batched_solve(None, x, np.ones_like(x), limit, 1e-8)  # type: ignore[arg-type]
    budget = 1 + fit.FIT_MAX_EVALUATIONS // fit.SEED_EVALUATIONS
    assert runs[0] == 1  # stalled at 5x the limit
    assert runs[3] == 1  # hopeless
    assert hopeless.tolist() == [False, False, False, True, False, False]
    # the other four go on together while at least BATCH_MIN_SEEDS do: the whole budget
    assert fit.BATCH_MIN_SEEDS <= 4
    assert all(runs[k] == budget for k in (1, 2, 4, 5))
    assert not alone.any()
    # with two still going after the first run, those two go on one by one
    runs.update(dict.fromkeys(behaviour, 0))
    x2 = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [2.0, 0.0]])
    monkeypatch.setattr(fit, "BATCH_MIN_SEEDS", 3)
    _, hopeless2, alone2 = fit._batched_solve(None, x2, np.ones_like(x2), limit, 1e-8)  # type: ignore[arg-type]
    assert alone2.tolist() == [False, True, False, True]  # seeds 1 and 2: still going
    assert runs[1] == 1
    assert runs[2] == 1
    assert not hopeless2[[1, 3]].any()
