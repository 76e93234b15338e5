"""Measure what the golden-image tolerances in render_helpers.py are based on.

Run ``python tests/render/measure_golden_tolerance.py`` (not a test: it prints figures). For
each golden pose and camera it measures the fraction of pixels whose largest channel difference
exceeds each level, the golden comparison's block fraction and the mean absolute difference:

* run to run: the same render twice in one process, and once in a fresh interpreter;
* multisampling off (0 samples) against the goldens' 4 samples;
* the camera moved sideways by 1/16, 1/8 and 1/4 pixel (at the hips): every edge moves a
  little, stand-ins for the rasterisation drift of another Mesa/LLVM version;
* every colour off by +-2 levels (seeded noise) or by +2, stand-ins for shading drift;
* each of the ten bones turned by 10 degrees about the axis perpendicular to it and the line
  of sight (what the sensitivity test asserts must fail), best of the two cameras.

The last line is one JSON object with the figures.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from render_helpers import (
    BLOCK_FRACTION,
    CHANGED_FRACTION,
    GOLDEN_CAMERAS,
    GOLDEN_SAMPLES,
    GOLDEN_SIZE,
    MEAN_ABS_TOL,
    PIXEL_LEVEL,
    STRIDE_DEG,
    TPOSE_DEG,
    bone_turned_in_view,
    compare_images,
    pose_from_rotations,
)

from imumocap.bones import BONES
from imumocap.render.camera import Camera
from imumocap.render.context import create_offscreen
from imumocap.render.params import RenderParams
from imumocap.render.scene import Renderer
from imumocap.skeleton.model import BodyParams, Skeleton

LEVELS = (0, 8, 16, 24, 32, 48)
assert PIXEL_LEVEL in LEVELS


def _poses(sk: Skeleton) -> dict:
    return {
        "attention": pose_from_rotations(sk, {}),
        "tpose": pose_from_rotations(sk, TPOSE_DEG),
        "stride": pose_from_rotations(sk, STRIDE_DEG),
    }


class _Painter:
    def __init__(self, sk: Skeleton) -> None:
        self.sk = sk
        self.cache: dict[int, tuple] = {}

    def render(self, pose, camera, samples: int = GOLDEN_SAMPLES) -> np.ndarray:
        if samples not in self.cache:
            t = create_offscreen(*GOLDEN_SIZE, samples, software_samples=None)
            self.cache[samples] = (t, Renderer(t, self.sk, RenderParams()))
        t, r = self.cache[samples]
        with t.ctx:  # two contexts live here: make this one current
            r.draw(pose, camera)
            return t.read_pixels()


def _figures(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Fractions of pixels changed by more than each level, the golden comparison's block
    fraction, and the mean absolute difference."""
    m = np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1)
    out = {f">{lv}": float((m > lv).mean()) for lv in LEVELS}
    c = compare_images(a, b)
    out["block"] = c.block_fraction
    out["mean_abs"] = c.mean_abs
    return out


def _shifted(camera: Camera, px: float) -> Camera:
    eye, target = np.asarray(camera.eye_world), np.asarray(camera.target_world)
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    metres_per_px = 2 * np.linalg.norm(target - eye) * np.tan(np.radians(camera.fov_deg / 2))
    d = right * px * metres_per_px / GOLDEN_SIZE[1]
    return Camera(eye + d, target + d, fov_deg=camera.fov_deg)


def _dump(path: str) -> None:
    sk = Skeleton.from_body(BodyParams())
    painter = _Painter(sk)
    imgs = {f"{p}_{c}": painter.render(pose, cam)
            for p, pose in _poses(sk).items() for c, cam in GOLDEN_CAMERAS.items()}  # fmt: skip
    np.savez(path, **imgs)


def main() -> None:
    sk = Skeleton.from_body(BodyParams())
    painter = _Painter(sk)
    rng = np.random.default_rng(1)
    tmp = Path(tempfile.mkdtemp()) / "fresh.npz"
    subprocess.run([sys.executable, __file__, "--dump", str(tmp)], check=True)
    fresh = np.load(tmp)
    drift: dict[str, dict[str, float]] = {}  # case -> figure -> worst over the goldens
    turns: dict[str, dict[str, float]] = {}  # "pose/bone" -> figure -> best of the cameras
    for pname, pose in _poses(sk).items():
        for cname, cam in GOLDEN_CAMERAS.items():
            key = f"{pname}_{cname}"
            ref = painter.render(pose, cam)
            noise = rng.integers(-2, 3, ref.shape)
            cases = {
                "run_to_run": painter.render(pose, cam),
                "fresh_process": fresh[key],
                "msaa_off": painter.render(pose, cam, samples=0),
                "shift_1/16_px": painter.render(pose, _shifted(cam, 1 / 16)),
                "shift_-1/16_px": painter.render(pose, _shifted(cam, -1 / 16)),
                "shift_1/8_px": painter.render(pose, _shifted(cam, 1 / 8)),
                "shift_1/4_px": painter.render(pose, _shifted(cam, 1 / 4)),
                "colour_noise_2": np.clip(ref.astype(int) + noise, 0, 255).astype(np.uint8),
                "colour_shift_2": np.clip(ref.astype(int) + 2, 0, 255).astype(np.uint8),
            }
            for bone in BONES:
                turned = bone_turned_in_view(sk, pose, bone, cam, 10.0)
                cases[f"turn10/{pname}/{bone}"] = painter.render(turned, cam)
            for case, img in cases.items():
                f = _figures(img, ref)
                if case.startswith("turn10/"):
                    t = turns.setdefault(case[len("turn10/") :], {})
                    for k, v in f.items():
                        t[k] = max(t.get(k, 0.0), v)
                else:
                    w = drift.setdefault(case, {})
                    for k, v in f.items():
                        w[k] = max(w.get(k, 0.0), v)

    def line(name: str, f: dict[str, float]) -> str:
        return f"  {name:26s} " + " ".join(
            f"{k}:{v:.3f}" if k == "mean_abs" else f"{k}:{100 * v:.3f}%" for k, v in f.items()
        )

    print("drift stand-ins (worst over the six goldens):")
    for case, f in drift.items():
        print(line(case, f))
    print("10-degree bone turns (best of the two cameras):")
    for case, f in turns.items():
        print(line(case, f))
    weakest = {k: min(f[k] for f in turns.values()) for k in next(iter(turns.values()))}
    print(line("weakest turn, per figure", weakest))
    passing = [c for c, f in turns.items()
               if f["block"] <= BLOCK_FRACTION and f[f">{PIXEL_LEVEL}"] <= CHANGED_FRACTION
               and f["mean_abs"] <= MEAN_ABS_TOL]  # fmt: skip
    print(f"bone turns the goldens would miss: {passing or 'none'}")
    print(json.dumps({"drift": drift, "turn10_weakest": weakest, "turn10_missed": passing}))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--dump":
        _dump(sys.argv[2])
    else:
        main()
