"""Device simulators: 3-Space Gen-2 sensor and dongle, Gen-3 sensor, line and teapot emitters.

Each simulated device is a small state machine with no I/O of its own:

* ``receive(data) -> bytes``: command bytes from the host in, reply bytes out;
* ``due(now_ns) -> bytes``: streamed packets whose time has come;
* ``next_deadline_ns()``: when the next packet is due (``None`` while not streaming);
* ``power_cycle()``: back to the power-on state (what a replugged device does).

Two adapters put a device on a wire: :class:`PtyServer` (a pseudo-terminal pair in raw mode, the
closest thing to a USB CDC port: the driver opens the slave path with pyserial like a real
device; :meth:`PtyServer.unplug` / :meth:`PtyServer.replug` emulate pulling the cable) and the
``yostsim://`` pyserial URL scheme (:mod:`imumocap.sensors.protocol_yostsim`, in-process).

Every device is driven by a *motion source*: a callable ``motion(t_s) -> ndarray (n, 4)`` of unit
quaternions ``q_ref_sensor`` (w, x, y, z) for sensors 0..n-1 (logical ids on a dongle). The
devices convert to wire order themselves. The default is :class:`SyntheticMotion`.

The simulated device clock (the header's timestamp field) is the host's ``time.monotonic_ns()``
in microseconds, modulo 2^32, taken when a packet is generated: on one machine this gives the
arrival-to-buffer latency of every sample (``tools/bench_ingest.py``).
"""

from __future__ import annotations

import errno
import importlib
import os
import select
import struct
import tempfile
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from imumocap.geometry import quat
from imumocap.sensors.protocols import line as line_proto
from imumocap.sensors.protocols import teapot as teapot_proto
from imumocap.sensors.protocols import yost2 as y
from imumocap.sensors.protocols import yost3 as y3

Motion = Callable[[float], NDArray[np.float64]]

FIRMWARE = b"25Apr2013A00"  # 12 bytes: a "%d%b%Y" date, then 3 characters
SERIAL_DONGLE = 0x2000_0000
SERIAL_WIRED = 0x1000_0000
SERIAL_SENSOR_BASE = 0x1000_0100
#: Channel and PAN id a simulated dongle reports (the paper used channel 13).
DEFAULT_WIRELESS_CHANNEL = 13
DEFAULT_PAN_ID = 1
#: Streaming interval of a device that has never been given one (0x52), microseconds.
DEFAULT_INTERVAL_US = 5_000
#: How long the pty server waits for the host to make room before dropping bytes.
SEND_WAIT_S = 0.05


def hardware_string(kind: str) -> bytes:
    """A 32-byte hardware version with the device type at ``[4:-8]`` (e.g. ``DNG``, ``WL``)."""
    return b"TSS-" + kind.encode("ascii").ljust(20) + b"SIMULATE"


class SyntheticMotion:
    """Smooth, distinct, deterministic motion of ``n`` sensors (a default motion source).

    Sensor ``i`` swings about its own fixed axis by ``amplitude * sin(2 pi f_i t + phase_i)`` on
    top of a fixed start orientation, so every sensor moves and no two move alike.
    """

    def __init__(self, n: int, amplitude_rad: float = 0.8, seed: int = 7) -> None:
        rng = np.random.default_rng(seed)
        self.n = n
        axes = rng.normal(size=(n, 3))
        self.axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        self.freq_hz = 0.2 + 0.6 * rng.random(n)
        self.phase = 2 * np.pi * rng.random(n)
        self.amplitude = amplitude_rad
        self.q_start = quat.random(rng, (n,))

    def __call__(self, t_s: float) -> NDArray[np.float64]:
        angle = self.amplitude * np.sin(2 * np.pi * self.freq_hz * t_s + self.phase)
        q_swing = quat.from_axis_angle(self.axes, angle)
        return quat.multiply(self.q_start, q_swing)


def _checked_motion(motion: Motion, t_s: float, n: int) -> NDArray[np.float64]:
    q = np.asarray(motion(t_s), dtype=np.float64)
    if q.shape != (n, 4):
        raise ValueError(f"motion must return an ({n}, 4) array, got shape {q.shape}")
    return q


_MOTIONS: dict[str, Callable[[int], Motion]] = {}
#: Modules imported on first use of a motion name, so that they can register it themselves.
_MOTION_MODULES = {"demo": "imumocap.sources.demo"}


def register_motion(name: str, factory: Callable[[int], Motion]) -> None:
    """Make ``factory(n) -> motion`` available to ``yostsim://...?motion=name`` and ``imumocap sim``.

    The demo performer registers itself this way, so a simulated suit can wear it.
    """
    _MOTIONS[name] = factory


