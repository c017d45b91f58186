"""Per-finger time series and the setup of a log: the core type the log I/O produces.

Times are integer nanoseconds (the log's ``timestamp``, authoritative);
angles are unwrapped radians.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from tactloc._types import FloatArray, IntArray

__all__ = [
    "FingerSeries",
    "GroundTruth",
    "LogSetup",
    "TactileLog",
    "TimeSeries",
]


@dataclass(frozen=True)
class TimeSeries:
    """One scalar stream: sorted times (ns) and values.

    Attributes
    ----------
    t_ns : ndarray of int64, shape (M,)
    value : ndarray of float64, shape (M,)
    """

    t_ns: IntArray
    value: FloatArray

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def span_ns(self) -> tuple[int, int]:
        """First and last time, ns."""
        return int(self.t_ns[0]), int(self.t_ns[-1])


@dataclass(frozen=True)
class FingerSeries:
    """What one finger recorded.

    Attributes
    ----------
    u : TimeSeries
        Contact location on the fingertip (rad, finger frame, unwrapped); only
        in-contact samples.
    angle : TimeSeries
        Finger orientation in the world frame (rad, unwrapped).
    position : tuple of TimeSeries (x, y) or None
        Disk centre in the world frame, metres, when logged.
    lost : tuple of (int, int)
        Intervals (ns) without contact: each runs from the last in-contact
        sample before the loss to the first one after it. Rolling relates
        readings only inside one in-contact span.
    """

    u: TimeSeries
    angle: TimeSeries
    position: tuple[TimeSeries, TimeSeries] | None = None
    lost: tuple[tuple[int, int], ...] = ()


def stated_per_finger(values: Sequence[float | None]) -> tuple[float, ...] | None:
    """Per-finger values for a setup: None when no finger states one, else 0 where one does not."""
    if all(v is None for v in values):
        return None
    return tuple(float(v or 0.0) for v in values)


@dataclass(frozen=True)
class LogSetup:
    """The ``tactloc`` metadata of a log.

    Attributes
    ----------
    fingers : int
        1 or 2.
    radii : tuple of float
        Disk radius of each finger, metres.
    object_free : bool
    shape : str or None
        Name of the shape the log was recorded on, when known.
    noise_u, noise_angle : float or None
        1-sigma sensor noise (rad), when known.
    angles_calibrated : bool
        u = 0 and angle = 0 aligned with the world frame for both fingers.
    metadata : dict
        Every key of the metadata record, as strings.
    """

    fingers: int
    radii: tuple[float, ...]
    object_free: bool
    shape: str | None = None
    noise_u: float | None = None
    noise_angle: float | None = None
    angles_calibrated: bool = False
    metadata: dict[str, str] = field(default_factory=dict)
    #: relative 1-sigma of each finger's effective radius, when the log states it
    #: (``finger{i}_radius_sigma``); None: not stated
    radius_sigma: tuple[float, ...] | None = None
    #: seconds each finger's contact stream lags its angle stream
    #: (``finger{i}_contact_latency``), and the 1-sigma of that
    #: (``finger{i}_contact_latency_sigma``); None: not stated
    contact_latency: tuple[float, ...] | None = None
    contact_latency_sigma: tuple[float, ...] | None = None

    @classmethod
    def of(
        cls,
        radii: tuple[float, ...],
        object_free: bool,
        *,
        shape: str | None = None,
        noise_u: float | None = None,
        noise_angle: float | None = None,
        angles_calibrated: bool = False,
        radius_sigma: tuple[float, ...] | None = None,
        contact_latency: tuple[float, ...] | None = None,
        contact_latency_sigma: tuple[float, ...] | None = None,
        extra: dict[str, str] | None = None,
    ) -> LogSetup:
        """A setup with its format-1 ``tactloc`` metadata record built from the fields.

        The one place that writes that record (``docs/log-format.md``): keys in a
        fixed order, numbers as ``repr``, flags as ``true``/``false``, then ``extra``.
        """
        meta = {
            "format": "1",
            "fingers": str(len(radii)),
            "object_free": "true" if object_free else "false",
            "angles_calibrated": "true" if angles_calibrated else "false",
        }
        if noise_u is not None:
            meta["noise_u"] = repr(float(noise_u))
        if noise_angle is not None:
            meta["noise_angle"] = repr(float(noise_angle))
        for i, r in enumerate(radii):
            meta[f"finger{i}_radius"] = repr(float(r))
        for i, rs in enumerate(radius_sigma or ()):
            meta[f"finger{i}_radius_sigma"] = repr(float(rs))
        for i, lat in enumerate(contact_latency or ()):
            meta[f"finger{i}_contact_latency"] = repr(float(lat))
        for i, ls in enumerate(contact_latency_sigma or ()):
            meta[f"finger{i}_contact_latency_sigma"] = repr(float(ls))
        if shape:
            meta["shape"] = shape
        meta.update(extra or {})
        return cls(
            fingers=len(radii),
            radii=tuple(float(r) for r in radii),
            object_free=object_free,
            shape=shape,
            noise_u=noise_u,
            noise_angle=noise_angle,
            angles_calibrated=angles_calibrated,
            metadata=meta,
            radius_sigma=tuple(float(x) for x in radius_sigma) if radius_sigma else None,
            contact_latency=tuple(float(x) for x in contact_latency) if contact_latency else None,
            contact_latency_sigma=(
                tuple(float(x) for x in contact_latency_sigma) if contact_latency_sigma else None
            ),
        )


@dataclass(frozen=True)
class GroundTruth:
    """Simulated truth: each finger's contact on the object and the object pose.

    Attributes
    ----------
    contact_t_ns : tuple of int64 arrays, one per finger
    contact_s : tuple of float arrays
        Arc length in [0, P), metres.
    contact_xy : tuple of (M, 2) arrays
        Contact point in the object frame.
    pose_t_ns : int64 array
    pose : (M, 3) array
        Object pose x, y, theta in the world frame.
    """

    contact_t_ns: tuple[IntArray, ...]
    contact_s: tuple[FloatArray, ...]
    contact_xy: tuple[FloatArray, ...]
    pose_t_ns: IntArray
    pose: FloatArray

    def contact_at(self, finger: int, t_ns: float, perimeter: float) -> float:
        """Finger ``finger``'s true contact arc length in [0, P) at ``t_ns`` (interpolated)."""
        s = np.unwrap(self.contact_s[finger], period=perimeter)
        value = np.interp(float(t_ns), self.contact_t_ns[finger].astype(float), s)
        return float(np.mod(value, perimeter))


