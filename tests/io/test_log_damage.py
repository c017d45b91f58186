"""Damaged and irregular logs: corrupt chunks, CRC mismatches, repeated timestamps, lost contact."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from tactloc.errors import LogError
from tactloc.io.assemble import lost_contact
from tactloc.io.log_file import read_log, write_log
from tactloc.localize.readings import contact_spans, readings_at
from tests.conftest import SAMPLE_LOGS
from tests.logs_helpers import stamp, write_raw

SAMPLE = SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"
META1 = {"format": "1", "fingers": "1", "finger0_radius": "0.006", "object_free": "false"}


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every chunk record, found by walking the records."""
    out = []
    pos = 8  # magic
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if opcode == 0x06:
            out.append((pos, 9 + length))
        if opcode == 0x02:  # footer
            break
        pos += 9 + length
    return out


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_a_corrupt_chunk_is_skipped_and_reported(tmp_path: Path, compression: str) -> None:
    log = read_log(SAMPLE)
    full = tmp_path / "full.mcap"
    write_log(log, full, compression=compression)
    data = bytearray(full.read_bytes())
    chunks = _chunks(bytes(data))
    assert len(chunks) >= 3
    off, length = chunks[1]
    data[off + length - 20] ^= 0xFF  # inside the chunk's records
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    got = read_log(bad)
    assert any(
        "bad.mcap: " in n
        and ("CRC mismatch in the chunk" in n or "is corrupt" in n)
        and "its messages were skipped" in n
        for n in got.notes
    ), got.notes
    # the other chunks were read: most samples survive, all of them genuine
    n_all, n_got = len(log.fingers[0].u), len(got.fingers[0].u)
    assert 0.5 * n_all < n_got < n_all
    assert np.isin(got.fingers[0].u.t_ns, log.fingers[0].u.t_ns).all()


def test_an_uncompressed_chunk_with_a_flipped_bit_fails_its_crc(tmp_path: Path) -> None:
    full = tmp_path / "full.mcap"
    write_log(read_log(SAMPLE), full, compression="none")
    data = bytearray(full.read_bytes())
    off, length = _chunks(bytes(data))[0]
    data[off + length - 5] ^= 0x01
    (tmp_path / "flip.mcap").write_bytes(bytes(data))
    got = read_log(tmp_path / "flip.mcap")
    assert any(
        n.startswith(f"{tmp_path / 'flip.mcap'}: CRC mismatch in the chunk") for n in got.notes
    )


def test_data_section_crc_mismatch_is_reported(tmp_path: Path) -> None:
    """An unchunked file has no chunk CRCs: the data-section CRC catches an altered value."""
    full = tmp_path / "flat.mcap"
    write_log(read_log(SAMPLE), full, chunked=False)
    data = bytearray(full.read_bytes())
    at = data.index(b'"u": ') + 8  # a digit of the first u value
    data[at] = ord("1") if data[at] != ord("1") else ord("2")
    (tmp_path / "altered.mcap").write_bytes(bytes(data))
    got = read_log(tmp_path / "altered.mcap")
    assert any("CRC mismatch: the data section fails its check" in n for n in got.notes), got.notes


@pytest.mark.parametrize(
    ("compression", "chunked"), [("zstd", True), ("lz4", True), ("none", True), ("none", False)]
)
def test_every_compression_and_layout_reads_the_same(
    tmp_path: Path, compression: str, chunked: bool
) -> None:
    log = read_log(SAMPLE)
    out = tmp_path / "x.mcap"
    write_log(log, out, compression=compression, chunked=chunked)
    got = read_log(out)
    assert got.notes == ()
    np.testing.assert_array_equal(got.fingers[0].u.value, log.fingers[0].u.value)
    np.testing.assert_array_equal(got.fingers[0].angle.t_ns, log.fingers[0].angle.t_ns)


def _contact_log(tmp_path: Path, messages: list[tuple[str, int, dict[str, object]]]) -> Path:
    path = tmp_path / "hand.mcap"
    write_raw(path, META1, messages)
    return path


def _ramp(
    t0: int, t1: int, step: int, topic: str, field: str, rate: float
) -> list[tuple[str, int, dict[str, object]]]:
    return [(topic, t, {"timestamp": stamp(t), field: rate * t / 1e9}) for t in range(t0, t1, step)]


