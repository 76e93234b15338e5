"""Parameters of the renderer and window (the ``render`` section)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class RenderParams:
    width: int = field(default=1280, metadata={"min": 64, "max": 8192, "unit": "px"})
    height: int = field(default=720, metadata={"min": 64, "max": 8192, "unit": "px"})
    vsync: bool = True
    #: Multisample count where the context offers it (0 = off).
    samples: int = field(default=4, metadata={"min": 0, "max": 16})
    camera: Literal["third_person", "first_person", "orbit"] = "third_person"
