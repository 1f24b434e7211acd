"""Videos per hour and frames per second of `snappose3d predict FOLDER --workers N`, N = 1 and 2,
and with ``--ray`` of the same run on a local Ray cluster of as many CPUs (Ray's overhead).

    python benchmarks/bench_batch.py [--videos 4] [--frames 60] [--size 960x540] [--workers 1,2] [--ray]

The videos are the bundled photo (two people) at ``--size``, shifted a pixel a frame, written
to a temporary folder; each run is a fresh ``predict`` process into a fresh output folder,
at the defaults (JSON, MP4, viewer). Printed: wall seconds, videos per hour, frames per
second, and each N's speed-up over the first.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

PHOTO = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--videos", type=int, default=4)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="960x540", help="WxH px")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--ray", action="store_true", help="also on a local Ray cluster (`ray start --head`)")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "videos"
        folder.mkdir()
        base = cv2.resize(cv2.imread(str(PHOTO)), (w, h))
        for v in range(args.videos):
            out = cv2.VideoWriter(str(folder / f"clip{v}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (w, h))
            for f in range(args.frames):
                out.write(np.roll(base, (f + 7 * v) % 16, axis=1))
            out.release()
        predict = [sys.executable, "-c", "from snappose3d.cli import main; main()", "predict", str(folder)]
        for n in (int(v) for v in args.workers.split(",")):
            t0 = time.perf_counter()
            subprocess.run([*predict, "--out", str(Path(tmp) / f"out{n}"), "--workers", str(n)], check=True,
                           capture_output=True)
            rows.append((f"{n} local", time.perf_counter() - t0))
        if args.ray:
            cpus = os.cpu_count() or 1
            subprocess.run(["ray", "start", "--head", "--node-ip-address", "127.0.0.1", "--num-cpus", str(cpus),
                            "--disable-usage-stats", "--include-dashboard", "false"], check=True, capture_output=True)
            try:
                t0 = time.perf_counter()
                subprocess.run([*predict, "--out", str(Path(tmp) / "out_ray"), "--ray", "auto"], check=True,
                               capture_output=True)
                rows.append((f"{cpus} Ray", time.perf_counter() - t0))
            finally:
                subprocess.run(["ray", "stop", "--force"], capture_output=True)
    frames = args.videos * args.frames
    print(f"`snappose3d predict FOLDER --workers N` at the defaults, {args.videos} videos of {args.frames} frames "
          f"of {w} x {h} ({time.strftime('%Y-%m-%d')}):")
    print(f"  {'workers':>9s} {'wall s':>8s} {'videos/h':>9s} {'frames/s':>9s} {'speed-up':>9s}")
    for n, wall in rows:
        print(f"  {n:>9s} {wall:8.1f} {args.videos * 3600 / wall:9.0f} {frames / wall:9.2f} {rows[0][1] / wall:8.2f}x")


if __name__ == "__main__":
    main()
