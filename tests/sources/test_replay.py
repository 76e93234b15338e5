"""Replay of recordings into the latest-sample buffer: timing on a fake clock, fast mode, events."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from imumocap.io.recording import Recorder, Recording, read_recording
from imumocap.sensors.buffer import LatestSampleBuffer
from imumocap.sensors.sample import Sample
from imumocap.sources.replay import ReplaySource

ORIGIN_S = 5.0  # the recording's first sample is at t_s = 5 (any origin must work)
CLOCK0_S = 1000.0


def _recording(n_per: int = 100, rate_hz: float = 100.0, channels=(13, 14, 15), events=()):
    rng = np.random.default_rng(11)
    t, ch = [], []
    for i in range(n_per):
        for k, c in enumerate(channels):
            # Channels staggered by 1 ms, as separate sensors are.
            t.append(ORIGIN_S + i / rate_hz + k * 0.001)
            ch.append(c)
    q = rng.normal(size=(len(t), 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    accel = rng.normal(size=(len(t), 3))
    accel[::2] = np.nan
    return Recording.from_arrays(t, ch, q, accel=accel, events=events)


class FakeClock:
    def __init__(self, t: float = CLOCK0_S) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _collect(buffer: LatestSampleBuffer) -> list[Sample]:
    got: list[Sample] = []
    buffer.add_listener(got.append)
    return got


@pytest.mark.parametrize("speed", [1.0, 2.0, 0.5])
def test_fake_clock_publishes_the_right_samples_at_the_right_times(speed: float) -> None:
    rec = _recording()
    clock = FakeClock()
    src = ReplaySource(rec, speed=speed, clock=clock)
    got = _collect(src.buffer)
    assert src.progress().state == "ready"
    rel = rec.t_s - ORIGIN_S
    order = np.argsort(rec.t_s, kind="stable")
    for step in (0.0, 0.0123, 0.25, 0.25, 0.5, 0.999, 2.0):
        clock.t = CLOCK0_S + step
        src.pump()
        due = order[rel[order] <= step * speed + 1e-12]
        assert len(got) == due.shape[0], step
        # Exactly the due rows, in time order, stamped at their mapped clock instants.
        assert [s.channel for s in got] == rec.channel[due].tolist()
        assert [s.q_ref_sensor for s in got] == [tuple(q) for q in rec.q_ref_sensor[due].tolist()]
        expected_ns = [round((CLOCK0_S + r / speed) * 1e9) for r in rel[due]]
        assert [s.t_ns for s in got] == expected_ns
    assert src.progress().state == "finished"
    assert src.progress().published == len(rec)
    # The latest slot of each channel is its last recorded sample; absent accel stays absent.
    for c in rec.channels():
        last = np.flatnonzero(rec.channel == c)[-1]
        s = src.buffer.latest(c)
        assert s is not None and s.q_ref_sensor == tuple(rec.q_ref_sensor[last])
        assert (s.accel is None) == bool(np.isnan(rec.accel[last]).all())
    # Rates seen by the buffer are the recording's rate in replay-clock terms.
    stats = src.buffer.snapshot().stats
    assert all(abs(st.rate_hz - 100.0 * speed) < 1e-6 * speed for st in stats)


def test_first_pump_begins_replay_at_that_instant() -> None:
    rec = _recording(n_per=10)
    src = ReplaySource(rec, clock=FakeClock(50.0))
    assert src.pump(77.0) == 1  # only the first sample (channel 13 at relative time 0)
    assert src.buffer.latest(13).t_ns == 77_000_000_000
    assert src.buffer.latest(14) is None
    assert src.pump(77.0015) == 1  # channel 14 at +1 ms
    assert src.next_due_s() == pytest.approx(77.002)


def test_fast_mode_publishes_everything_in_order() -> None:
    rec = _recording(n_per=500)
    src = ReplaySource(rec, speed=None, clock=FakeClock())
    got = _collect(src.buffer)
    assert src.pump() == len(rec)
    assert len(got) == len(rec)
    t = [s.t_ns for s in got]
    assert t == sorted(t)
    # Stamped on the original spacing from the start instant.
    assert t[-1] - t[0] == round((rec.t_s.max() - rec.t_s.min()) * 1e9)
    assert src.progress().state == "finished" and src.pump() == 0


def test_thread_fast_mode_publishes_all() -> None:
    rec = _recording(n_per=2000)
    src = ReplaySource(rec, speed=None)
    got = _collect(src.buffer)
    src.start()
    assert src.wait(30.0)
    src.stop()
    assert len(got) == len(rec)


def test_thread_real_time_replay() -> None:
    rec = _recording(n_per=20, rate_hz=100.0)  # 0.2 s
    src = ReplaySource(rec, speed=1.0)
    got = _collect(src.buffer)
    t_start = time.monotonic_ns()
    src.start()
    with pytest.raises(RuntimeError, match="own thread"):
        src.pump()
    assert src.wait(30.0)
    src.stop()
    assert len(got) == len(rec)
    span_ns = got[-1].t_ns - got[0].t_ns
    assert span_ns == pytest.approx((rec.t_s.max() - ORIGIN_S) * 1e9, abs=10)
    # Stamps are on the monotonic clock and published no earlier than due.
    assert got[0].t_ns >= t_start
    assert time.monotonic_ns() >= got[-1].t_ns


def test_loop_starts_again_one_interval_after_the_end() -> None:
    rec = _recording(n_per=10, rate_hz=10.0, channels=(13,))  # samples at 0.0..0.9 s
    clock = FakeClock()
    src = ReplaySource(rec, clock=clock, loop=True)
    got = _collect(src.buffer)
    for step in np.arange(0.0, 2.06, 0.05):  # period 1.0 s: passes 0, 1 and the start of 2
        src.pump(CLOCK0_S + step)
    assert len(got) == 21
    rel = [(s.t_ns - round(CLOCK0_S * 1e9)) / 1e9 for s in got]
    np.testing.assert_allclose(rel, np.concatenate([np.arange(20) * 0.1, [2.0]]), atol=1e-9)
    assert src.progress().loops == 2 and src.progress().state == "playing"
    # After a long pause it does not replay every missed pass: at most the one before now.
    src.pump(CLOCK0_S + 100.05)
    assert 21 < len(got) <= 21 + 10 + 1
    assert got[-1].t_ns == round((CLOCK0_S + 100.0) * 1e9)
    assert src.progress().loops == 100


def test_events_are_replayed_in_order_on_the_replay_clock() -> None:
    events = [
        (ORIGIN_S + 0.305, "sample", {"pose": "attention"}),
        (ORIGIN_S - 0.5, "phase", {"name": "attention"}),  # before the first sample
        (ORIGIN_S + 0.6, "disconnect", {"channel": 14}),
    ]
    rec = _recording(n_per=100, events=events)
    log: list[tuple] = []
    clock = FakeClock()
    src = ReplaySource(
        rec, speed=2.0, clock=clock, on_event=lambda t, k, d: log.append(("event", t, k))
    )
    src.buffer.add_listener(lambda s: log.append(("data", s.t_ns / 1e9, s.channel)))
    # Replay begins with the earliest thing recorded: the phase event, 0.5 s before samples.
    src.pump(CLOCK0_S)
    assert log == [("event", CLOCK0_S, "phase")]
    assert src.poll_events() == [(CLOCK0_S, "phase", {"name": "attention"})]
    t_pose = CLOCK0_S + (0.5 + 0.305) / 2.0
    src.pump(t_pose)
    assert log[-1] == ("event", pytest.approx(t_pose), "sample")
    assert [e[1] for e in src.poll_events()] == ["sample"]
    # Samples up to the pose event came before it, on the same clock.
    data = [e for e in log if e[0] == "data"]
    assert data and all(t < t_pose for _k, t, _c in data)
    src.pump(CLOCK0_S + 10.0)
    i = next(i for i, e in enumerate(log) if e[0] == "event" and e[2] == "disconnect")
    t_disc = CLOCK0_S + (0.5 + 0.6) / 2.0
    assert log[i][1] == pytest.approx(t_disc)
    assert all(e[1] < t_disc for e in log[:i]) and all(e[1] >= t_disc for e in log[i + 1 :])
    assert [e[1] for e in src.poll_events()] == ["disconnect"]
    assert src.progress().events == 3


def test_recorded_calibration_times_drive_the_replay_clock(tmp_path: Path) -> None:
    """A recording's wizard events come back at the same offsets from its samples."""
    t0 = 10**12
    path = tmp_path / "cal.imurec"
    with Recorder(path, start_ns=t0) as r:
        for i in range(1300):
            r.add_sample(Sample(13, t0 + i * 10_000_000, (1.0, 0.0, 0.0, 0.0), i))
        for pose, t in (("attention", 4.0), ("tpose", 8.0), ("attention_final", 12.0)):
            r.add_wizard_event(("sample", pose, t0 / 1e9 + t))
    rec = read_recording(path)
    src = ReplaySource(rec, clock=FakeClock(0.0))
    src.pump(0.0)
    src.pump(100.0)
    got = {d["pose"]: t for t, k, d in src.poll_events()}
    assert got == pytest.approx({"attention": 4.0, "tpose": 8.0, "attention_final": 12.0})


