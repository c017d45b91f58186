"""Tactile logs, MCAP format 1 (``docs/log-format.md``) <-> :class:`~tactloc.series.TactileLog`.

Reading is one non-seeking pass over the records in file order
(:class:`mcap.stream_reader.StreamReader`), so memory is bounded by the data
kept, and a truncated or partly corrupt file yields every message before the
damage (with a note saying how much was recovered).
"""

from __future__ import annotations

import heapq
import io
import json
import math
import os
from array import array
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from tactloc.errors import LogError
from tactloc.io.files import open_input
from tactloc.series import FingerSeries, GroundTruth, LogSetup, TactileLog, TimeSeries

__all__ = [
    "GAP_PERIODS",
    "LOG_FORMAT",
    "MAX_UNWRAP_JUMP",
    "SCHEMAS",
    "Collected",
    "assemble",
    "lost_contact",
    "read_log",
    "records",
    "summary_records",
    "write_log",
]

#: The log format version written and read.
LOG_FORMAT = "1"
#: Largest jump between consecutive samples that can still be unwrapped
#: unambiguously (a larger one means the stream is too sparse).
MAX_UNWRAP_JUMP = 0.8 * math.pi
#: The library string written into the MCAP header (fixed, so that a given
#: scenario always produces the same bytes).
WRITER_LIBRARY = "tactloc"
#: Uncompressed chunk size written: small enough that a truncated file loses
#: little, large enough for good compression.
CHUNK_SIZE = 32 * 1024

_TIMESTAMP = {
    "type": "object",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "required": ["sec", "nsec"],
}


def _schema(title: str, fields: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": {"timestamp": _TIMESTAMP, **fields},
        "required": ["timestamp", *required],
    }


_NUM = {"type": "number"}
#: The JSON schemas of format 1, by schema name.
SCHEMAS: dict[str, dict[str, Any]] = {
    "tactloc.FingerContact": _schema(
        "tactloc.FingerContact",
        {
            "u": {**_NUM, "description": "contact angle on the fingertip, rad, finger frame"},
            "in_contact": {"type": "boolean"},
        },
        ["u"],
    ),
    "tactloc.FingerAngle": _schema(
        "tactloc.FingerAngle",
        {"angle": {**_NUM, "description": "finger orientation, rad, world frame"}},
        ["angle"],
    ),
    "tactloc.FingerPosition": _schema("tactloc.FingerPosition", {"x": _NUM, "y": _NUM}, ["x", "y"]),
    "tactloc.ObjectContact": _schema(
        "tactloc.ObjectContact", {"s": _NUM, "x": _NUM, "y": _NUM}, ["s", "x", "y"]
    ),
    "tactloc.ObjectPose": _schema(
        "tactloc.ObjectPose", {"x": _NUM, "y": _NUM, "theta": _NUM}, ["x", "y", "theta"]
    ),
}


def _topics(fingers: int) -> dict[str, tuple[str, str]]:
    """topic -> (schema name, role) for a log of ``fingers`` fingers."""
    out = {}
    for i in range(fingers):
        out[f"/finger{i}/contact"] = ("tactloc.FingerContact", "contact")
        out[f"/finger{i}/angle"] = ("tactloc.FingerAngle", "angle")
        out[f"/finger{i}/position"] = ("tactloc.FingerPosition", "position")
        out[f"/ground_truth/finger{i}/contact"] = ("tactloc.ObjectContact", "truth")
    out["/ground_truth/object/pose"] = ("tactloc.ObjectPose", "pose")
    return out


