"""One sensor reading, as it crosses from a reader thread to the rest of the app."""

from __future__ import annotations

from typing import NamedTuple

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


class Sample(NamedTuple):
    """An immutable sensor reading (a tuple: published by one reference assignment).

    ``q_ref_sensor`` is the orientation as the sensor reports it, in the sensor's own reference
    frame, already converted from wire order to ``(w, x, y, z)`` and checked to be a finite unit
    quaternion by the parser; no calibration is applied.
    """

    #: Sensor channel (see the ``channels`` config: bone to channel).
    channel: int
    #: Receive time, ``time.monotonic_ns()`` of the reader when the bytes were complete.
    t_ns: int
    #: Orientation as reported, (w, x, y, z).
    q_ref_sensor: Quat
    #: Per-channel sequence number assigned by the reader (0, 1, 2, ...), to count gaps.
    seq: int = 0
    #: The device's own timestamp in microseconds, where the protocol has one.
    device_t_us: int | None = None
    #: Accelerometer, m/s^2, sensor frame, where the device sends one.
    accel: Vec3 | None = None
    #: Gyroscope, rad/s, sensor frame, where the device sends one.
    gyro: Vec3 | None = None
