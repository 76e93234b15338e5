"""The MPU6050 DMP "InvenSense teapot" packet of i2cdevlib's ``MPU6050_DMP6`` sketch.

Pure byte handling, no I/O. The packet is 14 bytes, fixed (facts from the sketch and its
Processing decoder, as summarised in the project's protocol notes; written from those facts):

====== ===== ================================================================================
offset bytes value
====== ===== ================================================================================
0      1     ``'$'`` (0x24)
1      1     0x02
2-9    8     w, x, y, z: int16 **big-endian**, Q14 (value / 16384)
10     1     0x00 in the stock sketch; used here as a **sensor id** (0 = the port's own channel)
11     1     packet counter, incremented per packet, wrapping at 0xFF
12-13  2     ``'\\r' '\\n'``
====== ===== ================================================================================

The parser resynchronises by looking for ``'$'`` and checking byte 1 and the closing CR LF.
The counter gives lost-packet counts (per sensor id). The sketch waits for any character on the
serial port before it starts the DMP, so the host writes one byte after opening the port.

Example (identity, counter 7): ``24 02 40 00 00 00 00 00 00 00 00 07 0D 0A``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imumocap.sensors.sample import Quat

PACKET_SIZE = 14
START = 0x24  # '$'
PACKET_TYPE = 0x02
END = b"\r\n"
#: Q14 fixed point: 1.0 is 16384.
SCALE = 16384.0
#: The counter wraps at this modulus.
COUNTER_MODULO = 256
#: A quaternion whose norm is further than this from 1 is rejected (closer ones are normalised).
NORM_TOLERANCE = 0.1

_Q = struct.Struct(">4h")


class TeapotRecord(NamedTuple):
    """One decoded teapot packet."""

    #: Byte 10: 0 for the stock sketch (the port's channel); other ids map via ids_to_channels.
    sensor_id: int
    #: The teapot packet has no clock.
    device_t_us: int | None
    #: Unit quaternion (w, x, y, z).
    q_ref_sensor: Quat
    #: Byte 11: packet counter, wrapping at 256.
    counter: int


class Reject(NamedTuple):
    sensor_id: int
    #: ``"invalid"``: zero or far-from-unit quaternion.
    reason: str


def quat_from_q14(w: int, x: int, y: int, z: int) -> Quat | None:
    """Four Q14 integers to a unit (w, x, y, z), or ``None`` (zero or far from unit)."""
    n2 = (w * w + x * x + y * y + z * z) / (SCALE * SCALE)
    if not (1.0 - NORM_TOLERANCE) ** 2 <= n2 <= (1.0 + NORM_TOLERANCE) ** 2:
        return None
    s = 1.0 / (math.sqrt(n2) * SCALE)
    return (w * s, x * s, y * s, z * s)


def packet(
    q_wxyz: Sequence[float] | NDArray[np.float64], counter: int, sensor_id: int = 0
) -> bytes:
    """One 14-byte packet as the sketch writes it (for simulators and tests).

    Components are rounded to Q14 and clipped to the int16 range.
    """
    if not 0 <= sensor_id <= 0xFF:
        raise ValueError(f"sensor id must be 0-255, got {sensor_id}")
    ints = [max(-32768, min(32767, round(float(c) * SCALE))) for c in q_wxyz]
    if len(ints) != 4:
        raise ValueError("a quaternion has four components (w, x, y, z)")
    return bytes((START, PACKET_TYPE)) + _Q.pack(*ints) + bytes((sensor_id, counter & 0xFF)) + END


class TeapotParser:
    """Decode teapot packets from a byte stream; resynchronise on ``'$'`` after garbage.

    Running totals: :attr:`frames`, :attr:`garbage_bytes` (bytes skipped while looking for a
    packet), :attr:`invalid` (zero or far-from-unit quaternions); :attr:`checksum_errors` stays 0
    (the packet has no checksum: the fixed bytes are its only check). After each :meth:`feed`,
    :attr:`rejects` lists ``Reject(sensor_id, reason)``.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.garbage_bytes = 0
        self.checksum_errors = 0
        self.invalid = 0
        self.rejects: list[Reject] = []

    def reset(self) -> None:
        """Forget buffered bytes (after a reconnect)."""
        self._buf.clear()

    def feed(self, data: bytes | bytearray | memoryview) -> list[TeapotRecord]:
        """Add bytes; return the packets completed by them (never raises on bad input)."""
        buf = self._buf
        buf += data
        out: list[TeapotRecord] = []
        self.rejects = []
        n = len(buf)
        i = 0
        while True:
            j = buf.find(b"$", i)
            if j < 0:
                self.garbage_bytes += n - i
                i = n
                break
            self.garbage_bytes += j - i
            i = j
            if n - i < PACKET_SIZE:
                break
            if buf[i + 1] != PACKET_TYPE or buf[i + 12] != 0x0D or buf[i + 13] != 0x0A:
                i += 1  # a '$' inside garbage or inside a packet's data
                self.garbage_bytes += 1
                continue
            w, x, y, z = _Q.unpack_from(buf, i + 2)
            sid = buf[i + 10]
            counter = buf[i + 11]
            i += PACKET_SIZE
            q = quat_from_q14(w, x, y, z)
            if q is None:
                self.invalid += 1
                self.rejects.append(Reject(sid, "invalid"))
                continue
            self.frames += 1
            out.append(TeapotRecord(sid, None, q, counter))
        if i:
            del buf[:i]
        return out
