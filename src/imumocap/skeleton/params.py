"""Parameters of the foot-anchored solver (the ``solver`` section)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class SolverParams:
    #: The free foot must be this much lower than the planted one before the plant switches
    #: (paper IV.F.2: 0.0005 Unity units, here metres).
    planted_epsilon_m: float = field(default=0.0005, metadata={"min": 0.0, "max": 0.1, "unit": "m"})
    #: Fraction of the planted foot's height error removed each frame (paper: half-way back).
    pullback_fraction: float = field(default=0.5, metadata={"min": 0.0, "max": 1.0})