@dataclass(frozen=True)
class TactileLog:
    """A whole tactile recording: setup, per-finger series, optional ground truth.

    Attributes
    ----------
    setup : LogSetup
    fingers : tuple of FingerSeries
    ground_truth : GroundTruth or None
    source : str
        Where it was read from.
    notes : tuple of str
        Warnings raised while reading (salvage, dropped samples); the CLI
        prints them on stderr.
    topics : tuple of (topic, message count, first ns, last ns)
        Every topic in the file, for ``tactloc info``.
    reference_ns : int or None
        The reference of instants when it is not the smallest finger timestamp
        (a log with its contact streams realigned keeps the recording's).
    """

    setup: LogSetup
    fingers: tuple[FingerSeries, ...]
    ground_truth: GroundTruth | None = None
    source: str = "<memory>"
    notes: tuple[str, ...] = ()
    topics: tuple[tuple[str, int, int, int], ...] = ()
    reference_ns: int | None = None

    @property
    def t_ref_ns(self) -> int:
        """The smallest timestamp on the finger contact and angle streams (or ``reference_ns``)."""
        if self.reference_ns is not None:
            return self.reference_ns
        return min(min(int(f.u.t_ns[0]), int(f.angle.t_ns[0])) for f in self.fingers)

    def realigned(self, latency: Sequence[float]) -> TactileLog:
        """The log with finger i's contact stream (and its losses of contact) stamped
        ``latency[i]`` seconds earlier: a stream that lags by tau holds u(t - tau) at t.

        Instants keep the recording's reference. Returns ``self`` when no latency is nonzero.
        """
        lags = [round(float(x) * 1e9) for x in latency[: len(self.fingers)]]
        if not any(lags):
            return self
        lags += [0] * (len(self.fingers) - len(lags))
        fingers = tuple(
            dataclasses.replace(
                f,
                u=TimeSeries(f.u.t_ns - lag, f.u.value),
                lost=tuple((a - lag, b - lag) for a, b in f.lost),
            )
            if lag
            else f
            for f, lag in zip(self.fingers, lags, strict=True)
        )
        return dataclasses.replace(self, fingers=fingers, reference_ns=self.t_ref_ns)

    def between(self, start_ns: int, end_ns: int) -> TactileLog:
        """The recording's finger streams within [start_ns, end_ns) (ns), losses of contact
        clipped to it, without ground truth: a part of a recording as its own log (the
        reference of instants becomes the part's own first timestamp)."""

        def part(x: TimeSeries) -> TimeSeries:
            m = (x.t_ns >= start_ns) & (x.t_ns < end_ns)
            return TimeSeries(x.t_ns[m], x.value[m])

        fingers = tuple(
            dataclasses.replace(
                f,
                u=part(f.u),
                angle=part(f.angle),
                position=None if f.position is None else (part(f.position[0]), part(f.position[1])),
                lost=tuple(
                    (max(a, start_ns), min(b, end_ns - 1))
                    for a, b in f.lost
                    if b >= start_ns and a < end_ns
                ),
            )
            for f in self.fingers
        )
        return dataclasses.replace(self, fingers=fingers, ground_truth=None, reference_ns=None)

    @property
    def t_end_ns(self) -> int:
        """The largest timestamp on the finger contact and angle streams."""
        return max(max(int(f.u.t_ns[-1]), int(f.angle.t_ns[-1])) for f in self.fingers)