def get_motion(name: str, n: int = 10) -> Motion:
    """The motion source registered as ``name`` for ``n`` sensors (``synthetic`` is built in)."""
    if name == "synthetic":
        return SyntheticMotion(n)
    if name not in _MOTIONS and name in _MOTION_MODULES:
        try:
            importlib.import_module(_MOTION_MODULES[name])
        except ImportError:
            pass
    try:
        return _MOTIONS[name](n)
    except KeyError:
        known = ", ".join(["synthetic", *sorted(_MOTIONS)])
        raise ValueError(f"unknown motion {name!r} (known: {known})") from None


def _check_rate(rate_hz: float) -> None:
    """Streaming rates every simulator accepts."""
    if not 0 < rate_hz <= 10_000:
        raise ValueError(f"rate must be in (0, 10000] Hz, got {rate_hz}")


class _Sensor:
    """Streaming state of one simulated 3-Space sensor (wired, or behind a dongle)."""

    def __init__(self, index: int, serial: int, kind: str) -> None:
        self.index = index  # row of the motion array
        self.serial = serial
        self.kind = kind
        self.reset()

    def reset(self) -> None:
        self.slots: tuple[int, ...] = (y.CMD_TARED_QUAT,)
        self.interval_us = DEFAULT_INTERVAL_US
        self.duration_us = y.STREAM_DURATION_INFINITE
        self.delay_us = 0
        self.streaming = False
        self.headered = True
        self.next_ns = 0
        self.stop_ns: int | None = None
        self.q_tare = np.array([1.0, 0.0, 0.0, 0.0])


