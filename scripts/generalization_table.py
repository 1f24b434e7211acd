"""The generalization table: diffusion models and their twins on data no training run touches.

Sets: (a) the Bandai held-out clips through unseen virtual cameras with detector-like 2D,
(b) the 8 real Human3.6M and MPI-INF-3DHP frames (every frame), (c) the Pose2Sim videos
(MediaPipe 2D per view against the triangulated landmarks; MediaPipe's world landmarks
beside), (d) Human3.6M S9/S11 (every 100th frame, 4 cameras); and MPJPE against Gaussian
2D noise (px) on Human3.6M S9/S11. Writes ``OUT/table.md`` and ``OUT/table.json``.

Usage: python scripts/generalization_table.py --out docs/results/generalization \
    --model new=snappose3d/weights/snappose3d_general.safetensors,snappose3d/weights/snappose3d_general_twin.safetensors \
    --model old=snappose3d/weights/snappose3d_cpu_visibility.safetensors,snappose3d/weights/snappose3d_cpu_twin.safetensors \
    [--noise-model clean2d=runs/compare/person_clean2d/best.safetensors]
"""
import argparse
import json
from pathlib import Path

import numpy as np
import torch

from snappose3d.data.h36m import TEST_SUBJECTS, H36MMocap, normalized_inputs
from snappose3d.evaluation.core import sample_all
from snappose3d.evaluation.runner import evaluate, load_rows
from snappose3d.aggregation import median
from snappose3d.metrics import mpjpe
from snappose3d.models.checkpoint import load_lifter

SETS = {"a": ("npz", "runs/sets/bandai_heldout.npz", 1), "b": ("npz", "runs/sets/real_frames.npz", 1),
        "c": ("pose2sim", "runs/pose2sim/reference.npz", 1), "d": ("h36m", "../shared/data/h36m", 100)}
NOISE_PX = (0.0, 5.0, 10.0, 20.0, 40.0)


def summary(res: dict, rows: dict) -> dict:
    s = res["scores"]
    out = {"frames": res["frames"], "p_mpjpe_M": s["p_mpjpe"]["median"]["average"], "mpjpe_M": s["mpjpe"]["median"]["average"],
           "spearman": res["confidence"]["spearman"], "mpjpe_at_90": res["confidence"]["mpjpe_at_90"],
           "mpjpe_at_100": res["confidence"]["mpjpe_at_100"]}
    for row in ("twin", "baseline_3d"):
        if row in s["p_mpjpe"]:
            out[f"p_mpjpe_{row}"] = s["p_mpjpe"][row]["average"]
            out[f"mpjpe_{row}"] = s["mpjpe"][row]["average"]
    if len(set(rows["group"])) <= 12:
        out["per_group_p_mpjpe_M"] = {k: v for k, v in s["p_mpjpe"]["median"].items() if k != "average"}
        if "twin" in s["p_mpjpe"]:
            out["per_group_p_mpjpe_twin"] = {k: v for k, v in s["p_mpjpe"]["twin"].items() if k != "average"}
    return out


def noise_sweep(models: dict, data: str, hypotheses: int, steps: int) -> dict:
    rows = H36MMocap(data, subjects=TEST_SUBJECTS).views(TEST_SUBJECTS, stride=400)
    gt = rows["p3d"] * 1000
    out = {"noise_px": list(NOISE_PX), "frames": int(len(gt))}
    for name, lifter in models.items():
        errs = []
        for sigma in NOISE_PX:
            noisy = {**rows, "k2d": rows["k2d"] + np.random.default_rng(0).normal(0, sigma, rows["k2d"].shape)}
            x = normalized_inputs(noisy, lifter.config.model.input_norm).astype(np.float32)
            hyps = sample_all(lifter, x, hypotheses, steps, 0, desc=f"{name} {sigma:g}px") * 1000
            errs.append(float(np.mean(mpjpe(median(hyps), gt))))
        out[name] = errs
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--model", action="append", required=True, help="name=diffusion.safetensors,twin.safetensors")
    ap.add_argument("--noise-model", action="append", default=[], help="name=checkpoint: extra rows of the noise sweep")
    ap.add_argument("-H", "--hypotheses", type=int, default=20)
    ap.add_argument("-K", "--steps", type=int, default=2)
    ap.add_argument("--sets", default="abcd")
    opts = ap.parse_args()
    torch.set_num_threads(1)
    opts.out.mkdir(parents=True, exist_ok=True)
    table = {"hypotheses": opts.hypotheses, "steps": opts.steps, "sets": {}}
    pairs = {}
    for spec in opts.model:
        name, paths = spec.split("=", 1)
        main_path, twin_path = paths.split(",")
        pairs[name] = (load_lifter(main_path), load_lifter(twin_path))
    for key in opts.sets:
        dataset, path, stride = SETS[key]
        rows, report = load_rows(dataset, path, stride)
        table["sets"][key] = {"dataset": dataset, "data": path, "stride": stride, "report": report}
        for name, (lifter, twin) in pairs.items():
            res = evaluate(lifter, rows, dataset, opts.hypotheses, opts.steps, 0, twin)
            table["sets"][key][name] = summary(res, rows)
            print(key, name, json.dumps(table["sets"][key][name])[:400], flush=True)
    noise = {name: lifter for name, (lifter, _) in pairs.items()}
    for spec in opts.noise_model:
        name, path = spec.split("=", 1)
        noise[name] = load_lifter(path)
    table["noise_sweep"] = noise_sweep(noise, SETS["d"][1], opts.hypotheses, opts.steps)
    (opts.out / "table.json").write_text(json.dumps(table, indent=2))
    print(json.dumps(table["noise_sweep"]))


if __name__ == "__main__":
    main()
