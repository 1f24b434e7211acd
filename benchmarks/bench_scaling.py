"""Lifting speed against the network's width: poses/s at H = 20, K = 2 through ONNX Runtime (the
shipped runtime) for each config of the scaling study, batched and one frame a call, with
ratios to the shipped width measured in this run.

    python benchmarks/bench_scaling.py [--configs general_d8,general,general_d32,general_d48] \
        [--threads 1] [--json OUT.json]

Weights are random (seeded): speed does not depend on them. Each config is exported to ONNX
(``models.export.export_onnx``) and timed on the bundled demo's 2D, repeated to BATCH frames
for the batched rows; poses/s = aggregated poses (frames) per second.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

H, K = 20, 2  # the inference defaults
BATCH = 256  # frames a call in the batched rows
MIN_SECONDS = 3.0  # each row repeats for at least this long


def poses_per_second(lifter, x: np.ndarray) -> float:
    lifter.sample_numpy(x, H, K, batch_size=len(x))  # warm-up
    n, t0 = 0, time.perf_counter()
    while n < 3 or time.perf_counter() - t0 < MIN_SECONDS:
        lifter.sample_numpy(x, H, K, batch_size=len(x))
        n += 1
    return n * len(x) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", default="general_d8,general,general_d32,general_d48")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    import torch

    from snappose3d.camera import normalize_inputs
    from snappose3d.inference.onnx import OnnxLifter
    from snappose3d.models.config import load_config
    from snappose3d.models.export import export_onnx
    from snappose3d.models.lifter import Lifter

    demo = np.load(Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "demo_h36m.npz")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.configs.split(","):
            config = load_config(name)
            torch.manual_seed(0)
            lifter = Lifter(config).eval()
            params = sum(p.numel() for p in lifter.parameters())
            x = normalize_inputs(demo["keypoints_2d"], demo["image_size"], config.model.input_norm,
                                 f=demo["intrinsics"][:, :2], c=demo["intrinsics"][:, 2:]).astype(np.float32)
            onnx = OnnxLifter(export_onnx(lifter, Path(tmp) / f"{name}.onnx"), threads=args.threads)
            row = {"config": name, "dim": config.model.dim, "parameters": params,
                   "batched_poses_per_s": poses_per_second(onnx, np.repeat(x, BATCH // len(x), axis=0)),
                   "b1_poses_per_s": poses_per_second(onnx, x[:1])}
            rows.append(row)
            print(f"{name:12s} d = {row['dim']:3d}  {params:9,d} parameters  batched {row['batched_poses_per_s']:8.1f} "
                  f"poses/s  B = 1 {row['b1_poses_per_s']:7.1f} poses/s", flush=True)
    ref = next((r for r in rows if r["config"] == "general"), rows[0])
    print(f"\nratios to {ref['config']} (H = {H}, K = {K}, {args.threads} thread(s), ONNX Runtime):")
    for r in rows:
        print(f"  {r['config']:12s} batched x{r['batched_poses_per_s'] / ref['batched_poses_per_s']:.2f}  "
              f"B = 1 x{r['b1_poses_per_s'] / ref['b1_poses_per_s']:.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps({"H": H, "K": K, "threads": args.threads, "batch": BATCH, "rows": rows},
                                        indent=1))


if __name__ == "__main__":
    main()