# --- writing ------------------------------------------------------------------


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def write_log(
    log: TactileLog,
    output: str | Path | IO[bytes],
    compression: str = "zstd",
    chunked: bool = True,
) -> None:
    """Write ``log`` as an MCAP format-1 file.

    Parameters
    ----------
    log : TactileLog
    output : path or binary file object
        A file object must be writable (and needs ``tell``; see
        :func:`tactloc.io.results.atomic_output` for pipes).
    compression : {"zstd", "lz4", "none"}
    chunked : bool
        Write chunks with message indices (the default) or a flat file.
    """
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    if compression not in comp:
        raise ValueError(f"`compression` must be zstd, lz4 or none, not {compression!r}")
    close = False
    if isinstance(output, (str, Path)):
        fh: IO[bytes] = open(output, "wb")  # noqa: SIM115 - closed below
        close = True
    else:
        fh = output
    try:
        writer = Writer(
            fh,
            chunk_size=CHUNK_SIZE,
            compression=comp[compression],
            use_chunking=chunked,
            enable_data_crcs=True,  # protects unchunked files, which have no chunk CRCs
        )
        writer.start(profile="", library=WRITER_LIBRARY)
        # metadata first: a truncated file still says what it is
        writer.add_metadata("tactloc", dict(log.setup.metadata))
        schema_ids = {
            name: writer.register_schema(name, "jsonschema", json.dumps(s).encode())
            for name, s in SCHEMAS.items()
        }
        # (channel, field names, times, values (M, k)) per stream; merged lazily by time
        streams: list[tuple[int, tuple[str, ...], np.ndarray, np.ndarray]] = []

        def stream(topic: str, schema: str, names: tuple[str, ...], t: Any, *cols: Any) -> None:
            cid = writer.register_channel(topic, "json", schema_ids[schema])
            values = np.column_stack([np.asarray(c, dtype=float) for c in cols])
            streams.append((cid, names, np.asarray(t, dtype=np.int64), values))

        for i, f in enumerate(log.fingers):
            stream(f"/finger{i}/contact", "tactloc.FingerContact", ("u",), f.u.t_ns, f.u.value)
            stream(
                f"/finger{i}/angle", "tactloc.FingerAngle", ("angle",), f.angle.t_ns, f.angle.value
            )
            if f.position is not None:
                px, py = f.position
                stream(
                    f"/finger{i}/position",
                    "tactloc.FingerPosition",
                    ("x", "y"),
                    px.t_ns,
                    px.value,
                    py.value,
                )
        gt = log.ground_truth
        if gt is not None:
            for i in range(len(log.fingers)):
                xy = np.asarray(gt.contact_xy[i], dtype=float).reshape(-1, 2)
                stream(
                    f"/ground_truth/finger{i}/contact",
                    "tactloc.ObjectContact",
                    ("s", "x", "y"),
                    gt.contact_t_ns[i],
                    gt.contact_s[i],
                    xy[:, 0],
                    xy[:, 1],
                )
            pose = np.asarray(gt.pose, dtype=float).reshape(-1, 3)
            stream(
                "/ground_truth/object/pose",
                "tactloc.ObjectPose",
                ("x", "y", "theta"),
                gt.pose_t_ns,
                pose[:, 0],
                pose[:, 1],
                pose[:, 2],
            )

        def keyed(j: int) -> Iterator[tuple[int, int, int, int, int]]:
            cid, _, t, _ = streams[j]
            order = np.argsort(t, kind="stable")  # times are sorted; this keeps ties in order
            for seq, k in enumerate(order.tolist()):
                yield int(t[k]), cid, seq, j, k

        # by (time, channel), each stream in its own order: bounded memory for long logs
        for t_ns, cid, seq, j, k in heapq.merge(*(keyed(j) for j in range(len(streams)))):
            _, names, _, values = streams[j]
            row = values[k].tolist()
            payload = {"timestamp": _stamp(t_ns), **dict(zip(names, row, strict=True))}
            writer.add_message(
                cid,
                log_time=t_ns,
                publish_time=t_ns,
                sequence=seq,
                data=json.dumps(payload).encode(),
            )
        writer.finish()  # type: ignore[no-untyped-call]
    finally:
        if close:
            fh.close()


# --- reading ------------------------------------------------------------------

#: A contact stream silent for longer than this many median sampling periods has
#: lost contact (a tactile sensor publishes continuously while it touches).
GAP_PERIODS = 10.0
#: Largest record the reader loads: far above any chunk tactloc or ROS 2 writes,
#: small enough that a corrupted length field cannot ask for gigabytes.
MAX_RECORD_BYTES = 256 * 2**20

#: ``progress(bytes_read, bytes_total)``, called as the file is read.
Progress = Callable[[int, int], None]


