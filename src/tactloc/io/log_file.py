"""Tactile logs, MCAP format 1 (``docs/log-format.md``) <-> :class:`~tactloc.series.TactileLog`.

Reading is one salvaging pass over the records (:mod:`tactloc.io.mcap_stream`),
so memory is bounded by the data kept, and a truncated or partly corrupt file
yields every message before the damage (with a note saying how much was
recovered); the samples become a log in :mod:`tactloc.io.assemble`.
"""

from __future__ import annotations

import heapq
import io
import json
import math
import operator
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from tactloc._types import Progress
from tactloc.errors import LogError
from tactloc.io.assemble import Collected, assemble
from tactloc.io.files import open_input
from tactloc.io.mcap_stream import (
    Block,
    Walked,
    blocks,
    messages_of,
    messages_of_blocks,
    summary_records,
)
from tactloc.series import LogSetup, TactileLog

__all__ = [
    "LOG_FORMAT",
    "SCHEMAS",
    "Format1Records",
    "read_log",
    "setup_from_metadata",
    "write_log",
]

#: The log format version written and read.
LOG_FORMAT = "1"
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
    from mcap.records import Channel, Metadata

    source = str(path)
    reading = _Reading(source)
    got, encodings = reading.got, reading.encodings
    metadata: dict[str, str] | None = None
    fh = open_input(path, "log", LogError)
    try:
        # channels from the summary first, when it is intact: a corrupt chunk that held
        # the channel records then loses only its own messages
        for rec in summary_records(fh):
            if isinstance(rec, Channel):
                reading.record(rec)
        # consecutive chunks wait here to be located and decoded in bulk, a few thousand
        # messages at a time (a call's fixed cost is then shared by many chunks)
        batch: list[Block] = []
        waiting = 0
        for rec in blocks(fh, source, got.notes, progress):
            if isinstance(rec, Block):
                batch.append(rec)
                waiting += len(rec.data)
                if waiting >= BULK_BYTES:
                    reading.blocks(batch)
                    batch, waiting = [], 0
                continue
            reading.blocks(batch)  # in file order
            batch, waiting = [], 0
            if isinstance(rec, Metadata):
                if rec.name == "tactloc":
                    metadata = dict(rec.metadata)
                continue
            reading.record(rec)
        reading.blocks(batch)
    finally:
        fh.close()
    if metadata is None:
        if "cdr" in encodings:
            raise LogError(
                f"{source}: no `tactloc` metadata record, and the messages are CDR: a ROS 2 "
                "recording; say where the finger readings are with a topic map, `topics` "
                "(see docs/ros2.md)",
                parameters=("topics",),
            )
        raise LogError(
            f"{source}: no `tactloc` metadata record; format 1 needs one with at least "
            "format, fingers, finger0_radius and object_free"
        )
    setup = setup_from_metadata(metadata, source)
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


#: Bytes of consecutive chunks gathered before their messages are located and decoded
#: in bulk: the fixed costs of the numpy and decoding calls are shared by many small
#: chunks (some 20 000 messages of the sizes tactloc writes), the memory stays bounded.
BULK_BYTES = 2**21


