"""What the test flip costs, and what a larger shipped model costs: ``SnapPose3D.lift`` poses
per second with and without the flip, for each model named, in one run.

    python benchmarks/bench_test_flip.py [--models general,large] [--threads 2] [--repeats 3]

The shipped models (``--models``, default the default one) on ONNX Runtime, H = 20, K = 2
(the defaults), 1088 x 1920 images: batches of 256 poses (``lift`` of 256 rows; the hypotheses
are the same in number, half of them drawn from the mirrored 2D in a second sampler call) and
B = 1 (one pose a call, 30 calls). Each setting is timed ``--repeats`` times, alternating, and
its best time kept. Prints poses/s, the ratio with / without the flip and, for each model after
the first, its ratio to the first.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from snappose3d import SnapPose3D
from snappose3d.inference import DEFAULT_MODEL

SIZE = (1088, 1920)
BATCH, SINGLE_CALLS = 256, 30
KINDS = ("batched", "B = 1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default=DEFAULT_MODEL, help="shipped models, comma-separated")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    opts = ap.parse_args()
    models = {name: SnapPose3D.load(name, threads=opts.threads) for name in opts.models.split(",")}
    rng = np.random.default_rng(0)
    k2d = np.stack([rng.uniform(300, 700, (BATCH, 17)), rng.uniform(700, 1200, (BATCH, 17))], -1)
    best = {(name, flip, kind): np.inf for name in models for flip in (False, True) for kind in KINDS}
    for model in models.values():  # warm-up
        for flip in (False, True):
            model.lift(k2d[:8], SIZE, test_flip=flip)
    for _ in range(opts.repeats):
        for name, model in models.items():
            for flip in (False, True):
                t0 = time.perf_counter()
                model.lift(k2d, SIZE, test_flip=flip)
                best[(name, flip, "batched")] = min(best[(name, flip, "batched")], (time.perf_counter() - t0) / BATCH)
                t0 = time.perf_counter()
                for i in range(SINGLE_CALLS):
                    model.lift(k2d[i:i + 1], SIZE, test_flip=flip)
                best[(name, flip, "B = 1")] = min(best[(name, flip, "B = 1")],
                                                  (time.perf_counter() - t0) / SINGLE_CALLS)
    first = next(iter(models))
    print(f"lift, H = 20, K = 2, {opts.threads} ONNX Runtime threads, best of {opts.repeats}: poses/s")
    print(f"  {'':18s} {'no flip':>9s} {'test flip':>10s} {'ratio':>7s}" + (f" {'flip, to ' + first:>16s}"
                                                                           if len(models) > 1 else ""))
    for name in models:
        for kind in KINDS:
            off, on = 1 / best[(name, False, kind)], 1 / best[(name, True, kind)]
            to_first = best[(first, True, kind)] / best[(name, True, kind)]
            print(f"  {name + ', ' + kind:18s} {off:9.1f} {on:10.1f} {on / off:7.2f}"
                  + (f" {to_first:16.2f}" if len(models) > 1 else ""))


if __name__ == "__main__":
    main()
