"""What the test flip costs: ``SnapPose3D.lift`` poses per second with and without it, in one run.

    python benchmarks/bench_test_flip.py [--threads 2] [--repeats 3]

The shipped model on ONNX Runtime, H = 20, K = 2 (the defaults), 1088 x 1920 images: batches
of 256 poses (``lift`` of 256 rows; the hypotheses are the same in number, half of them
drawn from the mirrored 2D in a second sampler call) and B = 1 (one pose a call, 30 calls).
Each setting is timed ``--repeats`` times, alternating, and its best time kept. Prints
poses/s and the ratio with / without.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from snappose3d import SnapPose3D

SIZE = (1088, 1920)
BATCH, SINGLE_CALLS = 256, 30


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    opts = ap.parse_args()
    model = SnapPose3D.load(threads=opts.threads)
    rng = np.random.default_rng(0)
    k2d = np.stack([rng.uniform(300, 700, (BATCH, 17)), rng.uniform(700, 1200, (BATCH, 17))], -1)
    best = {(flip, kind): np.inf for flip in (False, True) for kind in ("batched", "B = 1")}
    for flip in (False, True):  # warm-up
        model.lift(k2d[:8], SIZE, test_flip=flip)
    for _ in range(opts.repeats):
        for flip in (False, True):
            t0 = time.perf_counter()
            model.lift(k2d, SIZE, test_flip=flip)
            best[(flip, "batched")] = min(best[(flip, "batched")], (time.perf_counter() - t0) / BATCH)
            t0 = time.perf_counter()
            for i in range(SINGLE_CALLS):
                model.lift(k2d[i:i + 1], SIZE, test_flip=flip)
            best[(flip, "B = 1")] = min(best[(flip, "B = 1")], (time.perf_counter() - t0) / SINGLE_CALLS)
    print(f"lift, H = 20, K = 2, {opts.threads} ONNX Runtime threads, best of {opts.repeats}: poses/s")
    print(f"  {'':10s} {'no flip':>9s} {'test flip':>10s} {'ratio':>7s}")
    for kind in ("batched", "B = 1"):
        off, on = 1 / best[(False, kind)], 1 / best[(True, kind)]
        print(f"  {kind:10s} {off:9.1f} {on:10.1f} {on / off:7.2f}")


if __name__ == "__main__":
    main()
