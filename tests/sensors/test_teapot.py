"""MPU6050 DMP teapot packets: known bytes, resync on '$', counter, rejection, fuzzing."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imumocap.sensors.protocols import teapot as tp

H = bytes.fromhex
HALF = 0.5**0.5

# Reference (protocol notes, section 2.1): identity, counter 7. w = 0x4000 = 16384 = 1.0 in Q14.
IDENTITY_7 = "24 02 40 00 00 00 00 00 00 00 00 07 0D 0A"
# 90 degrees about z: w = z = round(0.70710678 * 16384) = 11585 = 0x2D41; sensor id 0, count 42.
Z90_42 = "24 02 2D 41 00 00 00 00 2D 41 00 2A 0D 0A"
# w = -0.5 (0xE000, int16 -8192), x = 0.5 (0x2000), y = -0.5, z = 0.5; sensor id 3, count 255.
NEG_3_255 = "24 02 E0 00 20 00 E0 00 20 00 03 FF 0D 0A"


def processing_decode(p: bytes) -> tuple[float, ...]:
    """The sketch's Processing decoder, restated: unsigned / 16384, then >= 2 wraps to -4 + q."""
    out = []
    for i in (2, 4, 6, 8):
        q = ((p[i] << 8) | p[i + 1]) / 16384.0
        out.append(-4 + q if q >= 2 else q)
    return tuple(out)


@pytest.mark.parametrize(
    ("hexbytes", "q", "sid", "counter"),
    [
        (IDENTITY_7, (1.0, 0.0, 0.0, 0.0), 0, 7),
        (Z90_42, (HALF, 0.0, 0.0, HALF), 0, 42),
        (NEG_3_255, (-0.5, 0.5, -0.5, 0.5), 3, 255),
    ],
)
def test_known_packets(hexbytes, q, sid, counter):
    raw = H(hexbytes)
    assert len(raw) == tp.PACKET_SIZE
    assert tp.packet(q, counter, sensor_id=sid) == raw
    (r,) = tp.TeapotParser().feed(raw)
    assert (r.sensor_id, r.counter, r.device_t_us) == (sid, counter, None)
    assert r.q_ref_sensor == pytest.approx(q, abs=1e-4)
    assert math.isclose(math.fsum(c * c for c in r.q_ref_sensor), 1.0, rel_tol=1e-12)
    # Same numbers as the Processing decoder (before our normalisation).
    n = math.sqrt(math.fsum(c * c for c in processing_decode(raw)))
    assert tuple(c / n for c in processing_decode(raw)) == pytest.approx(r.q_ref_sensor, abs=1e-12)


def test_packet_clips_and_checks():
    raw = tp.packet((2.5, 0, 0, 0), 300)
    assert raw[2:4] == H("7F FF") and raw[11] == 300 % 256
    with pytest.raises(ValueError, match="0-255"):
        tp.packet((1, 0, 0, 0), 0, sensor_id=256)
    with pytest.raises(ValueError, match="four"):
        tp.packet((1, 0, 0), 0)


def test_truncated_packet_waits_for_the_rest():
    p = tp.TeapotParser()
    raw = H(IDENTITY_7)
    for cut in range(1, tp.PACKET_SIZE):
        p.reset()
        assert p.feed(raw[:cut]) == []
        assert len(p.feed(raw[cut:])) == 1
    assert p.garbage_bytes == 0


def test_resync_after_garbage_with_false_dollars():
    p = tp.TeapotParser()
    raw = H(IDENTITY_7)
    garbage = b"ypr\t1.0\t2.0\r\n$$\x02" + b"$" + bytes(13) + b"\xff"
    recs = p.feed(garbage + raw + garbage[:5])
    recs += p.feed(garbage[5:] + raw + raw)
    assert [r.counter for r in recs] == [7, 7, 7]
    assert p.garbage_bytes == 2 * len(garbage)


@pytest.mark.parametrize(
    ("index", "value"),
    [(1, 0x03), (12, 0x0A), (13, 0x0D), (13, 0x00)],
)
def test_broken_fixed_bytes_are_garbage(index, value):
    bad = bytearray(H(IDENTITY_7))
    bad[index] = value
    p = tp.TeapotParser()
    recs = p.feed(bytes(bad) + H(Z90_42))
    assert [r.counter for r in recs] == [42]
    assert p.garbage_bytes == tp.PACKET_SIZE
    assert p.invalid == 0


@pytest.mark.parametrize(
    "q",
    [(0, 0, 0, 0), (1.9, 0, 0, 0), (0.5, 0, 0, 0), (1.5, 1.5, 0, 0)],
)
def test_zero_and_far_quaternions_are_counted_never_emitted(q):
    p = tp.TeapotParser()
    recs = p.feed(tp.packet(q, 1, sensor_id=2) + H(IDENTITY_7))
    assert [r.counter for r in recs] == [7]
    assert p.invalid == 1
    assert p.rejects == [tp.Reject(2, "invalid")]


def test_quat_from_q14():
    assert tp.quat_from_q14(16384, 0, 0, 0) == (1.0, 0.0, 0.0, 0.0)
    assert tp.quat_from_q14(0, 0, 0, 0) is None
    assert tp.quat_from_q14(-16384, 0, 0, 0) == (-1.0, 0.0, 0.0, 0.0)  # q and -q both fine


# ---------------------------------------------------------------------------------------------
# Fuzzing


def check_records(recs):
    for r in recs:
        assert all(math.isfinite(c) for c in r.q_ref_sensor)
        assert abs(math.fsum(c * c for c in r.q_ref_sensor) - 1.0) < 1e-9
        assert 0 <= r.sensor_id <= 255 and 0 <= r.counter <= 255


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.binary(max_size=64), max_size=8))
def test_fuzz_random_bytes(chunks):
    p = tp.TeapotParser()
    fed = 0
    out = 0
    for c in chunks:
        recs = p.feed(c)
        check_records(recs)
        fed += len(c)
        out += len(recs)
    # Every byte is accounted for: in a packet, skipped, or still buffered (< one packet).
    assert (out + p.invalid) * tp.PACKET_SIZE + p.garbage_bytes + len(p._buf) == fed
    assert len(p._buf) < tp.PACKET_SIZE


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(*[st.integers(-32768, 32767)] * 4), min_size=1, max_size=8),
    st.lists(st.tuples(st.integers(0, 200), st.integers(0, 255)), max_size=6),
    st.lists(st.integers(0, 200), max_size=3),
)
def test_fuzz_mutated_packets(ints, flips, cuts):
    data = bytearray(
        b"".join(tp.packet([c / tp.SCALE for c in q], i, i % 4) for i, q in enumerate(ints))
    )
    for pos, val in flips:
        data[pos % len(data)] = val
    p = tp.TeapotParser()
    bounds = sorted({0, len(data), *(c % (len(data) + 1) for c in cuts)})
    recs = []
    for a, b in itertools.pairwise(bounds):
        recs += p.feed(bytes(data[a:b]))
    check_records(recs)
    if not flips:
        n_ok = sum(tp.quat_from_q14(*q) is not None for q in ints)
        assert len(recs) == n_ok and p.invalid == len(ints) - n_ok
        assert [r.counter for r in recs] == [
            i for i, q in enumerate(ints) if tp.quat_from_q14(*q) is not None
        ]
