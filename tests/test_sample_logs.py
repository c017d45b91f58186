"""The bundled sample logs are current: each equals what its scenario produces today.

"Equals" is structural and exact (channels, schemas, message counts, log and
publish times, metadata, every message's fields and their order, integers and
strings) and numerical to a tolerance per log: the simulator integrates the
rolling ODE with scipy's DOP853 and evaluates the outline through scipy's
splines, whose last digits depend on the numpy/scipy versions and the CPU
(seen: 2.6e-10 relative on 506 of 1803 messages of the clover log between two
machines). The noise itself is drawn from a seeded generator and is exact.
Refresh the logs with ``sample_logs/regenerate.sh``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from tactloc.api import simulate_log
from tests.compare import Tolerance, mismatch
from tests.conftest import SAMPLE_LOGS

SCENARIOS = sorted((SAMPLE_LOGS / "scenarios").glob("*.yaml"))


#: The default: 4000x the largest difference seen between machines (2.6e-10
#: relative), still a million times below the logs' own noise (1e-4 rad and up)
#: and far below anything a localization could notice; atol is a picometre /
#: a picoradian, for values that pass through zero.
DEFAULT_TOLERANCE = Tolerance(
    1e-6, 1e-12, "integration and spline rounding differ between library versions and CPUs"
)

#: Per log, where it needs another value (none does today; a log whose
#: simulation amplifies rounding, e.g. near a tangency, would get one here with
#: its reason).
TOLERANCES: dict[str, Tolerance] = {}


@dataclass(frozen=True)
class Records:
    """A log's content in the order written: structure and message payloads."""

    channels: list[tuple[str, str, str, str]]  # topic, encoding, schema name, schema data
    messages: list[tuple[str, int, int]]  # topic, log time, publish time
    payloads: list[Any]
    metadata: dict[str, dict[str, str]]


def records(path: Path) -> Records:
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        channels: dict[str, tuple[str, str, str, str]] = {}
        messages, payloads = [], []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None
            channels.setdefault(
                channel.topic,
                (
                    channel.topic,
                    channel.message_encoding,
                    schema.name,
                    schema.data.decode(),
                ),
            )
            messages.append((channel.topic, message.log_time, message.publish_time))
            payloads.append(json.loads(message.data))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return Records(list(channels.values()), messages, payloads, metadata)


def test_every_scenario_has_its_log_and_back() -> None:
    logs = {p.stem for p in SAMPLE_LOGS.glob("*.mcap")}
    assert logs == {p.stem for p in SCENARIOS}
    total = sum(p.stat().st_size for p in SAMPLE_LOGS.glob("*.mcap"))
    assert total < 1_000_000


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda p: p.stem)
def test_sample_log_is_current(tmp_path: Path, scenario: Path) -> None:
    out = tmp_path / f"{scenario.stem}.mcap"
    simulate_log(scenario, out)
    new, old = records(out), records(SAMPLE_LOGS / f"{scenario.stem}.mcap")
    assert new.channels == old.channels
    assert new.metadata == old.metadata
    assert new.messages == old.messages
    tol = TOLERANCES.get(scenario.stem, DEFAULT_TOLERANCE)
    bad = [
        f"message {i} ({topic}){found}"
        for i, ((topic, _, _), a, b) in enumerate(zip(new.messages, new.payloads, old.payloads))
        if (found := mismatch(a, b, tol))
    ]
    assert not bad, f"{len(bad)} messages differ beyond {tol}; the first: {bad[0]}"


@pytest.mark.parametrize(
    ("a", "b", "found"),
    [
        ({"x": 1.0}, {"x": 1.0 + 1e-9}, None),
        ({"x": 1.0}, {"x": 1.001}, ".x: 1.0 != 1.001"),
        ({"x": 1.0, "y": 2.0}, {"y": 2.0, "x": 1.0}, "fields"),
        ({"t": {"sec": 1}}, {"t": {"sec": 2}}, ".t.sec: 1 != 2"),
        ({"x": 1}, {"x": 1.0}, "differ in type"),
        ({"v": [1.0, 2.0]}, {"v": [1.0]}, ".v"),
        ({"v": [0.0]}, {"v": [1e-13]}, None),
        ({"k": "a"}, {"k": "b"}, ".k: 'a' != 'b'"),
        ({"k": "chi2 12.34 of 10"}, {"k": "chi2 12.35 of 10"}, None),
        ({"k": "chi2 12.34 of 10"}, {"k": "chi2 13.34 of 10"}, "the number 12.34 != 13.34"),
        ({"k": "chi2 12 of 10"}, {"k": "chi2 of 10"}, ".k"),
    ],
)
def test_the_comparison_itself(a: Any, b: Any, found: str | None) -> None:
    got = mismatch(a, b, DEFAULT_TOLERANCE)
    if found is None:
        assert got is None
    else:
        assert got is not None
        assert found in got
