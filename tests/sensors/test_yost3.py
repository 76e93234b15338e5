"""Yost 3-Space Gen-3 codec: known byte tables, settings lines, resync, rejection, fuzzing."""

from __future__ import annotations

import itertools
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imumocap.sensors.protocols import yost2 as y2
from imumocap.sensors.protocols import yost3 as y3

H = bytes.fromhex
HALF = 0.5**0.5

# Gen-3 reference (protocol notes, section 1b): identity quaternion, little-endian x, y, z, w.
IDENTITY_LE = "00 00 00 00 00 00 00 00 00 00 00 00 00 00 80 3F"
# 90 degrees about z: (x, y, z, w) = (0, 0, 0.70710677, 0.70710677), float32 0x3F3504F3 each.
Z90_LE = "00 00 00 00 00 00 00 00 F3 04 35 3F F3 04 35 3F"
# Header 0x2C = echo (bit 2), checksum (bit 3), length (bit 5), in bit order:
# echo 0x00 (command 0), checksum 0xBF = (0x80 + 0x3F) % 256, length 0x0010 little-endian.
F9_REPLY_2C = "00 BF 10 00 " + IDENTITY_LE
# A streamed packet with header 0x2E (timestamp too): timestamp 200000 us = 0x00030D40 LE,
# echo 84 (0x54, one streaming batch), checksum 2 * (0xF3 + 0x04 + 0x35 + 0x3F) % 256 = 0xD6,
# length 16.
STREAM_2E = "40 0D 03 00 54 D6 10 00 " + Z90_LE


COMMANDS = [
    (lambda: y3.command(0), "F7 00 00"),
    (lambda: y3.command(6), "F7 06 06"),
    (lambda: y3.command(85), "F7 55 55"),
    (lambda: y3.command(86), "F7 56 56"),
    (lambda: y3.command(96), "F7 60 60"),
    (lambda: y3.command(84), "F7 54 54"),
    (lambda: y3.command(0, header=True), "F9 00 00"),
    (lambda: y3.command(85, header=True), "F9 55 55"),
    # checksum = (command + sum(data)) % 256, data little-endian
    (lambda: y3.command(0x10, struct.pack("<H", 0x0201)), "F7 10 01 02 13"),
    (lambda: y3.command(0xFF, b"\x02"), "F7 FF 02 01"),
]


@pytest.mark.parametrize(("build", "expected"), COMMANDS)
def test_command_bytes(build, expected):
    assert build() == H(expected)


def test_command_range():
    with pytest.raises(ValueError, match="out of range"):
        y3.command(256)


def test_settings_lines():
    assert y3.write_settings({"header": 44}) == b"!header=44\n"
    line = y3.write_settings(
        {"header": y3.HEADER_STREAM, "stream_slots": y3.stream_slots_value([6]), "stream_hz": 200.0}
    )
    assert line == b"!header=46;stream_slots=6,255;stream_hz=200\n"
    assert y3.write_settings({"stream_hz": 12.5, "led": True}) == b"!stream_hz=12.5;led=1\n"
    assert y3.read_settings(["serial_number", "version_firmware"]) == (
        b"?serial_number;version_firmware\n"
    )
    assert y3.stream_slots_value(range(16)) == tuple(range(16))  # all 16 used: no terminator


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: y3.write_settings({}), "no settings"),
        (lambda: y3.write_settings({"a;b": 1}), "bad settings key"),
        (lambda: y3.write_settings({"a": "x;y"}), "bad setting value"),
        (lambda: y3.write_settings({"a": math.nan}), "finite"),
        (lambda: y3.read_settings(["a b"]), "bad settings key"),
        (lambda: y3.stream_slots_value([]), "1-16"),
        (lambda: y3.stream_slots_value([255]), "0-254"),
    ],
)
def test_settings_argument_checks(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        (b"0,3\n", (0, 3)),
        (b"0,1\r\n", (0, 1)),
        (b"2,1", (2, 1)),
        (b"header=46", None),
        (b"0,1,2", None),
        (b"x,1", None),
        (b"-1,1", None),
        (b"\xff\x00", None),
    ],
)
def test_parse_write_reply(line, expected):
    assert y3.parse_write_reply(line) == expected