class _Stream:
    """One stream's samples as compact arrays (8 bytes per number, not a Python object)."""

    __slots__ = ("t", "v", "width")

    def __init__(self, width: int) -> None:
        self.t = array("q")
        self.v = array("d")
        self.width = width

    def add(self, t: int, values: tuple[float, ...]) -> None:
        self.t.append(t)
        self.v.extend(values)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and values (shape (M, width)) sorted by time (stable)."""
        t = np.frombuffer(self.t, dtype=np.int64) if len(self.t) else np.empty(0, np.int64)
        v = np.frombuffer(self.v, dtype=float) if len(self.v) else np.empty(0)
        v = v.reshape(-1, self.width)
        order = np.argsort(t, kind="stable")
        return t[order], v[order]


@dataclass
class _Topic:
    count: int = 0
    first: int = 0
    last: int = 0


@dataclass
class Collected:
    """What a pass over a log's messages gathered, before it becomes a :class:`TactileLog`.

    ``streams`` is keyed by ``(role, finger)`` with role one of ``contact``,
    ``angle``, ``position``, ``truth`` (finger index) and ``pose`` (finger -1);
    ``lost`` holds, per finger, the times of samples flagged out of contact.
    """

    source: str
    streams: dict[tuple[str, int], _Stream] = field(default_factory=dict)
    lost: dict[int, array[int]] = field(default_factory=dict)
    topics: dict[str, _Topic] = field(default_factory=dict)
    names: dict[tuple[str, int], str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def count(self, topic: str, t: int) -> None:
        info = self.topics.get(topic)
        if info is None:
            self.topics[topic] = _Topic(1, t, t)
            return
        info.count += 1
        if t < info.first:
            info.first = t
        if t > info.last:
            info.last = t

    def add(self, key: tuple[str, int], topic: str, t: int, values: tuple[float, ...]) -> None:
        st = self.streams.get(key)
        if st is None:
            st = self.streams[key] = _Stream(len(values))
            self.names[key] = topic
        st.add(t, values)

    def drop(self, finger: int, t: int) -> None:
        self.lost.setdefault(finger, array("q")).append(t)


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


_FIELDS = {
    "contact": ("u",),
    "angle": ("angle",),
    "position": ("x", "y"),
    "truth": ("s", "x", "y"),
    "pose": ("x", "y", "theta"),
}


def read_log(path: str | Path, progress: Progress | None = None) -> TactileLog:
    """Read a format-1 tactile log.

    Returns the per-finger series sorted by time, with u and angle unwrapped,
    samples at one timestamp merged (their mean), ``in_contact == false``
    samples dropped and the spans of lost contact recorded, and the setup from
    the metadata; ``notes`` carries warnings (salvage of a damaged file, CRC
    mismatches, dropped or merged samples).

    Parameters
    ----------
    path : path
    progress : callable, optional
        ``progress(bytes_read, bytes_total)``, called as the file is read.

    Raises
    ------
    LogError
        When the file is not MCAP, the ``tactloc`` metadata is missing or
        inconsistent with the topics, a required topic is missing (the message
        lists the topics that are there), a message is not valid JSON or lacks
        a field, a value is not finite, or a stream is too sparse to unwrap.
    """
    from mcap.records import Channel, Message, Metadata, Schema

    source = str(path)
    got = Collected(source)
    schemas: dict[int, str] = {}
    # channel id -> (topic, stream key or None for topics format 1 does not use)
    channels: dict[int, tuple[str, tuple[str, int] | None]] = {}
    metadata: dict[str, str] | None = None
    encodings: set[str] = set()
    wanted = _topics(2)
    fh = open_input(path, "log", LogError)
    try:
        # channels from the summary first, when it is intact: a corrupt chunk that held
        # the channel records then loses only its own messages
        for rec in summary_records(fh):
            if isinstance(rec, Channel):
                channels[rec.id] = _channel(rec, wanted, source)
                encodings.add(rec.message_encoding)
        for rec in records(fh, source, got.notes, progress):
            if isinstance(rec, Message):
                chan = channels.get(rec.channel_id)
                if chan is None:
                    continue
                topic, key = chan
                got.count(topic, rec.log_time)
                if key is None:
                    continue
                t, vals, keep = _decode(rec.data, topic, key[0], source)
                if keep:
                    got.add(key, topic, t, vals)
                else:
                    got.drop(key[1], t)
            elif isinstance(rec, Channel):
                channels[rec.id] = _channel(rec, wanted, source)
                encodings.add(rec.message_encoding)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Metadata) and rec.name == "tactloc":
                metadata = dict(rec.metadata)
    finally:
        fh.close()
    if metadata is None:
        if "cdr" in encodings:
            raise LogError(
                f"{source}: no `tactloc` metadata record, and the messages are CDR: a ROS 2 "
                "recording; say where the finger readings are with --topics MAP.yaml "
                "(see docs/ros2.md)"
            )
        raise LogError(
            f"{source}: no `tactloc` metadata record; format 1 needs one with at least "
            "format, fingers, finger0_radius and object_free"
        )
    setup = _setup(metadata, source)
    extra = [
        t
        for t in got.topics
        if t.startswith("/finger")
        and t.split("/")[1] not in {f"finger{i}" for i in range(setup.fingers)}
    ]
    if extra:
        raise LogError(
            f"{source}: metadata says fingers = {setup.fingers} but the file has "
            f"{', '.join(sorted(extra))}"
        )
    return assemble(got, setup)


def _channel(
    rec: Any, wanted: dict[str, tuple[str, str]], source: str
) -> tuple[str, tuple[str, int] | None]:
    """(topic, stream key) of a channel record; format 1 topics must be JSON."""
    if rec.topic in wanted and rec.message_encoding != "json":
        raise LogError(
            f"{source}: topic {rec.topic} has message encoding {rec.message_encoding!r}; "
            "format 1 needs 'json' (for ROS 2 bags use --topics)"
        )
    return rec.topic, _key(rec.topic, wanted)


def _key(topic: str, wanted: dict[str, tuple[str, str]]) -> tuple[str, int] | None:
    if topic not in wanted:
        return None
    role = wanted[topic][1]
    if role == "pose":
        return ("pose", -1)
    finger = int(topic.split("/finger")[1].split("/")[0])
    return (role, finger)


def assemble(got: Collected, setup: LogSetup) -> TactileLog:
    """Turn collected streams into a :class:`TactileLog` (sorting, unwrapping, merging).

    Raises
    ------
    LogError
        When a finger's contact or angle stream is missing or has no in-contact
        samples, or a stream is too sparse to unwrap.
    """
    source = got.source
    present = sorted(got.topics)
    fingers = []
    for i in range(setup.fingers):
        series = []
        lost: tuple[tuple[int, int], ...] = ()
        for kind in ("contact", "angle"):
            key = (kind, i)
            if key not in got.streams:
                topic = got.names.get(key, f"/finger{i}/{kind}")
                listing = ", ".join(present) if present else "none"
                flagged = kind == "contact" and i in got.lost
                what = "has no in-contact samples" if flagged else "is missing"
                damage = f" ({got.notes[0]})" if got.notes else ""
                raise LogError(
                    f"{source}: required topic {topic} {what} (the log says "
                    f"fingers = {setup.fingers}); topics in the file: {listing}{damage}"
                )
            topic = got.names[key]
            ts, vs = got.streams[key].arrays()
            values = vs[:, 0]
            if kind == "contact":
                dropped = got.lost.get(i)
                if dropped is not None:
                    got.notes.append(
                        f"{source}: {topic}: {len(dropped)} samples with in_contact = false "
                        "were not used"
                    )
                lost = lost_contact(ts, np.frombuffer(dropped, np.int64) if dropped else None)
            values = _unwrap(values, topic, source, ts, lost)
            ts, merged, repeated = _by_time(ts, values[:, None])
            if repeated:
                got.notes.append(
                    f"{source}: {topic}: {repeated} samples repeat a timestamp; each group of "
                    "samples at one timestamp was replaced by its mean"
                )
            series.append(TimeSeries(ts, merged[:, 0]))
        pos = None
        if ("position", i) in got.streams:
            ts, vs = got.streams[("position", i)].arrays()
            ts, vs, _ = _by_time(ts, vs)
            pos = (TimeSeries(ts, vs[:, 0]), TimeSeries(ts, vs[:, 1]))
        fingers.append(FingerSeries(u=series[0], angle=series[1], position=pos, lost=lost))
    truth = _truth(got.streams, setup.fingers)
    return TactileLog(
        setup=setup,
        fingers=tuple(fingers),
        ground_truth=truth,
        source=source,
        notes=tuple(got.notes),
        topics=tuple((k, v.count, v.first, v.last) for k, v in sorted(got.topics.items())),
    )


def _by_time(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Merge samples sharing a timestamp (sorted ``t``) into their mean; and how many repeated."""
    if t.size < 2 or np.all(np.diff(t) > 0):
        return t, v, 0
    first = np.r_[True, np.diff(t) > 0]
    starts = np.flatnonzero(first)
    sizes = np.diff(np.r_[starts, t.size])
    mean = np.add.reduceat(v, starts, axis=0) / sizes[:, None]
    return t[starts], mean, int(t.size - starts.size)


