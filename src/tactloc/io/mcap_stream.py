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
from collections.abc import Iterator
from typing import IO, Any

from tactloc._types import Progress
from tactloc.errors import LogError

__all__ = ["MAX_RECORD_BYTES", "records", "summary_records"]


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
            except CRCValidationError as exc:
                bad_chunks += 1
                notes.append(
                    f"{source}: CRC mismatch in the chunk of messages from "
                    f"t = {rec.message_start_time} to {rec.message_end_time} ns ({exc}); "
                    "its messages were skipped"
                )
                continue
            except Exception as exc:
                bad_chunks += 1
                notes.append(
                    f"{source}: the chunk of messages from t = {rec.message_start_time} to "
                    f"{rec.message_end_time} ns is corrupt ({type(exc).__name__}: {exc}); "
                    "its messages were skipped"
                )
                continue
            yield from inner
        else:
            yield rec
        if progress is not None and total:
            progress(fh.tell(), total)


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


def _size(fh: IO[bytes]) -> int:
    try:
        return os.fstat(fh.fileno()).st_size
    except (OSError, AttributeError, io.UnsupportedOperation):
        return 0
