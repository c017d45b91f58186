"""CLI outputs on the samples equal their golden copies (structure exact, numbers to a tolerance)."""

from __future__ import annotations

import pytest

from tests.compare import mismatch
from tests.golden_cases import CASES, golden, run_case, tolerance


@pytest.mark.parametrize("name", sorted(CASES))
def test_output_equals_its_golden_copy(name: str) -> None:
    want = golden(name)
    assert want["args"] == CASES[name], (
        "the case changed: refresh with python3 -m tests.golden_cases"
    )
    got = run_case(name)
    for doc in (*got["documents"], *want["documents"]):
        doc.pop("tactloc_version", None)
    tol = tolerance(name)
    found = mismatch(got, want, tol)
    assert found is None, f"{name}: {found} (tolerance: {tol.why})"