KEYS = ["serial_number", "version_firmware", "version_hardware"]


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        (
            b"serial_number=42;version_firmware=1.2;version_hardware=USB\r\n",
            {"serial_number": "42", "version_firmware": "1.2", "version_hardware": "USB"},
        ),
        # Unknown key in place: matched by position.
        (
            b"serial_number=42;<KEY_ERROR>;version_hardware=USB\n",
            {"serial_number": "42", "version_firmware": None, "version_hardware": "USB"},
        ),
        # One <KEY_ERROR> for the whole query: every key unknown.
        (b"<KEY_ERROR>\n", {k: None for k in KEYS}),
        # Entries in another order are matched by name; a missing one is unknown.
        (
            b"version_firmware=9;serial_number=1",
            {"serial_number": "1", "version_firmware": "9", "version_hardware": None},
        ),
        (b"other_key=1", None),  # not a reply to this query
        (b"\xf7\x00", None),  # binary bytes
        (b"", None),
    ],
)
def test_parse_read_reply(line, expected):
    assert y3.parse_read_reply(line, KEYS) == expected


def test_header_layout_0x2c_matches_reference_reply():
    layout = y3.HeaderLayout(y3.HEADER_REQUIRED)
    assert y3.HEADER_REQUIRED == 0x2C and layout.size == 4
    assert layout.names == ("echo", "checksum", "length")
    hdr = layout.unpack(H(F9_REPLY_2C))
    assert hdr == y3.ResponseHeader(echo=0x00, checksum=0xBF, length=16)
    assert hdr.checksum == sum(H(IDENTITY_LE)) % 256
    assert y3.reply_packet(layout, 0, H(IDENTITY_LE)) == H(F9_REPLY_2C)


def test_full_header_layout_is_little_endian():
    full = y3.HeaderLayout(0x3F)
    assert full.names == ("status", "timestamp_us", "echo", "checksum", "serial", "length")
    assert full.size == 1 + 4 + 1 + 1 + 4 + 2
    h = y3.ResponseHeader(-1, 0x01020304, 0x54, 9, 0xA1B2C3D4, 0x0102)
    raw = full.pack(h)
    assert raw == H("FF 04 03 02 01 54 09 D4 C3 B2 A1 02 01")
    assert full.unpack(raw) == h
    with pytest.raises(ValueError, match="unknown Gen-3 header bits"):
        y3.HeaderLayout(0x40)


def test_quaternions_little_endian_x_first():
    assert y3.quat_from_bytes(H(IDENTITY_LE)) == (1.0, 0.0, 0.0, 0.0)
    q = y3.quat_from_bytes(H(Z90_LE))
    assert q == pytest.approx((HALF, 0.0, 0.0, HALF), abs=1e-7)
    assert math.isclose(math.fsum(c * c for c in q), 1.0, rel_tol=1e-15)
    assert y3.quat_to_wire((1, 0, 0, 0)) == H(IDENTITY_LE)
    assert y3.quat_to_wire((HALF, 0, 0, HALF)) == H(Z90_LE)
    # Gen-2 (big-endian) identity bytes read as Gen 3 are a near-zero quaternion: rejected.
    assert y3.quat_from_bytes(y2.quat_to_wire((1, 0, 0, 0))) is None


def test_stream_reference_packet():
    layout = y3.HeaderLayout(y3.HEADER_STREAM)
    assert y3.stream_packet(layout, H(Z90_LE), timestamp_us=200_000) == H(STREAM_2E)
    p = y3.StreamParser()
    (r,) = p.feed(H(STREAM_2E))
    assert (r.logical_id, r.device_t_us) == (0, 200_000)
    assert r.q_ref_sensor == pytest.approx((HALF, 0, 0, HALF), abs=1e-7)
    assert (p.frames, p.garbage_bytes, p.checksum_errors, p.invalid) == (1, 0, 0, 0)


def test_stream_with_minimal_header_and_sensor_id():
    layout = y3.HeaderLayout(0x2C)
    pkt = y3.stream_packet(layout, H(IDENTITY_LE))
    assert pkt == H("54 BF 10 00 " + IDENTITY_LE)
    (r,) = y3.StreamParser(0x2C, sensor_id=4).feed(pkt)
    assert (r.logical_id, r.device_t_us, r.q_ref_sensor) == (4, None, (1.0, 0.0, 0.0, 0.0))


def test_stream_truncated_frame_waits_for_the_rest():
    p = y3.StreamParser()
    pkt = H(STREAM_2E)
    for cut in (1, 5, 8, len(pkt) - 1):
        p.reset()
        assert p.feed(pkt[:cut]) == []
        assert len(p.feed(pkt[cut:])) == 1
    assert p.garbage_bytes == 0


def test_stream_resyncs_after_garbage():
    p = y3.StreamParser()
    pkt = H(STREAM_2E)
    # Garbage that looks like the start of a frame: echo 0x54 and length 16 but a wrong checksum.
    garbage = H("54 00 10 00 54 54 10 00 FF 00 F7 56 56")
    chunks = [garbage + pkt + garbage[:6], garbage[6:] + pkt + pkt]
    recs = []
    for c in chunks:
        recs += p.feed(c)
    assert [r.device_t_us for r in recs] == [200_000] * 3
    assert p.garbage_bytes == 2 * len(garbage)


