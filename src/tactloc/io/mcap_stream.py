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

from tactloc._types import Progress
from tactloc.errors import LogError

__all__ = [
    "MAX_RECORD_BYTES",
    "Block",
    "blocks",
    "messages_of",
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
    """A chunk's decompressed, CRC-checked records (``data``), and the chunk itself."""

    __slots__ = ("chunk", "data")

    def __init__(self, chunk: Any, data: bytes) -> None:
        self.chunk = chunk
        self.data = data


def blocks(
    fh: IO[bytes], source: str, notes: list[str], progress: Progress | None = None
) -> Iterator[Any]:
    """As :func:`records`, but each chunk comes as one :class:`Block` (its records' bytes,
    decompressed and checked against the chunk's CRC), for readers that walk the
    messages in bulk (:func:`messages_of`); damage is handled as there.

    The top-level records are walked here rather than by
    :class:`mcap.stream_reader.StreamReader`, which parses every message index
    entry and updates the data section's CRC read by read (together about 4 us a
    message): headers and bodies are read whole, the message indexes skipped,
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
            yield Block(rec, data)
            if progress is not None and total:
                progress(fh.tell(), total)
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


#: Opcodes of the records a chunk holds besides messages (MCAP spec).
_SCHEMA_OPCODE = 0x03
_CHANNEL_OPCODE = 0x04


def messages_of(data: bytes) -> tuple[dict[int, tuple[list[bytes], list[int]]], list[Any]] | None:
    """A chunk's records: per channel id the payloads and log times (ns) of its message
    records, in order, and its schema and channel records (parsed, in order); None when
    the chunk holds any other record, a truncated one, or a message before the channel
    record of its id (its records are then read one by one,
    :func:`mcap.stream_reader.breakup_chunk`, as their order requires).

    One pass of :mod:`struct` over the bytes: about a microsecond a message, a
    fraction of what parsing each record into an object costs.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema

    out: dict[int, tuple[list[bytes], list[int]]] = {}
    others: list[Any] = []
    unpack = _MESSAGE_HEAD.unpack_from
    head = _MESSAGE_HEAD.size
    end = len(data)
    pos = 0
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
                pos = stop
                continue
            got = out.get(channel)
            if got is None:
                got = out[channel] = ([], [])
            got[0].append(data[pos + head : stop])
            got[1].append(log_time)
            pos = stop
    except (struct.error, EOFError, UnicodeDecodeError, ValueError):
        return None
    return out, others


def summary_records(fh: IO[bytes]) -> list[Any]:
    """The schema and channel records of the file's summary section ([] when unreadable).

    Leaves ``fh`` at the start of the file.
    """
    from mcap.reader import SeekingReader

    out: list[Any] = []
    try:
        summary = SeekingReader(fh, validate_crcs=True).get_summary()
        if summary is not None:
            out = [*summary.schemas.values(), *summary.channels.values()]
    except Exception:  # a damaged summary is not an error: the data section is read anyway
        out = []
    fh.seek(0)
    return out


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
