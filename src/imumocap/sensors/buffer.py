"""The lock-free latest-sample buffer between reader threads and the frame loop.

One slot per sensor channel. Each channel has exactly one owner: the reader thread of the port it
arrives on, which holds that channel's :class:`ChannelWriter`. A writer publishes a new immutable
:class:`~imumocap.sensors.sample.Sample` (and a new immutable :class:`ChannelStats`) by one
reference assignment into a list slot, so a reader of the slot sees either the old tuple or the new
one, never a mixture (house style rule 9). The frame loop calls :meth:`LatestSampleBuffer.snapshot`,
which copies the slot lists into tuples without taking a lock and without waiting on any sensor: a
stalled sensor only makes its own slot stale.

A recorder that needs *every* sample, not just the latest, registers a listener with
:meth:`LatestSampleBuffer.add_listener`; it is called on the reader thread and must not block
(``queue.SimpleQueue.put`` is the intended use, see :class:`QueueTap`).
"""

from __future__ import annotations

import math
import queue
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imumocap.sensors.sample import Quat, Sample, Vec3

#: Window over which a channel's sample rate is measured.
RATE_WINDOW_S = 1.0
#: At most this many receive times are kept per channel for the rate (bounds memory at high rates).
RATE_WINDOW_MAX_SAMPLES = 1024

Listener = Callable[[Sample], None]


class ChannelStats(NamedTuple):
    """Counters of one channel, published as one immutable tuple by the channel's owner thread."""

    #: Samples published so far.
    samples: int = 0
    #: Sample rate over the last :data:`RATE_WINDOW_S` seconds of receive times (0 until two).
    rate_hz: float = 0.0
    #: Receive time of the newest sample (``time.monotonic_ns``), 0 before the first one.
    last_t_ns: int = 0
    #: Samples missing according to the device's sequence numbers or timestamps, where it has them.
    seq_gaps: int = 0
    #: Frames for this channel rejected for a bad checksum.
    checksum_errors: int = 0
    #: Frames for this channel rejected for a NaN, infinite, zero or far-from-unit quaternion.
    invalid: int = 0
    #: Times the port this channel arrives on was reopened after a failure.
    reconnects: int = 0
    #: Listener calls that raised (the listener is kept; the reader never dies of it).
    listener_errors: int = 0


