"""LatestSampleBuffer: one owner per channel, lock-free consistent snapshots, listeners."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from imumocap.sensors.buffer import LatestSampleBuffer, QueueTap
from imumocap.sensors.sample import Sample

IDENT = (1.0, 0.0, 0.0, 0.0)
HALF = 0.5**0.5


def test_snapshot_before_any_sample_is_empty_and_invalid():
    buf = LatestSampleBuffer([13, 14, 15])
    snap = buf.snapshot()
    assert snap.channels == (13, 14, 15)
    assert snap.samples == (None, None, None)
    q, valid = snap.quaternions()
    assert q.shape == (3, 4)
    np.testing.assert_array_equal(q, np.tile([1.0, 0, 0, 0], (3, 1)))
    assert not valid.any()
    assert math.isinf(snap.age_s(14))


def test_publish_assigns_seq_and_quaternions_come_back_in_requested_order():
    buf = LatestSampleBuffer([13, 14])
    w13 = buf.writer(13)
    w14 = buf.writer(14)
    s0 = w13.publish(IDENT, t_ns=1_000, device_t_us=5)
    s1 = w13.publish((HALF, 0.0, 0.0, HALF), t_ns=2_000)
    w14.publish((0.0, 1.0, 0.0, 0.0), t_ns=3_000)
    assert (s0.seq, s1.seq) == (0, 1)
    assert isinstance(s1, Sample) and s1.channel == 13
    snap = buf.snapshot()
    q, valid = snap.quaternions([14, 13])
    np.testing.assert_allclose(q, [[0, 1, 0, 0], [HALF, 0, 0, HALF]])
    assert valid.tolist() == [True, True]
    assert snap.stats[0].samples == 2
    with pytest.raises(KeyError):
        snap.quaternions([99])


def test_stale_samples_are_invalid():
    buf = LatestSampleBuffer([1, 2])
    buf.writer(1).publish(IDENT, t_ns=0)  # very old
    w2 = buf.writer(2)
    w2.publish(IDENT)
    snap = buf.snapshot()
    _, valid = snap.quaternions(stale_after_s=10.0)
    assert valid.tolist() == [False, True]
    assert snap.age_s(1) > 10.0


def test_one_writer_per_channel():
    buf = LatestSampleBuffer([1])
    w = buf.writer(1)
    with pytest.raises(ValueError, match="already has a writer"):
        buf.writer(1)
    buf.release(w)
    buf.writer(1)
    with pytest.raises(KeyError):
        buf.writer(2)
    with pytest.raises(ValueError, match="distinct"):
        LatestSampleBuffer([1, 1])


def test_rate_over_window_and_device_sequence_gaps():
    buf = LatestSampleBuffer([1])
    w = buf.writer(1)
    for k in range(101):  # 100 intervals of 5 ms = 200 Hz
        w.publish(IDENT, t_ns=10**9 + k * 5_000_000, device_seq=(k * 1 if k < 50 else k + 3) % 256)
    st = buf.snapshot().stats[0]
    assert st.rate_hz == pytest.approx(200.0, rel=1e-9)
    assert st.seq_gaps == 3
    assert st.samples == 101
    # Sample times older than the window drop out of the rate.
    w.publish(IDENT, t_ns=10**9 + 500_000_000 + 2 * 10**9)
    assert buf.snapshot().stats[0].rate_hz == 0.0


def test_counters_are_published_by_the_owner():
    buf = LatestSampleBuffer([1])
    w = buf.writer(1)
    w.count_checksum_error()
    w.count_invalid(2)
    w.count_reconnect()
    st = buf.snapshot().stats[0]
    assert (st.checksum_errors, st.invalid, st.reconnects) == (1, 2, 1)


def test_listener_gets_every_sample_and_a_raising_listener_is_counted():
    buf = LatestSampleBuffer([1])
    tap = QueueTap(buf)

    def bad(_sample):
        raise RuntimeError("boom")

    remove_bad = buf.add_listener(bad)
    w = buf.writer(1)
    for k in range(5):
        w.publish(IDENT, t_ns=k + 1)
    assert [s.seq for s in tap.drain()] == [0, 1, 2, 3, 4]
    assert buf.snapshot().stats[0].listener_errors == 5
    remove_bad()
    tap.close()
    w.publish(IDENT)
    assert tap.drain() == []
    assert buf.snapshot().stats[0].listener_errors == 5


def test_snapshot_is_consistent_under_a_concurrent_writer():
    """Every snapshot slot is one whole sample: its quaternion matches its seq, never torn."""
    buf = LatestSampleBuffer([1, 2])
    writers = [buf.writer(1), buf.writer(2)]
    stop = threading.Event()
    started = threading.Event()

    def q_for(seq: int) -> tuple[float, float, float, float]:
        a = seq * 1e-3
        return (math.cos(a), math.sin(a), 0.0, 0.0)

    def run():
        seq = 0
        started.set()
        while not stop.is_set():
            for w in writers:
                w.publish(q_for(seq), t_ns=seq + 1, device_t_us=seq)
            seq += 1

    t = threading.Thread(target=run)
    t.start()
    assert started.wait(5.0)
    checked = 0
    try:
        while checked < 20_000:
            snap = buf.snapshot()
            for s, st in zip(snap.samples, snap.stats, strict=False):
                if s is None:
                    continue
                assert s.q_ref_sensor == q_for(s.seq)
                assert s.device_t_us == s.seq
                assert st.samples >= 1
                checked += 1
    finally:
        stop.set()
        t.join()
    assert checked >= 20_000
