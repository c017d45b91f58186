"""Topic maps: ROS 2 (CDR) and JSON recordings read through a map, and every refusal."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer as McapWriter
from mcap_ros2.writer import Writer

from tactloc.errors import LogError, TactlocError, TopicMapError
from tactloc.io.bags import is_bag
from tactloc.io.log_file import read_log
from tactloc.io.recording import read_recording
from tactloc.io.ros2 import bag_files, read_mapped_log
from tactloc.io.topic_map import load_topic_map, parse_topic_map
from tests.conftest import SAMPLE_LOGS
from tests.ros2_helpers import MSGDEFS, map_text, stamp, write_bag, write_ros2

TWO = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"


@pytest.fixture(scope="module")
def two() -> object:
    return read_log(TWO)


@pytest.fixture
def map_file(tmp_path: Path, two) -> Path:  # type: ignore[no-untyped-def]
    path = tmp_path / "map.yaml"
    path.write_text(map_text(two))
    return path


@pytest.mark.parametrize("variant", ["default", "joint", "plain"])
def test_ros2_streams_equal_the_format1_streams(
    tmp_path: Path, two, map_file: Path, variant: str
) -> None:  # type: ignore[no-untyped-def]
    bag = tmp_path / "trial.mcap"
    write_ros2(two, bag, variant)
    if variant == "plain":  # a bare Point: the message itself is the point
        map_file.write_text(
            map_file.read_text().replace("contact_point, field: point", "contact_point")
        )
    got = read_recording(bag, map_file)
    assert got.setup.fingers == 2
    assert got.setup.object_free
    assert got.setup.radii == two.setup.radii
    assert got.setup.angles_calibrated == two.setup.angles_calibrated
    tol = 1e-6 if variant == "plain" else 1e-12  # Float32 holds u to ~1e-7
    for i in range(2):
        f, g = two.fingers[i], got.fingers[i]
        np.testing.assert_array_equal(g.u.t_ns, f.u.t_ns)
        # a point gives u = atan2(y, x): the same angle up to whole turns
        turns = np.round((g.u.value[0] - f.u.value[0]) / (2 * math.pi)) * 2 * math.pi
        np.testing.assert_allclose(g.u.value - turns, f.u.value, atol=tol, rtol=0)
        if variant == "joint" and i == 1:
            # finger 1 was written at finger 0's instants, interpolated
            want = np.interp(two.fingers[0].angle.t_ns, f.angle.t_ns, f.angle.value)
            np.testing.assert_allclose(g.angle.value, want, atol=1e-12)
        else:
            np.testing.assert_array_equal(g.angle.t_ns, f.angle.t_ns)
            np.testing.assert_allclose(g.angle.value, f.angle.value, atol=1e-12, rtol=0)


def test_the_test_files_are_valid_ros2_bags_for_rosbags(tmp_path: Path, two) -> None:  # type: ignore[no-untyped-def]
    """rosbags (an independent implementation) reads what mcap_ros2 wrote."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    path = tmp_path / "trial.mcap"
    write_ros2(two, path)
    store = get_typestore(Stores.ROS2_HUMBLE)
    counts: dict[str, int] = {}
    with Reader(path) as reader:
        for conn, t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/joint_states":
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
                assert len(msg.name) == len(msg.position) == 1
    assert counts == {
        "/joint_states": len(two.fingers[0].angle) + len(two.fingers[1].angle),
        "/finger0/contact_point": len(two.fingers[0].u),
        "/finger1/contact_angle": len(two.fingers[1].u),
    }


def test_a_bag_directory_is_read_as_one_recording(tmp_path: Path, two, map_file: Path) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(two, tmp_path / "bag")
    assert is_bag(bag)
    assert bag_files(bag) == [bag / "bag.mcap"]
    got = read_recording(bag, map_file)
    np.testing.assert_allclose(got.fingers[1].u.value, two.fingers[1].u.value, atol=1e-12)
    assert got.source == str(bag)


