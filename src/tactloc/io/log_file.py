"""Tactile logs, MCAP format 1 (``docs/log-format.md``) <-> :class:`~tactloc.series.TactileLog`.

Reading is one non-seeking pass over the records in file order
(:class:`mcap.stream_reader.StreamReader`), so memory is bounded by the data
kept, and a truncated or partly corrupt file yields every message before the
damage (with a note saying how much was recovered).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from tactloc.errors import LogError
from tactloc.io.files import open_input
from tactloc.series import FingerSeries, GroundTruth, LogSetup, TactileLog, TimeSeries

__all__ = [
    "LOG_FORMAT",
    "MAX_UNWRAP_JUMP",
    "SCHEMAS",
    "read_log",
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
            fh, chunk_size=CHUNK_SIZE, compression=comp[compression], use_chunking=chunked
        )
        writer.start(profile="", library=WRITER_LIBRARY)
        # metadata first: a truncated file still says what it is
        writer.add_metadata("tactloc", dict(log.setup.metadata))
        schema_ids = {
            name: writer.register_schema(name, "jsonschema", json.dumps(s).encode())
            for name, s in SCHEMAS.items()
        }
        messages: list[tuple[int, int, dict[str, Any]]] = []

        def channel(topic: str, schema: str) -> int:
            return writer.register_channel(topic, "json", schema_ids[schema])

        for i, f in enumerate(log.fingers):
            cid = channel(f"/finger{i}/contact", "tactloc.FingerContact")
            messages += [
                (int(t), cid, {"u": float(v)}) for t, v in zip(f.u.t_ns, f.u.value, strict=True)
            ]
            cid = channel(f"/finger{i}/angle", "tactloc.FingerAngle")
            messages += [
                (int(t), cid, {"angle": float(v)})
                for t, v in zip(f.angle.t_ns, f.angle.value, strict=True)
            ]
            if f.position is not None:
                cid = channel(f"/finger{i}/position", "tactloc.FingerPosition")
                px, py = f.position
                messages += [
                    (int(t), cid, {"x": float(x), "y": float(y)})
                    for t, x, y in zip(px.t_ns, px.value, py.value, strict=True)
                ]
        gt = log.ground_truth
        if gt is not None:
            for i in range(len(log.fingers)):
                cid = channel(f"/ground_truth/finger{i}/contact", "tactloc.ObjectContact")
                messages += [
                    (int(t), cid, {"s": float(s), "x": float(x), "y": float(y)})
                    for t, s, (x, y) in zip(
                        gt.contact_t_ns[i], gt.contact_s[i], gt.contact_xy[i], strict=True
                    )
                ]
            cid = channel("/ground_truth/object/pose", "tactloc.ObjectPose")
            messages += [
                (int(t), cid, {"x": float(p[0]), "y": float(p[1]), "theta": float(p[2])})
                for t, p in zip(gt.pose_t_ns, gt.pose, strict=True)
            ]
        messages.sort(key=lambda m: (m[0], m[1]))
        seq: dict[int, int] = {}
        for t, cid, body in messages:
            payload = {"timestamp": _stamp(t), **body}
            n = seq.get(cid, 0)
            seq[cid] = n + 1
            writer.add_message(
                cid, log_time=t, publish_time=t, sequence=n, data=json.dumps(payload).encode()
            )
        writer.finish()  # type: ignore[no-untyped-call]
    finally:
        if close:
            fh.close()


# --- reading ------------------------------------------------------------------


@dataclass
class _Stream:
    t: list[int] = field(default_factory=list)
    v: list[tuple[float, ...]] = field(default_factory=list)


@dataclass
class _Topic:
    count: int = 0
    first: int = 0
    last: int = 0


def _records(fh: IO[bytes], source: str, notes: list[str]) -> Iterator[Any]:
    """Records in file order; stops (with a note) at the first damaged record."""
    from mcap.stream_reader import StreamReader

    reader = StreamReader(fh, validate_crcs=True)
    count = 0
    try:
        for rec in reader.records:
            count += 1
            yield rec
    except LogError:
        raise
    except Exception as exc:  # mcap, struct and the decompressors raise their own types
        detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        if count == 0:
            raise LogError(f"{source}: not an MCAP file ({detail})") from None
        notes.append(
            f"{source}: the file is damaged or truncated after {count} records ({detail}); "
            "using the messages before the damage"
        )


_FIELDS = {
    "contact": ("u",),
    "angle": ("angle",),
    "position": ("x", "y"),
    "truth": ("s", "x", "y"),
    "pose": ("x", "y", "theta"),
}


def read_log(path: str | Path) -> TactileLog:
    """Read a format-1 tactile log.

    Returns the per-finger series sorted by time, with u and angle unwrapped
    and ``in_contact == false`` samples dropped, and the setup from the
    metadata; ``notes`` carries warnings (salvage of a damaged file, dropped
    samples).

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
    notes: list[str] = []
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}  # id -> (topic, schema name)
    topics: dict[str, _Topic] = {}
    streams: dict[str, _Stream] = {}
    metadata: dict[str, str] | None = None
    dropped: dict[str, int] = {}
    wanted = _topics(2)
    fh = open_input(path, "log", LogError)
    try:
        for rec in _records(fh, source, notes):
            if isinstance(rec, Message):
                chan = channels.get(rec.channel_id)
                if chan is None:
                    continue
                topic = chan[0]
                info = topics.setdefault(topic, _Topic(0, rec.log_time, rec.log_time))
                info.count += 1
                info.first = min(info.first, rec.log_time)
                info.last = max(info.last, rec.log_time)
                if topic not in wanted:
                    continue
                role = wanted[topic][1]
                t, vals, keep = _decode(rec.data, topic, role, source)
                if not keep:
                    dropped[topic] = dropped.get(topic, 0) + 1
                    continue
                st = streams.setdefault(topic, _Stream())
                st.t.append(t)
                st.v.append(vals)
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                if rec.topic in wanted and rec.message_encoding != "json":
                    raise LogError(
                        f"{source}: topic {rec.topic} has message encoding "
                        f"{rec.message_encoding!r}; format 1 needs 'json' (for ROS 2 bags "
                        "use --topics)"
                    )
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Metadata) and rec.name == "tactloc":
                metadata = dict(rec.metadata)
    finally:
        fh.close()
    for topic, n in sorted(dropped.items()):
        notes.append(f"{source}: {topic}: {n} samples with in_contact = false were not used")
    if metadata is None:
        raise LogError(
            f"{source}: no `tactloc` metadata record; format 1 needs one with at least "
            "format, fingers, finger0_radius and object_free"
        )
    setup = _setup(metadata, source)
    present = sorted(topics)
    fingers = []
    for i in range(setup.fingers):
        series = []
        for kind in ("contact", "angle"):
            topic = f"/finger{i}/{kind}"
            if topic not in streams:
                listing = ", ".join(present) if present else "none"
                what = "has no in-contact samples" if topic in topics else "is missing"
                damage = f" ({notes[0]})" if notes else ""
                raise LogError(
                    f"{source}: required topic {topic} {what} (the log says "
                    f"fingers = {setup.fingers}); topics in the file: {listing}{damage}"
                )
            ts, vs = _sorted(streams[topic])
            series.append(TimeSeries(ts, _unwrap(vs[:, 0], topic, source)))
        pos = None
        if f"/finger{i}/position" in streams:
            ts, vs = _sorted(streams[f"/finger{i}/position"])
            pos = (TimeSeries(ts, vs[:, 0]), TimeSeries(ts, vs[:, 1]))
        fingers.append(FingerSeries(u=series[0], angle=series[1], position=pos))
    extra = [
        t
        for t in topics
        if t.startswith("/finger")
        and t.split("/")[1] not in {f"finger{i}" for i in range(setup.fingers)}
    ]
    if extra:
        raise LogError(
            f"{source}: metadata says fingers = {setup.fingers} but the file has "
            f"{', '.join(sorted(extra))}"
        )
    truth = _truth(streams, setup.fingers)
    return TactileLog(
        setup=setup,
        fingers=tuple(fingers),
        ground_truth=truth,
        source=source,
        notes=tuple(notes),
        topics=tuple((k, v.count, v.first, v.last) for k, v in sorted(topics.items())),
    )


def _decode(data: bytes, topic: str, role: str, source: str) -> tuple[int, tuple[float, ...], bool]:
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


def _sorted(st: _Stream) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(st.t, dtype=np.int64)
    v = np.asarray(st.v, dtype=float)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _unwrap(x: np.ndarray, topic: str, source: str) -> np.ndarray:
    if x.size < 2:
        return x
    step = np.diff(x)
    wrapped = np.mod(step + math.pi, 2 * math.pi) - math.pi
    big = np.abs(wrapped) > MAX_UNWRAP_JUMP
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


def _truth(streams: dict[str, _Stream], fingers: int) -> GroundTruth | None:
    keys = [f"/ground_truth/finger{i}/contact" for i in range(fingers)]
    if not all(k in streams for k in keys) or "/ground_truth/object/pose" not in streams:
        return None
    ct, cs, cxy = [], [], []
    for k in keys:
        t, v = _sorted(streams[k])
        ct.append(t)
        cs.append(v[:, 0])
        cxy.append(v[:, 1:3])
    t, v = _sorted(streams["/ground_truth/object/pose"])
    return GroundTruth(tuple(ct), tuple(cs), tuple(cxy), t, v)
