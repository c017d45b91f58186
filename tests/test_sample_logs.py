"""The bundled sample logs are current: each equals what its scenario produces today."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from tactloc.api import simulate_log
from tests.conftest import SAMPLE_LOGS

SCENARIOS = sorted((SAMPLE_LOGS / "scenarios").glob("*.yaml"))


def records(path: Path) -> tuple[list[tuple[str, int, bytes]], dict[str, dict[str, str]]]:
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        msgs = [
            (c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)
        ]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return msgs, meta


def test_every_scenario_has_its_log_and_back() -> None:
    logs = {p.stem for p in SAMPLE_LOGS.glob("*.mcap")}
    assert logs == {p.stem for p in SCENARIOS}
    total = sum(p.stat().st_size for p in SAMPLE_LOGS.glob("*.mcap"))
    assert total < 1_000_000


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda p: p.stem)
def test_sample_log_is_current(tmp_path: Path, scenario: Path) -> None:
    out = tmp_path / f"{scenario.stem}.mcap"
    simulate_log(scenario, out)
    assert records(out) == records(SAMPLE_LOGS / f"{scenario.stem}.mcap")