def test_repeated_timestamps_are_merged_into_their_mean(tmp_path: Path) -> None:
    msgs = _ramp(0, 1_000_000_000, 10_000_000, "/finger0/contact", "u", -1.0)
    msgs += _ramp(0, 1_000_000_000, 10_000_000, "/finger0/angle", "angle", 2.0)
    t = 500_000_000
    msgs += [
        ("/finger0/contact", t, {"timestamp": stamp(t), "u": -0.5 + 0.002}),
        ("/finger0/contact", t, {"timestamp": stamp(t), "u": -0.5 - 0.002}),
    ]
    log = read_log(_contact_log(tmp_path, msgs))
    u = log.fingers[0].u
    assert np.all(np.diff(u.t_ns) > 0)
    assert len(u) == 100
    k = int(np.flatnonzero(u.t_ns == t)[0])
    assert u.value[k] == pytest.approx(-0.5, abs=1e-12)  # mean of -0.5, -0.498, -0.502
    assert any(
        "/finger0/contact: 2 samples repeat a timestamp; each group of samples at one "
        "timestamp was replaced by its mean" in n
        for n in log.notes
    )


def test_lost_contact_flagged_and_silent_gaps_split_the_spans(tmp_path: Path) -> None:
    step = 10_000_000
    msgs = _ramp(0, 3_000_000_000, step, "/finger0/angle", "angle", 2.0)
    contact = _ramp(0, 3_000_000_000, step, "/finger0/contact", "u", -1.0)
    flagged = set(range(80, 90))  # 0.80-0.89 s flagged out of contact
    silent = set(range(200, 230))  # 2.00-2.29 s: no messages at all
    for k, m in enumerate(contact):
        if k in silent:
            continue
        if k in flagged:
            m = (m[0], m[1], {**m[2], "in_contact": False})
        msgs.append(m)
    log = read_log(_contact_log(tmp_path, msgs))
    lost = log.fingers[0].lost
    assert lost == ((79 * step, 90 * step), (199 * step, 230 * step))
    spans = contact_spans(log)
    assert spans == [(0, 79 * step), (90 * step, 199 * step), (230 * step, 299 * step)]
    rd = readings_at(log)
    # the middle span rolls farthest (1.09 s at 1 rad/s)
    assert rd.t[0] == pytest.approx(0.90)
    assert rd.t[-1] == pytest.approx(1.99)
    assert len(rd.notes) == 1
    assert "contact was lost 2 times ([0.79, 0.9], [1.99, 2.3] s)" in rd.notes[0]
    assert "localized on [0.9, 1.99] s, the one with the most rolling of the 3 spans" in rd.notes[0]
    with pytest.raises(
        LogError,
        match=r"the instants from 0.5 to 1.5 s reach into the loss of "
        r"contact of finger 0 between 0.79 and 0.9 s; rolling relates readings only "
        r"within one in-contact span: \[0, 0.79\], \[0.9, 1.99\], \[2.3, 2.99\] s",
    ):
        readings_at(log, [0.5, 1.5])
    readings_at(log, [2.3, 2.5, 2.9])  # inside one span: fine


def test_a_jump_across_lost_contact_is_not_an_unwrap_error(tmp_path: Path) -> None:
    step = 10_000_000
    msgs = _ramp(0, 2_000_000_000, step, "/finger0/angle", "angle", 2.0)
    for k, t in enumerate(range(0, 2_000_000_000, step)):
        if 90 <= k < 110:
            continue  # silent: contact lost
        u = -t / 1e9 + (2.5 if k >= 110 else 0.0)  # touched down elsewhere on the fingertip
        msgs.append(("/finger0/contact", t, {"timestamp": stamp(t), "u": u}))
    log = read_log(_contact_log(tmp_path, msgs))
    assert len(log.fingers[0].lost) == 1


def test_lost_contact_intervals_from_flags_and_silence() -> None:
    t = np.arange(0, 100, 1, dtype=np.int64) * 10
    assert lost_contact(t, None) == ()
    assert lost_contact(t, np.array([505, 507])) == ((500, 510),)
    assert lost_contact(t, np.array([-5, 2000])) == ()  # before the first, after the last
    t2 = np.r_[t[:50], t[50:] + 500]
    assert lost_contact(t2, None) == ((490, 1000),)
