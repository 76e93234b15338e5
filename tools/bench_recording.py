"""Throughput of the recording formats: recorder intake, native reader, CSV read/write, replay.

The reference size is one hour of ten channels at 100 Hz (3.6 M samples). Prints figures, then
one JSON object on the last line. Run: ``python tools/bench_recording.py [--rows N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from imumocap.io.csvstream import read_csv_stream, write_csv_stream
from imumocap.io.recording import Recorder, Recording, read_recording, write_recording
from imumocap.sensors.sample import Sample
from imumocap.sources.replay import ReplaySource


def synthetic(n: int, imu: bool, seed: int = 5) -> Recording:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    i = np.arange(n)
    return Recording.from_arrays(
        (i // 10) * 0.01 + (i % 10) * 1e-4,
        13 + i % 10,
        q,
        device_t_us=(i // 10) * 10_000 if imu else None,
        accel=rng.normal(size=(n, 3)).astype(np.float32) if imu else None,
        gyro=rng.normal(size=(n, 3)).astype(np.float32) if imu else None,
    )


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--rows", type=int, default=3_600_000, help="samples (default 1 h x 10 x 100 Hz)"
    )
    ap.add_argument("--intake", type=int, default=200_000, help="samples through a Recorder")
    ap.add_argument("--replay", type=int, default=200_000, help="samples replayed (fast mode)")
    args = ap.parse_args()
    n = args.rows
    res: dict[str, float | int | str] = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}",
        "rows": n,
    }
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        # Recorder intake: add_sample cost on the producer thread, then the writer's drain.
        samples = [
            Sample(13 + k % 10, 10**12 + k * 100_000, (1.0, 0.0, 0.0, 0.0), k // 10, None)
            for k in range(args.intake)
        ]
        rec_obj = Recorder(tmp / "intake.imurec", start_ns=10**12)
        t0 = time.perf_counter()
        for s in samples:
            rec_obj.add_sample(s)
        t_add = time.perf_counter() - t0
        _, t_close = timed(rec_obj.close)
        res["recorder_add_sample_us"] = round(t_add / args.intake * 1e6, 3)
        res["recorder_writer_samples_per_s"] = round(args.intake / (t_add + t_close))
        print(
            f"Recorder.add_sample: {res['recorder_add_sample_us']} us each; writer keeps up "
            f"with {res['recorder_writer_samples_per_s']:,} samples/s (add + drain + close)"
        )

        for imu in (False, True):
            tag = "imu" if imu else "q"
            rec = synthetic(n, imu)
            native = tmp / f"{tag}.imurec"
            _, t_w = timed(lambda rec=rec, native=native: write_recording(rec, native))
            back, t_r = timed(lambda native=native: read_recording(native))
            assert len(back) == n
            size_mb = native.stat().st_size / 1e6
            res[f"native_read_{tag}_samples_per_s"] = round(n / t_r)
            res[f"native_write_{tag}_samples_per_s"] = round(n / t_w)
            print(
                f"native ({tag}): {size_mb:.0f} MB; read {t_r:.2f} s = {n / t_r / 1e6:.1f} M "
                f"samples/s; write {t_w:.2f} s"
            )
            csv = tmp / f"{tag}.csv"
            _, t_cw = timed(lambda rec=rec, csv=csv: write_csv_stream(rec, csv))
            back, t_cr = timed(lambda csv=csv: read_csv_stream(csv))
            assert len(back) == n
            np.testing.assert_allclose(back.q_ref_sensor, rec.q_ref_sensor, atol=1e-9, rtol=0)
            res[f"csv_read_{tag}_rows_per_s"] = round(n / t_cr)
            res[f"csv_write_{tag}_rows_per_s"] = round(n / t_cw)
            print(
                f"CSV ({tag}, {csv.stat().st_size / 1e6:.0f} MB): read {t_cr:.1f} s = "
                f"{n / t_cr:,.0f} rows/s; write {t_cw:.1f} s = {n / t_cw:,.0f} rows/s"
            )
            del rec, back

        rec = synthetic(args.replay, False)
        src = ReplaySource(rec, speed=None, clock=lambda: 0.0)
        _, t_p = timed(src.pump)
        res["replay_fast_samples_per_s"] = round(args.replay / t_p)
        print(f"replay (fast mode, into the buffer): {args.replay / t_p:,.0f} samples/s")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
