"""Any MCAP recording (ROS 2 bag, JSON log) -> :class:`~tactloc.series.TactileLog` by a topic map.

The map (:mod:`tactloc.io.topic_map`, ``docs/ros2.md``) says, per finger,
which topic and field hold the finger angle and the contact on the fingertip.
CDR (ROS 2) messages are decoded with ``mcap-ros2-support`` (the ``ros2``
extra), JSON messages with the standard library. Values are taken as:

* a number (``std_msgs/msg/Float64``, ``Float32``, a JSON number);
* an entry of a list picked by ``name`` from the message's ``name`` list
  (``sensor_msgs/msg/JointState``: ``field: position, name: finger0_joint``);
* a point (``geometry_msgs/msg/Point``, ``PointStamped.point``, a JSON
  ``{"x", "y"}``): the contact angle u = atan2(y, x) in the finger frame;

then ``sign * value + offset``. Times come from ``header.stamp`` when the
message has one (or a format-1 JSON ``timestamp``), else the log time.
A directory holding ``metadata.yaml`` is one ROS 2 bag: its MCAP files are
read in order as one recording.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from array import array
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tactloc._types import Progress
from tactloc.errors import LogError, TactlocError
from tactloc.io.assemble import Collected, assemble
from tactloc.io.bags import is_bag
from tactloc.io.files import open_input, read_text
from tactloc.io.mcap_stream import records, summary_records
from tactloc.io.shape_file import safe_yaml_load
from tactloc.io.topic_map import MAX_MAP_FILE_BYTES, FieldSpec, TopicMap
from tactloc.series import TactileLog

__all__ = ["MappedRecords", "bag_files", "part_order", "read_mapped_log"]


#: How many similar topic names a "not in the file" error suggests.
SIMILAR_TOPICS = 3


def bag_files(path: str | Path) -> list[Path]:
    """The MCAP files of a ROS 2 bag directory, in recording order.

    The order is ``rosbag2_bagfile_information.relative_file_paths`` of
    ``metadata.yaml`` when it lists them, else the ``*.mcap`` files by the recorder's
    split index (:func:`part_order`).

    Raises
    ------
    LogError
        When the directory holds no MCAP file, or one listed is missing.
    """
    p = Path(path)
    listed: list[str] = []
    try:
        meta = safe_yaml_load(
            read_text(p / "metadata.yaml", "bag metadata", LogError, MAX_MAP_FILE_BYTES),
            str(p / "metadata.yaml"),
            LogError,
        )
        info = meta.get("rosbag2_bagfile_information", {}) if isinstance(meta, dict) else {}
        paths = info.get("relative_file_paths", []) if isinstance(info, dict) else []
        listed = [str(x) for x in paths if isinstance(x, str)]
    except LogError:
        listed = []
    if listed:
        files = [p / x for x in listed]
        missing = [f for f in files if not f.is_file()]
        if missing:
            raise LogError(
                f"{p}: metadata.yaml lists {missing[0].name}, which is not in the bag directory"
            )
        if any(f.suffix != ".mcap" for f in files):
            raise LogError(
                f"{p}: the bag's storage is not MCAP ({files[0].name}); tactloc reads MCAP bags "
                "(record with `ros2 bag record -s mcap`)"
            )
        return files
    files = sorted(p.glob("*.mcap"), key=part_order)
    if not files:
        raise LogError(f"{p}: the bag directory holds no .mcap file")
    return files


def part_order(path: Path) -> tuple[int, int, str]:
    """The sort key of a bag's MCAP file: the recorder's split index (``NAME_12.mcap`` ->
    12, so that ``_10`` comes after ``_9``), files without one by name before them."""
    m = re.search(r"_(\d+)\.mcap$", path.name)
    return (1, int(m.group(1)), path.name) if m else (0, 0, path.name)


Decoder = Callable[[bytes], Any]


def _decoder(channel: Any, schema: Any, source: str) -> Decoder:
    """The message decoder of a channel: JSON, or CDR with a ros2msg schema."""
    enc = channel.message_encoding
    if enc == "json":
        return json.loads
    if enc != "cdr":
        raise LogError(
            f"{source}: topic {channel.topic} has message encoding {enc!r}; tactloc reads "
            "'cdr' (ROS 2) and 'json' messages"
        )
    if schema is None:
        raise LogError(f"{source}: topic {channel.topic} has no schema; CDR needs one to decode")
    if schema.encoding == "ros2idl":
        raise LogError(
            f"{source}: topic {channel.topic} ({schema.name}) has an 'ros2idl' schema, which "
            "cannot be decoded (mcap-ros2-support reads 'ros2msg' definitions only); record "
            "the topic with a .msg definition"
        )
    if schema.encoding != "ros2msg":
        raise LogError(
            f"{source}: topic {channel.topic} has schema encoding {schema.encoding!r}; CDR "
            "messages need a 'ros2msg' schema"
        )
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        raise TactlocError(
            "reading ROS 2 (CDR) messages needs mcap-ros2-support: install the extra with "
            "`pip install 'tactloc[ros2]'`"
        ) from None
    try:
        decoder = DecoderFactory().decoder_for("cdr", schema)
    except Exception as exc:  # the ros2msg parser raises its own types
        raise LogError(
            f"{source}: topic {channel.topic}: the {schema.name} definition cannot be parsed "
            f"({type(exc).__name__}: {exc})"
        ) from None
    if decoder is None:  # pragma: no cover - excluded by the checks above
        raise LogError(f"{source}: topic {channel.topic}: no decoder for {schema.name}")
    return decoder


def _fields(obj: Any) -> list[str]:
    if isinstance(obj, dict):
        return [str(k) for k in obj]
    return list(getattr(obj, "__slots__", ()))


def _type_name(obj: Any, schema: str) -> str:
    return str(getattr(obj, "_type", "")) or schema or type(obj).__name__


def _get(obj: Any, key: str) -> Any:
    if isinstance(obj, dict):
        return obj[key]
    if key not in _fields(obj):
        raise KeyError(key)
    return getattr(obj, key)


class _Extractor:
    """Pulls one value out of decoded messages of one topic, as the map says."""

    def __init__(
        self,
        spec: FieldSpec,
        role: str,
        finger: int,
        source: str,
        schema: str,
        unnamed: dict[str, set[str]],
    ) -> None:
        self.spec = spec
        self.role = role
        self.finger = finger
        self.source = source
        self.schema = schema
        self.path = spec.field.split(".") if spec.field else []
        self.label = f"field `{spec.field}`" if spec.field else "the message"
        self.index: dict[tuple[str, ...], int | None] = {}
        #: map field -> the entry names seen in messages that lack the named one
        self.unnamed = unnamed

    def _fail(self, msg: Any, what: str) -> LogError:
        return LogError(
            f"{self.source}: {self.spec.topic} ({_type_name(msg, self.schema)}): {what} "
            f"(map field `{self.spec.where}`)"
        )

    def _walk(self, msg: Any, path: Sequence[str]) -> tuple[Any, Any]:
        parent, obj = None, msg
        for depth, part in enumerate(path):
            try:
                parent, obj = obj, _get(obj, part)
            except (KeyError, TypeError, AttributeError):
                here = ".".join(path[:depth]) or "the message"
                have = ", ".join(_fields(obj)) or "none"
                raise self._fail(msg, f"{here} has no field `{part}`; its fields: {have}") from None
        return parent, obj

    def value(self, msg: Any) -> float | None:
        """The value, or None when a list message lacks the named entry (another publisher's)."""
        parent, obj = self._walk(msg, self.path)
        spec = self.spec
        if not isinstance(obj, (str, bytes, dict)) and isinstance(obj, (Sequence, array)):
            if spec.name is None:
                raise self._fail(
                    msg,
                    f"{self.label} is a list of {len(obj)} values: give `name:` "
                    "(the entry of the message's `name` list) in the map",
                )
            try:
                names = tuple(str(n) for n in _get(parent, "name"))
            except (KeyError, TypeError, AttributeError):
                raise self._fail(
                    msg, f"`name: {spec.name}` needs a `name` list beside `{spec.field}`"
                ) from None
            if names not in self.index:
                self.index[names] = names.index(spec.name) if spec.name in names else None
            k = self.index[names]
            if k is None:
                # /joint_states often has several publishers, each with its own joints
                self.unnamed.setdefault(spec.where, set()).update(names)
                return None
            if k >= len(obj):
                raise self._fail(
                    msg, f"`{spec.field}` has {len(obj)} values, fewer than its {len(names)} names"
                )
            obj = obj[k]
        elif spec.name is not None:
            raise self._fail(msg, f"{self.label} is not a list, so `name:` does not apply")
        if isinstance(obj, bool):
            raise self._fail(msg, f"{self.label} is a boolean, not a number")
        if isinstance(obj, (int, float)) or hasattr(obj, "__float__"):
            x = float(obj)
        elif {"x", "y"} <= set(_fields(obj)):
            if self.role != "contact":
                raise self._fail(msg, f"{self.label} is a point; a finger angle must be a number")
            x = math.atan2(float(_get(obj, "y")), float(_get(obj, "x")))
        else:
            kind = _type_name(obj, "") if not isinstance(obj, (str, dict)) else type(obj).__name__
            raise self._fail(
                msg,
                f"{self.label} is a {kind}, not a number, a point or a list with names",
            )
        if not math.isfinite(x):
            raise self._fail(msg, f"{self.label} = {x!r} is not finite")
        return spec.sign * x + spec.offset

    def touching(self, msg: Any) -> bool:
        if self.spec.in_contact is None:
            return True
        _, flag = self._walk(msg, self.spec.in_contact.split("."))
        if not isinstance(flag, bool):
            raise self._fail(msg, f"`{self.spec.in_contact}` = {flag!r} must be true or false")
        return flag


def _stamp(msg: Any, log_time: int) -> int:
    """header.stamp (ROS 2), a format-1 ``timestamp``, else the log time (ns).

    A zero ``header.stamp`` (a publisher that never sets it) counts as absent.
    """
    try:
        header = _get(msg, "header")
        stamp = _get(header, "stamp")
        t = int(_get(stamp, "sec")) * 1_000_000_000 + int(_get(stamp, "nanosec"))
        if t != 0:
            return t
    except (KeyError, TypeError, AttributeError, ValueError):
        pass
    if isinstance(msg, dict) and isinstance(msg.get("timestamp"), dict):
        ts = msg["timestamp"]
        if isinstance(ts.get("sec"), int) and isinstance(ts.get("nsec"), int):
            return int(ts["sec"]) * 1_000_000_000 + int(ts["nsec"])
    return log_time


def _similar(topic: str, topics: Sequence[str]) -> str:
    near = difflib.get_close_matches(topic, topics, n=SIMILAR_TOPICS, cutoff=0.5)
    if near:
        return f"similar: {', '.join(near)}"
    return f"topics in the file: {', '.join(sorted(topics)) or 'none'}"


def read_mapped_log(
    path: str | Path, topic_map: TopicMap, progress: Progress | None = None
) -> TactileLog:
    """Read the finger streams of any MCAP file (or ROS 2 bag directory) through a topic map.

    Parameters
    ----------
    path : path
        An MCAP file, or a directory holding ``metadata.yaml`` (a ROS 2 bag).
    topic_map : TopicMap
    progress : callable, optional
        ``progress(bytes_read, bytes_total)`` per file.

    Raises
    ------
    LogError
        When a mapped topic is not in the recording (similar ones are named), a
        message does not hold the field the map names, a JointState lacks the
        named entry, a schema cannot be decoded, or the streams are unusable.
    """
    from mcap.records import Channel, Message, Schema

    source = str(path)
    files = bag_files(path) if is_bag(path) else [Path(path)]
    got = Collected(source)
    # topic -> [(finger, role, spec)]
    wanted: dict[str, list[tuple[int, str, FieldSpec]]] = {}
    for i, f in enumerate(topic_map.fingers):
        wanted.setdefault(f.angle.topic, []).append((i, "angle", f.angle))
        wanted.setdefault(f.contact.topic, []).append((i, "contact", f.contact))
    unnamed: dict[str, set[str]] = {}
    for file in files:
        fsrc = str(file)
        schemas: dict[int, Any] = {}
        channels: dict[int, Any] = {}
        plans: dict[int, tuple[Decoder, list[_Extractor]] | None] = {}
        fh = open_input(file, "log", LogError)
        try:
            for rec in summary_records(fh):
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
            for rec in records(fh, fsrc, got.notes, progress):
                if isinstance(rec, Message):
                    chan = channels.get(rec.channel_id)
                    if chan is None:
                        continue
                    got.count(chan.topic, rec.log_time)
                    if rec.channel_id not in plans:
                        plans[rec.channel_id] = _plan(chan, schemas, wanted, fsrc, unnamed)
                    plan = plans[rec.channel_id]
                    if plan is None:
                        continue
                    decode, extractors = plan
                    try:
                        msg = decode(rec.data)
                    except Exception as exc:  # CDR and JSON decoders raise their own types
                        raise LogError(
                            f"{fsrc}: {chan.topic}: a message cannot be decoded "
                            f"({type(exc).__name__}: {exc})"
                        ) from None
                    t = _stamp(msg, rec.log_time)
                    for ex in extractors:
                        if ex.role == "contact" and not ex.touching(msg):
                            got.drop(ex.finger, t)
                            continue
                        value = ex.value(msg)
                        if value is not None:
                            got.add((ex.role, ex.finger), ex.spec.topic, t, (value,))
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
        finally:
            fh.close()
    present = list(got.topics)
    for topic, uses in wanted.items():
        if topic not in got.topics:
            spec = uses[0][2]
            raise LogError(
                f"{source}: topic {topic} (map field `{spec.where}.topic` of "
                f"{topic_map.source}) is not in the recording; {_similar(topic, present)}"
            )
    for i, f in enumerate(topic_map.fingers):
        for role, spec in (("angle", f.angle), ("contact", f.contact)):
            if (role, i) not in got.streams and spec.where in unnamed:
                listing = ", ".join(sorted(unnamed[spec.where]))
                raise LogError(
                    f"{source}: {spec.topic}: no message has an entry named {spec.name!r} "
                    f"(map field `{spec.where}.name`); the entries are: {listing}"
                )
    return assemble(got, topic_map.setup())


def _plan(
    chan: Any,
    schemas: dict[int, Any],
    wanted: dict[str, list[tuple[int, str, FieldSpec]]],
    source: str,
    unnamed: dict[str, set[str]],
) -> tuple[Decoder, list[_Extractor]] | None:
    uses = wanted.get(chan.topic)
    if not uses:
        return None
    schema = schemas.get(chan.schema_id)
    decode = _decoder(chan, schema, source)
    name = schema.name if schema is not None else ""
    return decode, [_Extractor(spec, role, i, source, name, unnamed) for i, role, spec in uses]


class MappedRecords:
    """Records of any MCAP file to readings through a topic map, one record at a time (a
    recording still being written): each mapped message becomes ``(role, finger, t_ns,
    value or None)`` (None: not in contact), as :func:`read_mapped_log` reads them."""

    def __init__(self, topic_map: TopicMap, source: str) -> None:
        self.source = source
        self.setup = topic_map.setup()
        self._wanted: dict[str, list[tuple[int, str, FieldSpec]]] = {}
        for i, f in enumerate(topic_map.fingers):
            self._wanted.setdefault(f.angle.topic, []).append((i, "angle", f.angle))
            self._wanted.setdefault(f.contact.topic, []).append((i, "contact", f.contact))
        self._schemas: dict[int, Any] = {}
        self._channels: dict[int, Any] = {}
        self._plans: dict[int, tuple[Decoder, list[_Extractor]] | None] = {}
        self._unnamed: dict[str, set[str]] = {}

    def take(self, rec: Any) -> list[tuple[str, int, int, float | None]]:
        """What one record says: readings of a mapped message; [] for the others."""
        from mcap.records import Channel, Message, Schema

        if isinstance(rec, Schema):
            self._schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self._channels[rec.id] = rec
        elif isinstance(rec, Message):
            chan = self._channels.get(rec.channel_id)
            if chan is None:
                return []
            if rec.channel_id not in self._plans:
                self._plans[rec.channel_id] = _plan(
                    chan, self._schemas, self._wanted, self.source, self._unnamed
                )
            plan = self._plans[rec.channel_id]
            if plan is None:
                return []
            decode, extractors = plan
            try:
                msg = decode(rec.data)
            except Exception as exc:  # CDR and JSON decoders raise their own types
                raise LogError(
                    f"{self.source}: {chan.topic}: a message cannot be decoded "
                    f"({type(exc).__name__}: {exc})"
                ) from None
            t = _stamp(msg, rec.log_time)
            out: list[tuple[str, int, int, float | None]] = []
            for ex in extractors:
                if ex.role == "contact" and not ex.touching(msg):
                    out.append(("contact", ex.finger, t, None))
                    continue
                value = ex.value(msg)
                if value is not None:
                    out.append((ex.role, ex.finger, t, float(value)))
            return out
        return []