def test_a_bag_split_into_files_reads_them_in_order(tmp_path: Path, two, map_file: Path) -> None:  # type: ignore[no-untyped-def]
    """A bag listed as two files (recorded with --max-bag-duration) reads as one."""
    import dataclasses

    from tactloc.series import FingerSeries, TimeSeries

    def part(lo: int, hi: int) -> object:
        def cut(ts: TimeSeries) -> TimeSeries:
            keep = (ts.t_ns >= lo) & (ts.t_ns < hi)
            return TimeSeries(ts.t_ns[keep], ts.value[keep])

        fingers = tuple(FingerSeries(cut(f.u), cut(f.angle)) for f in two.fingers)
        return dataclasses.replace(two, fingers=fingers, ground_truth=None)

    mid = 1_500_000_000
    folder = tmp_path / "split"
    folder.mkdir()
    write_ros2(part(0, mid), folder / "split_1.mcap")
    write_ros2(part(mid, 10**12), folder / "split_0.mcap")  # names out of order on purpose
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"
        "  relative_file_paths: [split_1.mcap, split_0.mcap]\n"
    )
    assert bag_files(folder) == [folder / "split_1.mcap", folder / "split_0.mcap"]
    got = read_recording(folder, map_file)
    np.testing.assert_array_equal(got.fingers[0].u.t_ns, two.fingers[0].u.t_ns)


def test_a_bag_without_a_map_is_refused(tmp_path: Path, two) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(two, tmp_path / "bag")
    with pytest.raises(
        LogError,
        match=r"bag: a ROS 2 bag directory; say where the finger readings are with a topic map, `topics`",
    ):
        read_recording(bag)
    with pytest.raises(
        LogError,
        match=r"bag.mcap: no `tactloc` metadata record, and the messages are CDR: a ROS 2 recording; say where the finger readings are with a topic map, `topics`",
    ):
        read_log(bag / "bag.mcap")


