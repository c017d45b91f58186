"""A salvaging pass over an MCAP file's records, shared by every log reader.

:func:`records` yields the records in file order with chunks opened, one
non-seeking pass (:class:`mcap.stream_reader.StreamReader`, CRCs checked), so
memory is bounded by the data kept; damage ends the pass or skips a chunk with
a note instead of failing. :func:`summary_records` reads the summary's schemas
and channels when they are intact.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Callable, Generator, Iterator
from typing import IO, Any

import numpy as np

from tactloc._types import Progress
from tactloc.errors import LogError

__all__ = [
    "MAX_RECORD_BYTES",
    "Block",
    "blocks",
    "messages_of",
    "messages_of_blocks",
    "records",
    "summary_records",
    "tail_records",
]


#: Largest record the reader loads: far above any chunk tactloc or ROS 2 writes,
#: small enough that a corrupted length field cannot ask for gigabytes.
MAX_RECORD_BYTES = 256 * 2**20


def records(
    fh: IO[bytes], source: str, notes: list[str], progress: Progress | None = None
) -> Iterator[Any]:
    """Records in file order, chunks opened; damage ends the pass with a note.

    A chunk whose CRC does not match, or that cannot be decompressed, is skipped
    with a note and reading goes on with the next record (the records around it
    are intact: the chunk's length is in its header). A damaged record header
    (a cut file, a corrupt length) ends the pass: everything before it is kept.
    A data-section CRC mismatch is noted.
    """
    from mcap.records import Chunk
    from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

    total = _size(fh)
    reader = StreamReader(
        fh, emit_chunks=True, validate_crcs=True, record_size_limit=MAX_RECORD_BYTES
    )
    it = iter(reader.records)
    count = 0
    bad_chunks = 0
    while True:
        try:
            rec = next(it)
        except StopIteration:
            break
        except CRCValidationError as exc:
            if not bad_chunks:  # a skipped chunk already explains the mismatch
                notes.append(
                    f"{source}: CRC mismatch: the data section fails its check ({exc}); the "
                    "file was altered after it was written, its messages were used as read"
                )
            break
        except Exception as exc:  # mcap, struct and the decompressors raise their own types
            detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            if count == 0:
                raise LogError(f"{source}: not an MCAP file ({detail})") from None
            notes.append(
                f"{source}: the file is damaged or truncated after {count} records ({detail}); "
                "using the messages before the damage"
            )
            break
        count += 1
        if isinstance(rec, Chunk):
            try:
                inner = breakup_chunk(rec, validate_crc=True)
            except Exception as exc:  # a CRC mismatch, or a chunk that does not decompress
                bad_chunks += 1
                notes.append(_chunk_note(source, rec, exc))
                continue
            yield from inner
        else:
            yield rec
        if progress is not None and total:
            progress(fh.tell(), total)


class Block:
    """A chunk's decompressed, CRC-checked records (``data``), the chunk itself, and the
    bodies of the message index records that follow it (``indexes``: unchecked hints
    of where its messages start, which :func:`messages_of` verifies against ``data``)."""

    __slots__ = ("chunk", "data", "indexes")

    def __init__(self, chunk: Any, data: bytes, indexes: list[bytes] | None = None) -> None:
        self.chunk = chunk
        self.data = data
        self.indexes = indexes if indexes is not None else []


def blocks(
    fh: IO[bytes], source: str, notes: list[str], progress: Progress | None = None
) -> Iterator[Any]:
    """As :func:`records`, but each chunk comes as one :class:`Block` (its records' bytes,
    decompressed and checked against the chunk's CRC), for readers that walk the
    messages in bulk (:func:`messages_of`); damage is handled as there.

    The top-level records are walked here rather than by
    :class:`mcap.stream_reader.StreamReader`, which parses every message index
    entry and updates the data section's CRC read by read (together about 4 us a
    message): headers and bodies are read whole, the message indexes kept as
    bytes with their chunk (a block comes once the record after them is read),
    the CRC taken over each record at once, and the data section's checked at
    its end record, where the pass stops (the summary after it holds nothing a
    reader of the data needs: :func:`summary_records` reads it).
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, DataEnd, Message, Metadata, Schema

    def parsed(op: int, body: bytes) -> Any:
        stream = ReadDataStream(io.BytesIO(body))
        if op == _MESSAGE_OPCODE:
            return Message.read(stream, len(body))
        return _PARSERS[op][1](stream) if op in _PARSERS else None

    _PARSERS.update(
        {
            0x03: ("schema", Schema.read),
            0x04: ("channel", Channel.read),
            0x06: ("chunk", Chunk.read),
            0x0C: ("metadata", Metadata.read),
            0x0F: ("data end", DataEnd.read),
        }
    )
    total = _size(fh)
    magic = fh.read(len(_MAGIC))
    if magic != _MAGIC:
        detail = f"its first bytes are {magic!r}" if magic else "it is empty"
        raise LogError(f"{source}: not an MCAP file ({detail})")
    crc = zlib.crc32(magic)
    count = 0
    bad_chunks = 0
    held: Block | None = None  # the last chunk, gathering its message indexes
    while True:
        head = fh.read(9)
        if not head:
            problem = "it ends without its footer"
        elif len(head) < 9:
            problem = "a record header is cut"
        else:
            op = head[0]
            length = int.from_bytes(head[1:], "little")
            if length > MAX_RECORD_BYTES:
                problem = f"a record claims {length} bytes, more than {MAX_RECORD_BYTES}"
            else:
                body = fh.read(length)
                problem = "a record is cut" if len(body) < length else ""
        if held is not None and (problem or op != _MESSAGE_INDEX_OPCODE):
            yield held
            held = None
            if progress is not None and total:
                progress(fh.tell(), total)
        if problem:
            if count == 0:
                raise LogError(f"{source}: not an MCAP file ({problem})") from None
            notes.append(
                f"{source}: the file is damaged or truncated after {count} records ({problem}); "
                "using the messages before the damage"
            )
            return
        if op == 0x0F:  # data end: its CRC covers everything before it
            end = DataEnd.read(ReadDataStream(io.BytesIO(body)))
            if end.data_section_crc not in (0, crc) and not bad_chunks:
                notes.append(
                    f"{source}: CRC mismatch: the data section fails its check (expected "
                    f"{end.data_section_crc}, got {crc}); the file was altered after it was "
                    "written, its messages were used as read"
                )
            return
        crc = zlib.crc32(body, zlib.crc32(head, crc))
        count += 1
        if op == _MESSAGE_INDEX_OPCODE:
            if held is not None:
                held.indexes.append(body)
            continue
        if op not in _PARSERS and op != _MESSAGE_OPCODE:
            continue  # message indexes, attachments, statistics: not needed
        try:
            rec = parsed(op, body)
        except Exception as exc:  # mcap, struct raise their own types
            detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            notes.append(
                f"{source}: the file is damaged or truncated after {count - 1} records "
                f"({detail}); using the messages before the damage"
            )
            return
        if isinstance(rec, Chunk):
            try:
                data = _decompressed(rec)
            except Exception as exc:
                bad_chunks += 1
                notes.append(_chunk_note(source, rec, exc))
                continue
            held = Block(rec, data)
        elif rec is not None:
            yield rec


#: The file's first (and last) bytes.
_MAGIC = b"\x89MCAP0\r\n"
#: Top-level records the bulk pass parses (opcode -> name, parser); filled on first use.
_PARSERS: dict[int, tuple[str, Any]] = {}


def tail_records(
    fh: IO[bytes],
    source: str,
    notes: list[str],
    *,
    idle_timeout: float,
    poll: float = 0.05,
    clock: Callable[[], float] | None = None,
    sleep: Callable[[float], None] | None = None,
) -> Generator[list[Any], None, bool]:
    """The records of an MCAP file that is still being written, as they appear: one list a
    complete top-level record (a chunk's records broken up and in it, CRC checked), so
    that a chunk's messages come together.

    A record not yet whole is waited for (checking every ``poll`` seconds); the pass
    ends at the data section's end (the writer finished), or when the file has not
    grown for ``idle_timeout`` seconds (a note says so). A damaged chunk is skipped
    with a note, as :func:`records` does.

    Returns
    -------
    bool
        The generator's return value (``yield from``): True when the writer finished
        the file (its data end or footer came), False when the pass ended early (idle,
        or a damaged record length).

    Raises
    ------
    LogError
        When the file does not start as an MCAP file (once it has its first bytes).
    """
    import time

    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Message, Metadata, Schema
    from mcap.stream_reader import breakup_chunk

    now = clock or time.monotonic
    wait = sleep or time.sleep
    parsers = {0x03: Schema.read, 0x04: Channel.read, 0x06: Chunk.read, 0x0C: Metadata.read}
    last_growth = now()
    seen = 0  # the most bytes the file has been seen to hold

    def read(n: int) -> bytes | None:
        """``n`` bytes, waiting while the file grows; None once it has not grown for
        ``idle_timeout`` seconds."""
        nonlocal last_growth, seen
        start = fh.tell()
        while True:
            data = fh.read(n)
            if start + len(data) > seen:
                seen, last_growth = start + len(data), now()
            if len(data) == n:
                return data
            fh.seek(start)
            if now() - last_growth > idle_timeout:
                return None
            wait(poll)

    magic = read(len(_MAGIC))
    if magic is None:
        notes.append(f"{source}: no MCAP data came within {idle_timeout:g} s")
        return False
    if magic != _MAGIC:
        raise LogError(f"{source}: not an MCAP file (its first bytes are {magic!r})")
    while True:
        head = read(9)
        body = None
        if head is not None:
            length = int.from_bytes(head[1:], "little")
            if length > MAX_RECORD_BYTES:
                notes.append(
                    f"{source}: a record claims {length} bytes, more than {MAX_RECORD_BYTES}; "
                    "the file is damaged there: the messages before it were used"
                )
                return False
            body = read(length)
        if head is None or body is None:
            notes.append(
                f"{source}: the file did not grow for {idle_timeout:g} s (the idle timeout) "
                "and has no end yet: followed up to there"
            )
            return False
        op = head[0]
        if op in (0x0F, 0x02):  # data end or footer: the writer finished
            return True
        if op == _MESSAGE_OPCODE:
            yield [Message.read(ReadDataStream(io.BytesIO(body)), len(body))]
            continue
        if op not in parsers:
            continue
        rec = parsers[op](ReadDataStream(io.BytesIO(body)))
        if isinstance(rec, Chunk):
            try:
                inner = list(breakup_chunk(rec, validate_crc=True))
            except Exception as exc:  # mcap and zstd raise their own types
                notes.append(_chunk_note(source, rec, exc))
                continue
            yield inner
            continue
        yield [rec]


def _chunk_note(source: str, chunk: Any, exc: Exception) -> str:
    """The note of a chunk that is skipped: a CRC mismatch, or damage."""
    from mcap.stream_reader import CRCValidationError

    span = f"t = {chunk.message_start_time} to {chunk.message_end_time} ns"
    if isinstance(exc, CRCValidationError):
        return (
            f"{source}: CRC mismatch in the chunk of messages from {span} ({exc}); "
            "its messages were skipped"
        )
    return (
        f"{source}: the chunk of messages from {span} is corrupt ({type(exc).__name__}: "
        f"{exc}); its messages were skipped"
    )


#: Message records (opcode, length, channel, sequence, log time, publish time).
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_OPCODE = 0x05
_MESSAGE_INDEX_OPCODE = 0x07


#: Opcodes of the records a chunk holds besides messages (MCAP spec).
_SCHEMA_OPCODE = 0x03
_CHANNEL_OPCODE = 0x04


#: Walked = per channel id the payloads and log times (ns) of its messages, and the
#: chunk's schema and channel records.
Walked = tuple[dict[int, tuple[list[bytes], list[int]]], list[Any]]


def messages_of(data: bytes, indexes: list[bytes] | None = None) -> Walked | None:
    """A chunk's records: per channel id the payloads and log times (ns) of its message
    records, in order, and its schema and channel records (parsed, in order); None when
    the chunk holds any other record, a truncated one, or a message before the channel
    record of its id (its records are then read one by one,
    :func:`mcap.stream_reader.breakup_chunk`, as their order requires).

    With the chunk's message indexes (``indexes``, :class:`Block`), the records are
    located from them in bulk (:func:`messages_of_blocks`); otherwise one pass of
    :mod:`struct` over the bytes: about a microsecond a message.
    """
    if indexes:
        walked = messages_of_blocks([Block(None, data, indexes)])
        if walked is not None:
            return walked
    return _walk(data, 0, len(data), {}, [])


def _walk(
    data: bytes,
    pos: int,
    end: int,
    out: dict[int, tuple[list[bytes], list[int]]],
    others: list[Any],
    *,
    messages: bool = True,
    positions: list[int] | None = None,
) -> Walked | None:
    """The records of ``data[pos:end]`` walked one by one into ``out`` and ``others``
    (:func:`messages_of`); with ``messages=False`` only schema and channel records may
    be there, and ``positions`` gets the offset of each."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema

    unpack = _MESSAGE_HEAD.unpack_from
    head = _MESSAGE_HEAD.size
    try:
        while pos < end:
            op, length, channel, _, log_time, _ = unpack(data, pos)
            stop = pos + 9 + length
            if stop > end:
                return None
            if op != _MESSAGE_OPCODE:
                if op not in (_SCHEMA_OPCODE, _CHANNEL_OPCODE):
                    return None
                body = ReadDataStream(io.BytesIO(data[pos + 9 : stop]))
                rec = Schema.read(body) if op == _SCHEMA_OPCODE else Channel.read(body)
                if op == _CHANNEL_OPCODE and rec.id in out:
                    return None
                others.append(rec)
                if positions is not None:
                    positions.append(pos)
                pos = stop
                continue
            if not messages:
                return None
            got = out.get(channel)
            if got is None:
                got = out[channel] = ([], [])
            got[0].append(data[pos + head : stop])
            got[1].append(log_time)
            pos = stop
    except (struct.error, EOFError, UnicodeDecodeError, ValueError):
        return None
    return out, others


#: A message record's head as numpy reads it (packed, as the file has it).
_HEAD_DTYPE = np.dtype(
    [("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
     ("log_time", "<u8"), ("publish_time", "<u8")]
)  # fmt: skip


def messages_of_blocks(batch: list[Block]) -> Walked | None:
    """:func:`messages_of` for consecutive chunks at once (their messages merged per
    channel, in file order), located from their message indexes; None unless every
    chunk has indexes and they check out.

    The indexes are only hints (no CRC covers them): their offsets are gathered, the
    records' heads read at once with numpy, and accepted only when every offset
    points at a message record inside its own chunk, and the records end to end
    cover each chunk, the gaps between them holding only schema and channel records
    (walked one by one, each before the messages of its channel). Working on many
    chunks at once shares numpy's fixed costs: about a tenth of a microsecond a
    message, against a microsecond for the walk.
    """
    from mcap.records import Channel

    parts = []
    ends = []
    base = 0
    for block in batch:
        if not block.indexes:
            return None
        pairs = []
        for body in block.indexes:  # channel (u16), byte length (u32), (log time, offset)s
            if int.from_bytes(body[2:6], "little") != len(body) - 6 or (len(body) - 6) % 16:
                return None
            pairs.append(body[6:])
        offsets = np.frombuffer(b"".join(pairs), "<u8")[1::2]
        if len(offsets) and offsets.max() >= len(block.data):
            return None
        parts.append(offsets.astype(np.int64) + base)
        base += len(block.data)
        ends.append(base)
    data = batch[0].data if len(batch) == 1 else b"".join(b.data for b in batch)
    size = len(data)
    at = np.sort(np.concatenate(parts)) if parts else np.zeros(0, np.int64)
    head = _MESSAGE_HEAD.size
    if not len(at) or at[-1] > size - head:
        return None
    raw = np.frombuffer(data, np.uint8)
    heads = raw[at[:, None] + np.arange(head)].view(_HEAD_DTYPE).ravel()
    if np.any(heads["op"] != _MESSAGE_OPCODE) or np.any(heads["length"] > size):
        return None
    stops = at + 9 + heads["length"].astype(np.int64)  # (fields copied out: packed is slow)
    # each chunk's end as an empty record, so that no record or gap crosses it
    chunk_ends = np.asarray(ends, np.int64)
    first = np.concatenate([at, chunk_ends])
    last = np.concatenate([stops, chunk_ends])
    order = np.lexsort((last, first))
    first, last = first[order], last[order]
    if np.any(last[:-1] > first[1:]):
        return None  # overlapping records, one listed twice, or one past its chunk's end
    others: list[Any] = []
    positions: list[int] = []
    gaps = np.flatnonzero(last[:-1] != first[1:])
    starts = [0, *last[gaps].tolist()]
    for a, b in zip(starts, [int(first[0]), *first[gaps + 1].tolist()], strict=True):
        if a < b and _walk(data, a, b, {}, others, messages=False, positions=positions) is None:
            return None  # a message the indexes miss, or a record of another kind
    channels = heads["channel"].astype(np.int64)
    for rec, pos in zip(others, positions, strict=True):
        if isinstance(rec, Channel) and np.any(channels[at < pos] == rec.id):
            return None  # a message before its channel record: read one by one
    out: dict[int, tuple[list[bytes], list[int]]] = {}
    order = np.argsort(channels, kind="stable")  # by channel, each in file order
    cuts = np.flatnonzero(np.diff(channels[order])) + 1
    firsts = (at[order] + head).tolist()
    lasts = stops[order].tolist()
    times = heads["log_time"][order].tolist()
    ids = channels[order][np.r_[0, cuts]].tolist()
    for channel, a, b in zip(ids, [0, *cuts.tolist()], [*cuts.tolist(), len(order)], strict=True):
        out[channel] = (
            [data[i:j] for i, j in zip(firsts[a:b], lasts[a:b], strict=True)],
            times[a:b],
        )
    return out, others


def summary_records(fh: IO[bytes]) -> list[Any]:
    """The schema and channel records of the file's summary section ([] when there is
    none, or it is damaged: its CRC fails, a record runs past it).

    The footer gives where the summary starts; the section is read whole, checked
    against the footer's CRC, and only its schema and channel records are parsed
    (:class:`mcap.reader.SeekingReader` parses every chunk index too, a third of a
    microsecond a message of a long log). Leaves ``fh`` at the start of the file.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema

    out: list[Any] = []
    try:
        size = _size(fh)
        if size >= 2 * len(_MAGIC) + _FOOTER.size:
            fh.seek(size - len(_MAGIC) - _FOOTER.size)
            footer = fh.read(_FOOTER.size + len(_MAGIC))
            op, length, start, _, crc = _FOOTER.unpack_from(footer)
            if (
                op == _FOOTER_OPCODE
                and length == _FOOTER.size - 9
                and footer[_FOOTER.size :] == _MAGIC
                and len(_MAGIC) <= start <= size - len(_MAGIC) - _FOOTER.size
                and size - start <= MAX_RECORD_BYTES
            ):
                fh.seek(start)
                section = fh.read(size - len(_MAGIC) - _FOOTER.size - start)
                checked = footer[: _FOOTER.size - 4]  # the footer up to its CRC field
                if start and (crc == 0 or zlib.crc32(checked, zlib.crc32(section)) == crc):
                    out = _summary_of(section, Schema, Channel, ReadDataStream)
    except (OSError, ValueError, EOFError, struct.error, UnicodeDecodeError):
        out = []  # a damaged summary is not an error: the data section is read anyway
    fh.seek(0)
    return out


