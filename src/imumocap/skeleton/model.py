"""Body dimensions (the ``body`` section). Extended by the skeleton model."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class BodyParams:
    #: Standing height of the player; every segment length derives from it unless overridden.
    height_m: float = field(default=1.75, metadata={"min": 0.5, "max": 2.5, "unit": "m"})
