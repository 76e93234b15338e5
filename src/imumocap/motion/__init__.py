"""imumocap.motion: recorded human motion (DeepMimic clips) as bone rotations in our world."""

from imumocap.motion.deepmimic import (
    SHIPPED_CLIPS,
    Motion,
    load_deepmimic,
    loop,
    resample,
    shipped_clip,
    skeleton_from_rig,
)

__all__ = [
    "SHIPPED_CLIPS",
    "Motion",
    "load_deepmimic",
    "loop",
    "resample",
    "shipped_clip",
    "skeleton_from_rig",
]