def lost_contact(t: np.ndarray, dropped: np.ndarray | None) -> tuple[tuple[int, int], ...]:
    """Intervals (ns) without contact, between two in-contact samples of a contact stream.

    Contact is lost between the in-contact samples around a sample flagged
    ``in_contact = false``, and wherever the stream falls silent for more than
    :data:`GAP_PERIODS` median sampling periods.

    Parameters
    ----------
    t : int64 array, shape (M,)
        Sorted times of the in-contact samples.
    dropped : int64 array or None
        Times of the samples flagged out of contact.
    """
    if t.size < 2:
        return ()
    lo: list[np.ndarray] = []
    if dropped is not None and dropped.size:
        k = np.searchsorted(t, dropped, side="right")  # first kept sample after each
        inside = (k > 0) & (k < t.size)
        lo.append(k[inside] - 1)
    dt = np.diff(t)
    positive = dt[dt > 0]
    if positive.size:
        period = float(np.median(positive))
        lo.append(np.flatnonzero(dt > GAP_PERIODS * period))
    if not lo:
        return ()
    idx = np.unique(np.concatenate(lo))
    return tuple((int(t[j]), int(t[j + 1])) for j in idx)


_JSON = json.JSONDecoder()


def _decode(data: bytes, topic: str, role: str, source: str) -> tuple[int, tuple[float, ...], bool]:
    """(t_ns, values, in contact) of one format-1 message.

    The common case (integer timestamp, numeric fields) takes a fast path;
    anything else goes through :func:`_decode_checked`, which accepts what is
    valid and names what is not.
    """
    try:
        msg = _JSON.decode(data.decode("utf-8"))
        stamp = msg["timestamp"]
        sec, nsec = stamp["sec"], stamp["nsec"]
        if type(sec) is int and type(nsec) is int and nsec >= 0:  # bool is excluded
            vals = tuple(msg[name] for name in _FIELDS[role])
            if all((type(x) is float or type(x) is int) and math.isfinite(x) for x in vals):
                keep = msg.get("in_contact", True) if role == "contact" else True
                if keep is True or keep is False:
                    return sec * 1_000_000_000 + nsec, tuple(map(float, vals)), keep
    except (ValueError, UnicodeDecodeError, KeyError, TypeError, AttributeError):
        pass
    return _decode_checked(data, topic, role, source)