def test_stream_bad_checksum_is_counted_and_skipped():
    good = H(STREAM_2E)
    bad = bytearray(good)
    bad[-1] ^= 0x01
    p = y3.StreamParser()
    recs = p.feed(bytes(bad) + good)
    assert len(recs) == 1
    assert p.checksum_errors >= 1
    assert y3.Reject(0, "checksum") in p.rejects


def test_stream_ignores_command_replies_and_failed_status():
    p = y3.StreamParser(0x2C)
    assert p.feed(H(F9_REPLY_2C)) == []  # echo 0 is a command reply, not a batch
    status_layout = y3.HeaderLayout(0x2D)
    failed = y3.reply_packet(status_layout, y3.STREAM_ECHO, H(IDENTITY_LE), status=1)
    p = y3.StreamParser(0x2D)
    assert p.feed(failed) == []
    assert len(p.feed(y3.stream_packet(status_layout, H(IDENTITY_LE)))) == 1


@pytest.mark.parametrize(
    ("xyzw", "name"),
    [
        ((math.nan, 0.0, 0.0, 1.0), "nan"),
        ((0.0, 0.0, 0.0, 0.0), "zero"),
        ((0.0, math.inf, 0.0, 1.0), "inf"),
        ((0.0, 0.0, 0.0, 2.0), "far"),
        ((0.0, 0.0, 0.0, 0.5), "short"),
    ],
)
def test_stream_bad_quaternions_are_counted_never_emitted(xyzw, name):
    layout = y3.HeaderLayout(y3.HEADER_STREAM)
    bad = y3.stream_packet(layout, struct.pack("<4f", *xyzw), timestamp_us=1)
    p = y3.StreamParser()
    recs = p.feed(bad + H(STREAM_2E))
    assert [r.device_t_us for r in recs] == [200_000], name
    assert p.invalid == 1
    assert p.rejects == [y3.Reject(0, "invalid")]


def test_stream_parser_argument_checks():
    with pytest.raises(ValueError, match="0x2C"):
        y3.StreamParser(0x26)  # no checksum
    with pytest.raises(ValueError, match="0x2C"):
        y3.StreamParser(0x0E)  # no length
    with pytest.raises(ValueError, match="quaternion"):
        y3.StreamParser(slots=())
    with pytest.raises(ValueError, match="decode"):
        y3.StreamParser(slots=(6, 41))


def test_two_slots_tared_first():
    layout = y3.HeaderLayout(0x2C)
    payload = H(Z90_LE) + H(IDENTITY_LE)
    (r,) = y3.StreamParser(0x2C, slots=(0, 6)).feed(y3.stream_packet(layout, payload))
    assert r.q_ref_sensor == pytest.approx((HALF, 0, 0, HALF), abs=1e-7)


# ---------------------------------------------------------------------------------------------
# Fuzzing: no exception escapes, every emitted quaternion is a finite unit quaternion.


def check_records(recs):
    for r in recs:
        assert all(math.isfinite(c) for c in r.q_ref_sensor)
        assert abs(math.fsum(c * c for c in r.q_ref_sensor) - 1.0) < 1e-9


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.binary(max_size=64), max_size=8), st.sampled_from([0x2C, 0x2E, 0x2F, 0x3F]))
def test_fuzz_random_bytes(chunks, bits):
    p = y3.StreamParser(bits)
    for c in chunks:
        check_records(p.feed(c))


def _frames(bits, quats):
    layout = y3.HeaderLayout(bits)
    return b"".join(
        y3.stream_packet(layout, struct.pack("<4f", *q), timestamp_us=i)
        for i, q in enumerate(quats)
    )


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(*[st.floats(width=32)] * 4), min_size=1, max_size=6),
    st.lists(st.tuples(st.integers(0, 300), st.integers(0, 255)), max_size=6),
    st.lists(st.integers(0, 300), max_size=3),
    st.sampled_from([0x2C, 0x2E, 0x3F]),
)
def test_fuzz_mutated_frames(quats, flips, cuts, bits):
    data = bytearray(_frames(bits, quats))
    for pos, val in flips:
        data[pos % len(data)] = val
    p = y3.StreamParser(bits)
    bounds = sorted({0, len(data), *(c % (len(data) + 1) for c in cuts)})
    recs = []
    for a, b in itertools.pairwise(bounds):
        recs += p.feed(bytes(data[a:b]))
    check_records(recs)
    if not flips:
        # Unmutated: every valid quaternion comes out, every invalid one is counted.
        n_ok = sum(y3.quat_from_wire(*q) is not None for q in quats)
        assert len(recs) == n_ok
        assert p.invalid == len(quats) - n_ok
        assert p.garbage_bytes == 0
