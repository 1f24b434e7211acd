"""Training throughput of the shipped paper configs on one device, one process, and what it
means for the paper's recipe (``train.epochs`` over the Human3.6M training rows).

    python benchmarks/bench_train.py [--device auto|cpu|cuda|cuda:N] [--threads N]
        [--iterations N] [--image-iterations N] [--warmup N] [--batch N] [--data H36M]

Rows: ``paper`` (pose only, d = 128) and ``paper_image`` (HRNet-W32 at the config's crop
size, frozen, DCE, d = 128), random weights, at the config's ``train.batch_size`` unless
``--batch``. Each iteration is the trainer's own step (``training.trainer.train_step``:
the batch to the device, the loss under its autocast, backward, Adam) on a random batch
(random crops for the image branch) already in memory: data loading is not timed (with
images, ``train.workers`` decode and crop JPEGs in parallel with it). ``--warmup``
iterations go before the timed ones. The 50-epoch estimate divides the rows of an epoch by
the measured samples/s, for the rows of the placed mocap (counted from ``--data`` when it
is there) and for VideoPose3D's standard count.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import torch

from snappose3d.data.readers.h36m import CAMERA_IDS, TRAIN_SUBJECTS, H36MMocap
from snappose3d.models.config import load_config
from snappose3d.models.device import resolve_device, uses_bf16
from snappose3d.models.lifter import Lifter
from snappose3d.training.trainer import is_validation, train_step

# S1, S5, S6, S7, S8, 4 cameras, every frame of VideoPose3D's data_3d_h36m.npz.
VIDEOPOSE3D_TRAIN_ROWS = 1_559_752
CONFIGS = ("paper", "paper_image")
DEFAULT_DATA = Path(os.environ.get("SNAPPOSE3D_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")) / "h36m"


def random_batch(config, batch: int, generator: torch.Generator) -> tuple:
    """The trainer's inputs for one step: 2D in [-1, 1], 3D metres, no mask, and for an image
    model crops of the config's size with their joints inside the crop grid."""
    m = config.model
    x = torch.rand((batch, m.num_joints, 2), generator=generator) * 2 - 1
    y = torch.randn((batch, m.num_joints, 3), generator=generator) * 0.3
    if not m.uses_image:
        return x, y, None
    images = torch.randn((batch, 3, *m.image_size), generator=generator)
    joints = torch.rand((batch, m.num_joints, 2), generator=generator) * 1.6 - 0.8
    return x, y, None, images, joints


def measure(name: str, device: torch.device, batch: int | None, warmup: int, iterations: int) -> dict:
    config = load_config(name)
    batch = batch or config.train.batch_size
    torch.manual_seed(0)
    lifter = Lifter(config).to(device).train()
    opt = torch.optim.Adam([p for p in lifter.parameters() if p.requires_grad], lr=config.train.lr)
    gen = torch.Generator().manual_seed(0)  # on the CPU, as in the trainer
    inputs = random_batch(config, batch, gen)
    for _ in range(warmup):
        train_step(lifter, opt, inputs, gen, device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    for _ in range(iterations):
        loss = train_step(lifter, opt, inputs, gen, device)
    loss = float(loss.detach())  # waits for the last step on a GPU
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    seconds = time.perf_counter() - t0
    return {"config": name, "batch": batch, "iterations": iterations, "seconds": seconds,
            "it_s": iterations / seconds, "samples_s": iterations * batch / seconds, "loss": loss,
            "epochs": config.train.epochs}


def mocap_rows(data: Path, cache_dir: Path | None) -> tuple[int, int] | None:
    """(training rows: S1, S5, S6, S7, S8 x 4 cameras x every frame; the rows an epoch of
    ``snappose3d train`` uses, S8's validation sequences held out), or None without the data."""
    if not (data / "mocap_expmap").is_dir():
        return None
    seqs = [s for s in H36MMocap(data, subjects=TRAIN_SUBJECTS, cache_dir=cache_dir).sequences
            if s.subject in TRAIN_SUBJECTS]
    cams = len(CAMERA_IDS)
    total = sum(len(s.world) for s in seqs) * cams
    return total, total - sum(len(s.world) for s in seqs if is_validation(s.subject, s.name)) * cams


def hours(rows: int, epochs: int, samples_s: float) -> str:
    return f"{rows * epochs / samples_s / 3600:,.1f} h"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--iterations", type=int, default=20, help="timed iterations of paper")
    ap.add_argument("--image-iterations", type=int, default=3, help="timed iterations of image configs")
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--batch", type=int, default=None, help="default: each config's train.batch_size")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the Human3.6M folder, for the row count")
    ap.add_argument("--cache-dir", type=Path, default=None)
    args = ap.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU, {torch.get_num_threads()} threads"
    print(f"device {device} ({where}); torch {torch.__version__}; "
          f"precision {'bf16 autocast' if uses_bf16(device) else 'fp32'}; one process")
    # Other processes on the machine slow a CPU run down: the load says how busy it was.
    print("load average before (1, 5, 15 min): " + ", ".join(f"{v:.1f}" for v in os.getloadavg()))
    results = []
    for name in args.configs.split(","):
        n = args.image_iterations if load_config(name).model.uses_image else args.iterations
        results.append(measure(name, device, args.batch, args.warmup, n))
        r = results[-1]
        print(f"  measured {name}: {r['iterations']} iterations in {r['seconds']:.1f} s", flush=True)

    print(f"\n{'config':<12} {'batch':>5} {'iters':>5} {'it/s':>8} {'samples/s':>10}")
    for r in results:
        print(f"{r['config']:<12} {r['batch']:>5} {r['iterations']:>5} {r['it_s']:>8.3f} {r['samples_s']:>10.1f}")

    counts = [("VideoPose3D's standard count", "VideoPose3D", VIDEOPOSE3D_TRAIN_ROWS)]
    found = mocap_rows(args.data, args.cache_dir)
    if found is None:
        print(f"\n(no mocap at {args.data}: the estimate uses the standard count alone)")
    else:
        counts += [("placed mocap (21 files fewer)", "our mocap", found[0]),
                   ("of which an epoch trains (S8 val held out)", "an epoch's rows", found[1])]
    print("\ntraining rows (S1, S5, S6, S7, S8; 4 cameras; every frame):")
    for label, _, rows in counts:
        print(f"  {label:<44} {rows:>10,}")
    print("load average after (1, 5, 15 min): " + ", ".join(f"{v:.1f}" for v in os.getloadavg()))
    epochs = results[0]["epochs"]
    print(f"\nestimated wall time of {epochs} epochs at the measured samples/s:")
    print(f"  {'config':<12} " + " ".join(f"{short:>16}" for _, short, _ in counts))
    for r in results:
        print(f"  {r['config']:<12} " + " ".join(f"{hours(rows, r['epochs'], r['samples_s']):>16}"
                                             for _, _, rows in counts))

if __name__ == "__main__":
    main()
