"""``imumocap vmc``: the demo performer streamed to a python-osc receiver; limits and errors."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np
import pytest
from pythonosc import dispatcher, osc_server

from imumocap import cli
from imumocap.commands import vmc as vmc_cmd
from imumocap.io import vmc
from imumocap.skeleton.model import Skeleton
from imumocap.skeleton.pose import PoseSequence


@pytest.fixture
def receiver():
    counts = {"frames": 0, "bones": 0}
    lock = threading.Lock()

    def on_time(_address, *_args):
        with lock:
            counts["frames"] += 1

    def on_bone(_address, *_args):
        with lock:
            counts["bones"] += 1

    d = dispatcher.Dispatcher()
    d.map(vmc.ADDR_TIME, on_time)
    d.map(vmc.ADDR_BONE, on_bone)
    server = osc_server.ThreadingOSCUDPServer(("127.0.0.1", 0), d)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05},
                              daemon=True)  # fmt: skip
    thread.start()
    yield server.server_address[1], counts, lock
    server.shutdown()
    server.server_close()


def test_demo_streams_to_a_receiver(receiver, capsys):
    port, counts, lock = receiver
    rc = cli.main(["vmc", "--source", "demo", "--repeat", "1", "--speed", "0", "--fps", "30",
                   "--seconds", "2", "--port", str(port)])  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    # frames at t = 0, 1/30, ..., 2.0 s: 61 of them
    assert "sent 61 frames" in out
    deadline = threading.Event()
    for _ in range(100):
        with lock:
            if counts["frames"] >= 61:
                break
        deadline.wait(0.02)
    with lock:
        assert counts["frames"] == 61  # loopback UDP at this rate loses nothing
        assert counts["bones"] == 61 * len(vmc.UNITY_BONES)


class _Sink:
    def __init__(self):
        self.times = []

    def send(self, pose, t_s):
        self.times.append(t_s)


def _solved(n, rate_hz):
    t = np.arange(n) / rate_hz
    q = np.tile([1.0, 0, 0, 0], (n, 10, 1))
    poses = PoseSequence(t, q, np.zeros((n, 15, 3)), np.zeros(n, dtype=np.int8))
    return SimpleNamespace(poses=poses, rate_hz=rate_hz, skeleton=Skeleton.from_body())


def test_stream_loops_and_stops_at_seconds():
    sink = _Sink()
    sent, _wall = vmc_cmd.stream(_solved(10, 10.0), sink, speed=0, loop=True, seconds=2.5)
    # one lap lasts 1.0 s (10 frames of 0.1 s); t = 0.0 ... 2.5 inclusive
    assert (
        sent == 26 and sink.times[10] == pytest.approx(1.0) and sink.times[-1] == pytest.approx(2.5)
    )
    sink = _Sink()
    assert vmc_cmd.stream(_solved(10, 10.0), sink, speed=0)[0] == 10


def test_stream_stops_on_the_event():
    stop = threading.Event()
    stop.set()
    assert vmc_cmd.stream(_solved(10, 10.0), _Sink(), speed=1.0, stop=stop)[0] == 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["vmc"], "give a recording REC or --source demo"),
        (["vmc", "a.imurec", "--source", "demo"], "one of them"),
        (["vmc", "missing.imurec"], "no such file"),
        (["vmc", "--source", "demo", "--speed", "-1"], "--speed"),
        (["vmc", "--source", "demo", "--fps", "0.5"], "--fps"),
        (["vmc", "--source", "demo", "--port", "0"], "port must be 1-65535"),
    ],
)
def test_mistakes_are_one_line_errors(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) != 0
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
