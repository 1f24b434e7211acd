"""The starting noise's scale against the median's error: does a colder sampler beat the twin?

    python scripts/measure_temperature.py --data ../shared/data/h36m \
        --model snappose3d/weights/snappose3d_general.safetensors \
        --twin snappose3d/weights/snappose3d_general_twin.safetensors [--scales 1,0.8,0.6,0.4,0.2,0]

On the training's own validation frames (``trainer.validation_arrays``: 1,000 frames of the
held-out Human3.6M S8 sequences, true 2D, the lifter's frame), H = 20 hypotheses at K = 2
from one seed's noise times each scale (0: every hypothesis from the zero pose). Prints the
MPJPE and P-MPJPE (mm) of the median and the mean of the hypotheses at each scale, and the
twin's, root-relative.
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

from snappose3d.aggregation import median
from snappose3d.metrics import mpjpe, p_mpjpe
from snappose3d.models.checkpoint import load_lifter
from snappose3d.training.trainer import validation_arrays

HYPOTHESES, STEPS, BATCH = 20, 2, 100


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="the Human3.6M mocap folder")
    ap.add_argument("--model", required=True)
    ap.add_argument("--twin", required=True)
    ap.add_argument("--scales", default="1,0.8,0.6,0.4,0.2,0")
    opts = ap.parse_args()
    torch.set_num_threads(1)
    lifter, twin = load_lifter(opts.model).eval(), load_lifter(opts.twin).eval()
    pose_2d, pose_3d = validation_arrays(lifter.config, opts.data)
    gt = pose_3d * 1000
    noise = np.random.default_rng(0).standard_normal((len(pose_2d), HYPOTHESES, 17, 3), dtype=np.float32)
    pose = twin.sample(torch.from_numpy(pose_2d), 1, 1).numpy()[:, 0] * 1000
    print(f"{len(pose_2d)} validation frames; MPJPE / P-MPJPE mm")
    print(f"  twin                 {mpjpe(pose, gt).mean():6.2f} / {p_mpjpe(pose, gt).mean():6.2f}")
    for scale in (float(v) for v in opts.scales.split(",")):
        hyps = np.concatenate([lifter.sample(torch.from_numpy(pose_2d[i:i + BATCH]), HYPOTHESES, STEPS,
                                             noise=torch.from_numpy(noise[i:i + BATCH] * scale)).numpy()
                               for i in range(0, len(pose_2d), BATCH)]) * 1000
        m, a = median(hyps), hyps.mean(1)
        print(f"  scale {scale:4.2f} median {mpjpe(m, gt).mean():6.2f} / {p_mpjpe(m, gt).mean():6.2f}, "
              f"mean {mpjpe(a, gt).mean():6.2f} / {p_mpjpe(a, gt).mean():6.2f}", flush=True)


if __name__ == "__main__":
    main()
