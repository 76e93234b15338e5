"""Parameters of the sensor sources (the ``sensors`` section). Extended by the sensors layer."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Literal

#: A dongle has 15 logical-id slots.
MAX_LOGICAL_ID = 14

_AXIS = re.compile(r"^([+-])([xyz])([+-])([xyz])([+-])([xyz])$")


def parse_axis_remap(text: str) -> tuple[tuple[int, ...], ...]:
    """The 3x3 signed permutation matrix ``M`` of an axis-remap string (``v_world = M v_device``).

    ``"+y-x+z"`` means world x = +device y, world y = -device x, world z = +device z. The
    determinant must be +1 (a rotation; a mirror would turn right-handed readings left-handed).
    Raises ``ValueError`` naming the string otherwise.
    """
    m = _AXIS.match(text.strip().lower())
    if not m:
        raise ValueError(f"axis_remap must look like '+x+y+z' or '+y-x+z', got {text!r}")
    signs = [1 if m.group(i) == "+" else -1 for i in (1, 3, 5)]
    axes = ["xyz".index(m.group(i)) for i in (2, 4, 6)]
    if sorted(axes) != [0, 1, 2]:
        raise ValueError(f"axis_remap must name each of x, y, z once, got {text!r}")
    rows = tuple(tuple(signs[r] if c == axes[r] else 0 for c in range(3)) for r in range(3))
    a, b, c = rows
    det = (
        a[0] * (b[1] * c[2] - b[2] * c[1])
        - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
    )
    if det != 1:
        raise ValueError(f"axis_remap {text!r} is a mirror (determinant -1); it must be a rotation")
    return rows


@dataclass(frozen=True)
class PortParams:
    #: pyserial URL or device path: ``/dev/ttyACM0``, ``socket://host:port``, ``loop://``,
    #: ``yostsim://dongle?sensors=10`` (the built-in simulator), ...
    url: str = ""
    #: Wire protocol on this port.
    protocol: Literal["yost2", "line"] = "yost2"
    baudrate: int = field(default=115200, metadata={"min": 1200, "max": 4_000_000})
    #: Signed axis permutation from the device's axes to the world's, e.g. ``"+x+y+z"`` (identity)
    #: or ``"+y-x+z"``; determinant must be +1.
    axis_remap: str = "+x+y+z"
    #: Logical id (dongle) or sensor id (line protocol) to channel; empty for a wired sensor,
    #: which feeds ``channel``. A ``yost2`` port with ids here is driven as a wireless dongle.
    ids_to_channels: dict[int, int] = field(default_factory=dict)
    channel: int = field(default=-1, metadata={"min": -1, "max": 255})
    #: Yost: stream the tared quaternion (command 0x00) instead of the untared one (0x06).
    tared: bool = False
    #: Yost: streaming rate asked of each sensor (interval = 1/rate).
    rate_hz: float = field(default=200.0, metadata={"min": 1.0, "max": 1000.0, "unit": "Hz"})
    #: Yost: also enable the header's data-checksum field (bit 0x08) and check it.
    header_checksum: bool = False
    #: Line protocol: component order of plain CSV lines (``$Q`` lines name their own order).
    csv_order: Literal["wxyz", "xyzw"] = "wxyz"

    def __post_init__(self) -> None:
        if not self.url:
            raise ValueError("every port needs a url (device path or pyserial URL)")
        parse_axis_remap(self.axis_remap)
        if not self.ids_to_channels and self.channel < 0:
            raise ValueError(
                f"port {self.url}: give either channel (one sensor) or ids_to_channels"
            )
        if self.protocol == "yost2":
            bad = [i for i in self.ids_to_channels if not 0 <= i <= MAX_LOGICAL_ID]
            if bad:
                raise ValueError(f"port {self.url}: Yost logical ids must be 0-14, got {bad}")
        chans = list(self.ids_to_channels.values())
        if len(set(chans)) != len(chans):
            raise ValueError(f"port {self.url}: two ids share a channel: {self.ids_to_channels}")

    def channels(self) -> tuple[int, ...]:
        """Channels this port feeds."""
        if self.ids_to_channels:
            return tuple(self.ids_to_channels.values())
        return (self.channel,)


@dataclass(frozen=True)
class SensorsParams:
    #: ``demo``: the built-in demo performer (no hardware); ``ports``: the ports below.
    source: Literal["demo", "ports"] = "demo"
    ports: tuple[PortParams, ...] = ()
    #: A channel with no sample for this long is shown as stale.
    stale_after_s: float = field(default=0.25, metadata={"min": 0.01, "max": 60.0, "unit": "s"})
    #: Longest wait between two attempts to reopen a failed port (the wait doubles up to this).
    reconnect_max_s: float = field(default=2.0, metadata={"min": 0.05, "max": 60.0, "unit": "s"})

    def __post_init__(self) -> None:
        seen: dict[int, str] = {}
        for p in self.ports:
            for ch in p.channels():
                if ch in seen:
                    raise ValueError(f"channel {ch} is fed by two ports: {seen[ch]} and {p.url}")
                seen[ch] = p.url
