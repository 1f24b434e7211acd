"""What 8-bit weights would buy: the shipped ONNX step against its dynamically quantised copies,
speed and error measured in one run.

    python benchmarks/bench_quantized.py --data ../shared/data/h36m [--threads 2] [--repeats 3]

The copies are ONNX Runtime's dynamic quantisation of every MatMul (``quantize_dynamic``),
with unsigned and with signed 8-bit weights, written to a temporary folder. Speed:
``SnapPose3D.lift`` of 256 poses of a 1088 x 1920 image at H = 20, K = 2 with the test flip
(the defaults), each model timed ``--repeats`` times, alternating, its best kept. Error: the
training's 1,000 validation frames of Human3.6M S8 (``trainer.validation_arrays``, true 2D),
the median of H = 20 at K = 2 of each model against the truth (MPJPE, P-MPJPE mm) and against
fp32's. Prints both and the speed ratios.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from snappose3d import SnapPose3D
from snappose3d.aggregation import median
from snappose3d.inference.api import DEFAULT_ONNX, DEFAULT_WEIGHTS
from snappose3d.metrics import mpjpe, p_mpjpe

SIZE = (1088, 1920)
BATCH, H, K = 256, 20, 2


def quantise(src: Path, out: Path, weights: str) -> Path:
    """``src`` with every MatMul's weights in 8 bits (``weights``: QuantType's QUInt8 or QInt8), at ``out``."""
    import logging

    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    logging.getLogger().setLevel(logging.ERROR)  # quiet its advice to pre-process the model first
    quantize_dynamic(str(src), str(out), weight_type=getattr(QuantType, weights), op_types_to_quantize=["MatMul"])
    model = onnx.load(str(out))  # keep the config metadata the lifter reads
    have = {p.key for p in model.metadata_props}
    for p in onnx.load(str(src)).metadata_props:
        if p.key not in have:
            model.metadata_props.add(key=p.key, value=p.value)
    onnx.save(model, str(out))
    return out


def validation(data: str) -> tuple[np.ndarray, np.ndarray]:
    """The shipped model's validation frames: normalised 2D and root-relative 3D (mm)."""
    from snappose3d.models.checkpoint import load_lifter
    from snappose3d.training.trainer import validation_arrays

    pose_2d, pose_3d = validation_arrays(load_lifter(DEFAULT_WEIGHTS).config, data)
    return pose_2d, pose_3d * 1000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="the Human3.6M mocap folder (for the error)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"fp32": DEFAULT_ONNX, "uint8 weights": quantise(DEFAULT_ONNX, Path(tmp) / "uint8.onnx", "QUInt8"),
                 "int8 weights": quantise(DEFAULT_ONNX, Path(tmp) / "int8.onnx", "QInt8")}
        models = {k: SnapPose3D.load(p, threads=opts.threads) for k, p in paths.items()}
        rng = np.random.default_rng(0)
        k2d = np.stack([rng.uniform(300, 700, (BATCH, 17)), rng.uniform(700, 1200, (BATCH, 17))], -1)
        best = dict.fromkeys(models, np.inf)
        for m in models.values():  # warm-up
            m.lift(k2d[:8], SIZE)
        for _ in range(opts.repeats):
            for name, m in models.items():
                t0 = time.perf_counter()
                m.lift(k2d, SIZE)
                best[name] = min(best[name], time.perf_counter() - t0)
        pose_2d, gt = validation(opts.data)
        # The lifters timed above, on the validation frames (the lift's own inputs, no image to normalise).
        medians = {name: median(m.lifter.sample_numpy(pose_2d, H, K, batch_size=BATCH) * 1000)
                   for name, m in models.items()}
    print(f"lift, H = {H}, K = {K}, test flip, {opts.threads} ONNX Runtime threads, best of {opts.repeats}; "
          f"error on {len(gt)} S8 validation frames (median, mm)")
    print(f"  {'':15s} {'poses/s':>8s} {'MPJPE':>7s} {'P-MPJPE':>8s} {'MPJPE to fp32':>14s}")
    for name in models:
        print(f"  {name:15s} {BATCH / best[name]:8.1f} {mpjpe(medians[name], gt).mean():7.2f} "
              f"{p_mpjpe(medians[name], gt).mean():8.2f} {mpjpe(medians[name], medians['fp32']).mean():14.2f}")
    print("  speed against fp32: " + ", ".join(f"{name} x{best['fp32'] / best[name]:.2f}" for name in models if name != "fp32"))


if __name__ == "__main__":
    main()
