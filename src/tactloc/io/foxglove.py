"""Foxglove well-known messages (JSON encoding) for results, and writing them into MCAP.

The schemas are the official JSON schemas of the ``@foxglove/schemas`` npm
package (version 2.1.0, MIT licence, (c) Foxglove Technologies Inc.), shipped
unchanged as package data in ``tactloc/data/foxglove/``. This module only
converts arrays the caller computed into messages; it does no geometry.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import IO, Any

import numpy as np

from tactloc._types import FloatArray
from tactloc.errors import LogError

__all__ = [
    "SCENE_TOPIC",
    "TRANSFORM_TOPIC",
    "McapOutput",
    "Scene",
    "foxglove_schema",
    "frame_transform",
    "scene_update",
]

SCENE_TOPIC = "/tactloc/scene"
TRANSFORM_TOPIC = "/tactloc/object"
OBJECT_FRAME = "object"
WORLD_FRAME = "world"


def foxglove_schema(name: str) -> dict[str, Any]:
    """The official JSON schema ``foxglove.<name>`` (SceneUpdate, FrameTransform)."""
    text = resources.files("tactloc.data.foxglove").joinpath(f"foxglove.{name}.json").read_text()
    return dict(json.loads(text))


def _stamp(t_ns: int) -> dict[str, int]:
    t_ns = max(int(t_ns), 0)
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _pose(x: float = 0.0, y: float = 0.0) -> dict[str, Any]:
    return {
        "position": {"x": float(x), "y": float(y), "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


def _color(rgba: Sequence[float]) -> dict[str, float]:
    r, g, b, a = (float(v) for v in rgba)
    return {"r": r, "g": g, "b": b, "a": a}


@dataclass
class Scene:
    """One SceneEntity being assembled: lines, spheres and texts in the object frame."""

    id: str
    t_ns: int
    lines: list[dict[str, Any]] = field(default_factory=list)
    spheres: list[dict[str, Any]] = field(default_factory=list)
    texts: list[dict[str, Any]] = field(default_factory=list)

    def line(
        self, points: FloatArray, rgba: Sequence[float], thickness: float, loop: bool = False
    ) -> Scene:
        self.lines.append(
            {
                "type": 1 if loop else 0,
                "pose": _pose(),
                "thickness": float(thickness),
                "scale_invariant": False,
                "points": [{"x": float(x), "y": float(y), "z": 0.0} for x, y in np.asarray(points)],
                "color": _color(rgba),
                "colors": [],
                "indices": [],
            }
        )
        return self

    def sphere(self, xy: Sequence[float], rgba: Sequence[float], size: float) -> Scene:
        self.spheres.append(
            {
                "pose": _pose(xy[0], xy[1]),
                "size": {"x": float(size), "y": float(size), "z": float(size)},
                "color": _color(rgba),
            }
        )
        return self

    def text(
        self,
        xy: Sequence[float],
        text: str,
        rgba: Sequence[float] = (1, 1, 1, 1),
        size: float = 12.0,
    ) -> Scene:
        self.texts.append(
            {
                "pose": _pose(xy[0], xy[1]),
                "billboard": True,
                "font_size": float(size),
                "scale_invariant": True,
                "color": _color(rgba),
                "text": text,
            }
        )
        return self

    def entity(self) -> dict[str, Any]:
        return {
            "timestamp": _stamp(self.t_ns),
            "frame_id": OBJECT_FRAME,
            "id": self.id,
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False,
            "metadata": [],
            "arrows": [],
            "cubes": [],
            "spheres": self.spheres,
            "cylinders": [],
            "lines": self.lines,
            "triangles": [],
            "texts": self.texts,
            "models": [],
        }


def scene_update(entities: Iterable[Scene]) -> dict[str, Any]:
    """A foxglove.SceneUpdate message (no deletions)."""
    return {"deletions": [], "entities": [e.entity() for e in entities]}


def frame_transform(t_ns: int, xy: Sequence[float], theta: float) -> dict[str, Any]:
    """A foxglove.FrameTransform world -> object: translation (x, y), rotation theta about z."""
    half = 0.5 * float(theta)
    return {
        "timestamp": _stamp(t_ns),
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": OBJECT_FRAME,
        "translation": {"x": float(xy[0]), "y": float(xy[1]), "z": 0.0},
        "rotation": {"x": 0.0, "y": 0.0, "z": float(np.sin(half)), "w": float(np.cos(half))},
    }


class McapOutput:
    """An MCAP writer for results: JSON channels, Foxglove channels, and copied input."""

    def __init__(self, fh: IO[bytes]) -> None:
        from mcap.writer import Writer

        self._w = Writer(fh)
        self._w.start(profile="", library="tactloc")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def channel(self, topic: str, schema_name: str, schema: dict[str, Any]) -> int:
        if topic not in self._channels:
            if schema_name not in self._schemas:
                self._schemas[schema_name] = self._w.register_schema(
                    schema_name, "jsonschema", json.dumps(schema).encode()
                )
            self._channels[topic] = self._w.register_channel(
                topic, "json", self._schemas[schema_name]
            )
        return self._channels[topic]

    def message(
        self,
        topic: str,
        schema_name: str,
        schema: dict[str, Any],
        t_ns: int,
        body: dict[str, Any] | str,
    ) -> None:
        cid = self.channel(topic, schema_name, schema)
        data = body if isinstance(body, str) else json.dumps(body)
        t = max(int(t_ns), 0)
        self._w.add_message(cid, log_time=t, publish_time=t, data=data.encode())

    def copy_input(self, path: str | Path) -> None:
        """Copy every schema, channel, message and metadata record of an MCAP file, unchanged.

        A ROS 2 bag directory has each of its files copied.
        """
        from tactloc.io.bags import is_bag
        from tactloc.io.ros2 import bag_files

        for file in bag_files(path) if is_bag(path) else [Path(path)]:
            self._copy_file(file)

    def _copy_file(self, path: Path) -> None:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader

        try:
            with open(path, "rb") as fh:
                reader = make_reader(fh)
                schema_ids: dict[int, int] = {}
                chan_ids: dict[int, int] = {}
                for schema, channel, msg in reader.iter_messages(log_time_order=False):
                    if channel.id not in chan_ids:
                        sid = 0
                        if schema is not None:
                            if schema.id not in schema_ids:
                                schema_ids[schema.id] = self._w.register_schema(
                                    schema.name, schema.encoding, schema.data
                                )
                            sid = schema_ids[schema.id]
                        chan_ids[channel.id] = self._w.register_channel(
                            channel.topic, channel.message_encoding, sid, dict(channel.metadata)
                        )
                    self._w.add_message(
                        chan_ids[channel.id],
                        log_time=msg.log_time,
                        publish_time=msg.publish_time,
                        sequence=msg.sequence,
                        data=msg.data,
                    )
                for meta in reader.iter_metadata():
                    self._w.add_metadata(meta.name, dict(meta.metadata))
        except (McapError, OSError, ValueError) as exc:
            raise LogError(f"{path}: cannot copy the input log into the output: {exc}") from None

    def finish(self) -> None:
        self._w.finish()  # type: ignore[no-untyped-call]
