"""Parameters of the sensor sources (the ``sensors`` section). Extended by the sensors layer."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class PortParams:
    #: pyserial URL or device path: ``/dev/ttyACM0``, ``socket://host:port``, ``loop://``, ...
    url: str = ""
    #: Wire protocol on this port.
    protocol: Literal["yost2", "line"] = "yost2"
    baudrate: int = field(default=115200, metadata={"min": 1200, "max": 4_000_000})
    #: Signed axis permutation from the device's axes to the world's, e.g. ``"+x+y+z"`` (identity)
    #: or ``"+y-x+z"``; determinant must be +1.
    axis_remap: str = "+x+y+z"
    #: Logical id (dongle) or sensor id (line protocol) to channel; empty for a wired sensor,
    #: which feeds ``channel``.
    ids_to_channels: dict[int, int] = field(default_factory=dict)
    channel: int = field(default=-1, metadata={"min": -1, "max": 255})


@dataclass(frozen=True)
class SensorsParams:
    #: ``demo``: the built-in demo performer (no hardware); ``ports``: the ports below.
    source: Literal["demo", "ports"] = "demo"
    ports: tuple[PortParams, ...] = ()
    #: A channel with no sample for this long is shown as stale.
    stale_after_s: float = field(default=0.25, metadata={"min": 0.01, "max": 60.0, "unit": "s"})