def _summary_of(section: bytes, schema: Any, channel: Any, stream: Any) -> list[Any]:
    """The schema and channel records of a summary section's bytes."""
    out: list[Any] = []
    pos, end = 0, len(section)
    while pos < end:
        op, length = _RECORD_HEAD.unpack_from(section, pos)
        stop = pos + 9 + length
        if stop > end:
            return []
        if op in (_SCHEMA_OPCODE, _CHANNEL_OPCODE):
            body = stream(io.BytesIO(section[pos + 9 : stop]))
            out.append(schema.read(body) if op == _SCHEMA_OPCODE else channel.read(body))
        pos = stop
    return out


#: A record's opcode and length; the footer record (opcode, length, summary start,
#: summary offset start, summary CRC).
_RECORD_HEAD = struct.Struct("<BQ")
_FOOTER = struct.Struct("<BQQQI")
_FOOTER_OPCODE = 0x02


def _decompressed(chunk: Any) -> bytes:
    """A chunk's records, decompressed and checked against its CRC (mcap's own step)."""
    from mcap.stream_reader import get_chunk_data_stream

    stream, length = get_chunk_data_stream(chunk, validate_crc=True)
    return bytes(stream.read(length))


def _size(fh: IO[bytes]) -> int:
    try:
        return os.fstat(fh.fileno()).st_size
    except (OSError, AttributeError, io.UnsupportedOperation):
        return 0
