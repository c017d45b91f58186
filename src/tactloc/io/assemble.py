"""Collected samples -> :class:`~tactloc.series.TactileLog`: the part every log reader shares.

A reader (format 1, or a topic map over any MCAP file) fills a
:class:`Collected` in one pass; :func:`assemble` sorts each stream by time,
merges repeated timestamps, unwraps angles, and splits lost contact into spans.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

import numpy as np

from tactloc.errors import LogError
from tactloc.geometry.periodic import wrap_angle
from tactloc.series import FingerSeries, GroundTruth, LogSetup, TactileLog, TimeSeries

__all__ = ["GAP_PERIODS", "MAX_UNWRAP_JUMP", "Collected", "assemble", "lost_contact"]


#: Largest jump between consecutive samples that can still be unwrapped
#: unambiguously (a larger one means the stream is too sparse).
MAX_UNWRAP_JUMP = 0.8 * math.pi


#: A contact stream silent for longer than this many median sampling periods has
#: lost contact (a tactile sensor publishes continuously while it touches).
GAP_PERIODS = 10.0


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

    def extend(self, t: np.ndarray, values: np.ndarray) -> None:
        """Many samples at once: times (M,) int64 ns and values (M, width)."""
        self.t.frombytes(np.ascontiguousarray(t, dtype=np.int64).tobytes())
        self.v.frombytes(np.ascontiguousarray(values, dtype=float).tobytes())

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

    def count_many(self, topic: str, count: int, first: int, last: int) -> None:
        """``count`` messages of ``topic`` with log times from ``first`` to ``last`` (ns)."""
        info = self.topics.get(topic)
        if info is None:
            self.topics[topic] = _Topic(count, first, last)
            return
        info.count += count
        info.first = min(info.first, first)
        info.last = max(info.last, last)

    def add(self, key: tuple[str, int], topic: str, t: int, values: tuple[float, ...]) -> None:
        st = self.streams.get(key)
        if st is None:
            st = self.streams[key] = _Stream(len(values))
            self.names[key] = topic
        st.add(t, values)

    def add_many(self, key: tuple[str, int], topic: str, t: np.ndarray, values: np.ndarray) -> None:
        """Samples (M,) of one stream at once, values shape (M, width)."""
        st = self.streams.get(key)
        if st is None:
            st = self.streams[key] = _Stream(values.shape[1])
            self.names[key] = topic
        st.extend(t, values)

    def drop(self, finger: int, t: int) -> None:
        self.lost.setdefault(finger, array("q")).append(t)

    def drop_many(self, finger: int, t: np.ndarray) -> None:
        """Samples flagged out of contact, at times ``t`` (ns)."""
        if t.size:
            self.lost.setdefault(finger, array("q")).frombytes(t.astype(np.int64).tobytes())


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
    wrapped = wrap_angle(step)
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
