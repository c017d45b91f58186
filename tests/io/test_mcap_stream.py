"""Locating a chunk's messages: from its message indexes (checked against the chunk's bytes)
and by walking them one by one must agree, and indexes that do not check out are not used."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, MessageIndex

from tactloc.io.mcap_stream import Block, blocks, messages_of, messages_of_blocks
from tests.conftest import ROOT

SAMPLES = sorted((ROOT / "sample_logs").glob("*.mcap"))


def _blocks(path: Path) -> list[Block]:
    with open(path, "rb") as fh:
        return [b for b in blocks(fh, str(path), []) if isinstance(b, Block)]


def _merged(walks: list) -> dict:  # type: ignore[type-arg]
    out: dict[int, tuple[list[bytes], list[int]]] = {}
    for walked, _ in walks:
        for channel, (payloads, times) in walked.items():
            got = out.setdefault(channel, ([], []))
            got[0].extend(payloads)
            got[1].extend(times)
    return out


@pytest.mark.parametrize("path", SAMPLES, ids=[p.stem for p in SAMPLES])
def test_indexes_and_walk_agree_on_the_samples(path: Path) -> None:
    batch = _blocks(path)
    assert batch
    assert all(b.indexes for b in batch)
    walks = [messages_of(b.data) for b in batch]
    assert all(w is not None for w in walks)
    for block, walk in zip(batch, walks, strict=True):
        assert messages_of_blocks([block]) == walk
    together = messages_of_blocks(batch)
    assert together is not None
    assert together[0] == _merged(walks)  # type: ignore[arg-type]
    assert together[1] == [r for w in walks for r in w[1]]  # type: ignore[index]


def _message(channel: int, t: int, payload: bytes) -> bytes:
    return struct.pack("<BQHIQQ", 0x05, 22 + len(payload), channel, 0, t, t) + payload


def _channel(cid: int) -> bytes:
    builder = RecordBuilder()
    Channel(id=cid, schema_id=0, topic=f"/t{cid}", message_encoding="json", metadata={}).write(
        builder
    )
    return builder.end()


def _index(channel: int, entries: list[tuple[int, int]]) -> bytes:
    builder = RecordBuilder()
    MessageIndex(channel_id=channel, records=entries).write(builder)
    return builder.end()[9:]  # the body, as Block keeps it


def _chunk(
    parts: list[tuple[str, int, bytes]],
) -> tuple[bytes, dict[int, list[tuple[int, int]]]]:
    """Chunk bytes of ("m", channel, payload) messages and ("c", id, b"") channel records, and
    the true (log time, offset) index entries per channel."""
    data = b""
    entries: dict[int, list[tuple[int, int]]] = {}
    for t, (kind, cid, payload) in enumerate(parts):
        if kind == "m":
            entries.setdefault(cid, []).append((t, len(data)))
            data += _message(cid, t, payload)
        else:
            data += _channel(cid)
    return data, entries


def _indexes(entries: dict[int, list[tuple[int, int]]]) -> list[bytes]:
    return [_index(c, e) for c, e in entries.items()]


PARTS = [("c", 1, b""), ("m", 1, b'{"a": 1}'), ("c", 2, b""), ("m", 2, b"{}"), ("m", 1, b"[2]")]


def test_channel_records_between_messages_are_walked() -> None:
    data, entries = _chunk(PARTS)
    got = messages_of_blocks([Block(None, data, _indexes(entries))])
    assert got is not None
    assert got == messages_of(data)
    assert got[0] == {1: ([b'{"a": 1}', b"[2]"], [1, 4]), 2: ([b"{}"], [3])}
    assert [r.id for r in got[1]] == [1, 2]


def _tampered(kind: str) -> list[bytes]:
    data, entries = _chunk(PARTS)
    e = {c: list(v) for c, v in entries.items()}
    if kind == "missing":
        e[1] = e[1][:1]
    elif kind == "shifted":
        e[1][0] = (e[1][0][0], e[1][0][1] + 1)
    elif kind == "twice":
        e[2].append(e[1][0])
    elif kind == "past the end":
        e[2].append((9, len(data) + 10))
    elif kind == "inside a record":
        e[2].append((9, e[1][0][1] + 20))
    elif kind == "bad length":
        bodies = _indexes(e)
        return [bodies[0][:2] + struct.pack("<I", 999) + bodies[0][6:], *bodies[1:]]
    elif kind == "none":
        return []
    return _indexes(e)


@pytest.mark.parametrize(
    "kind", ["missing", "shifted", "twice", "past the end", "inside a record", "bad length", "none"]
)
def test_indexes_that_do_not_check_out_are_not_used(kind: str) -> None:
    data, _ = _chunk(PARTS)
    assert messages_of_blocks([Block(None, data, _tampered(kind))]) is None
    assert messages_of(data, _tampered(kind)) == messages_of(data)  # the walk instead


def test_a_channel_record_after_its_messages_is_left_to_the_record_reader() -> None:
    data, entries = _chunk([("m", 1, b"{}"), ("c", 1, b""), ("m", 1, b"{}")])
    assert messages_of_blocks([Block(None, data, _indexes(entries))]) is None
    assert messages_of(data) is None


def test_a_record_may_not_run_into_the_next_chunk() -> None:
    """Two chunks located together: the first one's index claims a record longer than the
    chunk (its bytes would run into the next chunk's)."""
    first, e1 = _chunk([("m", 1, b"{}")])
    second, e2 = _chunk([("m", 1, b"{}")])
    cut = first[:-1]  # the record now ends one byte into the second chunk
    blocks_ = [Block(None, cut, _indexes(e1)), Block(None, second, _indexes(e2))]
    assert messages_of_blocks(blocks_) is None
    whole = [Block(None, first, _indexes(e1)), Block(None, second, _indexes(e2))]
    got = messages_of_blocks(whole)
    assert got is not None
    assert got[0] == {1: ([b"{}", b"{}"], [0, 0])}