def _decode_checked(
    data: bytes, topic: str, role: str, source: str
) -> tuple[int, tuple[float, ...], bool]:
    try:
        msg = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        raise LogError(f"{source}: {topic}: a message is not valid JSON") from None
    if not isinstance(msg, dict):
        raise LogError(f"{source}: {topic}: a message is not a JSON object")
    stamp = msg.get("timestamp")
    try:
        assert isinstance(stamp, dict)
        sec, nsec = stamp["sec"], stamp["nsec"]
        if isinstance(sec, bool) or isinstance(nsec, bool):
            raise TypeError
        t = int(sec) * 1_000_000_000 + int(nsec)
        if int(sec) != sec or int(nsec) != nsec:
            raise TypeError
    except (AssertionError, KeyError, TypeError, ValueError):
        raise LogError(
            f"{source}: {topic}: a message has no valid `timestamp` "
            f'{{"sec": int, "nsec": int}} (got {stamp!r})'
        ) from None
    keep = True
    if role == "contact" and "in_contact" in msg:
        flag = msg["in_contact"]
        if not isinstance(flag, bool):
            raise LogError(f"{source}: {topic}: `in_contact` = {flag!r} must be true or false")
        keep = flag
    vals = []
    for name in _FIELDS[role]:
        if name not in msg:
            raise LogError(f"{source}: {topic}: a message at t = {t} ns lacks the field `{name}`")
        x = msg[name]
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise LogError(f"{source}: {topic}: `{name}` = {x!r} at t = {t} ns must be a number")
        if not math.isfinite(x):
            raise LogError(f"{source}: {topic}: `{name}` = {x!r} at t = {t} ns is not finite")
        vals.append(float(x))
    return t, tuple(vals), keep


