"""Helpers shared by the log tests: a hand-rolled format-1 writer built on the plain mcap API."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mcap.writer import Writer

SCHEMA = {"type": "object", "properties": {"timestamp": {"type": "object"}}}


def write_raw(
    path: Path,
    metadata: dict[str, str] | None,
    messages: list[tuple[str, int, Any]],
    encoding: str = "json",
) -> None:
    """Write (topic, t_ns, payload) messages with the plain mcap writer, in the given order."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("x", "jsonschema", json.dumps(SCHEMA).encode())
        chans: dict[str, int] = {}
        for topic, t, payload in messages:
            if topic not in chans:
                chans[topic] = w.register_channel(topic, encoding, sid)
            data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
            w.add_message(chans[topic], log_time=t, publish_time=t, data=data)
        if metadata is not None:
            w.add_metadata("tactloc", metadata)
        w.finish()


def stamp(t: int) -> dict[str, int]:
    return {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}
