"""Frame time of the renderer: off-screen (EGL) and, where a display or Xvfb exists, a window.

Draws the avatar mid-stride with the laser-target game and the full HUD from the third-person
camera, waits for the GL to finish every frame (``ctx.finish``), and prints the median and 99th
percentile frame time with a breakdown by setting (multisampling, shadow pass, HUD), the best
round's median (the machine's cores are shared, so this is the idle-machine estimate), CPU time
per frame and pipelined throughput. The last line is one JSON object. Target: median >= 120 fps at 1280x720 on Mesa llvmpipe with 2 cores.

    python tools/bench_render.py [--frames 100] [--rounds 5] [--size 1280x720] [--no-window]
"""

from __future__ import annotations

import argparse
import json
import os
import select
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from imumocap.bones import BONE_INDEX, BONES
from imumocap.geometry import quat
from imumocap.render.camera import third_person
from imumocap.render.context import create_offscreen, create_window
from imumocap.render.hud import HudState, SensorRow
from imumocap.render.params import RenderParams
from imumocap.render.scene import GameView, Piece, Renderer
from imumocap.skeleton.model import BodyParams, Skeleton
from imumocap.skeleton.pose import Pose
from imumocap.skeleton.solver import forward_kinematics


def scene(skeleton: Skeleton) -> tuple[Pose, GameView, HudState]:
    rotvec_deg = {
        "thigh_l": (30, 0, 0), "shin_l": (-10, 0, 0), "thigh_r": (-20, 0, 0),
        "shin_r": (-45, 0, 0), "upper_arm_l": (-25, 0, 0), "forearm_l": (-45, 0, 0),
        "upper_arm_r": (80, 0, 0), "forearm_r": (80, 0, 0),
    }  # fmt: skip
    q = np.tile(quat.IDENTITY, (len(BONES), 1))
    for bone, rv in rotvec_deg.items():
        q[BONE_INDEX[bone]] = quat.from_rotvec(np.radians(rv))
    p = forward_kinematics(skeleton, q, (0.0, 0.0, skeleton.leg_height_m))
    pose = Pose(q, p, 0)
    rng = np.random.default_rng(0)
    pieces = [
        Piece(rng.uniform((-0.5, 2.0, 0.8), (0.5, 3.0, 1.8)), quat.random(rng), 0.06)
        for _ in range(12)
    ]
    wrist = pose.joint("wrist_r")
    game = GameView((0.4, 2.6, 1.5), 0.2, True, pieces, True, wrist, (0.4, 2.6, 1.5), 300)
    rows = [SensorRow(f"{13 + i} {b}", 100.0, i == 4) for i, b in enumerate(BONES)]
    hud = HudState(sensors=rows, fps=120.0, frame_ms=8.3, score=300, camera="third_person")
    return pose, game, hud


def time_frames(target, renderer, pose, cam, game, hud, frames: int, present=None) -> dict:
    """Raw per-frame wall times (s), CPU time per frame (ms) and pipelined time per frame (ms)."""
    for _ in range(5):  # warm-up: shader compilation, first texture uploads
        renderer.draw(pose, cam, game, hud)
    target.ctx.finish()
    times = []
    cpu0 = time.process_time()
    for _ in range(frames):
        t0 = time.perf_counter()
        renderer.draw(pose, cam, game, hud)
        if present is not None:
            present()
        target.ctx.finish()
        times.append(time.perf_counter() - t0)
    cpu_ms = (time.process_time() - cpu0) * 1e3 / frames
    # Throughput without waiting for each frame: llvmpipe rasterises frame N on its worker
    # threads while the main thread prepares frame N+1 (what a window with a swap chain does).
    t0 = time.perf_counter()
    for _ in range(frames):
        renderer.draw(pose, cam, game, hud)
        if present is not None:
            present()
    target.ctx.finish()
    pipelined_ms = (time.perf_counter() - t0) * 1e3 / frames
    return {"times": times, "cpu_ms": cpu_ms, "pipelined_ms": pipelined_ms,
            "draw_calls": renderer.draw_calls, "samples": target.samples}  # fmt: skip


def summary(runs: list[dict]) -> dict:
    """Pool the rounds of one setting: median and p99 over all frames, best round's median
    (the closest to an idle machine: the cores are shared with other work), mean CPU time."""
    ms = np.concatenate([np.asarray(r["times"]) for r in runs]) * 1e3
    med = float(np.median(ms))
    best = min(float(np.median(r["times"])) * 1e3 for r in runs)
    return {
        "median_ms": round(med, 3),
        "p99_ms": round(float(np.percentile(ms, 99)), 3),
        "median_fps": round(1e3 / med, 1),
        "best_round_median_ms": round(best, 3),
        "best_round_fps": round(1e3 / best, 1),
        # CPU time of all of the process's threads (llvmpipe rasterises on worker threads).
        "cpu_ms_per_frame": round(float(np.mean([r["cpu_ms"] for r in runs])), 3),
        "pipelined_ms_per_frame": round(float(np.median([r["pipelined_ms"] for r in runs])), 3),
        "draw_calls": runs[-1]["draw_calls"],
        "samples": runs[-1]["samples"],
        "frames": int(ms.size),
    }


def offscreen(size, frames, samples, shadow_px, hud_on=True) -> dict:
    sk = Skeleton.from_body(BodyParams())
    pose, game, hud = scene(sk)
    target = create_offscreen(*size, samples=samples, software_samples=None)
    r = Renderer(target, sk, RenderParams(samples=samples, shadow_map_px=shadow_px))
    cam = third_person(pose.p_world_joint, sk.height_m)
    out = time_frames(target, r, pose, cam, game, hud if hud_on else None, frames)
    r.release()
    target.release()
    return out