def test_a_missing_topic_names_similar_ones(tmp_path: Path, two, map_file: Path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "trial.mcap"
    write_ros2(two, path)
    m = parse_topic_map(
        {
            "fingers": [
                {
                    "radius": 0.006,
                    "angle": {
                        "topic": "/joint_states",
                        "field": "position",
                        "name": "finger0_joint",
                    },
                    "contact": {"topic": "/finger0/contact_pt", "field": "point"},
                },
                {
                    "radius": 0.006,
                    "angle": {
                        "topic": "/joint_states",
                        "field": "position",
                        "name": "finger1_joint",
                    },
                    "contact": {"topic": "/finger1/contact_angle", "field": "data"},
                },
            ]
        },
        "m.yaml",
    )
    with pytest.raises(
        LogError,
        match=r"trial.mcap: topic /finger0/contact_pt \(map field `fingers\[0\].contact.topic` of m.yaml\) is not in the recording; similar: /finger0/contact_point",
    ):
        read_mapped_log(path, m)


def _one_finger_map(angle: dict[str, object], contact: dict[str, object]) -> object:
    return parse_topic_map(
        {"object_free": False, "fingers": [{"radius": 0.006, "angle": angle, "contact": contact}]},
        "m.yaml",
    )


def _write(path: Path, messages: list[tuple[str, str, int, dict[str, object]]]) -> None:
    with open(path, "wb") as fh:
        w = Writer(fh)
        schemas = {name: w.register_msgdef(name, text) for name, text in MSGDEFS.items()}
        for topic, kind, t, msg in messages:
            w.write_message(topic, schemas[kind], msg, log_time=t, publish_time=t)
        w.finish()


def _joint(t: int, names: list[str], pos: list[float]) -> tuple[str, str, int, dict[str, object]]:
    return (
        "/joint_states",
        "sensor_msgs/msg/JointState",
        t,
        {
            "header": {"stamp": stamp(t), "frame_id": ""},
            "name": names,
            "position": pos,
            "velocity": [],
            "effort": [],
        },
    )


def _floats(topic: str, t: int, x: float) -> tuple[str, str, int, dict[str, object]]:
    return (topic, "std_msgs/msg/Float64", t, {"data": x})


def test_a_joint_state_without_the_named_entry_is_refused(tmp_path: Path) -> None:
    msgs = []
    for k in range(20):
        t = k * 10_000_000
        msgs += [_joint(t, ["wrist", "elbow"], [0.1 * k, 0.2]), _floats("/c", t, -0.01 * k)]
    _write(tmp_path / "j.mcap", msgs)
    m = _one_finger_map(
        {"topic": "/joint_states", "field": "position", "name": "finger0_joint"},
        {"topic": "/c", "field": "data"},
    )
    with pytest.raises(
        LogError,
        match=r"j.mcap: /joint_states: no message has an entry named 'finger0_joint' \(map field `fingers\[0\].angle.name`\); the entries are: elbow, wrist",
    ):
        read_mapped_log(tmp_path / "j.mcap", m)


def test_joint_states_of_other_publishers_are_skipped(tmp_path: Path) -> None:
    msgs = []
    for k in range(20):
        t = k * 10_000_000
        msgs += [
            _joint(t, ["wrist"], [9.0]),
            _joint(t + 1, ["finger0_joint"], [0.1 * k]),
            _floats("/c", t, -0.01 * k),
        ]
    _write(tmp_path / "j.mcap", msgs)
    m = _one_finger_map(
        {"topic": "/joint_states", "field": "position", "name": "finger0_joint"},
        {"topic": "/c", "field": "data"},
    )
    log = read_mapped_log(tmp_path / "j.mcap", m)
    np.testing.assert_allclose(log.fingers[0].angle.value, 0.1 * np.arange(20))


@pytest.mark.parametrize(
    ("angle", "contact", "message"),
    [
        (
            {"topic": "/joint_states", "field": "positon", "name": "a"},
            {"topic": "/c", "field": "data"},
            r"/joint_states \(sensor_msgs/JointState\): the message has no field `positon`; its fields: header, name, position, velocity, effort \(map field `fingers\[0\].angle`\)",
        ),
        (
            {"topic": "/joint_states", "field": "position"},
            {"topic": "/c", "field": "data"},
            r"field `position` is a list of 1 values: give `name:` \(the entry of the message's `name` list\) in the map",
        ),
        (
            {"topic": "/joint_states", "field": "header", "name": "a"},
            {"topic": "/c", "field": "data"},
            r"field `header` is not a list, so `name:` does not apply",
        ),
        (
            {"topic": "/joint_states", "field": "header.frame_id"},
            {"topic": "/c", "field": "data"},
            r"field `header.frame_id` is a str, not a number, a point or a list with names",
        ),
        (
            {"topic": "/p", "field": "point"},
            {"topic": "/c", "field": "data"},
            r"/p \(geometry_msgs/PointStamped\): field `point` is a point; a finger angle must be a number",
        ),
        (
            {"topic": "/joint_states", "field": "position", "name": "a"},
            {"topic": "/c", "field": "data.x"},
            r"/c \(std_msgs/Float64\): data has no field `x`; its fields: none",
        ),
    ],
)
def test_a_field_that_does_not_fit_the_message_type(
    tmp_path: Path, angle: dict[str, object], contact: dict[str, object], message: str
) -> None:
    msgs = []
    for k in range(5):
        t = k * 10_000_000
        msgs += [
            _joint(t, ["a"], [0.1 * k]),
            _floats("/c", t, 0.1),
            (
                "/p",
                "geometry_msgs/msg/PointStamped",
                t,
                {
                    "header": {"stamp": stamp(t), "frame_id": ""},
                    "point": {"x": 1.0, "y": 0.0, "z": 0.0},
                },
            ),
        ]
    _write(tmp_path / "f.mcap", msgs)
    with pytest.raises(LogError, match=message):
        read_mapped_log(tmp_path / "f.mcap", _one_finger_map(angle, contact))


def _raw_file(
    path: Path,
    channels: list[tuple[str, str, str, str, bytes]],
    messages: list[tuple[str, int, bytes]],
) -> None:
    """A plain MCAP file: channels (topic, encoding, schema name, schema encoding, schema data)."""
    with open(path, "wb") as fh:
        w = McapWriter(fh)
        w.start()
        ids = {}
        for topic, enc, sname, senc, sdata in channels:
            sid = w.register_schema(sname, senc, sdata) if sname else 0
            ids[topic] = w.register_channel(topic, enc, sid)
        for topic, t, data in messages:
            w.add_message(ids[topic], log_time=t, publish_time=t, data=data)
        w.finish()


def test_an_idl_schema_is_refused_as_not_decodable(tmp_path: Path) -> None:
    _raw_file(
        tmp_path / "idl.mcap",
        [
            ("/c", "cdr", "std_msgs/msg/Float64", "ros2idl", b"module std_msgs { };"),
            ("/a", "json", "", "", b""),
        ],
        [("/c", 1, b"\x00\x01\x00\x00" + b"\x00" * 8), ("/a", 1, b'{"v": 1.0}')],
    )
    m = _one_finger_map({"topic": "/a", "field": "v"}, {"topic": "/c", "field": "data"})
    with pytest.raises(
        LogError,
        match=r"idl.mcap: topic /c \(std_msgs/msg/Float64\) has an 'ros2idl' schema, which cannot be decoded \(mcap-ros2-support reads 'ros2msg' definitions only\)",
    ):
        read_mapped_log(tmp_path / "idl.mcap", m)


def test_other_encodings_are_refused(tmp_path: Path) -> None:
    _raw_file(
        tmp_path / "pb.mcap",
        [("/c", "protobuf", "x.Y", "protobuf", b"\x00"), ("/a", "json", "", "", b"")],
        [("/c", 1, b"\x00"), ("/a", 1, b'{"v": 1.0}')],
    )
    m = _one_finger_map({"topic": "/a", "field": "v"}, {"topic": "/c", "field": "data"})
    with pytest.raises(
        LogError,
        match=r"pb.mcap: topic /c has message encoding 'protobuf'; tactloc reads 'cdr' \(ROS 2\) and 'json' messages",
    ):
        read_mapped_log(tmp_path / "pb.mcap", m)


def test_without_mcap_ros2_support_the_message_says_what_to_install(
    tmp_path: Path, two, map_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "trial.mcap"
    write_ros2(two, path)
    monkeypatch.setitem(sys.modules, "mcap_ros2.decoder", None)  # import fails
    with pytest.raises(
        TactlocError,
        match=r"^reading ROS 2 \(CDR\) messages needs mcap-ros2-support: install the extra with `pip install 'tactloc\[ros2\]'`$",
    ):
        read_recording(path, map_file)


def test_json_channels_by_field_path_with_their_own_times(tmp_path: Path) -> None:
    """JSON: nested field paths; times from header.stamp, a format-1 timestamp, or the log time."""
    msgs = []
    for k in range(30):
        t = 1_000_000_000 + k * 10_000_000
        sec, nsec = divmod(t + 5, 10**9)
        msgs.append(
            (
                "/enc",
                t + 777,
                json.dumps(
                    {
                        "header": {"stamp": {"sec": sec, "nanosec": nsec}},
                        "joint": {"angle": 0.1 * k},
                    }
                ).encode(),
            )
        )
        msgs.append(
            (
                "/tip",
                t + 999,
                json.dumps(
                    {
                        "timestamp": {"sec": sec, "nsec": nsec},
                        "contact": {"x": math.cos(-0.01 * k), "y": math.sin(-0.01 * k)},
                        "touch": True,
                    }
                ).encode(),
            )
        )
        msgs.append(("/raw", t, json.dumps({"u": -0.01 * k}).encode()))
    _raw_file(
        tmp_path / "j.mcap",
        [
            ("/enc", "json", "", "", b""),
            ("/tip", "json", "", "", b""),
            ("/raw", "json", "", "", b""),
        ],
        msgs,
    )
    m = _one_finger_map(
        {"topic": "/enc", "field": "joint.angle", "sign": -1, "offset": 1.0},
        {"topic": "/tip", "field": "contact", "in_contact": "touch"},
    )
    log = read_mapped_log(tmp_path / "j.mcap", m)
    f = log.fingers[0]
    expect_t = 1_000_000_005 + 10_000_000 * np.arange(30)
    np.testing.assert_array_equal(f.angle.t_ns, expect_t)
    np.testing.assert_array_equal(f.u.t_ns, expect_t)
    np.testing.assert_allclose(f.angle.value, 1.0 - 0.1 * np.arange(30), atol=1e-12)
    np.testing.assert_allclose(f.u.value, -0.01 * np.arange(30), atol=1e-12)
    m2 = _one_finger_map({"topic": "/enc", "field": "joint.angle"}, {"topic": "/raw", "field": "u"})
    raw = read_mapped_log(tmp_path / "j.mcap", m2).fingers[0].u
    np.testing.assert_array_equal(raw.t_ns, 1_000_000_000 + 10_000_000 * np.arange(30))  # log time


def test_an_unset_header_stamp_falls_back_to_the_log_time(tmp_path: Path) -> None:
    msgs = []
    for k in range(20):
        t = 5_000_000_000 + k * 10_000_000
        msgs += [
            (
                "/joint_states",
                "sensor_msgs/msg/JointState",
                t,
                {
                    "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                    "name": ["j"],
                    "position": [0.1 * k],
                    "velocity": [],
                    "effort": [],
                },
            ),
            _floats("/c", t, -0.01 * k),
        ]
    _write(tmp_path / "z.mcap", msgs)
    m = _one_finger_map(
        {"topic": "/joint_states", "field": "position", "name": "j"},
        {"topic": "/c", "field": "data"},
    )
    log = read_mapped_log(tmp_path / "z.mcap", m)
    np.testing.assert_array_equal(
        log.fingers[0].angle.t_ns, 5_000_000_000 + 10_000_000 * np.arange(20)
    )


def test_in_contact_false_drops_samples(tmp_path: Path) -> None:
    msgs = []
    for k in range(40):
        t = k * 10_000_000
        msgs.append(("/enc", t, json.dumps({"a": 0.1 * k}).encode()))
        msgs.append(("/tip", t, json.dumps({"u": -0.01 * k, "ok": not (10 <= k < 15)}).encode()))
    _raw_file(
        tmp_path / "c.mcap", [("/enc", "json", "", "", b""), ("/tip", "json", "", "", b"")], msgs
    )
    m = _one_finger_map(
        {"topic": "/enc", "field": "a"}, {"topic": "/tip", "field": "u", "in_contact": "ok"}
    )
    log = read_mapped_log(tmp_path / "c.mcap", m)
    assert len(log.fingers[0].u) == 35
    assert log.fingers[0].lost == ((90_000_000, 150_000_000),)


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ([], r"m.yaml: a topic map must be a YAML mapping with a `fingers` list"),
        ({"fingers": []}, r"m.yaml: field `fingers` = \[\]: must be a list of 1 or 2 fingers"),
        ({"fingers": [{}]}, r"m.yaml: missing field `fingers\[0\].radius`"),
        (
            {"fingers": [{"radius": -1, "angle": {}, "contact": {}}]},
            r"field `fingers\[0\].radius` = -1: must be > 0",
        ),
        (
            {"fingers": [{"radius": 0.01, "angle": {"field": "x"}, "contact": {}}]},
            r"m.yaml: missing field `fingers\[0\].angle.topic`",
        ),
        (
            {"fingers": [{"radius": 0.01, "angle": {"topic": "/a", "field": 3}, "contact": {}}]},
            r"field `fingers\[0\].angle.field` = 3: must be a dotted path \(a string\)",
        ),
        (
            {
                "fingers": [
                    {
                        "radius": 0.01,
                        "angle": {"topic": "/a", "field": "x", "sign": 2},
                        "contact": {"topic": "/b", "field": "y"},
                    }
                ]
            },
            r"field `fingers\[0\].angle.sign` = 2: must be 1 or -1",
        ),
        (
            {
                "fingers": [
                    {
                        "radius": 0.01,
                        "angle": {"topic": "/a", "field": "x", "in_contact": "t"},
                        "contact": {"topic": "/b", "field": "y"},
                    }
                ]
            },
            r"unknown field `fingers\[0\].angle.in_contact`; allowed here: field, name, offset, sign, topic",
        ),
        (
            {
                "fingers": [
                    {
                        "radius": 0.01,
                        "angle": {"topic": "", "field": "x"},
                        "contact": {"topic": "/b", "field": "y"},
                    }
                ]
            },
            r"field `fingers\[0\].angle.topic` = '': must be a non-empty string",
        ),
        ({"format": 2, "fingers": []}, r"field `format` = 2: must be 1 \(the only version\)"),
        (
            {"fingers": [], "topic": 1},
            r"unknown field `topic`; allowed here: angles_calibrated, calibration, fingers, format, noise, object_free, shape",
        ),
        (
            {
                "object_free": "yes",
                "fingers": [
                    {
                        "radius": 0.01,
                        "angle": {"topic": "/a", "field": "x"},
                        "contact": {"topic": "/b", "field": "y"},
                    }
                ],
            },
            r"field `object_free` = 'yes': must be true or false",
        ),
        (
            {
                "noise": {"u": -1},
                "fingers": [
                    {
                        "radius": 0.01,
                        "angle": {"topic": "/a", "field": "x"},
                        "contact": {"topic": "/b", "field": "y"},
                    }
                ],
            },
            r"field `noise.u` = -1: must be >= 0",
        ),
    ],
)
def test_bad_maps_are_refused(doc: object, message: str) -> None:
    with pytest.raises(TopicMapError, match=message):
        parse_topic_map(doc, "m.yaml")


