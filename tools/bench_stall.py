"""The stall test: does one silent sensor slow the frame loop? (The paper's half-second stutter.)

The app runs off-screen at 1280x720 on the real clock while a simulated suit (the demo
performer's mild error model, walking) streams on its own thread, as live port readers do.
``--gap-at`` seconds into the run one sensor goes silent for ``--gap``
seconds (0.5 s by default) and then comes back. The frame loop must not notice beyond flagging
that channel stale: every frame is timed (``time.perf_counter``), and the figures compare frames
during the silence with the rest.

Prints figures, then one JSON object on the last line. Run: ``python tools/bench_stall.py``
(``--seconds``, ``--width``, ``--height``, ``--bone``, ``--gap``, ``--gap-at``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time

import numpy as np

from imumocap import config as config_mod
from imumocap.app import App
from imumocap.bones import BONE_INDEX, BONES
from imumocap.clock import FakeClock, MonotonicClock
from imumocap.eval import pipeline
from imumocap.eval.simulate import ErrorModel, simulate
from imumocap.render.context import create_offscreen
from imumocap.sensors.buffer import LatestSampleBuffer
from imumocap.sensors.replay import ReplaySource


def calibrated(cfg, rec):
    """The calibration the app's own wizard makes from the recording's poses (fake clock)."""
    clock = FakeClock(0.05)
    buffer = LatestSampleBuffer([cfg.channels[b] for b in BONES])
    src = ReplaySource(rec, 1.0, clock, buffer=buffer)
    target = create_offscreen(64, 64, samples=0)
    app = App(cfg, src, target, clock)
    try:
        while app.calibration is None and clock.now_s() < 20.0:
            app.frame()
        if app.calibration is None:
            raise SystemExit("the wizard did not calibrate on the simulated poses")
        return app.calibration
    finally:
        app.close()
        target.release()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=12.0, help="length of the timed run")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--bone", default="forearm_r", choices=BONES, help="the sensor that stalls")
    ap.add_argument("--gap", type=float, default=0.5, help="seconds of silence")
    ap.add_argument("--gap-at", type=float, default=5.0, help="silence starts this far in (s)")
    ap.add_argument("--samples", type=int, default=4, help="MSAA samples")
    args = ap.parse_args()

    cfg = config_mod.load(None)
    truth = pipeline.load_motion("walk", max(2, int(args.seconds / 1.2) + 3))
    sim = simulate(truth.motion, ErrorModel.mild(seed=3), cfg.calibration, cfg.channels)
    rec = sim.to_recording(cfg.channels)
    cal = calibrated(cfg, rec)

    # The timed part: walking only, one channel silent for --gap seconds.
    t0 = sim.motion_start_s
    ch = cfg.channels[args.bone]
    gap_lo, gap_hi = t0 + args.gap_at, t0 + args.gap_at + args.gap
    keep = (rec.t_s >= t0) & ~((rec.channel == ch) & (rec.t_s > gap_lo) & (rec.t_s < gap_hi))
    walk = dataclasses.replace(rec.select(keep), events=())  # replay starts at the walk

    clock = MonotonicClock()
    buffer = LatestSampleBuffer([cfg.channels[b] for b in BONES])
    source = ReplaySource(walk, 1.0, clock.now_s, buffer=buffer)
    target = create_offscreen(args.width, args.height, samples=args.samples)
    app = App(cfg, source, target, clock, calibration=cal, pump_source=False)
    i_bone = BONE_INDEX[args.bone]
    try:
        for _ in range(5):  # warm-up: shader compilation, first HUD rasterisation
            app.frame()
        app.stats.work_s.clear()
        source.start()  # the "reader thread"
        start = time.perf_counter()
        frame_t, stale, stages = [], [], []
        while time.perf_counter() - start < args.seconds and not source.finished:
            t_frame = time.perf_counter() - start
            app.frame()
            frame_t.append(t_frame)
            stale.append(bool(app.stale[i_bone]))
            stages.append(dict(app.stats.stage_s))
        work = np.array(app.stats.work_s) * 1e3
    finally:
        app.close()
        target.release()

    frame_t = np.array(frame_t)
    stale = np.array(stale)
    in_gap = (frame_t >= args.gap_at) & (frame_t < args.gap_at + args.gap)
    med = float(np.median(work))
    slow = work > 2.0 * med
    gap_work = work[in_gap]
    out = {
        "bench": "stall",
        "machine": f"{os.cpu_count()} cores, {platform.machine()}, off-screen EGL (llvmpipe)",
        "width": args.width,
        "height": args.height,
        "frames": int(work.size),
        "seconds": round(float(frame_t[-1]) if frame_t.size else 0.0, 2),
        "median_ms": round(med, 2),
        "p95_ms": round(float(np.percentile(work, 95)), 2),
        "max_ms": round(float(work.max()), 2),
        "slow_frames": int(slow.sum()),
        "gap_bone": args.bone,
        "gap_s": args.gap,
        "gap_frames": int(in_gap.sum()),
        "gap_median_ms": round(float(np.median(gap_work)), 2) if gap_work.size else None,
        "gap_max_ms": round(float(gap_work.max()), 2) if gap_work.size else None,
        "gap_slow_frames": int(slow[in_gap].sum()),
        "stale_frames": int(stale.sum()),
        "stage_median_ms": {
            k: round(1e3 * float(np.median([st[k] for st in stages])), 3) for k in stages[0]
        },
        "ok": bool(not slow[in_gap].any() and stale.any()),
    }
    print(f"{out['frames']} frames at {args.width}x{args.height} in {out['seconds']} s")
    print(
        f"frame time: median {out['median_ms']} ms, p95 {out['p95_ms']} ms, max {out['max_ms']} ms"
    )
    print(f"frames slower than 2x median: {out['slow_frames']} (during the silence: "
          f"{out['gap_slow_frames']} of {out['gap_frames']})")  # fmt: skip
    print(f"{args.bone} silent {args.gap} s: flagged stale in {out['stale_frames']} frames; "
          f"median during the silence {out['gap_median_ms']} ms")  # fmt: skip
    print(
        "median per stage (ms): " + ", ".join(f"{k} {v}" for k, v in out["stage_median_ms"].items())
    )
    print("no frame waited on the silent sensor" if out["ok"] else "STALL: see figures above")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
