"""PortsSource: every configured port into one buffer, behind the SampleSource interface."""

from __future__ import annotations

import pytest

from imumocap.bones import BONES
from imumocap.config import DEFAULT_CHANNELS
from imumocap.errors import ConfigError
from imumocap.sensors.params import PortParams, SensorsParams
from imumocap.sensors.source import PortsSource, SampleSource


def test_ports_source_streams_all_bones(waiter_for):
    ports = (
        PortParams(url="yostsim://dongle?sensors=9", ids_to_channels={i: 14 + i for i in range(9)}),
        PortParams(url="yostsim://wired", channel=13),
    )
    src = PortsSource(SensorsParams(source="ports", ports=ports), DEFAULT_CHANNELS)
    assert isinstance(src, SampleSource)
    assert src.buffer.channels == tuple(DEFAULT_CHANNELS[b] for b in BONES)
    waiter = waiter_for(src.buffer)
    with src:
        assert waiter.wait_more(src.buffer.channels, 10), src.status()
        status = src.status()
    assert [s.state for s in status] == ["streaming", "streaming"]
    assert [s.state for s in src.status()] == ["stopped", "stopped"]
    _, valid = src.buffer.snapshot().quaternions()
    assert valid.all()


def test_ports_source_config_mistakes():
    with pytest.raises(ConfigError, match="no ports configured"):
        PortsSource(SensorsParams(source="ports"), DEFAULT_CHANNELS)
    ports = (PortParams(url="yostsim://wired", channel=99),)
    with pytest.raises(ConfigError, match=r"channel\(s\) \[99\]"):
        PortsSource(SensorsParams(source="ports", ports=ports), DEFAULT_CHANNELS)
