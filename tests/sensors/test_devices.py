"""Device listing, known USB ids, the probe handshake, and the devices/sim commands."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from imumocap import cli
from imumocap.sensors import devices


@pytest.mark.parametrize(
    ("vid", "pid", "name"),
    [
        (0x2476, 0x1020, "Yost 3-Space Gen-2 wireless dongle"),
        (0x2476, 0x1010, "Yost 3-Space Gen-2 USB sensor"),
        (0x2476, 0x1060, "Yost 3-Space Gen-2 Bluetooth sensor"),
        (0x2476, 0x3010, "Gen-3"),
        (0x2476, 0x2222, "unknown product"),
        (0x0403, 0x6001, ""),
        (None, None, ""),
    ],
)
def test_known_device(vid, pid, name):
    got = devices.known_device(vid, pid)
    assert (name in got) if name else got == ""


def fake_ports(monkeypatch, ports):
    monkeypatch.setattr(devices.list_ports, "comports", lambda: ports)


def test_list_serial_ports_names_yost(monkeypatch):
    fake_ports(
        monkeypatch,
        [
            SimpleNamespace(device="/dev/ttyACM1", vid=0x2476, pid=0x1020, description="3-Space"),
            SimpleNamespace(device="/dev/ttyS0", vid=None, pid=None, description="n/a"),
        ],
    )
    found = devices.list_serial_ports()
    assert [p.device for p in found] == ["/dev/ttyACM1", "/dev/ttyS0"]
    assert found[0].known == "Yost 3-Space Gen-2 wireless dongle"


def test_probe_dongle_and_wired_simulators():
    info = devices.probe("yostsim://dongle?sensors=10")
    assert info["type"] == "DNG"
    assert info["firmware"] == "25Apr2013A00"
    assert info["wireless_channel"] == 13 and info["pan_id"] == 1
    assert sorted(info["logical_ids"]) == list(range(10))
    info = devices.probe("yostsim://wired")
    assert info["type"] == "USB" and "logical_ids" not in info


def test_devices_command_no_ports_is_friendly(monkeypatch, capsys):
    fake_ports(monkeypatch, [])
    assert cli.main(["devices"]) == 0
    assert "No serial ports found" in capsys.readouterr().out


def test_devices_command_lists_and_probes_url(monkeypatch, capsys):
    fake_ports(
        monkeypatch,
        [SimpleNamespace(device="/dev/ttyACM9", vid=0x2476, pid=0x1010, description="")],
    )
    assert cli.main(["devices"]) == 0
    assert "/dev/ttyACM9 [2476:1010]  Yost 3-Space Gen-2 USB sensor" in capsys.readouterr().out
    assert cli.main(["devices", "--url", "yostsim://dongle?sensors=3"]) == 0
    out = capsys.readouterr().out
    assert "type DNG" in out and "wireless channel 13, PAN id 1" in out
    assert "paired sensors (3): 0=10000100, 1=10000101, 2=10000102" in out
    assert cli.main(["devices", "--json", "--url", "yostsim://wired"]) == 0
    (entry,) = json.loads(capsys.readouterr().out)
    assert entry["probe"]["type"] == "USB"


def test_devices_command_bad_url_is_one_line_error(capsys):
    assert cli.main(["devices", "--url", "/dev/nope-nope"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("imumocap: error: cannot open /dev/nope-nope") and err.count("\n") == 1


def test_sim_command_prints_path_and_config(capsys):
    assert cli.main(["sim", "yost-dongle", "--sensors", "2", "--seconds", "0.05"]) == 0
    out = capsys.readouterr().out
    assert "Simulated yost-dongle on /" in out
    assert "ids_to_channels: {0: 13, 1: 14}" in out
    assert cli.main(["sim", "line", "--motion", "nope", "--seconds", "0"]) == 3
