"""The sensors config section: ports, axis remaps and their validation."""

from __future__ import annotations

import pytest

from imumocap import config
from imumocap.errors import ConfigError
from imumocap.sensors.params import PortParams, SensorsParams, parse_axis_remap


def test_axis_remap_matrices():
    assert parse_axis_remap("+x+y+z") == ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    assert parse_axis_remap("+y-x+z") == ((0, 1, 0), (-1, 0, 0), (0, 0, 1))
    assert parse_axis_remap(" -X-Y+Z ") == ((-1, 0, 0), (0, -1, 0), (0, 0, 1))


@pytest.mark.parametrize(
    ("text", "message"),
    [("+x+y-z", "mirror"), ("+x+x+z", "each of x, y, z once"), ("xyz", "must look like")],
)
def test_axis_remap_rejects(text, message):
    with pytest.raises(ValueError, match=message):
        parse_axis_remap(text)


def test_port_validation():
    p = PortParams(url="/dev/ttyACM0", ids_to_channels={0: 13, 1: 14})
    assert p.channels() == (13, 14)
    assert PortParams(url="x", channel=5).channels() == (5,)
    with pytest.raises(ValueError, match="url"):
        PortParams(channel=1)
    with pytest.raises(ValueError, match="either channel"):
        PortParams(url="x")
    with pytest.raises(ValueError, match="0-14"):
        PortParams(url="x", ids_to_channels={15: 1})
    with pytest.raises(ValueError, match="share a channel"):
        PortParams(url="x", ids_to_channels={0: 1, 1: 1})
    with pytest.raises(ValueError, match="fed by two ports"):
        SensorsParams(ports=(PortParams(url="a", channel=1), PortParams(url="b", channel=1)))


def test_ports_load_from_yaml(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text(
        "schema_version: 1\nsensors:\n  source: ports\n  ports:\n"
        "    - url: yostsim://dongle\n      ids_to_channels: {0: 13, 1: 14}\n"
        "    - url: /dev/ttyUSB0\n      protocol: line\n      csv_order: xyzw\n      channel: 15\n"
    )
    cfg = config.load(f)
    a, b = cfg.sensors.ports
    assert a.ids_to_channels == {0: 13, 1: 14} and a.protocol == "yost2"
    assert (b.protocol, b.csv_order, b.channel) == ("line", "xyzw", 15)
    f.write_text(
        "schema_version: 1\nsensors:\n  ports:\n    - url: a\n      channel: 1\n"
        "      axis_remap: '+x+y-z'\n"
    )
    with pytest.raises(ConfigError, match="mirror"):
        config.load(f)