class Snapshot(NamedTuple):
    """An immutable picture of every channel at one instant (see :meth:`LatestSampleBuffer.snapshot`)."""

    #: Channel numbers, in the buffer's order.
    channels: tuple[int, ...]
    #: Newest sample of each channel (``None`` before the first), in ``channels`` order.
    samples: tuple[Sample | None, ...]
    #: Counters of each channel, in ``channels`` order.
    stats: tuple[ChannelStats, ...]
    #: ``time.monotonic_ns()`` when the snapshot was taken.
    t_ns: int

    def sample(self, channel: int) -> Sample | None:
        """Newest sample of ``channel`` (``None`` if none yet). ``KeyError`` for unknown channels."""
        try:
            return self.samples[self.channels.index(channel)]
        except ValueError:
            raise KeyError(channel) from None

    def age_s(self, channel: int) -> float:
        """Seconds since ``channel``'s newest sample arrived (``inf`` if none yet)."""
        s = self.sample(channel)
        return math.inf if s is None else (self.t_ns - s.t_ns) * 1e-9

    def ages_s(self) -> tuple[float, ...]:
        """:meth:`age_s` of every channel, in ``channels`` order."""
        return tuple(math.inf if s is None else (self.t_ns - s.t_ns) * 1e-9 for s in self.samples)

    def quaternions(
        self, channel_order: Sequence[int] | None = None, stale_after_s: float | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Orientations of the given channels as one array.

        Parameters
        ----------
        channel_order : sequence of int, optional
            Channels to return, in this order (default: ``channels``).
        stale_after_s : float, optional
            A sample older than this counts as invalid.

        Returns
        -------
        q_ref_sensor : ndarray (n, 4)
            Unit quaternions (w, x, y, z) as reported; identity where ``valid`` is false.
        valid : ndarray (n,) of bool
            True where the channel has a (fresh enough) sample.
        """
        order = self.channels if channel_order is None else tuple(channel_order)
        index = {ch: i for i, ch in enumerate(self.channels)}
        q = np.zeros((len(order), 4))
        q[:, 0] = 1.0
        valid = np.zeros(len(order), dtype=bool)
        for k, ch in enumerate(order):
            i = index.get(ch)
            if i is None:
                raise KeyError(f"channel {ch} is not in this buffer (channels {self.channels})")
            s = self.samples[i]
            if s is None:
                continue
            if stale_after_s is not None and (self.t_ns - s.t_ns) * 1e-9 > stale_after_s:
                continue
            q[k] = s.q_ref_sensor
            valid[k] = True
        return q, valid


class ChannelWriter:
    """The single-owner publisher of one channel. Only one thread may call its methods.

    It keeps the channel's mutable bookkeeping (sequence counter, recent receive times) to itself
    and publishes immutable tuples into the buffer.
    """

    def __init__(self, buffer: LatestSampleBuffer, index: int, channel: int) -> None:
        self._buffer = buffer
        self._index = index
        self.channel = channel
        self._seq = 0
        self._times: deque[int] = deque(maxlen=RATE_WINDOW_MAX_SAMPLES)
        self._stats = ChannelStats()
        self._last_device_seq: int | None = None

    @property
    def stats(self) -> ChannelStats:
        return self._stats

    def publish(
        self,
        q_ref_sensor: Quat,
        t_ns: int | None = None,
        device_t_us: int | None = None,
        accel: Vec3 | None = None,
        gyro: Vec3 | None = None,
        device_seq: int | None = None,
        device_seq_modulo: int = 256,
        missed: int = 0,
    ) -> Sample:
        """Publish one already-validated reading; returns the :class:`Sample` it became.

        ``device_seq`` is a device-side packet counter (wrapping at ``device_seq_modulo``) used
        to count gaps; alternatively the caller says how many samples it knows were ``missed``
        just before this one (e.g. from device timestamps). The per-channel ``seq`` of the
        sample is always assigned here.
        """
        if t_ns is None:
            t_ns = time.monotonic_ns()
        sample = Sample(self.channel, t_ns, q_ref_sensor, self._seq, device_t_us, accel, gyro)
        self._seq += 1
        gaps = self._stats.seq_gaps + missed
        if device_seq is not None:
            if self._last_device_seq is not None:
                gaps += (device_seq - self._last_device_seq - 1) % device_seq_modulo
            self._last_device_seq = device_seq
        times = self._times
        times.append(t_ns)
        horizon = t_ns - int(RATE_WINDOW_S * 1e9)
        while times[0] < horizon:
            times.popleft()
        span = times[-1] - times[0]
        rate = (len(times) - 1) * 1e9 / span if span > 0 else 0.0
        st = self._stats
        new = st._replace(samples=st.samples + 1, rate_hz=rate, last_t_ns=t_ns, seq_gaps=gaps)
        self._stats = new
        buf = self._buffer
        buf._samples[self._index] = sample  # one reference assignment each (rule 9)
        buf._stats[self._index] = new
        for listener in buf._listeners:
            try:
                listener(sample)
            except Exception:
                self._count(listener_errors=1)
        return sample

    def _count(self, **increments: int) -> None:
        st = self._stats
        new = st._replace(**{k: getattr(st, k) + v for k, v in increments.items()})
        self._stats = new
        self._buffer._stats[self._index] = new

    def count_checksum_error(self, n: int = 1) -> None:
        self._count(checksum_errors=n)

    def count_invalid(self, n: int = 1) -> None:
        self._count(invalid=n)

    def count_reconnect(self) -> None:
        self._count(reconnects=1)


class LatestSampleBuffer:
    """One slot per channel holding the newest :class:`Sample`; snapshots never wait.

    Parameters
    ----------
    channels : iterable of int
        The channel numbers, in the order snapshots report them (e.g. bone order).
    """

    def __init__(self, channels: Iterable[int]) -> None:
        chans = tuple(int(c) for c in channels)
        if len(set(chans)) != len(chans):
            raise ValueError(f"channels must be distinct, got {chans}")
        self.channels: tuple[int, ...] = chans
        self._index = {ch: i for i, ch in enumerate(chans)}
        self._samples: list[Sample | None] = [None] * len(chans)
        self._stats: list[ChannelStats] = [ChannelStats()] * len(chans)
        self._writers: dict[int, ChannelWriter] = {}
        self._listeners: tuple[Listener, ...] = ()

    def writer(self, channel: int) -> ChannelWriter:
        """The one writer of ``channel``; asking twice is an error (one owner per channel)."""
        if channel not in self._index:
            raise KeyError(f"channel {channel} is not in this buffer (channels {self.channels})")
        if channel in self._writers:
            raise ValueError(f"channel {channel} already has a writer (one owner per channel)")
        w = ChannelWriter(self, self._index[channel], channel)
        self._writers[channel] = w
        return w

    def release(self, writer: ChannelWriter) -> None:
        """Give up ownership of a channel so that another writer may be made for it."""
        if self._writers.get(writer.channel) is writer:
            del self._writers[writer.channel]

    def snapshot(self) -> Snapshot:
        """All slots at once, without locks. Each slot is an immutable tuple.

        Samples and stats are copied one after the other, so a channel's stats may be one
        sample behind its sample; each item is whole, never a mixture of two updates.
        """
        # tuple(list) copies under the GIL in one C call; each item is itself immutable.
        return Snapshot(
            self.channels, tuple(self._samples), tuple(self._stats), time.monotonic_ns()
        )

    def latest(self, channel: int) -> Sample | None:
        return self._samples[self._index[channel]]

    def add_listener(self, listener: Listener) -> Callable[[], None]:
        """Call ``listener(sample)`` on the reader thread for every published sample.

        The listener must return quickly and never block (put the sample on a queue). Returns a
        function that removes it again.
        """
        self._listeners = (*self._listeners, listener)  # rebind, never mutate in place

        def remove() -> None:
            self._listeners = tuple(x for x in self._listeners if x is not listener)

        return remove


class QueueTap:
    """A listener that puts every sample on an unbounded ``queue.SimpleQueue`` (never blocks).

    >>> tap = QueueTap(buffer)        # doctest: +SKIP
    >>> sample = tap.queue.get()      # doctest: +SKIP
    """

    def __init__(self, buffer: LatestSampleBuffer) -> None:
        self.queue: queue.SimpleQueue[Sample] = queue.SimpleQueue()
        self._remove = buffer.add_listener(self.queue.put)

    def close(self) -> None:
        self._remove()

    def drain(self) -> list[Sample]:
        out = []
        while True:
            try:
                out.append(self.queue.get_nowait())
            except queue.Empty:
                return out
