"""The generalization table: diffusion models and their twins on data no training run touches.

Sets: (a) the Bandai held-out clips through unseen virtual cameras with detector-like 2D,
(b) the 8 real Human3.6M and MPI-INF-3DHP frames (every frame), (m) the same frames with
MediaPipe's 2D (those it finds; MediaPipe's world landmarks beside), (c) the Pose2Sim videos
(MediaPipe 2D per view against the triangulated landmarks; MediaPipe's world landmarks
beside), (l) the same scored on the limb joints alone (``pose2sim.LIMB_JOINTS``: the
reference's hips are MediaPipe's), (d) Human3.6M S9/S11 (every 100th frame, 4 cameras); and MPJPE against Gaussian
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

from snappose3d.data.readers.h36m import TEST_SUBJECTS, H36MMocap
from snappose3d.evaluation.runner import evaluate, load_rows
from snappose3d.evaluation.sweeps import lift_rows
from snappose3d.aggregation import median
from snappose3d import provenance
from snappose3d.metrics import MEAN_OVER_FRAMES, MEAN_OVER_GROUPS, mpjpe
from snappose3d.models.checkpoint import load_lifter

SETS = {"a": ("npz", "runs/sets/bandai_heldout.npz", 1), "b": ("npz", "runs/sets/real_frames.npz", 1),
        "m": ("npz", "runs/sets/real_frames_mediapipe.npz", 1),
        "c": ("pose2sim", "runs/pose2sim/reference.npz", 1), "l": ("pose2sim_limbs", "runs/pose2sim/reference.npz", 1),
        "d": ("h36m", "../shared/data/h36m", 100)}
NOISE_PX = (0.0, 5.0, 10.0, 20.0, 40.0)


def summary(res: dict, rows: dict) -> dict:
    s = res["scores"]
    g = MEAN_OVER_GROUPS  # the table's first rows average the groups of each set (GROUPS below)
    out = {"frames": res["frames"], "p_mpjpe_M": s["p_mpjpe"]["median"][g], "mpjpe_M": s["mpjpe"]["median"][g],
           "spearman": res["confidence"]["spearman"], "mpjpe_at_90": res["confidence"]["mpjpe_at_90"],
           "mpjpe_at_100": res["confidence"]["mpjpe_at_100"]}
    for row in ("twin", "baseline_3d"):
        if row in s["p_mpjpe"]:
            out[f"p_mpjpe_{row}"] = s["p_mpjpe"][row][g]
            out[f"mpjpe_{row}"] = s["mpjpe"][row][g]
    if len(set(rows.group)) <= 12:
        overall = (MEAN_OVER_GROUPS, MEAN_OVER_FRAMES)
        out["per_group_p_mpjpe_M"] = {k: v for k, v in s["p_mpjpe"]["median"].items() if k not in overall}
        if "twin" in s["p_mpjpe"]:
            out["per_group_p_mpjpe_twin"] = {k: v for k, v in s["p_mpjpe"]["twin"].items() if k not in overall}
    return out


def noise_sweep(models: dict, data: str, hypotheses: int, steps: int) -> dict:
    rows = H36MMocap(data, subjects=TEST_SUBJECTS).views(TEST_SUBJECTS, stride=400)
    gt = rows.pose_3d * 1000
    out = {"noise_px": list(NOISE_PX), "frames": int(len(gt))}
    for name, lifter in models.items():
        errs = []
        for sigma in NOISE_PX:
            jitter = np.random.default_rng(0).normal(0, sigma, rows.keypoints_2d.shape)
            noisy = rows.replace(keypoints_2d=rows.keypoints_2d + jitter)
            hyps = lift_rows(lifter, noisy, hypotheses, steps, 0, desc=f"{name} {sigma:g}px") * 1000
            errs.append(float(np.mean(mpjpe(median(hyps), gt))))
        out[name] = errs
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--model", action="append", required=True, help="name=diffusion.safetensors[,twin.safetensors]")
    ap.add_argument("--noise-model", action="append", default=[], help="name=checkpoint: extra rows of the noise sweep")
    ap.add_argument("-H", "--hypotheses", type=int, default=20)
    ap.add_argument("-K", "--steps", type=int, default=2)
    ap.add_argument("--sets", default="abmcld")
    ap.add_argument("--h36m-stride", type=int, default=SETS["d"][2])
    ap.add_argument("--no-noise-sweep", dest="noise_sweep", action="store_false")
    ap.add_argument("--test-flip", action="store_true",
                    help="half the hypotheses from the mirrored 2D (predict's default; models.flip_test)")
    opts = ap.parse_args()
    torch.set_num_threads(1)
    opts.out.mkdir(parents=True, exist_ok=True)
    table = {"hypotheses": opts.hypotheses, "steps": opts.steps, "test_flip": opts.test_flip, "sets": {}}
    pairs, files = {}, {}
    for spec in opts.model:
        name, paths = spec.split("=", 1)
        main_path, _, twin_path = paths.partition(",")
        pairs[name] = (load_lifter(main_path), load_lifter(twin_path) if twin_path else None)
        files[name] = (main_path, pairs[name][0].config.to_dict())
        if twin_path:
            files[f"{name}_twin"] = (twin_path, pairs[name][1].config.to_dict())
    for key in opts.sets:
        dataset, path, stride = SETS[key]
        stride = opts.h36m_stride if key == "d" else stride
        rows, report, _ = load_rows(dataset, path, stride)
        table["sets"][key] = {"dataset": dataset, "data": path, "stride": stride, "report": report}
        for name, (lifter, twin) in pairs.items():
            res = evaluate(lifter, rows, dataset, hypotheses=opts.hypotheses, steps=opts.steps, seed=0, twin=twin,
                           test_flip=opts.test_flip)
            table["sets"][key][name] = summary(res, rows)
            print(key, name, json.dumps(table["sets"][key][name])[:400], flush=True)
    if opts.noise_sweep:
        noise = {name: lifter for name, (lifter, _) in pairs.items()}
        for spec in opts.noise_model:
            name, path = spec.split("=", 1)
            noise[name] = load_lifter(path)
            files[name] = (path, noise[name].config.to_dict())
        table["noise_sweep"] = noise_sweep(noise, SETS["d"][1], opts.hypotheses, opts.steps)
        print(json.dumps(table["noise_sweep"]))
    data = [SETS[k][1] for k in opts.sets]
    table = {"provenance": provenance.record(models=files, data=data), **table}
    (opts.out / "table.json").write_text(json.dumps(table, indent=2))
    (opts.out / "table.md").write_text(markdown(table, list(pairs)))


SET_NAMES = {"a": "(a) Bandai held-out, virtual cameras, detector-like 2D", "b": "(b) real frames, true 2D",
             "m": "(b') real frames, MediaPipe 2D", "c": "(c) Pose2Sim, MediaPipe 2D",
             "l": "(c) Pose2Sim, limb joints", "d": "(d) Human3.6M S9/S11"}
# What the first table averages over (each group frame-weighted inside, then the plain mean).
GROUPS = {"a": "contents", "b": "frames", "m": "frames", "c": "views", "l": "views", "d": "actions"}


def markdown(table: dict, names: list[str]) -> str:
    """The one table (P-MPJPE / MPJPE, mm), the confidence rows, per-frame tables and the noise sweep."""
    keys = [k for k in SET_NAMES if k in table["sets"] and table["sets"][k].get(names[0])]
    head = "| | " + " | ".join(SET_NAMES[k] for k in keys) + " |\n|---|" + "---:|" * len(keys) + "\n"
    lines = []

    def cell(k, name, metric):
        v = table["sets"][k].get(name, {}).get(metric)
        return "-" if v is None else f"{v:.1f}"

    for name in names:
        for label, suffix in (("M", "M"), ("twin", "twin")):
            if any(f"p_mpjpe_{suffix}" in table["sets"][k].get(name, {}) for k in keys):
                lines.append(f"| {name} {label} | " + " | ".join(
                    f"{cell(k, name, f'p_mpjpe_{suffix}')} / {cell(k, name, f'mpjpe_{suffix}')}" for k in keys) + " |")
    first = names[0]
    if any("p_mpjpe_baseline_3d" in table["sets"][k].get(first, {}) for k in keys):
        lines.append("| MediaPipe world landmarks | " + " | ".join(
            f"{cell(k, first, 'p_mpjpe_baseline_3d')} / {cell(k, first, 'mpjpe_baseline_3d')}"
            if "p_mpjpe_baseline_3d" in table["sets"][k].get(first, {}) else "-" for k in keys) + " |")

        def below(k):  # the first model's median against MediaPipe's 3D: how much lower its P-MPJPE is
            r = table["sets"][k].get(first, {})
            return f"{100 * (1 - r['p_mpjpe_M'] / r['p_mpjpe_baseline_3d']):.1f} %" if "p_mpjpe_baseline_3d" in r else "-"
        lines.append(f"| {first} M: P-MPJPE below MediaPipe's | " + " | ".join(below(k) for k in keys) + " |")

    def confidence(k, name):
        r = table["sets"][k].get(name, {})
        return f"{r['spearman']:.2f}; {r['mpjpe_at_90']:.1f} / {r['mpjpe_at_100']:.1f}" if r else "-"

    d = table["sets"].get("d", {})
    means = "; ".join(f"{k}: mean over {GROUPS[k]}" for k in keys)
    flip = ", half of them from the mirrored 2D (test flip; the twin: the mean of its two poses)" \
        if table.get("test_flip") else ""
    every = f"; (d) every {d['stride']}th frame of the 4 cameras" if d else ""
    out = [f"**P-MPJPE / MPJPE (mm)**, median of H = {table['hypotheses']} hypotheses at K = {table['steps']}{flip} "
           f"({means}{every})\n",
           head + "\n".join(lines), "",
           "**Confidence**: Spearman (confidence, MPJPE); MPJPE (mean over frames) of the 90 % most confident "
           "frames / of all frames\n",
           head + "\n".join(f"| {name} | " + " | ".join(confidence(k, name) for k in keys) + " |" for name in names)]
    for k in ("b", "m"):
        if k not in keys:
            continue
        frames = list(table["sets"][k][first]["per_group_p_mpjpe_M"])
        out += ["", f"**{SET_NAMES[k]}: P-MPJPE (mm) per frame**\n",
                "| | " + " | ".join(frames) + " |\n|---|" + "---:|" * len(frames)]
        for name in names:
            for suffix in ("M", "twin"):
                per = table["sets"][k][name].get(f"per_group_p_mpjpe_{suffix}")
                if per:
                    out.append(f"| {name} {suffix} | " + " | ".join(f"{per[f]:.1f}" for f in frames) + " |")
    if "noise_sweep" in table:
        ns = table["noise_sweep"]
        out += ["", f"**MPJPE (mm, M) against Gaussian 2D noise** (Human3.6M S9/S11, every 400th frame, "
                f"{ns['frames']} rows)\n", "| sigma (px) | " + " | ".join(f"{v:g}" for v in ns["noise_px"]) + " |\n|---|"
                + "---:|" * len(ns["noise_px"])]
        out += [f"| {name} | " + " | ".join(f"{v:.1f}" for v in vals) + " |"
                for name, vals in ns.items() if name not in ("noise_px", "frames")]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