class _Reading:
    """What a pass over a format-1 log has gathered: the channels known so far (id ->
    (topic, stream key or None for topics format 1 does not use)), their message
    encodings, and the samples (:class:`~tactloc.io.assemble.Collected`)."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.got = Collected(source)
        self.channels: dict[int, tuple[str, tuple[str, int] | None]] = {}
        self.encodings: set[str] = set()
        self.wanted = _topics(2)

    def record(self, rec: Any) -> None:
        """A record read one by one: a message decoded, a channel registered (schemas and
        the rest need nothing)."""
        from mcap.records import Channel, Message

        if isinstance(rec, Message):
            chan = self.channels.get(rec.channel_id)
            if chan is None:
                return
            topic, key = chan
            self.got.count(topic, rec.log_time)
            if key is not None:
                self._one(rec.data, topic, key)
        elif isinstance(rec, Channel):
            self.channels[rec.id] = _channel(rec, self.wanted, self.source)
            self.encodings.add(rec.message_encoding)

    def blocks(self, batch: list[Block]) -> None:
        """The messages of consecutive chunks: located from their indexes and decoded in
        bulk where the indexes check out, else chunk by chunk (walked in bulk, or read
        record by record where the walk cannot vouch for the order)."""
        from mcap.stream_reader import breakup_chunk

        if not batch or self._take(messages_of_blocks(batch)):
            return
        for block in batch:
            if not self._take(messages_of(block.data)):
                for inner in breakup_chunk(block.chunk):  # records one by one (CRC checked)
                    self.record(inner)

    def _take(self, walked: Walked | None) -> bool:
        """Walked chunks' channels registered, then their messages decoded in bulk; False
        (nothing decoded) when a message's channel is unknown, so that the chunks are
        read record by record."""
        if walked is None:
            return False
        for inner in walked[1]:  # the chunks' schemas and channels first
            self.record(inner)
        if not all(c in self.channels for c in walked[0]):
            return False
        for channel, (payloads, times) in walked[0].items():
            topic, key = self.channels[channel]
            self.got.count_many(topic, len(times), min(times), max(times))
            if key is not None:
                self._many(payloads, topic, key)
        return True

    def _many(self, payloads: list[bytes], topic: str, key: tuple[str, int]) -> None:
        """One channel's messages: in bulk where every one is valid (:func:`_decode_bulk`),
        else one by one."""
        bulk = _decode_bulk(payloads, key[0])
        if bulk is None:
            for data in payloads:
                self._one(data, topic, key)
            return
        t_ns, values, touching = bulk
        if touching is None or touching.all():
            self.got.add_many(key, topic, t_ns, values)
        else:
            self.got.add_many(key, topic, t_ns[touching], values[touching])
            self.got.drop_many(key[1], t_ns[~touching])

    def _one(self, data: bytes, topic: str, key: tuple[str, int]) -> None:
        t, vals, keep = _decode(data, topic, key[0], self.source)
        if keep:
            self.got.add(key, topic, t, vals)
        else:
            self.got.drop(key[1], t)


#: Largest ``sec`` the bulk decoder takes: sec * 1e9 + nsec must fit an int64 of
#: nanoseconds (9.2e18); anything larger goes one by one and is named there.
_BULK_MAX_SEC = 9_000_000_000
#: Largest ``nsec`` the bulk decoder takes (the sum's headroom, as above).
_BULK_MAX_NSEC = 10**17


def _bulk_decoder(role: str) -> Any:
    """A :mod:`msgspec` decoder of a JSON array of format-1 messages of ``role``: typed
    (integer ``sec`` and ``nsec`` >= 0, numeric fields, ``in_contact`` a boolean),
    unknown fields ignored, any key order or spacing, as the one-by-one decoder takes."""
    from typing import Annotated

    import msgspec

    stamp = msgspec.defstruct(
        "Stamp",
        [
            ("sec", Annotated[int, msgspec.Meta(ge=0, le=_BULK_MAX_SEC)]),
            ("nsec", Annotated[int, msgspec.Meta(ge=0, le=_BULK_MAX_NSEC)]),
        ],
        gc=False,
    )
    fields: list[Any] = [("timestamp", stamp)]
    fields += [(name, float) for name in _FIELDS[role]]
    if role == "contact":
        fields.append(("in_contact", bool, True))
    message = msgspec.defstruct(f"{role.title()}Message", fields, gc=False)
    return msgspec.json.Decoder(list[message])  # type: ignore[valid-type]


#: The decoders by role, made on first use (not at import: every command imports this).
_BULK: dict[str, Any] = {}


def _decode_bulk(
    payloads: list[bytes], role: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    """(t_ns (M,), values (M, fields), in contact (M,) or None) of messages of one role,
    decoded as one JSON array (:func:`_bulk_decoder`, about half a microsecond a
    message); None when any message is not valid, typed format 1 with finite values
    (they are then decoded one by one, and the bad one named)."""
    import msgspec

    decoder = _BULK.get(role)
    if decoder is None:
        decoder = _BULK[role] = _bulk_decoder(role)
    try:
        msgs = decoder.decode(b"[" + b",".join(payloads) + b"]")
    except msgspec.MsgspecError:  # invalid JSON, a wrong type, a number out of range
        return None
    n = len(msgs)
    if n != len(payloads) or not n:
        return None  # a payload that is itself several JSON values ("1, 2")
    stamps = [m.timestamp for m in msgs]
    t_ns = np.fromiter(map(_SEC, stamps), np.int64, n) * 1_000_000_000
    t_ns += np.fromiter(map(_NSEC, stamps), np.int64, n)
    vals = np.empty((n, len(_FIELDS[role])))
    for j, name in enumerate(_FIELDS[role]):
        vals[:, j] = np.fromiter(map(operator.attrgetter(name), msgs), float, n)
    if not np.all(np.isfinite(vals)):
        return None
    keep = np.fromiter(map(_IN_CONTACT, msgs), bool, n) if role == "contact" else None
    return t_ns, vals, keep


_SEC = operator.attrgetter("sec")
_NSEC = operator.attrgetter("nsec")
_IN_CONTACT = operator.attrgetter("in_contact")


def _channel(
    rec: Any, wanted: dict[str, tuple[str, str]], source: str
) -> tuple[str, tuple[str, int] | None]:
    """(topic, stream key) of a channel record; format 1 topics must be JSON."""
    if rec.topic in wanted and rec.message_encoding != "json":
        raise LogError(
            f"{source}: topic {rec.topic} has message encoding {rec.message_encoding!r}; "
            "format 1 needs 'json' (for ROS 2 bags give a topic map, `topics`)",
            parameters=("topics",),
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


def setup_from_metadata(meta: dict[str, str], source: str) -> LogSetup:
    """The setup a format-1 ``tactloc`` metadata record states (``docs/log-format.md``).

    Raises
    ------
    LogError
        A key missing or a value out of range; the message names ``source``, the key
        and the value.
    """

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

    def per_finger(
        name: str, ok: Callable[[float], bool], unit: str, valid: str
    ) -> tuple[float, ...] | None:
        values = []
        for i in range(n):
            key = f"finger{i}_{name}"
            if key in meta:
                try:
                    x = float(meta[key])
                except ValueError:
                    raise err(key, f"must be a number ({unit})") from None
                if not math.isfinite(x) or not ok(x):
                    raise err(key, f"must be {valid}")
                values.append(x)
        if values and len(values) != n:
            raise LogError(
                f"{source}: metadata `tactloc` gives `finger{{i}}_{name}` for some fingers "
                "only; give it for every finger or none"
            )
        return tuple(values) if values else None

    sigmas = per_finger(
        "radius_sigma",
        lambda x: 0 <= x < 1,
        "relative, e.g. 0.03",
        "a relative 1-sigma in [0, 1) (e.g. 0.03)",
    )
    latency = per_finger(
        "contact_latency", lambda x: abs(x) < 1, "seconds, e.g. 0.012", "seconds in (-1, 1)"
    )
    latency_sigma = per_finger(
        "contact_latency_sigma",
        lambda x: 0 <= x < 1,
        "seconds, e.g. 0.005",
        "a 1-sigma in seconds in [0, 1) (e.g. 0.005)",
    )
    return LogSetup(
        fingers=n,
        radii=tuple(radii),
        object_free=free == "true",
        shape=meta.get("shape"),
        noise_u=noise[0],
        noise_angle=noise[1],
        angles_calibrated=cal == "true",
        metadata=dict(meta),
        radius_sigma=sigmas,
        contact_latency=latency,
        contact_latency_sigma=latency_sigma,
    )


# --- the summary alone (tactloc info) -----------------------------------------


def summarize_log(path: str | Path) -> dict[str, Any] | None:
    """What ``tactloc info`` reports on a format-1 log, from its summary and indexes alone.

    The summary's statistics give each channel's message count, the message
    indexes of the first and last chunk holding a channel its first and last
    log time (the timestamps: format 1 sets ``log_time`` to them), the metadata
    index the ``tactloc`` record; no message is decoded, so a 10-minute log at
    1 kHz takes a fraction of a second. Returns None when the file has no
    usable summary (no statistics, chunk indexes or metadata index; a file cut
    before its end): the caller reads the messages instead. The document is the
    one :func:`~tactloc.io.results.log_info_to_json` makes, except that samples
    flagged out of contact count (they are messages), the file's CRCs are not
    checked, and ``read`` is ``"summary"``.

    Raises
    ------
    LogError
        A file that is not MCAP, or whose ``tactloc`` metadata is bad (as for :func:`read_log`).
    """
    from mcap.reader import SeekingReader

    source = str(path)
    fh = open_input(path, "log", LogError)
    try:
        try:
            reader = SeekingReader(fh, validate_crcs=False)
            summary = reader.get_summary()
        except Exception:  # no footer, a damaged summary: scan instead
            return None
        if (
            summary is None
            or summary.statistics is None
            or not summary.chunk_indexes
            or not summary.metadata_indexes
        ):
            return None
        meta = None
        for index in summary.metadata_indexes:
            if index.name == "tactloc":
                fh.seek(index.offset)
                meta = _metadata_at(fh)
        if meta is None:
            return None
        setup = setup_from_metadata(meta, source)
        counts = summary.statistics.channel_message_counts
        chunks = sorted(summary.chunk_indexes, key=lambda c: c.message_start_time)
        listing: list[tuple[str, int, int, int]] = []
        for cid, channel in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
            count = int(counts.get(cid, 0))
            holding = [c for c in chunks if cid in c.message_index_offsets]
            if not count or not holding:
                continue
            first = _index_times(fh, holding[0].message_index_offsets[cid])
            last = _index_times(fh, holding[-1].message_index_offsets[cid])
            if first is None or last is None:
                return None
            listing.append((channel.topic, count, int(first.min()), int(last.max())))
    finally:
        fh.close()
    spans = {topic: (a, b) for topic, _, a, b in listing}
    finger_topics = [f"/finger{i}/{k}" for i in range(setup.fingers) for k in ("contact", "angle")]
    missing = [t for t in finger_topics if t not in spans]
    if missing:
        return None  # the scan names what is missing
    t_ref = min(spans[t][0] for t in finger_topics)
    t_end = max(spans[t][1] for t in finger_topics)
    truth = all(f"/ground_truth/finger{i}/contact" in spans for i in range(setup.fingers))
    return {
        "kind": "log_info",
        "log": source,
        "fingers": setup.fingers,
        "finger_radius": list(setup.radii),
        "object_free": setup.object_free,
        "shape": setup.shape,
        "t_ref_ns": t_ref,
        "duration": (t_end - t_ref) / 1e9,
        "topics": [
            {
                "topic": topic,
                "messages": count,
                "rate_hz": (count - 1) / ((b - a) / 1e9) if count > 1 and b > a else None,
            }
            for topic, count, a, b in listing
        ],
        "metadata": dict(setup.metadata),
        "ground_truth": truth and "/ground_truth/object/pose" in spans,
        "notes": [],
        "read": "summary",
    }


def _metadata_at(fh: IO[bytes]) -> dict[str, str] | None:
    """The key-value pairs of the metadata record at the file position, or None."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Metadata

    head = fh.read(9)
    if len(head) < 9 or head[0] != 0x0C:
        return None
    length = int.from_bytes(head[1:], "little")
    try:
        return dict(Metadata.read(ReadDataStream(io.BytesIO(fh.read(length)))).metadata)
    except Exception:
        return None


