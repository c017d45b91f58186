"""Writing simulated recordings as real ROS 2 MCAP files and bags, for the topic-map tests.

The message definitions are written out in full, as ``ros2 bag record``
stores them (the type, then each dependency after a line of 80 ``=``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from mcap_ros2.writer import Writer

from tactloc.series import TactileLog

SEP = "=" * 80 + "\n"

TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
POINT = "float64 x\nfloat64 y\nfloat64 z\n"

#: full ros2msg definitions, dependencies included
MSGDEFS = {
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n"
        f"{SEP}MSG: std_msgs/Header\n{HEADER}{SEP}MSG: builtin_interfaces/Time\n{TIME}"
    ),
    "geometry_msgs/msg/PointStamped": (
        "std_msgs/Header header\ngeometry_msgs/Point point\n"
        f"{SEP}MSG: std_msgs/Header\n{HEADER}{SEP}MSG: builtin_interfaces/Time\n{TIME}"
        f"{SEP}MSG: geometry_msgs/Point\n{POINT}"
    ),
    "geometry_msgs/msg/Point": POINT,
    "std_msgs/msg/Float64": "float64 data\n",
    "std_msgs/msg/Float32": "float32 data\n",
}

#: the map of :func:`write_ros2` with the default layout (``docs/ros2.md`` shows it)
MAP_TEXT = """\
object_free: true
angles_calibrated: {calibrated}
noise: {{u: {nu}, angle: {na}}}
fingers:
  - radius: {r0}
    angle:   {{topic: /joint_states, field: position, name: finger0_joint, sign: -1, offset: 0.3}}
    contact: {{topic: /finger0/contact_point, field: point}}
  - radius: {r1}
    angle:   {{topic: /joint_states, field: position, name: finger1_joint}}
    contact: {{topic: /finger1/contact_angle, field: data}}
"""


def stamp(t: int) -> dict[str, Any]:
    return {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000}


def ros2_messages(
    log: TactileLog, variant: str = "default"
) -> list[tuple[int, str, str, dict[str, Any]]]:
    """(t_ns, topic, type, message) for a simulated log, sorted by time.

    ``default``: JointState per finger (one publisher each, finger 0 stored as
    ``0.3 - angle``), finger 0 contact as PointStamped on the fingertip circle,
    finger 1 contact as Float64 radians. ``joint`` puts both joints in every
    JointState (finger 1 interpolated at finger 0's instants). ``plain``:
    finger 0 contact as a bare Point (log time), finger 1 as Float32.
    """
    out: list[tuple[int, str, str, dict[str, Any]]] = []
    f0, f1 = log.fingers
    if variant == "joint":
        t = f0.angle.t_ns
        a1 = np.interp(t, f1.angle.t_ns, f1.angle.value)
        for k, tk in enumerate(t.tolist()):
            out.append(
                (
                    tk,
                    "/joint_states",
                    "sensor_msgs/msg/JointState",
                    {
                        "header": {"stamp": stamp(tk), "frame_id": ""},
                        "name": ["finger1_joint", "finger0_joint"],
                        "position": [float(a1[k]), 0.3 - float(f0.angle.value[k])],
                        "velocity": [],
                        "effort": [],
                    },
                )
            )
    else:
        for i, f in enumerate(log.fingers):
            for tk, a in zip(f.angle.t_ns.tolist(), f.angle.value.tolist(), strict=True):
                out.append(
                    (
                        tk,
                        "/joint_states",
                        "sensor_msgs/msg/JointState",
                        {
                            "header": {"stamp": stamp(tk), "frame_id": f"finger{i}"},
                            "name": [f"finger{i}_joint"],
                            "position": [0.3 - a if i == 0 else a],
                            "velocity": [],
                            "effort": [],
                        },
                    )
                )
    r0 = log.setup.radii[0]
    for tk, u in zip(f0.u.t_ns.tolist(), f0.u.value.tolist(), strict=True):
        point = {"x": r0 * math.cos(u), "y": r0 * math.sin(u), "z": 0.0}
        if variant == "plain":
            out.append((tk, "/finger0/contact_point", "geometry_msgs/msg/Point", point))
        else:
            out.append(
                (
                    tk,
                    "/finger0/contact_point",
                    "geometry_msgs/msg/PointStamped",
                    {
                        "header": {"stamp": stamp(tk), "frame_id": "finger0_tip"},
                        "point": point,
                    },
                )
            )
    kind = "std_msgs/msg/Float32" if variant == "plain" else "std_msgs/msg/Float64"
    for tk, u in zip(f1.u.t_ns.tolist(), f1.u.value.tolist(), strict=True):
        out.append((tk, "/finger1/contact_angle", kind, {"data": u}))
    out.sort(key=lambda m: m[0])
    return out


def write_ros2(log: TactileLog, path: Path, variant: str = "default") -> None:
    """Write a two-finger log as a ROS 2 MCAP file with ``mcap_ros2.writer``."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        schemas = {name: w.register_msgdef(name, text) for name, text in MSGDEFS.items()}
        for t, topic, kind, msg in ros2_messages(log, variant):
            w.write_message(topic, schemas[kind], msg, log_time=t, publish_time=t)
        w.finish()


def write_bag(log: TactileLog, folder: Path, variant: str = "default") -> Path:
    """Write a ROS 2 bag directory (metadata.yaml + MCAP) with rosbags' own writer."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as BagWriter
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    Time = types["builtin_interfaces/msg/Time"]
    Header = types["std_msgs/msg/Header"]

    def build(kind: str, msg: dict[str, Any]) -> Any:
        if kind == "sensor_msgs/msg/JointState":
            h = msg["header"]
            return types[kind](
                header=Header(stamp=Time(**h["stamp"]), frame_id=h["frame_id"]),
                name=list(msg["name"]),
                position=np.array(msg["position"], dtype=np.float64),
                velocity=np.array([], dtype=np.float64),
                effort=np.array([], dtype=np.float64),
            )
        if kind == "geometry_msgs/msg/PointStamped":
            h = msg["header"]
            return types[kind](
                header=Header(stamp=Time(**h["stamp"]), frame_id=h["frame_id"]),
                point=types["geometry_msgs/msg/Point"](**msg["point"]),
            )
        if kind == "geometry_msgs/msg/Point":
            return types[kind](**msg)
        return types[kind](data=msg["data"])

    with BagWriter(folder, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
        conns: dict[str, Any] = {}
        for t, topic, kind, msg in ros2_messages(log, variant):
            if topic not in conns:
                conns[topic] = bag.add_connection(topic, kind, typestore=store)
            bag.write(conns[topic], t, store.serialize_cdr(build(kind, msg), kind))
    return folder


def map_text(log: TactileLog) -> str:
    """The topic map of :func:`write_ros2` for ``log`` (its radii, noise and calibration)."""
    s = log.setup
    r0, r1 = s.radii
    return MAP_TEXT.format(
        r0=r0,
        r1=r1,
        calibrated="true" if s.angles_calibrated else "false",
        nu=s.noise_u if s.noise_u is not None else 0.005,
        na=s.noise_angle if s.noise_angle is not None else 0.001,
    )
