"""Does lifting a video's frames in batches (one noise draw per batch) make the poses jitter?

    python scripts/measure_batch_noise.py --data ../shared/data/h36m --out docs/results/batch_noise

Clips as ``measure_smoothing.make_clips`` builds them (S9 and S11, every 6th sequence, 64
frames at 50 Hz from the middle, detector-like 2D), lifted by the shipped model (H = 20,
K = 2, median, seed 0) in batches of 1 (the same noise for every frame), 8 and 64 frames, as
``predict --batch-frames`` does. MPJPE (mm) and acceleration error (mm/frame^2) as in
``measure_smoothing.summary``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import measure_smoothing as ms  # noqa: E402

from snappose3d.data.readers.h36m import TEST_SUBJECTS, H36MMocap  # noqa: E402
from snappose3d.inference.api import SnapPose3D  # noqa: E402

BATCHES = (1, 8, 64)


def lift_in_batches(model: SnapPose3D, clips: dict[str, np.ndarray], batch: int) -> np.ndarray:
    """(C, L, 17, 3) m, NaN where a frame hides more joints than the model takes."""
    c, n = clips["k2d"].shape[:2]
    pose = np.full((c, n, 17, 3), np.nan)
    for i in range(c):
        for s in range(0, n, batch):
            rows = np.arange(s, min(s + batch, n))
            rows = rows[(~clips["visible"][i][rows]).sum(1) <= model.max_hidden_joints]
            if len(rows):
                pose[i, rows] = model.lift(clips["k2d"][i][rows], tuple(clips["wh"][i]), hypotheses=ms.HYPOTHESES,
                                           steps=ms.STEPS, visible=clips["visible"][i][rows], seed=0,
                                     test_flip=False).pose_3d
    return pose


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data/h36m"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/batch_noise"))
    opts = ap.parse_args()
    clips = ms.make_clips(H36MMocap(opts.data), TEST_SUBJECTS, 64, 6, 1)
    model = SnapPose3D.load()
    rows = {b: ms.summary(lift_in_batches(model, clips, b), clips["p3d"], clips["gross"]) for b in BATCHES}
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps({"clips": list(clips["name"]), "by_batch": rows}, indent=1))
    lines = [f"{len(clips['name'])} clips of 64 frames (S9, S11), H = {ms.HYPOTHESES}, K = {ms.STEPS}, median",
             "| frames a batch | MPJPE mm | accel mm/frame^2 |", "|---:|---:|---:|"]
    lines += [f"| {b} | {r['mpjpe_mm']:.1f} | {r['accel_mm_per_frame2']:.1f} |" for b, r in rows.items()]
    (opts.out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
