"""Human3.6M Protocol 1 (MPJPE) and Protocol 2 (P-MPJPE) per action, one row per aggregation.

Input 2D is the placed mocap projected through the real cameras (ground-truth 2D), test
subjects S9 and S11, all four cameras, every ``stride``-th frame.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .. import aggregation as agg
from ..data.h36m import ACTIONS, CAMERA_IDS, TEST_SUBJECTS, H36MMocap, normalized_inputs
from ..metrics import mpjpe, p_mpjpe, per_action
from ..models.lifter import Lifter

ROWS = ("average", "median", "random", "best_pose", "best_joint", "reprojection")


def sample_all(lifter: Lifter, x: np.ndarray, hypotheses: int, steps: int, seed: int,
               batch_size: int = 64, desc: str = "sampling") -> np.ndarray:
    """(N, 17, 2) normalised 2D -> (N, H, 17, 3) metres, batched with a progress bar."""
    gen = torch.Generator().manual_seed(seed)
    out = []
    for i in tqdm(range(0, len(x), batch_size), desc=desc, unit="batch"):
        out.append(lifter.sample(torch.from_numpy(x[i:i + batch_size]), hypotheses, steps, gen).numpy())
    return np.concatenate(out).astype(np.float64)


def evaluate_h36m(lifter: Lifter, data: str | Path, stride: int = 100, hypotheses: int = 20, steps: int = 20,
                  seed: int = 0, twin: Lifter | None = None, cache_dir: str | Path | None = None) -> dict:
    """Scores in mm: {"mpjpe": {row: {action: v, "average": v}}, "p_mpjpe": {...}, ...}."""
    mocap = H36MMocap(data, subjects=TEST_SUBJECTS, cache_dir=cache_dir, progress=True)
    v = mocap.views(TEST_SUBJECTS, stride=stride)
    x = normalized_inputs(v["k2d"], v["wh"]).astype(np.float32)
    gt = v["p3d"].astype(np.float64) * 1000
    f = np.stack([mocap.camera(s, c).f for s, c in zip(v["subject"], v["camera"])])
    c = np.stack([mocap.camera(s, c).c for s, c in zip(v["subject"], v["camera"])])
    t0 = time.time()
    hyps = sample_all(lifter, x, hypotheses, steps, seed) * 1000
    seconds = time.time() - t0
    results: dict = {"protocol": {"subjects": list(TEST_SUBJECTS), "cameras": list(CAMERA_IDS), "stride": stride,
                                  "frames": int(len(x)), "hypotheses": hypotheses, "steps": steps, "seed": seed,
                                  "input_2d": "ground truth (placed mocap through the real cameras)"},
                     "seconds_sampling": seconds, "mpjpe": {}, "p_mpjpe": {}}
    for row in ROWS:
        pose = agg.aggregate(hyps, row, gt=gt, seed=seed, uv=v["k2d"].astype(np.float64), f=f, c=c)
        results["mpjpe"][row] = per_action(mpjpe(pose, gt), v["action"])
        results["p_mpjpe"][row] = per_action(p_mpjpe(pose, gt), v["action"])
    conf = agg.confidence(hyps)
    results["confidence_spearman"] = _spearman(conf, mpjpe(agg.median(hyps), gt))
    if twin is not None:
        pose = sample_all(twin, x, 1, 1, seed, batch_size=1024, desc="twin")[:, 0] * 1000
        results["mpjpe"]["twin"] = per_action(mpjpe(pose, gt), v["action"])
        results["p_mpjpe"]["twin"] = per_action(p_mpjpe(pose, gt), v["action"])
    return results


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra = np.argsort(np.argsort(a)).astype(np.float64)
    rb = np.argsort(np.argsort(b)).astype(np.float64)
    return float(np.corrcoef(ra, rb)[0, 1])


def markdown_table(results: dict) -> str:
    """The paper's Table 1/2 layout: one row per aggregation, the 15 actions and the average."""
    lines = []
    for metric, title in (("mpjpe", "Protocol 1, MPJPE (mm)"), ("p_mpjpe", "Protocol 2, P-MPJPE (mm)")):
        lines += [f"**{title}**", "", "| | " + " | ".join(ACTIONS) + " | **Avg** |",
                  "|---|" + "---:|" * (len(ACTIONS) + 1)]
        for row, scores in results[metric].items():
            name = agg.SHORT_NAMES.get(row, row)
            cells = [f"{scores.get(a, float('nan')):.1f}" for a in ACTIONS]
            lines.append(f"| {name} | " + " | ".join(cells) + f" | **{scores['average']:.1f}** |")
        lines.append("")
    return "\n".join(lines)


def write_results(results: dict, out: str | Path) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    (out / "results.md").write_text(markdown_table(results))