def test_map_files_errors(tmp_path: Path) -> None:
    with pytest.raises(TopicMapError, match=r"nope.yaml: no such topic map file"):
        load_topic_map(tmp_path / "nope.yaml")
    (tmp_path / "bad.yaml").write_text("fingers: [\n")
    with pytest.raises(TopicMapError, match=r"bad.yaml: invalid YAML at line"):
        load_topic_map(tmp_path / "bad.yaml")
    (tmp_path / "bomb.yaml").write_text("a: &x [1]\nfingers: *x\n")
    with pytest.raises(TopicMapError, match=r"YAML aliases \(\*name\) are not accepted"):
        load_topic_map(tmp_path / "bomb.yaml")


def test_one_finger_map_defaults_to_a_stationary_object() -> None:
    m = _one_finger_map({"topic": "/a", "field": "x"}, {"topic": "/b", "field": "y"})
    assert m.object_free is False
    two_fingers = parse_topic_map(
        {
            "fingers": [
                {
                    "radius": 0.01,
                    "angle": {"topic": "/a", "field": "x"},
                    "contact": {"topic": "/b", "field": "y"},
                }
            ]
            * 2
        }
    )
    assert two_fingers.object_free is True


def test_a_bag_without_a_file_list_is_read_in_the_recorders_split_order(tmp_path: Path) -> None:
    """``trial_10.mcap`` comes after ``trial_9.mcap`` (not after ``trial_1.mcap``)."""
    from tactloc.io.ros2 import part_order

    folder = tmp_path / "bag"
    folder.mkdir()
    for k in (0, 1, 2, 9, 10, 11):
        (folder / f"trial_{k}.mcap").write_bytes(b"")
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert [p.name for p in bag_files(folder)] == [
        "trial_0.mcap", "trial_1.mcap", "trial_2.mcap", "trial_9.mcap", "trial_10.mcap",
        "trial_11.mcap",
    ]  # fmt: skip
    assert part_order(folder / "extra.mcap") < part_order(folder / "trial_0.mcap")