def _unwrap(
    x: np.ndarray,
    topic: str,
    source: str,
    t: np.ndarray | None = None,
    lost: tuple[tuple[int, int], ...] = (),
) -> np.ndarray:
    """Unwrap an angle stream; jumps across lost contact (``lost``, at times ``t``) are allowed."""
    if x.size < 2:
        return x
    step = np.diff(x)
    wrapped = np.mod(step + math.pi, 2 * math.pi) - math.pi
    big = np.abs(wrapped) > MAX_UNWRAP_JUMP
    if lost and t is not None:
        # the fingertip may touch down anywhere after contact was lost
        starts = np.array([a for a, _ in lost], dtype=np.int64)
        big[np.searchsorted(t, starts)] = False
    if np.any(big):
        k = int(np.flatnonzero(big)[0])
        raise LogError(
            f"{source}: {topic}: consecutive samples {k} and {k + 1} differ by "
            f"{abs(wrapped[k]):.3f} rad (more than 0.8 pi): the stream is too sparse to unwrap; "
            "record it faster"
        )
    return np.asarray(x[0] + np.r_[0.0, np.cumsum(wrapped)], dtype=float)


def _setup(meta: dict[str, str], source: str) -> LogSetup:
    def err(key: str, what: str) -> LogError:
        return LogError(f"{source}: metadata `tactloc`: `{key}` = {meta.get(key)!r}: {what}")

    fmt = meta.get("format")
    if fmt != LOG_FORMAT:
        raise err("format", f"must be {LOG_FORMAT!r} (the only log format)")
    fingers = meta.get("fingers")
    if fingers not in ("1", "2"):
        raise err("fingers", "must be '1' or '2'")
    n = int(fingers)
    radii = []
    for i in range(n):
        key = f"finger{i}_radius"
        if key not in meta:
            raise LogError(f"{source}: metadata `tactloc` lacks `{key}` (fingers = {n})")
        try:
            r = float(meta[key])
        except ValueError:
            raise err(key, "must be a number (metres)") from None
        if not math.isfinite(r) or r <= 0:
            raise err(key, "must be a finite radius > 0 (metres)")
        radii.append(r)
    free = meta.get("object_free")
    if free not in ("true", "false"):
        raise err("object_free", "must be 'true' or 'false'")
    noise: list[float | None] = []
    for key in ("noise_u", "noise_angle"):
        if key in meta:
            try:
                x = float(meta[key])
            except ValueError:
                raise err(key, "must be a number (radians)") from None
            if not math.isfinite(x) or x < 0:
                raise err(key, "must be a finite number >= 0 (radians)")
            noise.append(x)
        else:
            noise.append(None)
    cal = meta.get("angles_calibrated", "false")
    if cal not in ("true", "false"):
        raise err("angles_calibrated", "must be 'true' or 'false'")
    return LogSetup(
        fingers=n,
        radii=tuple(radii),
        object_free=free == "true",
        shape=meta.get("shape"),
        noise_u=noise[0],
        noise_angle=noise[1],
        angles_calibrated=cal == "true",
        metadata=dict(meta),
    )


def _truth(streams: dict[tuple[str, int], _Stream], fingers: int) -> GroundTruth | None:
    keys = [("truth", i) for i in range(fingers)]
    if not all(k in streams for k in keys) or ("pose", -1) not in streams:
        return None
    ct, cs, cxy = [], [], []
    for k in keys:
        t, v, _ = _by_time(*streams[k].arrays())
        ct.append(t)
        cs.append(v[:, 0])
        cxy.append(v[:, 1:3])
    t, v, _ = _by_time(*streams[("pose", -1)].arrays())
    return GroundTruth(tuple(ct), tuple(cs), tuple(cxy), t, v)
