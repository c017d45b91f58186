"""Format-1 logs: round trip, a log written with the plain mcap writer, damage, and every refusal."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from tactloc.errors import LogError
from tactloc.geometry.profile import Profile
from tactloc.io.log_file import SCHEMAS, read_log, write_log
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.conftest import SHAPES
from tests.logs_helpers import stamp, write_raw

META1 = {"format": "1", "fingers": "1", "finger0_radius": "0.006", "object_free": "false"}


@pytest.fixture(scope="module")
def sim_log():  # type: ignore[no-untyped-def]
    prof = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    sc = Scenario(
        fingers=(
            FingerMotion(0.006, 0.02, PiecewiseLinear.constant(1.0), 0.3),
            FingerMotion(0.005, 0.17, PiecewiseLinear.constant(-0.8), -1.0),
        ),
        duration=2.0,
        object_omega=PiecewiseLinear.constant(0.2),
        object_free=True,
        noise_u=0.003,
        noise_angle=0.001,
        jitter=0.0003,
        wrap_angles=True,
        seed=1,
    )
    return simulate(sc, prof).log


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("chunked", [True, False])
def test_round_trip_gives_back_the_same_series(
    tmp_path: Path, sim_log, compression: str, chunked: bool
) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "log.mcap"
    write_log(sim_log, path, compression=compression, chunked=chunked)
    back = read_log(path)
    assert back.setup == sim_log.setup
    assert back.notes == ()
    for a, b in zip(sim_log.fingers, back.fingers, strict=True):
        np.testing.assert_array_equal(a.u.t_ns, b.u.t_ns)
        np.testing.assert_array_equal(a.angle.t_ns, b.angle.t_ns)
        # the simulator wrapped the angles; the reader unwraps them
        np.testing.assert_allclose(np.angle(np.exp(1j * b.u.value)), a.u.value, atol=1e-12)
        np.testing.assert_allclose(np.angle(np.exp(1j * b.angle.value)), a.angle.value, atol=1e-12)
        assert np.max(np.abs(np.diff(b.angle.value))) < 0.5
        assert a.position is not None
        assert b.position is not None
        np.testing.assert_array_equal(a.position[0].value, b.position[0].value)
    assert back.ground_truth is not None
    assert sim_log.ground_truth is not None
    np.testing.assert_array_equal(back.ground_truth.contact_s[1], sim_log.ground_truth.contact_s[1])
    np.testing.assert_array_equal(back.ground_truth.pose, sim_log.ground_truth.pose)


def test_schemas_have_real_properties() -> None:
    for name, schema in SCHEMAS.items():
        assert schema["title"] == name
        assert "timestamp" in schema["properties"]
        assert len(schema["properties"]) >= 2


def test_reads_a_log_written_by_hand(tmp_path: Path) -> None:
    """Interleaved, jittered, unsynchronized streams, an encoder angle that wraps, extra topics."""
    rng = np.random.default_rng(3)
    msgs = []
    tc = np.sort(rng.uniform(0, 2e9, 150).astype(np.int64))
    ta = np.sort(rng.uniform(1e6, 2e9, 400).astype(np.int64))
    angle_true = 4.0 * ta / 1e9  # 8 rad in 2 s: wraps past pi several times
    for t in tc:
        msgs.append(
            ("/finger0/contact", int(t), {"timestamp": stamp(int(t)), "u": 0.1 - 0.5 * t / 1e9})
        )
    for t, a in zip(ta, angle_true, strict=True):
        wrapped = math.atan2(math.sin(a), math.cos(a))
        msgs.append(("/finger0/angle", int(t), {"timestamp": stamp(int(t)), "angle": wrapped}))
    msgs.append(("/camera/info", 5, {"anything": 1}))
    msgs.append(
        (
            "/finger0/contact",
            2_100_000_000,
            {"timestamp": stamp(2_100_000_000), "u": 5.0, "in_contact": False},
        )
    )
    order = rng.permutation(len(msgs))  # shuffled: the reader sorts by timestamp
    write_raw(tmp_path / "hand.mcap", META1, [msgs[i] for i in order])
    log = read_log(tmp_path / "hand.mcap")
    f = log.fingers[0]
    np.testing.assert_array_equal(f.u.t_ns, tc)
    np.testing.assert_allclose(f.u.value, 0.1 - 0.5 * tc / 1e9, atol=1e-15)
    np.testing.assert_allclose(f.angle.value, angle_true, atol=1e-12)
    assert log.setup.radii == (0.006,)
    assert log.ground_truth is None
    assert any("1 samples with in_contact = false were not used" in n for n in log.notes)
    assert ("/camera/info", 1, 5, 5) in log.topics


@pytest.mark.parametrize("chunked", [True, False])
def test_truncated_file_is_salvaged_with_a_note(tmp_path: Path, sim_log, chunked: bool) -> None:  # type: ignore[no-untyped-def]
    full = tmp_path / "full.mcap"
    write_log(sim_log, full, chunked=chunked)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    log = read_log(cut)
    assert len(log.notes) == 1
    assert re.search(
        r"cut.mcap: the file is damaged or truncated after \d+ records \(.+\); "
        r"using the messages before the damage",
        log.notes[0],
    )
    n_full = len(sim_log.fingers[0].u)
    assert 0.3 * n_full < len(log.fingers[0].u) < 0.75 * n_full
    # what was kept is exactly the head of the full series
    np.testing.assert_array_equal(
        log.fingers[0].u.t_ns, sim_log.fingers[0].u.t_ns[: len(log.fingers[0].u)]
    )


def _good(n: int = 20, finger: int = 0) -> list:  # type: ignore[type-arg]
    out = []
    for k in range(n):
        t = k * 10_000_000
        out.append((f"/finger{finger}/contact", t, {"timestamp": stamp(t), "u": 0.01 * k}))
        out.append((f"/finger{finger}/angle", t, {"timestamp": stamp(t), "angle": 0.02 * k}))
    return out


@pytest.mark.parametrize(
    ("meta", "msgs", "message"),
    [
        (None, _good(), r"no `tactloc` metadata record; format 1 needs one"),
        ({**META1, "format": "2"}, _good(), r"`format` = '2': must be '1'"),
        ({**META1, "fingers": "3"}, _good(), r"`fingers` = '3': must be '1' or '2'"),
        (
            {**META1, "finger0_radius": "big"},
            _good(),
            r"`finger0_radius` = 'big': must be a number",
        ),
        (
            {**META1, "finger0_radius": "-1"},
            _good(),
            r"`finger0_radius` = '-1': must be a finite radius > 0",
        ),
        (
            {**META1, "object_free": "yes"},
            _good(),
            r"`object_free` = 'yes': must be 'true' or 'false'",
        ),
        ({**META1, "noise_u": "nan"}, _good(), r"`noise_u` = 'nan': must be a finite number >= 0"),
        ({**META1, "fingers": "2"}, _good(), r"lacks `finger1_radius` \(fingers = 2\)"),
        (
            {**META1, "fingers": "2", "finger1_radius": "0.005"},
            _good(),
            r"required topic /finger1/contact is missing \(the log says fingers = 2\); topics in the "
            r"file: /finger0/angle, /finger0/contact",
        ),
        (
            META1,
            _good() + _good(finger=1),
            r"metadata says fingers = 1 but the file has /finger1/angle, /finger1/contact",
        ),
        (
            META1,
            [m for m in _good() if m[0].endswith("angle")],
            r"required topic /finger0/contact is missing .* topics in the file: /finger0/angle",
        ),
        (
            META1,
            [*_good(), ("/finger0/contact", 5, b"{not json")],
            r"/finger0/contact: a message is not valid JSON",
        ),
        (
            META1,
            [*_good(), ("/finger0/contact", 5, {"timestamp": stamp(5)})],
            r"/finger0/contact: a message at t = 5 ns lacks the field `u`",
        ),
        (
            META1,
            [*_good(), ("/finger0/angle", 5, {"timestamp": 5, "angle": 1.0})],
            r"/finger0/angle: a message has no valid `timestamp`",
        ),
        (
            META1,
            [*_good(), ("/finger0/angle", 5, {"timestamp": stamp(5), "angle": "x"})],
            r"`angle` = 'x' at t = 5 ns must be a number",
        ),
        (
            META1,
            [
                *_good(),
                ("/finger0/angle", 5, b'{"timestamp": {"sec": 0, "nsec": 5}, "angle": NaN}'),
            ],
            r"/finger0/angle: `angle` = nan at t = 5 ns is not finite",
        ),
        (
            META1,
            [*_good(), ("/finger0/contact", 5, {"timestamp": stamp(5), "u": 1, "in_contact": 1})],
            r"`in_contact` = 1 must be true or false",
        ),
        (
            META1,
            [
                ("/finger0/contact", k * 10**7, {"timestamp": stamp(k * 10**7), "u": 2.6 * k})
                for k in range(5)
            ]
            + [m for m in _good() if m[0].endswith("angle")],
            r"/finger0/contact: consecutive samples 0 and 1 differ by 2.600 rad \(more than 0.8 pi\): "
            r"the stream is too sparse to unwrap",
        ),
    ],
)
def test_bad_logs_are_refused(tmp_path: Path, meta: dict | None, msgs: list, message: str) -> None:  # type: ignore[type-arg]
    path = tmp_path / "bad.mcap"
    write_raw(path, meta, msgs)
    with pytest.raises(LogError, match=message):
        read_log(path)


def test_wrong_encoding_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "cdr.mcap"
    write_raw(path, META1, _good(), encoding="cdr")
    with pytest.raises(
        LogError, match=r"topic /finger0/contact has message encoding 'cdr'; format 1 needs 'json'"
    ):
        read_log(path)


def test_not_mcap_and_missing_files(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(LogError, match=r"junk.mcap: not an MCAP file"):
        read_log(junk)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match=r"empty.mcap: not an MCAP file"):
        read_log(empty)
    with pytest.raises(LogError, match=r"gone.mcap: no such log file"):
        read_log(tmp_path / "gone.mcap")
    with pytest.raises(LogError, match=r"is a directory, not a log file"):
        read_log(tmp_path)


_VALID_FORMS = [
    b'{"timestamp": {"sec": 1, "nsec": 5}, "u": 0.25}',
    b'{"timestamp":{"sec":1,"nsec":6},"u":-1e-3}',
    b'{ "u" : 3 , "timestamp" : { "nsec" : 7 , "sec" : 1 } }',  # key order, spacing, an int
    b'{"timestamp": {"sec": 1, "nsec": 8}, "u": 0.5, "in_contact": false, "extra": [1, {"a": 2}]}',
    b'{"timestamp": {"sec": 1, "nsec": 9},\n "u": 0.5, "in_contact": true}',  # a newline
    b'{"timestamp": {"sec": 0, "nsec": 1500000000}, "u": 1E+2}',  # nsec past a second
]
_INVALID_FORMS = [
    b'{"timestamp": {"sec": 1, "nsec": 5}, "u": NaN}',
    b'{"timestamp": {"sec": 1, "nsec": 5}, "u": 1e999}',
    b'{"timestamp": {"sec": 1, "nsec": 5}, "u": true}',
    b'{"timestamp": {"sec": 1, "nsec": 5}, "u": "1"}',
    b'{"timestamp": {"sec": 1.5, "nsec": 5}, "u": 1}',
    b'{"timestamp": {"sec": 1, "nsec": 5}}',
    b'{"timestamp": {"sec": 1, "nsec": 5}, "u": 1, "in_contact": 1}',
    b'{"timestamp": {"sec": 1, "nsec": -5}, "u": 1}',  # taken one by one (1 s less 5 ns)
    b'{"timestamp": {"sec": 99999999999999, "nsec": 5}, "u": 1}',  # past int64 nanoseconds
    b'{"timestamp": {"sec": 1, "nsec": 5}, "u": 1}, {"timestamp": {"sec": 1, "nsec": 6}, "u": 1}',
    b"",
    b"[1]",
]


def test_bulk_decoding_agrees_with_one_by_one() -> None:
    """What the bulk decoder takes it decodes as the one-by-one decoder does (any key order,
    spacing, extra fields); one message it does not take sends the batch one by one, which
    names a bad one."""
    from tactloc.io.log_file import _decode, _decode_bulk

    one = [_decode(p, "/finger0/contact", "contact", "x.mcap") for p in _VALID_FORMS]
    bulk = _decode_bulk(list(_VALID_FORMS), "contact")
    assert bulk is not None
    t_ns, vals, keep = bulk
    assert t_ns.tolist() == [t for t, _, _ in one]
    assert vals[:, 0].tolist() == pytest.approx([v[0] for _, v, _ in one], rel=1e-15)
    assert keep is not None
    assert keep.tolist() == [k for _, _, k in one]
    for bad in _INVALID_FORMS:
        assert _decode_bulk([_VALID_FORMS[0], bad], "contact") is None, bad
    for bad in _INVALID_FORMS[:7]:  # refused one by one too, and named
        with pytest.raises(LogError, match=r"x\.mcap: /finger0/contact: "):
            _decode(bad, "/finger0/contact", "contact", "x.mcap")
    angle = _decode_bulk([b'{"timestamp": {"sec": 2, "nsec": 0}, "angle": 1.5}'], "angle")
    assert angle is not None
    assert angle[2] is None
    assert angle[1].tolist() == [[1.5]]
    pose = _decode_bulk(
        [b'{"timestamp": {"sec": 0, "nsec": 3}, "x": 1, "y": 2, "theta": 3}'], "pose"
    )
    assert pose is not None
    assert pose[1].tolist() == [[1.0, 2.0, 3.0]]
