"""Helpers of the render tests: test poses, golden-image comparison.

Golden images live in ``tests/render/golden/``. To (re)write them after an intended change of
the picture, run ``IMUMOCAP_UPDATE_GOLDEN=1 python -m pytest tests/render`` and LOOK at the PNGs
before committing them. On a mismatch the actual, expected and difference images are written
to ``tests/render/_failed/``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from imumocap.bones import BONE_INDEX, BONES, JOINT_INDEX
from imumocap.geometry import quat
from imumocap.render.camera import Camera
from imumocap.skeleton.model import Skeleton
from imumocap.skeleton.pose import Pose
from imumocap.skeleton.solver import forward_kinematics

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden"
FAILED = HERE / "_failed"

# Golden-image tolerance. On one machine llvmpipe is bit-exact from run to run (measured: zero
# differing pixels over repeated runs), so any real change of the picture (a moved limb, a lost
# shadow, a colour change of a body part) changes hundreds of pixels by far more than these
# limits. What we allow for is drift between Mesa/LLVM versions on other machines: rounding in
# rasterisation and interpolation moves edge pixels by a little and changes flat colours by a
# level or two. So: mean absolute difference at most 1.0 (of 255) over all channels, and at most
# 0.5 % of the pixels may differ by more than 48 in some channel (a sliver of edge pixels at
# 160x120 is ~100 pixels; one wrongly placed forearm is several hundred).
MEAN_ABS_TOL = 1.0
BIG_DIFF_LEVEL = 48
BIG_DIFF_FRACTION = 0.005

#: The fixed golden-image camera: in front of the avatar and to its right, looking at the hips.
GOLDEN_CAMERA = Camera(np.array([1.35, 2.3, 1.35]), np.array([0.0, 0.0, 0.85]), fov_deg=50.0)
GOLDEN_SIZE = (160, 120)


def pose_from_rotations(skeleton: Skeleton, rotvec_deg: dict[str, tuple[float, float, float]]) -> Pose:  # fmt: skip
    """A pose from world-frame rotation vectors (degrees) of some bones (others: attention),
    placed by Eq. 9 from the root and then lifted so the lower ankle is at ankle height."""
    q = np.tile(quat.IDENTITY, (len(BONES), 1))
    for bone, rv in rotvec_deg.items():
        q[BONE_INDEX[bone]] = quat.from_rotvec(np.radians(rv))
    p = forward_kinematics(skeleton, q, (0.0, 0.0, skeleton.leg_height_m))
    ankles = p[[JOINT_INDEX["ankle_l"], JOINT_INDEX["ankle_r"]], 2]
    p = p + np.array([0.0, 0.0, skeleton.ankle_height_m - ankles.min()])
    planted = 0 if ankles[0] <= ankles[1] else 1
    return Pose(q, p, planted)


#: The calibration's modified T-pose (config/imumocap.yaml: calibration.tpose_rotvec_deg).
TPOSE_DEG = {
    "torso": (0.0, -15.0, 0.0),
    "upper_arm_l": (0.0, 90.0, 0.0),
    "upper_arm_r": (0.0, -90.0, 0.0),
    "forearm_l": (0.0, 90.0, 0.0),
    "forearm_r": (0.0, -90.0, 0.0),
    "thigh_l": (0.0, 25.0, 0.0),
    "thigh_r": (0.0, -25.0, 0.0),
    "shin_l": (0.0, 25.0, 0.0),
    "shin_r": (0.0, -25.0, 0.0),
}
#: Mid-stride: left leg forward, right leg back with the knee bent, arms swinging opposite.
STRIDE_DEG = {
    "thigh_l": (30.0, 0.0, 0.0),
    "shin_l": (5.0, 0.0, 0.0),
    "thigh_r": (-20.0, 0.0, 0.0),
    "shin_r": (-50.0, 0.0, 0.0),
    "upper_arm_l": (-20.0, 0.0, 0.0),
    "forearm_l": (-10.0, 0.0, 0.0),
    "upper_arm_r": (20.0, 0.0, 0.0),
    "forearm_r": (45.0, 0.0, 0.0),
    "pelvis": (0.0, 0.0, -5.0),
    "torso": (0.0, 0.0, 5.0),
}


# -- images -------------------------------------------------------------------------------------


def _save(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img, "RGB").save(path)


def _load(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def image_difference(actual: np.ndarray, expected: np.ndarray) -> tuple[float, float]:
    """(mean absolute difference, fraction of pixels off by more than BIG_DIFF_LEVEL)."""
    d = np.abs(actual.astype(np.int16) - expected.astype(np.int16))
    return float(d.mean()), float((d.max(axis=-1) > BIG_DIFF_LEVEL).mean())


def write_failure(name: str, actual: np.ndarray, expected: np.ndarray) -> Path:
    """Write actual/expected/diff PNGs to tests/render/_failed/ and return the folder."""
    d = np.abs(actual.astype(np.int16) - expected.astype(np.int16)).max(axis=-1)
    diff = np.zeros_like(actual)
    diff[..., 0] = np.clip(d * 4, 0, 255)
    diff[..., 1] = (d > 0) * 60
    _save(actual, FAILED / f"{name}_actual.png")
    _save(expected, FAILED / f"{name}_expected.png")
    _save(diff, FAILED / f"{name}_diff.png")
    return FAILED


def assert_images_close(name: str, actual: np.ndarray, expected: np.ndarray) -> None:
    """Compare two renders with the golden tolerances; on failure write the PNGs and fail."""
    if actual.shape != expected.shape:
        write_failure(name, actual, np.zeros_like(actual))
        pytest.fail(f"{name}: image shape {actual.shape} is not {expected.shape}")
    mean, big = image_difference(actual, expected)
    if mean > MEAN_ABS_TOL or big > BIG_DIFF_FRACTION:
        folder = write_failure(name, actual, expected)
        pytest.fail(
            f"{name}: mean abs diff {mean:.3f} (limit {MEAN_ABS_TOL}), {100 * big:.2f} % of "
            f"pixels off by > {BIG_DIFF_LEVEL} (limit {100 * BIG_DIFF_FRACTION} %); "
            f"see {folder}/{name}_{{actual,expected,diff}}.png"
        )


def assert_matches_golden(name: str, actual: np.ndarray) -> None:
    """Compare with ``golden/<name>.png`` (or write it when IMUMOCAP_UPDATE_GOLDEN=1)."""
    path = GOLDEN / f"{name}.png"
    if os.environ.get("IMUMOCAP_UPDATE_GOLDEN") == "1":
        _save(actual, path)
        return
    if not path.exists():
        _save(actual, FAILED / f"{name}_actual.png")
        pytest.fail(f"no golden image {path}; run with IMUMOCAP_UPDATE_GOLDEN=1 to create it")
    assert_images_close(name, actual, _load(path))
