"""Simulated devices answer the 3-Space commands with the documented bytes and stream on time."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from imumocap.geometry import quat
from imumocap.sensors import simulators as sim
from imumocap.sensors import transports  # noqa: F401  (registers yostsim://)
from imumocap.sensors.protocols import line as lp
from imumocap.sensors.protocols import yost2 as y

H = bytes.fromhex


class FakeClock:
    def __init__(self, t_ns: int = 1_000_000_000) -> None:
        self.t_ns = t_ns

    def __call__(self) -> int:
        return self.t_ns


def still(n):
    def motion(t_s):
        return np.tile(quat.from_axis_angle([0, 0, 1], np.pi / 2), (n, 1))

    return motion


def test_wired_identification_and_raw_replies():
    dev = sim.YostDevice("wired", motion=still(1), clock_ns=FakeClock())
    assert dev.receive(H("F7 DF DF")) == b"25Apr2013A00"
    hw = dev.receive(H("F7 E6 E6"))
    assert len(hw) == 32 and y.hardware_type(hw) == "USB"
    assert dev.receive(H("F7 ED ED")) == struct.pack(">I", sim.SERIAL_WIRED)
    # Untared quaternion, x y z w big-endian: 90 degrees about z.
    assert dev.receive(H("F7 06 06")) == H("00 00 00 00 00 00 00 00 3F 35 04 F3 3F 35 04 F3")
    # Bad checksum: ignored; garbage before a command: skipped.
    assert dev.receive(H("F7 DF 00")) == b""
    assert dev.receive(H("00 11 F7 ED ED")) == struct.pack(">I", sim.SERIAL_WIRED)


def test_wired_headered_reply_and_tare():
    clock = FakeClock(123_456_000)
    dev = sim.YostDevice("wired", motion=still(1), clock_ns=clock)
    assert dev.receive(H("F7 DD 00 00 00 47 24")) == b""
    assert dev.receive(H("F7 DE DE")) == H("00 00 00 47")
    # F9 get tared quat before any tare: the untared orientation, with the 0x47 header.
    reply = dev.receive(H("F9 00 00"))
    assert reply[:7] == H("00 00 01 E2 40 00 10")
    assert dev.receive(H("F9 60 60")) == H("00 00 01 E2 40 60 00")
    reply = dev.receive(H("F9 00 00"))
    assert reply[7:] == H("00 00 00 00 00 00 00 00 00 00 00 00 3F 80 00 00")  # identity
    # An unknown command fails with the header's failure byte set.
    assert dev.receive(y.command(0x99, header=True))[0] == 1


def test_dongle_tables_channel_pan_and_wireless_replies():
    dev = sim.YostDevice("dongle", sensors=10, motion=still(10), clock_ns=FakeClock())
    assert y.hardware_type(dev.receive(H("F7 E6 E6"))) == "DNG"
    assert dev.receive(H("F7 D0 02 D2")) == struct.pack(">I", sim.SERIAL_SENSOR_BASE + 2)
    assert dev.receive(y.command(0xD0, bytes([12]))) == bytes(4)  # empty slot
    assert dev.receive(H("F7 D1 02 12 34 56 78 E7")) == b""
    assert dev.receive(H("F7 D0 02 D2")) == H("12 34 56 78")
    assert dev.receive(H("F7 C2 C2")) == bytes([13])
    assert dev.receive(H("F7 C3 0D D0")) == b""
    assert dev.receive(y.command(0xC3, bytes([27]))) == b""  # out of range: refused
    assert dev.receive(H("F7 C2 C2")) == bytes([13])
    assert dev.receive(H("F7 C1 00 01 C2")) == b"" and dev.receive(H("F7 C0 C0")) == H("00 01")
    assert dev.receive(H("F7 C5 C5")) == b""
    # lid 2 now names an unknown serial: F8 fails with (1, lid); lid 3 answers.
    assert dev.receive(H("F8 02 00 02")) == H("01 02")
    assert dev.receive(H("F8 03 00 03"))[:3] == H("00 03 10")
    assert dev.receive(H("F7 DB 00 00 00 57 32")) == b""
    reply = dev.receive(H("FA 03 00 03"))
    hdr = y.HeaderLayout(0x57).unpack(reply)
    assert (hdr.failed, hdr.echo, hdr.logical_id, hdr.length) == (0, 0x00, 3, 16)
    assert len(reply) == 8 + 16


def test_dongle_streams_each_logical_id_on_schedule():
    clock = FakeClock()
    dev = sim.YostDevice("dongle", sensors=3, motion=still(3), clock_ns=clock)
    dev.receive(y.set_header_bitfield(0x57, wireless=True))
    for lid in range(3):
        dev.receive(y.command(0x50, y.slots_data([0x06]), logical_id=lid, header=True))
        dev.receive(y.command(0x52, y.timing_data(10_000), logical_id=lid, header=True))
        dev.receive(y.command(0x55, logical_id=lid, header=True))
    assert dev.next_deadline_ns() == clock.t_ns
    parser = y.StreamParser(0x57)
    recs = parser.feed(dev.due())
    assert sorted(r.logical_id for r in recs) == [0, 1, 2]
    assert all(r.device_t_us == (clock.t_ns // 1000) & 0xFFFFFFFF for r in recs)
    assert dev.due() == b""  # nothing more until the next interval
    clock.t_ns += 30_000_000  # 30 ms: three more intervals each
    assert len(parser.feed(dev.due())) == 9
    assert dev.sent == [4, 4, 4]
    dev.receive(y.command(0x56, logical_id=1, header=True))
    clock.t_ns += 10_000_000
    assert sorted(r.logical_id for r in parser.feed(dev.due())) == [0, 2]
    dev.receive(y.command(0x56))  # the dongle's own stop ends all
    assert dev.next_deadline_ns() is None
    dev.power_cycle()
    assert dev.wireless_bits == 0


def test_fixed_rate_overrides_host_interval():
    clock = FakeClock()
    dev = sim.YostDevice("wired", motion=still(1), rate_hz=1000.0, clock_ns=clock)
    dev.receive(y.set_header_bitfield(0x47))
    dev.receive(y.command(0x52, y.timing_data(100_000), header=True))
    dev.receive(y.command(0x55, header=True))
    clock.t_ns += 9_000_000
    assert len(y.StreamParser(0x47).feed(dev.due())) == 10


def test_line_emitter_and_motion_checks():
    clock = FakeClock()
    em = sim.LineEmitter(sensors=2, rate_hz=100.0, motion=still(2), clock_ns=clock)
    clock.t_ns += 20_000_000
    recs = lp.LineParser().feed(em.due())
    assert [r.sensor_id for r in recs] == [0, 1] * 3
    quat.assert_quat_close(
        np.array(recs[0].q_ref_sensor), quat.from_axis_angle([0, 0, 1], np.pi / 2), atol_rad=1e-5
    )
    bad = sim.LineEmitter(sensors=2, motion=still(3), clock_ns=clock)
    with pytest.raises(ValueError, match=r"\(2, 4\)"):
        bad.due(clock.t_ns + 10**8)
    with pytest.raises(ValueError):
        sim.YostDevice("dongle", sensors=16)


def test_synthetic_motion_is_unit_smooth_and_moving():
    m = sim.SyntheticMotion(10)
    q0, q1 = m(1.0), m(1.001)
    np.testing.assert_allclose(quat.norm(q0), 1.0, atol=1e-12)
    step = quat.angle_between(q0, q1)
    assert np.all(step < 0.01) and np.all(step > 0)
    assert len({tuple(np.round(r, 6)) for r in q0}) == 10


def test_registered_motion_reaches_the_url_scheme():
    sim.register_motion("test-still", still)
    port = serial.serial_for_url("yostsim://wired?motion=test-still", timeout=0.5)
    try:
        port.write(y.command(0x06))
        assert port.read(16) == H("00 00 00 00 00 00 00 00 3F 35 04 F3 3F 35 04 F3")
    finally:
        port.close()
    with pytest.raises(ValueError, match="unknown motion"):
        sim.get_motion("nope")


def test_url_scheme_rejects_unknown_options():
    with pytest.raises(serial.SerialException, match="unknown option"):
        serial.serial_for_url("yostsim://dongle?speed=3")
    with pytest.raises(serial.SerialException, match="unknown device"):
        serial.serial_for_url("yostsim://toaster")


def test_pty_server_round_trip_and_unplug():
    dev = sim.YostDevice("wired", motion=still(1))
    with sim.PtyServer(dev) as srv:
        port = serial.Serial(srv.path, 115200, timeout=1.0)
        try:
            port.write(y.command(0xED))
            assert port.read(4) == struct.pack(">I", sim.SERIAL_WIRED)
            srv.unplug()
            with pytest.raises((serial.SerialException, OSError)):
                port.write(y.command(0xED))
                port.read(4)
                port.read(4)
        finally:
            port.close()
        with pytest.raises(serial.SerialException):
            serial.Serial(srv.path)
        srv.replug()
        port = serial.Serial(srv.path, 115200, timeout=1.0)
        try:
            port.write(y.command(0xED))
            assert port.read(4) == struct.pack(">I", sim.SERIAL_WIRED)
        finally:
            port.close()


# ---------------------------------------------------------------------------------------------
# Gen-3 wired sensor and teapot board

from imumocap.sensors.protocols import teapot as tp  # noqa: E402
from imumocap.sensors.protocols import yost3 as y3  # noqa: E402

IDENTITY_LE = H("00 00 00 00 00 00 00 00 00 00 00 00 00 00 80 3F")


def identity(n):
    def motion(t_s):
        return np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))

    return motion


def test_gen3_answers_the_reference_bytes():
    dev = sim.Yost3Device(motion=identity(1), clock_ns=FakeClock())
    assert dev.receive(H("F7 00 00")) == IDENTITY_LE
    assert dev.receive(b"!header=44\n") == b"0,1\n"
    assert dev.receive(H("F9 00 00")) == H("00 BF 10 00") + IDENTITY_LE
    # Bad checksum: ignored; garbage before a command: skipped.
    assert dev.receive(H("F7 00 01")) == b""
    assert dev.receive(H("11 22 F7 06 06")) == IDENTITY_LE
    # An unknown command fails with the header's status (when the header has one).
    dev.receive(b"!header=45\n")
    reply = dev.receive(y3.command(0x99, header=True))
    assert y3.HeaderLayout(45).unpack(reply).status == 1


def test_gen3_settings_protocol():
    dev = sim.Yost3Device(motion=still(1), clock_ns=FakeClock())
    reply = dev.receive(b"?serial_number;version_firmware;no_such_key\n")
    assert (
        reply
        == (
            f"serial_number={sim.SERIAL_WIRED3};version_firmware={sim.FIRMWARE3};<KEY_ERROR>\n"
        ).encode()
    )
    assert dev.receive(b"!header=46;stream_slots=0,255;stream_hz=250\n") == b"0,3\n"
    assert (dev.header_bits, dev.slots, dev.interval_us) == (46, (0,), 4000)
    assert dev.receive(b"?header;stream_slots;stream_hz\n") == (
        b"header=46;stream_slots=0,255;stream_hz=250\n"
    )
    # Refused values and unknown or read-only keys: err 1 and the count of those applied.
    assert dev.receive(b"!stream_hz=0;header=99;serial_number=1;bogus=2;stream_hz=100\n") == (
        b"1,1\n"
    )
    assert dev.interval_us == 10_000
    # A line split over two writes is answered once it is complete.
    assert dev.receive(b"?head") == b""
    assert dev.receive(b"er\r\n") == b"header=46\n"


def test_gen3_streams_batches_with_echo_84_on_schedule():
    clock = FakeClock()
    dev = sim.Yost3Device(motion=still(1), clock_ns=clock)
    dev.receive(y3.write_settings({"header": 0x2E, "stream_slots": (6, 255), "stream_hz": 100}))
    start = dev.receive(y3.command(85, header=True))
    assert y3.HeaderLayout(0x2E).unpack(start) == y3.ResponseHeader(
        timestamp_us=(clock.t_ns // 1000) & 0xFFFFFFFF, echo=85, checksum=0, length=0
    )
    parser = y3.StreamParser(0x2E, (6,))
    recs = parser.feed(dev.due())
    assert len(recs) == 1
    quat.assert_quat_close(
        np.array(recs[0].q_ref_sensor), quat.from_axis_angle([0, 0, 1], np.pi / 2), atol_rad=1e-6
    )
    clock.t_ns += 50_000_000
    assert len(parser.feed(dev.due())) == 5
    assert parser.garbage_bytes == 0 and dev.sent == [6]
    dev.receive(y3.command(86))
    assert dev.next_deadline_ns() is None and dev.due(clock.t_ns + 10**9) == b""
    # Tare: the tared slot reads identity afterwards.
    dev.receive(y3.command(96))
    assert dev.receive(y3.command(0)) == IDENTITY_LE
    dev.power_cycle()
    assert dev.header_bits == 0 and not dev.streaming


def test_teapot_emitter_waits_for_a_character():
    clock = FakeClock()
    em = sim.TeapotEmitter(sensors=2, rate_hz=100.0, motion=still(2), clock_ns=clock)
    clock.t_ns += 50_000_000
    assert em.next_deadline_ns() is None and em.due() == b""
    em.receive(b"x")
    assert em.started and em.wakeups == 1
    clock.t_ns += 20_000_000  # three ticks: now, +10 ms, +20 ms
    recs = tp.TeapotParser().feed(em.due())
    assert [(r.sensor_id, r.counter) for r in recs] == [
        (0, 0), (1, 0), (0, 1), (1, 1), (0, 2), (1, 2),
    ]  # fmt: skip
    quat.assert_quat_close(
        np.array(recs[0].q_ref_sensor), quat.from_axis_angle([0, 0, 1], np.pi / 2), atol_rad=1e-3
    )
    em.receive(b"y")  # later characters change nothing
    assert em.wakeups == 1
    em.power_cycle()
    assert not em.started


def test_teapot_counter_wraps_at_256():
    clock = FakeClock()
    em = sim.TeapotEmitter(rate_hz=1000.0, motion=still(1), clock_ns=clock)
    em.receive(b"\n")
    clock.t_ns += 299_000_000
    recs = tp.TeapotParser().feed(em.due())
    assert [r.counter for r in recs] == [i % 256 for i in range(300)]


def test_url_schemes_for_gen3_and_teapot():
    sim.register_motion("test-still", still)
    port = serial.serial_for_url("yostsim://wired3?motion=test-still", timeout=0.5)
    try:
        port.write(b"?version_firmware\n")
        assert port.readline() == f"version_firmware={sim.FIRMWARE3}\n".encode()
        port.write(y3.command(6))
        assert port.read(16) == y3.quat_to_wire(quat.from_axis_angle([0, 0, 1], np.pi / 2))
    finally:
        port.close()
    port = serial.serial_for_url("yostsim://teapot?sensors=2&rate=200", timeout=0.5)
    try:
        assert port.read(14) == b""  # silent until woken
        port.write(b"s")
        recs = tp.TeapotParser().feed(port.read(4 * 14))
        assert [r.sensor_id for r in recs] == [0, 1, 0, 1]
    finally:
        port.close()


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.binary(max_size=48), max_size=6))
def test_gen3_simulator_survives_any_host_bytes(chunks):
    dev = sim.Yost3Device(motion=still(1), clock_ns=FakeClock())
    for c in chunks:
        dev.receive(c)
    # Whatever came before, a query is answered once a pending command or line is flushed (a
    # half-received binary command takes at most the next two bytes with it).
    assert dev.receive(b"\n\n\n?header\n").endswith(f"header={dev.header_bits}\n".encode())
