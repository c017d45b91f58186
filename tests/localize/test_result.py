"""Unit tests of the result types' own rules (what counts as ambiguous, and its words)."""

from __future__ import annotations

from tactloc.localize.noise import Noise
from tactloc.localize.result import Candidate, Contact, Localization


def _candidate(feasible: bool = True, span: tuple[float, float] | None = None) -> Candidate:
    k = Contact(0, 0.006, 0.01, 0.02, 1e-4, (0.0, 0.0), (0.0, 0.0), span, span)
    return Candidate(0.004, 100.0, 98, feasible, (k,))


def _loc(*cands: Candidate) -> Localization:
    return Localization(1, False, 0, 0.0, 1.0, 100, "search", Noise(0.004, 0.0005), cands)


def test_ambiguity_counts_feasible_candidates_and_continua() -> None:
    point, arc = _candidate(), _candidate(span=(0.01, 0.05))
    assert not _loc(point, _candidate(feasible=False)).ambiguous
    assert _loc(point, point).ambiguity() == "2 feasible candidates fit the readings"
    one = _loc(arc, _candidate(feasible=False))
    assert one.ambiguous
    assert one.ambiguity() == (
        "1 feasible candidate fits the readings (it is a continuum: the contacts rolled only "
        "along arcs or straight edges, anywhere on which the readings fit equally)"
    )
    assert (
        _loc(point, arc, arc)
        .ambiguity()
        .startswith("3 feasible candidates fit the readings (2 of them continua: ")
    )
