"""Topic maps (``docs/ros2.md``): where the finger readings are in any MCAP recording.

A topic map says, per finger, which topic and field hold the finger angle and
the contact on the fingertip (numbers, named list entries such as a
``JointState``'s, or points), with a sign and an offset; :mod:`tactloc.io.ros2`
reads a recording by it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactloc.errors import TopicMapError
from tactloc.io.fields import Fields
from tactloc.io.files import read_text
from tactloc.io.shape_file import safe_yaml_load
from tactloc.series import LogSetup, stated_per_finger

__all__ = [
    "TOPIC_MAP_FORMAT",
    "FieldSpec",
    "FingerMap",
    "TopicMap",
    "load_topic_map",
    "parse_topic_map",
]

#: The topic-map format version written in ``docs/ros2.md``.
TOPIC_MAP_FORMAT = 1
#: Largest topic-map file read (a map needs well under a kilobyte).
MAX_MAP_FILE_BYTES = 1024 * 1024


@dataclass(frozen=True)
class FieldSpec:
    """Where one value lives: ``sign * <topic>.<field>[name] + offset``.

    Attributes
    ----------
    topic : str
    field : str
        Dotted path into the message (``position``, ``point``, ``data``, ``a.b``);
        empty for the message itself (a bare ``geometry_msgs/msg/Point``).
    name : str or None
        The entry of a list field, looked up in the message's ``name`` list.
    sign, offset : float
        Applied to the value (radians for offset).
    where : str
        The map field this came from (for messages), e.g. ``fingers[0].angle``.
    in_contact : str or None
        Contact only: a dotted path to a boolean, false when the finger does not touch.
    """

    topic: str
    field: str
    name: str | None = None
    sign: float = 1.0
    offset: float = 0.0
    where: str = ""
    in_contact: str | None = None


@dataclass(frozen=True)
class FingerMap:
    """One finger of a topic map: radius (m) and where its angle and contact are."""

    radius: float
    angle: FieldSpec
    contact: FieldSpec
    radius_sigma: float | None = None
    contact_latency: float | None = None
    contact_latency_sigma: float | None = None


@dataclass(frozen=True)
class TopicMap:
    """A validated topic map (``docs/ros2.md``)."""

    source: str
    object_free: bool
    fingers: tuple[FingerMap, ...]
    noise_u: float | None = None
    noise_angle: float | None = None
    angles_calibrated: bool = False
    shape: str | None = None
    #: a calibration file (``calibration:``, relative to the map's folder) to apply
    calibration: Path | None = None

    def setup(self) -> LogSetup:
        """The log setup these fields describe."""
        return LogSetup.of(
            tuple(f.radius for f in self.fingers),
            self.object_free,
            shape=self.shape,
            noise_u=self.noise_u,
            noise_angle=self.noise_angle,
            angles_calibrated=self.angles_calibrated,
            radius_sigma=stated_per_finger([f.radius_sigma for f in self.fingers]),
            contact_latency=stated_per_finger([f.contact_latency for f in self.fingers]),
            contact_latency_sigma=stated_per_finger(
                [f.contact_latency_sigma for f in self.fingers]
            ),
            extra={"topic_map": self.source},
        )


# --- the map file -------------------------------------------------------------------

_TOP = {"format", "object_free", "angles_calibrated", "noise", "shape", "fingers", "calibration"}
_FINGER = {
    "radius",
    "radius_sigma",
    "contact_latency",
    "contact_latency_sigma",
    "angle",
    "contact",
}
_SPEC = {"topic", "field", "name", "sign", "offset"}
_CONTACT = {*_SPEC, "in_contact"}


class _Ctx(Fields):
    def __init__(self, source: str) -> None:
        super().__init__(source, TopicMapError)


def _spec(ctx: _Ctx, doc: Any, where: str, contact: bool) -> FieldSpec:
    d = ctx.mapping(where, doc, _CONTACT if contact else _SPEC)
    if "topic" not in d:
        raise TopicMapError(f"{ctx.source}: missing field `{where}.topic`")
    field = d.get("field", "")
    if not isinstance(field, str):
        raise ctx.error(f"{where}.field", field, "must be a dotted path (a string)")
    sign = ctx.number(f"{where}.sign", d.get("sign", 1.0))
    if sign not in (1.0, -1.0):
        raise ctx.error(f"{where}.sign", d.get("sign"), "must be 1 or -1")
    return FieldSpec(
        topic=ctx.text(f"{where}.topic", d["topic"]),
        field=field.strip(),
        name=ctx.text(f"{where}.name", d["name"]) if "name" in d else None,
        sign=sign,
        offset=ctx.number(f"{where}.offset", d.get("offset", 0.0)),
        where=where,
        in_contact=ctx.text(f"{where}.in_contact", d["in_contact"]) if "in_contact" in d else None,
    )


def parse_topic_map(doc: Any, source: str = "<topic map>") -> TopicMap:
    """Validate a topic-map document (already parsed from YAML).

    Raises
    ------
    TopicMapError
        Naming the field, the bad value and what would be valid.
    """
    ctx = _Ctx(source)
    if not isinstance(doc, dict):
        raise TopicMapError(f"{source}: a topic map must be a YAML mapping with a `fingers` list")
    d = ctx.mapping("", doc, _TOP)
    if "format" in d and d["format"] != TOPIC_MAP_FORMAT:
        raise ctx.error("format", d["format"], f"must be {TOPIC_MAP_FORMAT} (the only version)")
    fingers_doc = d.get("fingers")
    if not isinstance(fingers_doc, list) or len(fingers_doc) not in (1, 2):
        raise ctx.error("fingers", fingers_doc, "must be a list of 1 or 2 fingers")
    fingers = []
    for i, fd in enumerate(fingers_doc):
        where = f"fingers[{i}]"
        f = ctx.mapping(where, fd, _FINGER)
        ctx.require(where, f, ("radius", "angle", "contact"))
        fingers.append(
            FingerMap(
                radius=ctx.number(f"{where}.radius", f["radius"], 0.0, strict=True),
                angle=_spec(ctx, f["angle"], f"{where}.angle", contact=False),
                contact=_spec(ctx, f["contact"], f"{where}.contact", contact=True),
                radius_sigma=_relative(ctx, f"{where}.radius_sigma", f["radius_sigma"])
                if "radius_sigma" in f
                else None,
                contact_latency=_seconds(ctx, f"{where}.contact_latency", f["contact_latency"])
                if "contact_latency" in f
                else None,
                contact_latency_sigma=_seconds(
                    ctx, f"{where}.contact_latency_sigma", f["contact_latency_sigma"], 0.0
                )
                if "contact_latency_sigma" in f
                else None,
            )
        )
    free = ctx.flag("object_free", d.get("object_free", len(fingers) == 2))
    noise = ctx.mapping("noise", d.get("noise", {}), {"u", "angle"})
    nu = ctx.number("noise.u", noise["u"], 0.0) if "u" in noise else None
    na = ctx.number("noise.angle", noise["angle"], 0.0) if "angle" in noise else None
    return TopicMap(
        source=source,
        object_free=free,
        fingers=tuple(fingers),
        noise_u=nu,
        noise_angle=na,
        angles_calibrated=ctx.flag("angles_calibrated", d.get("angles_calibrated", False)),
        shape=ctx.text("shape", d["shape"]) if "shape" in d else None,
        calibration=(Path(source).parent / ctx.text("calibration", d["calibration"]))
        if "calibration" in d
        else None,
    )


def _relative(ctx: _Ctx, field: str, value: Any) -> float:
    x = ctx.number(field, value, 0.0)
    if x >= 1:
        raise ctx.error(field, value, "must be a relative 1-sigma below 1 (e.g. 0.03)")
    return x


def _seconds(ctx: _Ctx, field: str, value: Any, minimum: float | None = None) -> float:
    x = ctx.number(field, value, minimum)
    if abs(x) >= 1:
        raise ctx.error(field, value, "must be seconds below 1 (e.g. 0.012)")
    return x


def load_topic_map(path: str | Path) -> TopicMap:
    """Read and validate a topic-map file.

    Raises
    ------
    TopicMapError
    """
    text = read_text(path, "topic map", TopicMapError, MAX_MAP_FILE_BYTES)
    return parse_topic_map(safe_yaml_load(text, str(path), TopicMapError), str(path))


# --- bags -----------------------------------------------------------------------------


# --- reading --------------------------------------------------------------------------