class YostDevice:
    """A simulated 3-Space Gen-2 wired sensor (``kind="wired"``) or dongle (``kind="dongle"``).

    Parameters
    ----------
    kind : {"wired", "dongle"}
    sensors : int
        Wireless sensors paired to the dongle, on logical ids 0..sensors-1 (at most 15).
    motion : callable, optional
        ``motion(t_s) -> (n, 4)`` orientations (w, x, y, z); default :class:`SyntheticMotion`.
    rate_hz : float, optional
        Stream at this rate whatever interval the host asks for (a device with a fixed rate);
        ``None`` follows the host's ``0x52`` interval.
    clock_ns : callable
        Monotonic clock in ns (injectable for tests).
    stamp : {"schedule", "send"}
        ``schedule``: each packet is sampled and timestamped at its scheduled time (a real
        sensor's behaviour; late packets keep their time). ``send``: sampled and stamped when
        written, so that timestamp-to-arrival measures transport latency (the ingest bench).

    Counters: :attr:`sent` (streamed packets per motion row), :attr:`commands` (commands seen,
    in order, as ``(start, logical_id, cmd)``).
    """

    def __init__(
        self,
        kind: str = "dongle",
        sensors: int = 10,
        motion: Motion | None = None,
        rate_hz: float | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        stamp: str = "schedule",
    ) -> None:
        if stamp not in ("schedule", "send"):
            raise ValueError(f"stamp must be 'schedule' or 'send', got {stamp!r}")
        self.stamp = stamp
        if kind not in ("wired", "dongle"):
            raise ValueError(f"kind must be 'wired' or 'dongle', got {kind!r}")
        if kind == "wired":
            sensors = 1
        if not 1 <= sensors <= y.LOGICAL_ID_SLOTS:
            raise ValueError(f"a dongle serves 1-{y.LOGICAL_ID_SLOTS} sensors, got {sensors}")
        if rate_hz is not None:
            _check_rate(rate_hz)
        self.kind = kind
        self.n = sensors
        self.motion: Motion = motion if motion is not None else SyntheticMotion(sensors)
        self.rate_hz = rate_hz
        self.clock_ns = clock_ns
        self.t0_ns = clock_ns()
        if kind == "wired":
            self.sensors = [_Sensor(0, SERIAL_WIRED, "USB")]
        else:
            self.sensors = [_Sensor(i, SERIAL_SENSOR_BASE + i, "WL") for i in range(sensors)]
        self.serial = SERIAL_DONGLE if kind == "dongle" else SERIAL_WIRED
        self.sent = [0] * sensors
        self.commands: list[tuple[int, int | None, int]] = []
        self._lock = threading.Lock()  # receive() and due() may run on different threads
        self._seen = threading.Condition(self._lock)
        self.power_cycle()

    # -- state ---------------------------------------------------------------------------

    def power_cycle(self) -> None:
        """Back to the power-on state: not streaming, header bits 0; pairing is kept."""
        self.wired_bits = 0
        self.wireless_bits = 0
        self.wireless_channel = DEFAULT_WIRELESS_CHANNEL
        self.pan_id = DEFAULT_PAN_ID
        if self.kind == "dongle":
            self.table = [s.serial for s in self.sensors] + [0] * (y.LOGICAL_ID_SLOTS - self.n)
        for s in self.sensors:
            s.reset()
        self._inbuf = bytearray()

    def wait_command(
        self,
        cmd: int,
        logical_id: int | None = None,
        start: int | None = None,
        after: int = 0,
        timeout_s: float = 5.0,
    ) -> bool:
        """Wait until the device has received ``cmd`` (to ``logical_id``, with ``start``).

        Only commands from index ``after`` of :attr:`commands` on count.
        """

        def seen() -> bool:
            return any(
                c == cmd and lid == logical_id and (start is None or st == start)
                for st, lid, c in self.commands[after:]
            )

        with self._seen:
            return self._seen.wait_for(seen, timeout_s)

    def _device_time_us(self, now_ns: int) -> int:
        return (now_ns // 1000) & 0xFFFFFFFF

    def _sensor_at(self, lid: int) -> _Sensor | None:
        if self.kind != "dongle" or not 0 <= lid < y.LOGICAL_ID_SLOTS:
            return None
        serial = self.table[lid]
        return next((s for s in self.sensors if s.serial == serial and serial), None)

    def _lid_of(self, sensor: _Sensor) -> int:
        return self.table.index(sensor.serial) if self.kind == "dongle" else 0

    # -- commands ------------------------------------------------------------------------

    def receive(self, data: bytes) -> bytes:
        """Take host bytes; return the reply bytes (complete commands only; bad ones ignored)."""
        with self._lock:
            buf = self._inbuf
            buf += data
            out = bytearray()
            while buf:
                start = buf[0]
                if start not in y.START_BYTES:
                    del buf[0]
                    continue
                wireless = start in (y.START_WIRELESS, y.START_WIRELESS_HEADER)
                head = 3 if wireless else 2  # start (+ lid) + cmd
                if len(buf) < head:
                    break
                cmd = buf[head - 1]
                size = head + y.ARG_LENGTHS.get(cmd, 0) + 1
                if len(buf) < size:
                    break
                packet = bytes(buf[:size])
                del buf[:size]
                if y.checksum(packet[1:-1]) != packet[-1]:
                    continue  # a real device ignores a packet with a bad checksum
                lid = packet[1] if wireless else None
                args = packet[head:-1]
                self.commands.append((start, lid, cmd))
                out += self._command(start, lid, cmd, args)
                self._seen.notify_all()
            return bytes(out)

    def _command(self, start: int, lid: int | None, cmd: int, args: bytes) -> bytes:
        now = self.clock_ns()
        ts = self._device_time_us(now)
        if lid is None:
            target: _Sensor | None = self.sensors[0] if self.kind == "wired" else None
            ok, data = self._local(cmd, args, now, target)
            if start == y.START_WIRED:
                return data if ok else b""
            return y.reply_packet(
                y.HeaderLayout(self.wired_bits), cmd, data if ok else b"", failed=not ok,
                timestamp_us=ts, serial=self.serial,
            )  # fmt: skip
        sensor = self._sensor_at(lid)
        ok, data = (False, b"") if sensor is None else self._sensor_cmd(sensor, cmd, args, now)
        if start == y.START_WIRELESS:
            if not ok:
                return bytes((1, lid))
            return bytes((0, lid, len(data))) + data
        return y.reply_packet(
            y.HeaderLayout(self.wireless_bits), cmd, data if ok else b"", failed=not ok,
            timestamp_us=ts, logical_id=lid, serial=sensor.serial if sensor else 0,
        )  # fmt: skip

    def _local(self, cmd: int, args: bytes, now: int, sensor: _Sensor | None) -> tuple[bool, bytes]:
        """A command to the device on the port itself (the wired sensor, or the dongle)."""
        if cmd == y.CMD_SET_WIRED_HEADER:
            self.wired_bits = struct.unpack(">I", args)[0] & 0x7F
            return True, b""
        if cmd == y.CMD_GET_WIRED_HEADER:
            return True, struct.pack(">I", self.wired_bits)
        if cmd == y.CMD_FIRMWARE:
            return True, FIRMWARE
        if cmd == y.CMD_HARDWARE:
            return True, hardware_string("DNG" if self.kind == "dongle" else "USB")
        if cmd == y.CMD_SERIAL:
            return True, struct.pack(">I", self.serial)
        if sensor is not None:
            return self._sensor_cmd(sensor, cmd, args, now)
        # dongle-only commands
        if cmd == y.CMD_STOP_STREAMING:
            for s in self.sensors:
                s.streaming = False
            return True, b""
        if cmd == y.CMD_SET_WIRELESS_HEADER:
            self.wireless_bits = struct.unpack(">I", args)[0] & 0x7F
            return True, b""
        if cmd == y.CMD_GET_WIRELESS_HEADER:
            return True, struct.pack(">I", self.wireless_bits)
        if cmd == y.CMD_GET_SERIAL_AT_LID:
            lid = args[0]
            if lid >= y.LOGICAL_ID_SLOTS:
                return False, b""
            return True, struct.pack(">I", self.table[lid])
        if cmd == y.CMD_SET_SERIAL_AT_LID:
            lid, serial = struct.unpack(">BI", args)
            if lid >= y.LOGICAL_ID_SLOTS:
                return False, b""
            self.table[lid] = serial
            return True, b""
        if cmd == y.CMD_GET_WIRELESS_CHANNEL:
            return True, bytes((self.wireless_channel,))
        if cmd == y.CMD_SET_WIRELESS_CHANNEL:
            if not y.WIRELESS_CHANNEL_MIN <= args[0] <= y.WIRELESS_CHANNEL_MAX:
                return False, b""
            self.wireless_channel = args[0]
            return True, b""
        if cmd == y.CMD_GET_PAN_ID:
            return True, struct.pack(">H", self.pan_id)
        if cmd == y.CMD_SET_PAN_ID:
            self.pan_id = struct.unpack(">H", args)[0]
            return True, b""
        if cmd == y.CMD_COMMIT_WIRELESS:
            return True, b""
        if cmd == y.CMD_RECEPTION_BITFIELD:
            bits = sum(1 << i for i in range(y.LOGICAL_ID_SLOTS) if self._sensor_at(i))
            return True, struct.pack(">H", bits)
        return False, b""

    def _orientation(self, sensor: _Sensor, now: int, tared: bool) -> NDArray[np.float64]:
        q = _checked_motion(self.motion, (now - self.t0_ns) * 1e-9, self.n)[sensor.index]
        if tared:
            q = quat.multiply(quat.conjugate(sensor.q_tare), q)
        return q

    def _sensor_cmd(self, sensor: _Sensor, cmd: int, args: bytes, now: int) -> tuple[bool, bytes]:
        """A command to one 3-Space sensor (wired, or reached through the dongle)."""
        if cmd in (y.CMD_TARED_QUAT, y.CMD_UNTARED_QUAT):
            return True, y.quat_to_wire(self._orientation(sensor, now, cmd == y.CMD_TARED_QUAT))
        if cmd == y.CMD_TARE:
            sensor.q_tare = self._orientation(sensor, now, tared=False)
            return True, b""
        if cmd == y.CMD_SET_STREAM_SLOTS:
            slots = tuple(b for b in args if b != y.SLOT_EMPTY)
            if any(b not in y.SLOT_SIZES for b in slots):
                return False, b""
            sensor.slots = slots
            return True, b""
        if cmd == y.CMD_GET_STREAM_SLOTS:
            return True, y.slots_data(sensor.slots)
        if cmd == y.CMD_SET_STREAM_TIMING:
            sensor.interval_us, sensor.duration_us, sensor.delay_us = struct.unpack(">III", args)
            return True, b""
        if cmd == y.CMD_GET_STREAM_TIMING:
            return True, y.timing_data(sensor.interval_us, sensor.duration_us, sensor.delay_us)
        if cmd == y.CMD_START_STREAMING:
            sensor.streaming = True
            sensor.headered = True  # started with F7/F8 would be raw; the driver never does that
            # Start on the device's sampling grid, so sensors with one interval sample together.
            interval = self._interval_ns(sensor)
            first = now + sensor.delay_us * 1000
            sensor.next_ns = self.t0_ns + -(-(first - self.t0_ns) // interval) * interval
            dur = sensor.duration_us
            sensor.stop_ns = None if dur == y.STREAM_DURATION_INFINITE else now + dur * 1000
            return True, b""
        if cmd == y.CMD_STOP_STREAMING:
            sensor.streaming = False
            return True, b""
        if cmd == y.CMD_FIRMWARE:
            return True, FIRMWARE
        if cmd == y.CMD_HARDWARE:
            return True, hardware_string(sensor.kind)
        if cmd == y.CMD_SERIAL:
            return True, struct.pack(">I", sensor.serial)
        if cmd == y.CMD_UPDATE_TIMESTAMP:
            return True, b""
        return False, b""

    # -- streaming -----------------------------------------------------------------------

    def _interval_ns(self, sensor: _Sensor) -> int:
        if self.rate_hz is not None:
            return int(1e9 / self.rate_hz)
        return max(sensor.interval_us, 100) * 1000  # interval 0 = as fast as possible: 10 kHz

    def next_deadline_ns(self) -> int | None:
        with self._lock:
            times = [s.next_ns for s in self.sensors if s.streaming]
        return min(times) if times else None

    def due(self, now_ns: int | None = None) -> bytes:
        """Streamed packets due at ``now_ns`` (catching up on any missed intervals)."""
        now = self.clock_ns() if now_ns is None else now_ns
        with self._lock:
            due = [s for s in self.sensors if s.streaming and s.next_ns <= now]
            if not due:
                return b""
            send_stamp = self.stamp == "send"
            motion_at: dict[int, NDArray[np.float64]] = {}

            def orientations(t_ns: int) -> NDArray[np.float64]:
                q = motion_at.get(t_ns)
                if q is None:
                    q = _checked_motion(self.motion, (t_ns - self.t0_ns) * 1e-9, self.n)
                    motion_at[t_ns] = q
                return q

            out = bytearray()
            dongle = self.kind == "dongle"
            layout = y.HeaderLayout(self.wireless_bits if dongle else self.wired_bits)
            for s in due:
                if s.stop_ns is not None and now >= s.stop_ns:
                    s.streaming = False
                    continue
                lid = self._lid_of(s) if dongle else 0
                interval = self._interval_ns(s)
                while s.next_ns <= now:
                    # One packet per interval; missed ones are sent late, not skipped. The
                    # sample is taken (and stamped) at its scheduled time, like a real sensor's,
                    # unless ``stamp="send"`` asks for the time it is written.
                    t_sample = now if send_stamp else s.next_ns
                    payload = self._payload(s, orientations(t_sample)[s.index])
                    ts = self._device_time_us(t_sample)
                    if s.headered and layout.bits & y.HDR_ECHO:
                        out += y.stream_packet(layout, payload, timestamp_us=ts, logical_id=lid)
                    else:
                        out += payload
                    self.sent[s.index] += 1
                    s.next_ns += interval
            return bytes(out)

    def _payload(self, sensor: _Sensor, q_ref_sensor: NDArray[np.float64]) -> bytes:
        parts = []
        for slot in sensor.slots:
            if slot == y.CMD_UNTARED_QUAT:
                parts.append(y.quat_to_wire(q_ref_sensor))
            elif slot == y.CMD_TARED_QUAT:
                parts.append(
                    y.quat_to_wire(quat.multiply(quat.conjugate(sensor.q_tare), q_ref_sensor))
                )
            elif slot == y.CMD_ALL_CORRECTED:
                parts.append(struct.pack(">9f", 0, 0, 0, 0, 0, 1, 0.2, 0, 0.4))
            else:
                parts.append(bytes(y.SLOT_SIZES[slot]))
        return b"".join(parts)


class LineEmitter:
    """A simulated hobbyist board writing ``$Q`` lines for ``sensors`` ids at ``rate_hz``.

    It streams from power-on and ignores what the host writes. ``x_first`` writes ``$QX`` lines.
    """

    def __init__(
        self,
        sensors: int = 1,
        rate_hz: float = 100.0,
        motion: Motion | None = None,
        x_first: bool = False,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not 1 <= sensors <= 256:
            raise ValueError(f"sensors must be 1-256, got {sensors}")
        _check_rate(rate_hz)
        self.n = sensors
        self.rate_hz = rate_hz
        self.motion: Motion = motion if motion is not None else SyntheticMotion(sensors)
        self.x_first = x_first
        self.clock_ns = clock_ns
        self.t0_ns = clock_ns()
        self.sent = [0] * sensors
        self.power_cycle()

    def power_cycle(self) -> None:
        self._next_ns = self.clock_ns()

    def receive(self, data: bytes) -> bytes:
        return b""

    def next_deadline_ns(self) -> int | None:
        return self._next_ns

    def due(self, now_ns: int | None = None) -> bytes:
        now = self.clock_ns() if now_ns is None else now_ns
        out = bytearray()
        interval = int(1e9 / self.rate_hz)
        while self._next_ns <= now:
            t_s = (self._next_ns - self.t0_ns) * 1e-9
            q = _checked_motion(self.motion, t_s, self.n)
            t_ms = int(t_s * 1000)
            for i in range(self.n):
                out += line_proto.format_q_line(i, t_ms, q[i], x_first=self.x_first)
                self.sent[i] += 1
            self._next_ns += interval
        return bytes(out)


#: Settings a simulated Gen-3 sensor reports: firmware version and hardware version strings.
FIRMWARE3 = "SIM-3.0.0"
HARDWARE3 = "TSS-USB-SIM"
#: Serial number of a simulated Gen-3 wired sensor (its low 32 bits go in the header).
SERIAL_WIRED3 = 0x0011_0000_0000_3001
#: Longest settings line a simulated Gen-3 sensor accepts.
MAX_SETTINGS_LINE = 512


class Yost3Device:
    """A simulated 3-Space Gen-3 wired sensor: binary commands, ASCII settings, streaming.

    It answers ``F7``/``F9`` commands 0 and 6 (quaternion, little-endian x, y, z, w), 84 (one
    streaming batch), 85/86 (start/stop streaming) and 96 (tare); settings lines ``!k=v;..`` with
    ``err,num_successes`` and ``?k;..`` with ``k=v;..`` (``<KEY_ERROR>`` for an unknown key).
    Known settings: ``header``, ``stream_slots``, ``stream_hz``, ``stream_interval`` (us) and the
    read-only ``serial_number``, ``version_firmware``, ``version_hardware``. Streaming started with
    ``F9`` sends the header with echo 84 before each batch; started with ``F7``, raw batches.

    Parameters are those of :class:`YostDevice` (one sensor). Counters: :attr:`sent`,
    :attr:`commands` (``(start, None, cmd)`` for binary commands, ``(ord('!'|'?'), None, line)``
    for settings lines), :attr:`settings_written`.
    """

    kind = "wired3"

    def __init__(
        self,
        motion: Motion | None = None,
        rate_hz: float | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        stamp: str = "schedule",
    ) -> None:
        if stamp not in ("schedule", "send"):
            raise ValueError(f"stamp must be 'schedule' or 'send', got {stamp!r}")
        if rate_hz is not None:
            _check_rate(rate_hz)
        self.n = 1
        self.motion: Motion = motion if motion is not None else SyntheticMotion(1)
        self.rate_hz = rate_hz
        self.clock_ns = clock_ns
        self.stamp = stamp
        self.t0_ns = clock_ns()
        self.serial = SERIAL_WIRED3
        self.sent = [0]
        self.commands: list[tuple[int, None, int | str]] = []
        self.settings_written: list[dict[str, str]] = []
        self._lock = threading.Lock()
        self._seen = threading.Condition(self._lock)
        self.power_cycle()

    def power_cycle(self) -> None:
        """Power-on state: header 0, untared slot, 100 Hz, not streaming."""
        self.header_bits = 0
        self.slots: tuple[int, ...] = (y3.CMD_UNTARED_QUAT,)
        self.interval_us = 10_000
        self.streaming = False
        self.headered = True
        self.next_ns = 0
        self.q_tare = np.array([1.0, 0.0, 0.0, 0.0])
        self._inbuf = bytearray()

    def wait_command(self, cmd: int | str, after: int = 0, timeout_s: float = 5.0) -> bool:
        """Wait until :attr:`commands` (from index ``after``) holds ``cmd``."""
        with self._seen:
            return self._seen.wait_for(
                lambda: any(c == cmd for _, _, c in self.commands[after:]), timeout_s
            )

    # -- host bytes ------------------------------------------------------------------------

    def receive(self, data: bytes) -> bytes:
        """Take host bytes; return the reply bytes (complete commands and lines only)."""
        with self._lock:
            buf = self._inbuf
            buf += data
            out = bytearray()
            while buf:
                start = buf[0]
                if start in y3.START_BYTES:
                    if len(buf) < 3:
                        break
                    cmd = buf[1]
                    packet = bytes(buf[:3])
                    del buf[:3]
                    if y3.checksum(cmd) != packet[2]:
                        continue  # a bad checksum is ignored
                    self.commands.append((start, None, cmd))
                    out += self._binary(start == y3.START_COMMAND_HEADER, cmd)
                elif start in (ord("!"), ord("?")):
                    nl = buf.find(b"\n")
                    if nl < 0:
                        if len(buf) > MAX_SETTINGS_LINE:
                            del buf[:]
                        break
                    line = bytes(buf[1:nl]).rstrip(b"\r").decode("ascii", "replace")
                    del buf[: nl + 1]
                    self.commands.append((start, None, line))
                    if start == ord("!"):
                        out += self._write_settings(line)
                    else:
                        out += self._read_settings(line)
                else:
                    del buf[0]
                self._seen.notify_all()
            return bytes(out)

    def _now_us(self, now_ns: int) -> int:
        return (now_ns // 1000) & 0xFFFFFFFF

    def _orientation(self, t_ns: int, tared: bool) -> NDArray[np.float64]:
        q = _checked_motion(self.motion, (t_ns - self.t0_ns) * 1e-9, 1)[0]
        if tared:
            q = quat.multiply(quat.conjugate(self.q_tare), q)
        return q

    def _batch(self, t_ns: int) -> bytes:
        return b"".join(
            y3.quat_to_wire(self._orientation(t_ns, tared=s == y3.CMD_TARED_QUAT))
            for s in self.slots
        )

    def _binary(self, headered: bool, cmd: int) -> bytes:
        now = self.clock_ns()
        ok, data = True, b""
        if cmd in (y3.CMD_TARED_QUAT, y3.CMD_UNTARED_QUAT):
            data = y3.quat_to_wire(self._orientation(now, tared=cmd == y3.CMD_TARED_QUAT))
        elif cmd == y3.CMD_GET_STREAMING_BATCH:
            data = self._batch(now)
        elif cmd == y3.CMD_START_STREAMING:
            self.streaming = True
            self.headered = headered
            interval = self._interval_ns()
            self.next_ns = self.t0_ns + -(-(now - self.t0_ns) // interval) * interval
        elif cmd == y3.CMD_STOP_STREAMING:
            self.streaming = False
        elif cmd == y3.CMD_TARE:
            self.q_tare = self._orientation(now, tared=False)
        else:
            ok = False
        if not headered:
            return data if ok else b""
        return y3.reply_packet(
            y3.HeaderLayout(self.header_bits), cmd, data, status=0 if ok else 1,
            timestamp_us=self._now_us(now), serial=self.serial,
        )  # fmt: skip

    # -- settings --------------------------------------------------------------------------

    def _setting(self, key: str) -> str | None:
        if key == y3.KEY_HEADER:
            return str(self.header_bits)
        if key == y3.KEY_STREAM_SLOTS:
            return ",".join(str(s) for s in y3.stream_slots_value(self.slots))
        if key == y3.KEY_STREAM_HZ:
            return f"{1e6 / self.interval_us:g}"
        if key == "stream_interval":
            return str(self.interval_us)
        if key == y3.KEY_SERIAL:
            return str(self.serial)
        if key == y3.KEY_FIRMWARE:
            return FIRMWARE3
        if key == y3.KEY_HARDWARE:
            return HARDWARE3
        return None

    def _apply(self, key: str, value: str) -> bool:
        try:
            if key == y3.KEY_HEADER:
                bits = int(value)
                if not 0 <= bits <= y3.HDR_ALL:
                    return False
                self.header_bits = bits
            elif key == y3.KEY_STREAM_SLOTS:
                slots = tuple(int(v) for v in value.split(",") if v.strip())
                slots = tuple(s for s in slots if s != y3.SLOT_EMPTY)
                if len(slots) > y3.MAX_STREAM_SLOTS or any(s not in y3.SLOT_SIZES for s in slots):
                    return False
                self.slots = slots
            elif key == y3.KEY_STREAM_HZ:
                hz = float(value)
                if not 0 < hz <= y3.STREAM_HZ_MAX:
                    return False
                self.interval_us = max(1, round(1e6 / hz))
            elif key == "stream_interval":
                us = int(value)
                if us <= 0:
                    return False
                self.interval_us = us
            else:
                return False  # unknown or read-only
        except ValueError:
            return False
        return True

    def _write_settings(self, line: str) -> bytes:
        done = 0
        err = 0
        written = {}
        for entry in line.split(";"):
            key, sep, value = entry.partition("=")
            if sep and self._apply(key.strip(), value.strip()):
                done += 1
                written[key.strip()] = value.strip()
            else:
                err = 1
        self.settings_written.append(written)
        return f"{err},{done}\n".encode("ascii")

    def _read_settings(self, line: str) -> bytes:
        parts = []
        for key in line.split(";"):
            value = self._setting(key.strip())
            parts.append(y3.KEY_ERROR if value is None else f"{key.strip()}={value}")
        return (";".join(parts) + "\n").encode("ascii")

    # -- streaming -------------------------------------------------------------------------

    def _interval_ns(self) -> int:
        if self.rate_hz is not None:
            return int(1e9 / self.rate_hz)
        return max(self.interval_us, 100) * 1000

    def next_deadline_ns(self) -> int | None:
        with self._lock:
            return self.next_ns if self.streaming else None

    def due(self, now_ns: int | None = None) -> bytes:
        """Streamed batches due at ``now_ns`` (late ones are sent late, not skipped)."""
        now = self.clock_ns() if now_ns is None else now_ns
        with self._lock:
            if not self.streaming or self.next_ns > now:
                return b""
            out = bytearray()
            layout = y3.HeaderLayout(self.header_bits)
            interval = self._interval_ns()
            while self.next_ns <= now:
                t = now if self.stamp == "send" else self.next_ns
                payload = self._batch(t)
                if self.headered:
                    out += y3.stream_packet(
                        layout, payload, timestamp_us=self._now_us(t), serial=self.serial
                    )
                else:
                    out += payload
                self.sent[0] += 1
                self.next_ns += interval
            return bytes(out)


class TeapotEmitter:
    """A simulated MPU6050 board running i2cdevlib's DMP sketch in teapot mode.

    Like the sketch, it sends nothing until the host writes any byte; then it writes one 14-byte
    packet per sensor every ``1/rate_hz`` (sensor id ``i`` in byte 10 for sensor ``i``; the stock
    sketch has one sensor, id 0) with a per-sensor counter wrapping at 256. :attr:`started` says
    whether the wake-up byte has arrived.
    """

    def __init__(
        self,
        sensors: int = 1,
        rate_hz: float = 100.0,
        motion: Motion | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not 1 <= sensors <= 256:
            raise ValueError(f"sensors must be 1-256, got {sensors}")
        _check_rate(rate_hz)
        self.n = sensors
        self.rate_hz = rate_hz
        self.motion: Motion = motion if motion is not None else SyntheticMotion(sensors)
        self.clock_ns = clock_ns
        self.t0_ns = clock_ns()
        self.sent = [0] * sensors
        self.wakeups = 0
        self._lock = threading.Lock()
        self.power_cycle()

    def power_cycle(self) -> None:
        """Reset (a replugged board reboots and waits for a character again)."""
        self.started = False
        self._next_ns = 0
        self.counters = [0] * self.n

    def receive(self, data: bytes) -> bytes:
        with self._lock:
            if data and not self.started:
                self.started = True
                self.wakeups += 1
                self._next_ns = self.clock_ns()
        return b""

    def next_deadline_ns(self) -> int | None:
        return self._next_ns if self.started else None

    def due(self, now_ns: int | None = None) -> bytes:
        now = self.clock_ns() if now_ns is None else now_ns
        with self._lock:
            if not self.started:
                return b""
            out = bytearray()
            interval = int(1e9 / self.rate_hz)
            while self._next_ns <= now:
                q = _checked_motion(self.motion, (self._next_ns - self.t0_ns) * 1e-9, self.n)
                for i in range(self.n):
                    out += teapot_proto.packet(q[i], self.counters[i], sensor_id=i)
                    self.counters[i] = (self.counters[i] + 1) % teapot_proto.COUNTER_MODULO
                    self.sent[i] += 1
                self._next_ns += interval
            return bytes(out)


Device = YostDevice | Yost3Device | LineEmitter | TeapotEmitter


class PtyServer:
    """Serve a simulated device on a pseudo-terminal; the driver opens :attr:`path`.

    :attr:`path` is a symlink in a private temporary folder pointing at the current pty slave,
    so that after :meth:`unplug` and :meth:`replug` the same path reaches the new pty (like a
    udev rule's stable name for a USB device).
    """

    def __init__(self, device: Device, link_dir: str | None = None) -> None:
        self.device = device
        self._dir = tempfile.mkdtemp(prefix="imumocap-sim-", dir=link_dir)
        self.path = str(Path(self._dir) / "tty")
        self.dropped_bytes = 0
        self.plugged = threading.Event()
        self._master = -1
        self._slave = -1
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        self._pending: tuple[str, threading.Event] | None = None

    # lifecycle -----------------------------------------------------------------------------

    def start(self) -> PtyServer:
        self._plug()
        self._thread = threading.Thread(target=self._run, name="pty-sim", daemon=True)
        self._thread.start()
        return self

    def __enter__(self) -> PtyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop serving, remove the pty and its link (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(5.0)
        self._unplug_fds()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        try:
            os.rmdir(self._dir)
        except OSError:
            pass

    def _plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        tmp = self.path + ".new"
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.path)
        self.device.power_cycle()
        self.plugged.set()

    def _unplug_fds(self) -> None:
        self.plugged.clear()
        try:
            os.unlink(self.path)
        except OSError:
            pass
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1

    def unplug(self) -> None:
        """Pull the cable: the pty disappears, the driver's reads fail, the path is gone."""
        self._request("unplug")

    def replug(self) -> None:
        """Plug back in: a new pty at the same :attr:`path`, the device freshly powered on."""
        self._request("replug")

    def _request(self, what: str) -> None:
        done = threading.Event()
        self._pending = (what, done)
        os.write(self._wake_w, b"x")
        if not done.wait(5.0):
            raise RuntimeError(f"simulator did not {what}")

    # serving -------------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            deadline = self.device.next_deadline_ns() if self._master >= 0 else None
            timeout = 0.5 if deadline is None else max(0.0, (deadline - time.monotonic_ns()) * 1e-9)
            fds = [self._wake_r] + ([self._master] if self._master >= 0 else [])
            try:
                ready, _, _ = select.select(fds, [], [], timeout)
            except (OSError, ValueError):
                ready = []
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
                pending, self._pending = self._pending, None
                if pending is not None:
                    what, done = pending
                    if what == "unplug":
                        self._unplug_fds()
                    elif self._master < 0:
                        self._plug()
                    done.set()
                continue
            if self._master < 0:
                continue
            if self._master in ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    data = b""
                if data:
                    self._send(self.device.receive(data))
            self._send(self.device.due())

    def _send(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except BlockingIOError:
                # Wait briefly for the host to read; if it does not, drop the rest (a real USB
                # device drops data then too).
                _, writable, _ = select.select([], [self._master], [], SEND_WAIT_S)
                if not writable:
                    self.dropped_bytes += len(view)
                    return
                continue
            except OSError as e:
                if e.errno in (errno.EIO, errno.EBADF):
                    return
                raise
            view = view[n:]
