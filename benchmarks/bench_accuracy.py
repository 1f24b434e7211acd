"""Does accuracy hold under each speed-up? MPJPE (M) and time per frame of the shipped model
on Human3.6M S9/S11 frames, for fp32 torch, bf16 autocast and ONNX Runtime, and for K
in 1, 2, 5, 20 (H = 20), measured in one run.

    python benchmarks/bench_accuracy.py --data ../shared/data/h36m [--stride 500] [--threads 1]
"""
from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="the Human3.6M folder")
    ap.add_argument("--stride", type=int, default=500, help="every S-th frame of the 4-camera test rows")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cache-dir", type=Path, default=None)
    opts = ap.parse_args()

    import torch

    torch.set_num_threads(opts.threads)
    from snappose3d.aggregation import median
    from snappose3d.camera import rotate_rows
    from snappose3d.data.readers.h36m import TEST_SUBJECTS, H36MMocap, rows_inputs
    from snappose3d.inference.api import DEFAULT_WEIGHTS
    from snappose3d.inference.onnx import OnnxLifter
    from snappose3d.models.export import export_onnx
    from snappose3d.metrics import mpjpe
    from snappose3d.models.checkpoint import load_lifter

    rows = H36MMocap(opts.data, subjects=TEST_SUBJECTS, cache_dir=opts.cache_dir).views(TEST_SUBJECTS, stride=opts.stride)
    torch_lifter = load_lifter(DEFAULT_WEIGHTS)
    mode = torch_lifter.config.model.input_norm
    x, rot = rows_inputs(rows, mode)  # rot: the lifter's frame -> the camera's
    gt = rows.pose_3d * 1000
    with tempfile.TemporaryDirectory() as folder:
        onnx_lifter = OnnxLifter(export_onnx(torch_lifter, Path(folder) / "m.onnx"), threads=opts.threads)
        runs = [("torch fp32", torch_lifter, contextlib.nullcontext, (1, 2, 5, 20)),
                ("ONNX Runtime fp32", onnx_lifter, contextlib.nullcontext, (1, 2, 5, 20)),
                ("torch bf16 autocast", torch_lifter, lambda: torch.autocast("cpu", dtype=torch.bfloat16), (1, 2))]
        print(f"{len(x)} frames (S9/S11, 4 cameras, every {opts.stride}th), H = 20, {opts.threads} thread(s)\n")
        print(f"{'backend':22s} {'K':>3s} {'MPJPE M (mm)':>13s} {'ms/frame':>9s}")
        ref = {}
        for name, lifter, ctx, ks in runs:
            for k in ks:
                with ctx():
                    t0 = time.perf_counter()
                    hyps = rotate_rows(lifter.sample_numpy(x, 20, k, seed=0), rot)
                    sec = (time.perf_counter() - t0) / len(x)
                err = float(np.mean(mpjpe(median(hyps * 1000), gt)))
                ref.setdefault(k, err)
                print(f"{name:22s} {k:3d} {err:13.2f} {sec * 1000:9.1f}   (change against torch fp32: "
                      f"{err - ref[k]:+.2f} mm)", flush=True)


if __name__ == "__main__":
    main()
