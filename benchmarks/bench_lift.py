"""Lifting speed and memory on this machine: poses per second at B = 1 (one frame a call)
and peak resident memory, for each backend and setting, with ratios measured in this run.

    python benchmarks/bench_lift.py [--quick] [--json OUT.json]

Every configuration runs in a fresh subprocess, so that its thread count and its peak RSS
are its own. Rows: the shipped pose-only model (torch, batched hypotheses, conditioning
once per frame; the same through ONNX Runtime; bf16 autocast), a naive reference loop
(conditioning recomputed at every step, fp32, one hypothesis at a time), the `paper`
config pose-only (d = 128) and the `paper_image` config (HRNet-W32 at 256 x 192, DCE, d =
128; the backbone runs once per frame, inside the timing), both with random weights:
speed does not depend on them.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

WORKER = r'''
import json, resource, sys, time
import numpy as np, torch
args = json.loads(sys.argv[1])
torch.set_num_threads(args["threads"])
from snappose3d.inference.api import DEFAULT_WEIGHTS
from snappose3d.models.checkpoint import load_lifter
from snappose3d.models.config import load_config
from snappose3d.models.lifter import Lifter
x = np.load(args["sample"])["x"][:1]  # one frame, screen-normalised 2D
H, K, mode = args["H"], args["K"], args["mode"]
if mode == "onnx":
    from snappose3d.inference.onnx import OnnxLifter
    lifter = OnnxLifter(args["onnx"], threads=args["threads"])
elif mode in ("paper", "paper_image"):
    torch.manual_seed(0)
    lifter = Lifter(load_config(mode)).eval()
else:
    lifter = load_lifter(DEFAULT_WEIGHTS)

def naive():
    # The reference: context recomputed at every step, one hypothesis at a time (the shared loop).
    from snappose3d.diffusion.ddim import sample_loop
    d = lifter.denoiser
    p = torch.from_numpy(x)
    g = torch.Generator().manual_seed(0)
    sched = lifter.config.model.sampler(K)
    with torch.no_grad():
        for _ in range(H):
            sample_loop(lambda xt, t: d(d.encode_context(p), xt, torch.full((1,), t)),
                        torch.randn((1, 17, 3), generator=g), sched)

def with_image():
    # One frame: a 256 x 192 crop and its joints (the crop's content does not change the cost).
    g = torch.Generator().manual_seed(0)
    images = torch.randn((1, 3, *lifter.config.model.image_size), generator=g)
    joints = torch.rand((1, 17, 2), generator=g) * 1.6 - 0.8
    lifter.sample(torch.from_numpy(x), H, K, g, images=images, crop_joints=joints)

def batched():
    if mode == "paper_image":
        with_image()
    elif mode == "bf16":
        with torch.autocast("cpu", dtype=torch.bfloat16):
            lifter.sample_numpy(x, H, K)
    else:
        lifter.sample_numpy(x, H, K)

run = naive if mode == "naive" else batched
run()  # warm-up
n, t0 = 0, time.perf_counter()
while n < args["min_reps"] or (time.perf_counter() - t0 < args["min_seconds"] and n < 200):
    run()
    n += 1
sec = (time.perf_counter() - t0) / n
print(json.dumps({"poses_per_s": 1.0 / sec, "ms_per_pose": sec * 1000,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
'''


def measure(cfg: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", WORKER, json.dumps(cfg)], capture_output=True, text=True,
                         env={"OMP_NUM_THREADS": str(cfg["threads"]), "PATH": "/usr/bin:/bin"}, timeout=1800)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    ap.add_argument("--skip-paper", action="store_true", help="leave out the d = 128 paper config (slow)")
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        run_all(opts, Path(folder))


def run_all(opts: argparse.Namespace, tmp: Path) -> None:
    import numpy as np

    from snappose3d.camera import normalize_inputs
    from snappose3d.inference.api import DEFAULT_WEIGHTS
    from snappose3d.models.export import export_onnx
    from snappose3d.models.checkpoint import load_lifter

    demo = np.load(Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "demo_h36m.npz")
    shipped = load_lifter(DEFAULT_WEIGHTS)
    x = normalize_inputs(demo["keypoints_2d"], demo["image_size"], shipped.config.model.input_norm,
                         f=demo["intrinsics"][:, :2], c=demo["intrinsics"][:, 2:])
    np.savez(tmp / "x.npz", x=x.astype(np.float32))
    onnx = export_onnx(shipped, tmp / "m.onnx")
    base = {"sample": str(tmp / "x.npz"), "onnx": str(onnx), "min_reps": 2 if opts.quick else 5,
            "min_seconds": 0.5 if opts.quick else 3.0}
    rows = []

    def row(label: str, **cfg) -> dict:
        r = measure({**base, **cfg})
        r.update(label=label, **cfg)
        rows.append(r)
        print(f"{label:44s} H={cfg['H']:3d} K={cfg['K']:3d} threads={cfg['threads']}  "
              f"{r['poses_per_s']:8.2f} poses/s  {r['ms_per_pose']:9.1f} ms  peak RSS {r['peak_rss_mb']:6.0f} MB",
              flush=True)
        return r

    print("B = 1 (one frame a call); poses/s = aggregated poses (frames) per second\n")
    head = {}
    for threads in (1, 2):
        head[threads] = {m: row(f"shipped pose-only, {m}", mode=m, H=20, K=20, threads=threads)
                         for m in ("naive", "torch", "onnx", "bf16")}
    print("\nagainst H (K = 20) and K (H = 20), shipped model, torch and ONNX Runtime, 1 thread")
    sweep = {}
    for mode in ("torch", "onnx"):
        for h in (1, 5, 20, 50):
            sweep[(mode, "H", h)] = row(f"shipped, {mode}", mode=mode, H=h, K=20, threads=1)
        for k in (1, 2, 5, 10, 20):
            sweep[(mode, "K", k)] = row(f"shipped, {mode}", mode=mode, H=20, K=k, threads=1)
    if not opts.skip_paper:
        print("\npaper config (d = 128), pose only")
        for threads in (1, 2):
            row("paper config pose-only, torch", mode="paper", H=20, K=20, threads=threads)
    if not opts.skip_paper:
        print("\npaper config with the image branch (HRNet-W32 256 x 192 + DCE + pose), torch")
        for threads in (1, 2):
            row("paper_image config, torch", mode="paper_image", H=20, K=20, threads=threads)

    print("\nspeed-up ratios, measured in this run (H = K = 20 unless said)")
    for threads in (1, 2):
        h = head[threads]
        print(f"  {threads} thread(s): batched torch / naive loop   x{h['torch']['poses_per_s'] / h['naive']['poses_per_s']:.1f}")
        print(f"  {threads} thread(s): ONNX Runtime / batched torch  x{h['onnx']['poses_per_s'] / h['torch']['poses_per_s']:.2f}")
        print(f"  {threads} thread(s): ONNX Runtime / naive loop     x{h['onnx']['poses_per_s'] / h['naive']['poses_per_s']:.1f}")
        print(f"  {threads} thread(s): bf16 autocast / fp32 torch    x{h['bf16']['poses_per_s'] / h['torch']['poses_per_s']:.2f}")
    for mode in ("torch", "onnx"):
        print(f"  {mode}: K = 2 / K = 20   x{sweep[(mode, 'K', 2)]['poses_per_s'] / sweep[(mode, 'K', 20)]['poses_per_s']:.1f}"
              f"    K = 1 / K = 20   x{sweep[(mode, 'K', 1)]['poses_per_s'] / sweep[(mode, 'K', 20)]['poses_per_s']:.1f}")
    print(f"  2 threads / 1 thread (ONNX)  x{head[2]['onnx']['poses_per_s'] / head[1]['onnx']['poses_per_s']:.2f}")
    best = max(rows, key=lambda r: r["poses_per_s"] if (r["H"], r["K"]) == (20, 20) and not r["mode"].startswith("paper") else 0)
    print(f"\ntarget 100 poses/s at H = K = 20, B = 1: best {best['poses_per_s']:.1f} ({best['label']}, "
          f"{best['threads']} threads): {'reached' if best['poses_per_s'] >= 100 else 'NOT reached'}")
    image_rss = [r["peak_rss_mb"] for r in rows if r["mode"] == "paper_image"]
    if image_rss:
        print(f"target: paper config with the image branch under 1.5 GB peak RSS: {max(image_rss):.0f} MB, "
              f"{'reached' if max(image_rss) < 1536 else 'NOT reached'}")
    if opts.json:
        opts.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