def _index_times(fh: IO[bytes], offset: int) -> np.ndarray | None:
    """The log times (ns) of the message index record at ``offset``, or None."""
    fh.seek(offset)
    head = fh.read(9)
    if len(head) < 9 or head[0] != 0x07:
        return None
    body = fh.read(int.from_bytes(head[1:], "little"))
    if len(body) < 6:
        return None
    size = int.from_bytes(body[2:6], "little")
    entries = np.frombuffer(body[6 : 6 + size], dtype="<u8")
    if entries.size < 2 or entries.size % 2:
        return None
    return entries[0::2].astype(np.int64)


# --- following a log as it is written (tactloc localize --follow LOG.mcap) ----------


class Format1Records:
    """Format-1 records to readings, one record at a time (a log still being written):
    the ``tactloc`` metadata gives :attr:`setup`, channels are registered, and each
    finger message becomes ``(role, finger, t_ns, value or None)`` (None: not in contact)."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.setup: LogSetup | None = None
        self._channels: dict[int, tuple[str, tuple[str, int] | None]] = {}

    def take(self, rec: Any) -> list[tuple[str, int, int, float | None]]:
        """What one record says: readings of a message; [] for the others."""
        from mcap.records import Channel, Message, Metadata

        if isinstance(rec, Metadata) and rec.name == "tactloc":
            self.setup = setup_from_metadata(dict(rec.metadata), self.source)
        elif isinstance(rec, Channel):
            self._channels[rec.id] = _channel(rec, _topics(2), self.source)
        elif isinstance(rec, Message):
            chan = self._channels.get(rec.channel_id)
            if chan is None or chan[1] is None or chan[1][0] not in ("contact", "angle"):
                return []
            topic, (role, finger) = chan[0], chan[1]
            t, vals, keep = _decode(rec.data, topic, role, self.source)
            return [(role, finger, t, float(vals[0]) if keep else None)]
        return []
