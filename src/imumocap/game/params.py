"""Parameters of the laser-target game (the ``game`` section)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class GameParams:
    #: Forearm and upper-arm pointing vectors with a dot product above this make a straight arm
    #: (paper IV.G: 0.95).
    straight_dot: float = field(default=0.95, metadata={"min": 0.0, "max": 1.0})
    #: Upper-arm pointing vector and shoulder-to-target unit vector with a dot product above this
    #: aim at the target (paper IV.G: 0.975).
    aimed_dot: float = field(default=0.975, metadata={"min": 0.0, "max": 1.0})
    #: Seconds between a hit and the next target appearing ("a few seconds").
    respawn_s: float = field(default=2.0, metadata={"min": 0.0, "max": 60.0, "unit": "s"})
    #: Targets start to move after this many hits (paper: three).
    moving_after_hits: int = field(default=3, metadata={"min": 0, "max": 1000})