def test_advance_to_steps_on_recording_time() -> None:
    rec = _recording(n_per=100)
    src = ReplaySource(rec, speed=1.0, clock=FakeClock())
    got = _collect(src.buffer)
    src.advance_to(0.1)
    assert len(got) == int(np.sum(rec.t_s - ORIGIN_S <= 0.1 + 1e-12))
    assert src.progress().position_s == pytest.approx(0.1)


def test_shared_buffer_missing_channel_is_skipped_and_stop_releases() -> None:
    rec = _recording(n_per=10)
    buffer = LatestSampleBuffer([13, 14, 16])
    src = ReplaySource(rec, speed=None, buffer=buffer, clock=FakeClock())
    src.pump()
    assert src.progress().skipped_channels == 10  # channel 15 is not in the buffer
    assert buffer.latest(16) is None and buffer.latest(13) is not None
    src.stop()
    assert src.progress().state == "stopped"
    with pytest.raises(RuntimeError, match="stopped"):
        src.pump()
    again = ReplaySource(rec, speed=None, buffer=buffer, clock=FakeClock())  # writers free again
    assert again.pump() == 20


def test_status_is_one_entry_like_other_sources() -> None:
    from imumocap.sensors.source import SampleSource

    src = ReplaySource(_recording(n_per=3), clock=FakeClock())
    assert isinstance(src, SampleSource)
    (entry,) = src.status()
    assert entry == src.progress() and entry.state == "ready" and entry.total == 9


def test_bad_arguments() -> None:
    rec = _recording(n_per=2)
    with pytest.raises(ValueError, match="speed"):
        ReplaySource(rec, speed=0.0)
    with pytest.raises(ValueError, match="speed"):
        ReplaySource(rec, speed=float("nan"))
    empty = Recording.from_arrays([], [], np.zeros((0, 4)))
    with pytest.raises(ValueError, match="no duration"):
        ReplaySource(empty, loop=True)
    src = ReplaySource(empty, clock=FakeClock())
    assert src.pump() == 0 and src.progress().state == "finished"
