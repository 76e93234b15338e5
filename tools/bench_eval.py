"""Throughput and peak memory of ``imumocap export`` on a long ten-sensor recording.

Generates a recording (default one hour, ten sensors, 100 Hz: the looped DeepMimic walk through
the default error model, calibration poses first) in a child process, so that generation does
not count towards the measured peak memory, then exports it to BVH and pose CSV the way
``imumocap export`` does: read, calibrate, resample, solve, write. Prints the stage times,
frames per second and the peak resident memory (``resource.getrusage``), and one JSON object on
the last line.

    python tools/bench_eval.py            # one hour
    python tools/bench_eval.py --hours 0.1
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def generate(path: str, hours: float, rate_hz: float) -> None:
    """Write the benchmark recording (run in a child process)."""
    import math

    from imumocap.eval.simulate import ErrorModel, simulate
    from imumocap.io.recording import write_recording
    from imumocap.motion.deepmimic import load_deepmimic, loop, shipped_clip

    walk = load_deepmimic(shipped_clip("walk"))
    cycles = max(1, math.ceil(hours * 3600.0 / walk.duration_s))
    sim = simulate(loop(walk, cycles), ErrorModel(seed=0, rate_hz=rate_hz))
    write_recording(sim.to_recording(), path, overwrite=True)


def peak_rss_mb() -> float:
    # ru_maxrss is in kilobytes on Linux (bytes on macOS).
    scale = 1.0 / 1024.0 if sys.platform != "darwin" else 1.0 / (1024.0 * 1024.0)
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=100.0, help="sensor rate, Hz")
    ap.add_argument("--generate", metavar="PATH", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.generate:
        generate(args.generate, args.hours, args.rate)
        return 0

    from imumocap.config import Config
    from imumocap.eval import pipeline

    with tempfile.TemporaryDirectory() as tmp:
        rec_path = Path(tmp) / "bench.imurec"
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                __file__,
                "--generate",
                str(rec_path),
                "--hours",
                str(args.hours),
                "--rate",
                str(args.rate),
            ],
            check=True,
        )
        gen_s = time.perf_counter() - t0
        base_rss = peak_rss_mb()
        cfg = Config()
        skeleton = pipeline.load_skeleton(None, cfg)
        t1 = time.perf_counter()
        rec = pipeline.load_stream(rec_path)
        t2 = time.perf_counter()
        solved = pipeline.solve_stream(rec, cfg, skeleton)
        t3 = time.perf_counter()
        bvh_path, csv_path = Path(tmp) / "out.bvh", Path(tmp) / "out.csv"
        pipeline.export_files(solved, bvh_path, None)
        t4 = time.perf_counter()
        pipeline.export_files(solved, None, csv_path)
        t5 = time.perf_counter()
        frames = len(solved.poses)
        samples = len(rec)
        result = {
            "bench": "export",
            "hours": args.hours,
            "sensors": 10,
            "rate_hz": args.rate,
            "samples": samples,
            "frames": frames,
            "generate_s": round(gen_s, 2),
            "read_s": round(t2 - t1, 3),
            "calibrate_resample_solve_s": round(t3 - t2, 3),
            "write_bvh_s": round(t4 - t3, 3),
            "write_csv_s": round(t5 - t4, 3),
            "total_s": round(t5 - t1, 3),
            "frames_per_s": round(frames / (t5 - t1), 1),
            "solve_frames_per_s": round(frames / (t3 - t2), 1),
            "bvh_mb": round(bvh_path.stat().st_size / 1e6, 1),
            "csv_mb": round(csv_path.stat().st_size / 1e6, 1),
            "peak_rss_mb": round(peak_rss_mb(), 1),
            "rss_before_export_mb": round(base_rss, 1),
            "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.processor() or platform.platform()}",
            "python": platform.python_version(),
        }
    for k, v in result.items():
        print(f"{k:>28}: {v}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