def start_xvfb(size) -> tuple[subprocess.Popen, int]:
    """A private Xvfb on a display number it picks itself (-displayfd), ready for clients."""
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", f"{size[0]}x{size[1]}x24",
         "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(write_fd,),
    )  # fmt: skip
    os.close(write_fd)
    try:
        ready, _, _ = select.select([read_fd], [], [], 10.0)
        text = os.read(read_fd, 64).decode().strip() if ready else ""
    finally:
        os.close(read_fd)
    if not text.isdigit():
        proc.kill()
        proc.wait()
        raise RuntimeError("Xvfb did not start")
    return proc, int(text)


def window(size, frames, samples) -> dict | None:
    proc = None
    if not os.environ.get("DISPLAY"):
        if shutil.which("Xvfb") is None:
            return None
        proc, n = start_xvfb(size)
        os.environ["DISPLAY"] = f":{n}"
    try:
        sk = Skeleton.from_body(BodyParams())
        pose, game, hud = scene(sk)
        target = create_window(*size, title="bench", vsync=False, samples=samples,
                               software_samples=RenderParams().software_samples)  # fmt: skip
        r = Renderer(target, sk, RenderParams(samples=samples))
        cam = third_person(pose.p_world_joint, sk.height_m)
        out = summary([time_frames(target, r, pose, cam, game, hud, frames,
                                   present=target.swap_buffers)])  # fmt: skip
        out["renderer"] = target.ctx.info.get("GL_RENDERER", "")
        r.release()
        target.release()
        return out
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(5)
            del os.environ["DISPLAY"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100, help="frames per setting and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--size", default="1280x720")
    ap.add_argument("--no-window", action="store_true")
    ap.add_argument("--no-stall", action="store_true", help="skip the stall test")
    ap.add_argument("--stall-seconds", type=float, default=10.0, help="length of each stall run")
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.lower().split("x"))
    defaults = RenderParams()
    result: dict = {"size": list(size), "cores": os.cpu_count(), "host": socket.gethostname()}
    probe = create_offscreen(64, 64, 0)
    result["gl_renderer"] = probe.ctx.info.get("GL_RENDERER", "")
    probe.release()
    probe = create_offscreen(64, 64, defaults.samples, defaults.software_samples)
    default_samples = probe.samples
    probe.release()
    # "default" is what the shipped configuration uses on this machine.
    runs = {
        "default": (default_samples, defaults.shadow_map_px, True),
        "msaa4": (4, defaults.shadow_map_px, True),
        "no_msaa": (0, defaults.shadow_map_px, True),
        "no_shadow": (default_samples, 0, True),
        "no_hud": (default_samples, defaults.shadow_map_px, False),
        "no_msaa_no_shadow": (0, 0, True),
    }
    # Rounds interleave the settings so that load from other work on the shared cores falls on
    # all of them alike.
    pooled: dict[str, list[dict]] = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, (samples, shadow_px, hud_on) in runs.items():
            pooled[name].append(offscreen(size, args.frames, samples, shadow_px, hud_on))
    result["offscreen"] = {}
    for name in runs:
        r = summary(pooled[name])
        result["offscreen"][name] = r
        print(f"offscreen {name:18s} median {r['median_ms']:7.2f} ms ({r['median_fps']:6.1f} fps)"
              f"  p99 {r['p99_ms']:7.2f} ms  best round {r['best_round_median_ms']:6.2f} ms"
              f"  cpu {r['cpu_ms_per_frame']:6.2f} ms  pipelined {r['pipelined_ms_per_frame']:6.2f} ms"
              f"  samples {r['samples']}  draw calls {r['draw_calls']}")  # fmt: skip
    if not args.no_window:
        w = window(size, args.frames * args.rounds, defaults.samples)
        result["window"] = w
        if w is None:
            print("window: skipped (no DISPLAY and no Xvfb)")
        else:
            print(f"window (Xvfb)               median {w['median_ms']:7.2f} ms "
                  f"({w['median_fps']:6.1f} fps)  p99 {w['p99_ms']:7.2f} ms")  # fmt: skip
    if not args.no_stall:
        # The stall test (tools/bench_stall.py, the whole app loop on a simulated suit with one
        # sensor silent for 0.5 s) in a fresh interpreter, so its GL state is its own.
        stall = subprocess.run(
            [sys.executable, str(Path(__file__).with_name("bench_stall.py")),
             "--seconds", str(args.stall_seconds)],
            capture_output=True, text=True,
        )  # fmt: skip
        lines = stall.stdout.strip().splitlines()
        if stall.returncode == 0 and lines:
            st = json.loads(lines[-1])
            result["stall"] = {k: v for k, v in st.items() if k != "pairs"}
            print(f"stall test ({st['gap_bone']} silent {st['gap_s']} s): frame median "
                  f"{st['median_ms']:.2f} ms, max {st['max_ms']:.2f} ms, slow frames in the "
                  f"silence {st['gap_slow_frames']}, verdict {'ok' if st['ok'] else 'STALL'}")  # fmt: skip
        else:
            result["stall"] = {"error": (stall.stderr or stall.stdout)[-400:]}
            print("stall test failed to run:", result["stall"]["error"])
    result["target_fps"] = 120
    result["meets_target"] = result["offscreen"]["default"]["median_fps"] >= 120
    print(json.dumps(result))


if __name__ == "__main__":
    main()
