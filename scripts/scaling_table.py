"""The scaling study's table and curves: validation MPJPE against training samples for runs of
several widths (their ``log.csv``), beside each width's lifting speed (``bench_scaling.py``'s JSON).

    python scripts/scaling_table.py --out docs/results/scaling --speed docs/results/scaling/speed.json \
        --run general_d8=RUNS/general_d8/log.csv --run general=snappose3d/weights/snappose3d_general.log.csv \
        --run general_d32=RUNS/general_d32/log.csv

``--run NAME=LOG``: a run of config NAME (its width from the config file). The validation
MPJPE is the training's own (``trainer.validate``: 1,000 frames of the held-out Human3.6M S8
sequences, the mean of H = 5 hypotheses at K = 5), logged every
``val_every`` epochs. Writes ``<out>/results.md`` and ``<out>/curves.png``; a run still going
is shown as far as it has come.
"""
from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

from snappose3d import provenance
from snappose3d.models.config import load_config


def read_log(path: Path, samples_per_epoch: int) -> tuple[list[dict], float]:
    """A log.csv's validated epochs (epoch, samples seen, validation MPJPE mm) and the median
    training speed over all its epochs (samples/s)."""
    rows, speeds = [], []
    with open(path) as fh:
        for r in csv.DictReader(fh):
            speeds.append(float(r["samples_per_s"]))
            if r["val_mpjpe_mm"] not in ("", "nan"):
                rows.append({"epoch": int(r["epoch"]), "samples": int(r["epoch"]) * samples_per_epoch,
                             "val_mpjpe_mm": float(r["val_mpjpe_mm"])})
    return rows, float(statistics.median(speeds)) if speeds else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--speed", type=Path, required=True, help="the JSON of benchmarks/bench_scaling.py")
    ap.add_argument("--run", action="append", required=True, help="NAME=LOG.csv, NAME a config")
    args = ap.parse_args()
    speed = {r["config"]: r for r in json.loads(args.speed.read_text())["rows"]}
    runs = {}
    for item in args.run:
        name, log = item.split("=", 1)
        config = load_config(name)
        rows, train_speed = read_log(Path(log), config.train.samples_per_epoch)
        runs[name] = {"dim": config.model.dim, "epochs": config.train.epochs, "rows": rows,
                      "train_speed": train_speed, "log": log}
    epochs = sorted({r["epoch"] for run in runs.values() for r in run["rows"]})
    lines = ["# Scaling: width against training samples and speed", "",
             f"`{provenance.record()['command']}`", "",
             "Validation MPJPE (mm, the training's own: 1,000 frames of the held-out Human3.6M S8 sequences, "
             "the mean of H = 5 hypotheses at K = 5) after each number of epochs of 64,000 samples, and the "
             "lifting speed of each width (`benchmarks/bench_scaling.py`: ONNX Runtime, H = 20, K = 2, "
             "random weights, poses/s).", "",
             "| config | d | parameters | batched poses/s | B = 1 poses/s | training samples/s | "
             + " | ".join(f"{e} ep." for e in epochs) + " |",
             "|---|---:|---:|---:|---:|---:|" + "---:|" * len(epochs)]
    for name, run in runs.items():
        s = speed.get(name, {})
        by_epoch = {r["epoch"]: r["val_mpjpe_mm"] for r in run["rows"]}
        lines.append(f"| {name} | {run['dim']} | {s.get('parameters', 0):,} | {s.get('batched_poses_per_s', float('nan')):.1f} | "
                     f"{s.get('b1_poses_per_s', float('nan')):.1f} | {run['train_speed']:.0f} | "
                     + " | ".join(f"{by_epoch[e]:.1f}" if e in by_epoch else "-" for e in epochs) + " |")
    lines += ["", "Logs: " + ", ".join(f"{n}: `{r['log']}` ({len(r['rows'])} of {r['epochs'] // 10} validations)"
                                       for n, r in runs.items()), ""]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.md").write_text("\n".join(lines))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for run in runs.values():
        ax.plot([r["samples"] / 1e6 for r in run["rows"]], [r["val_mpjpe_mm"] for r in run["rows"]], "o-",
                label=f"d = {run['dim']}")
    ax.set_xlabel("training samples (millions)")
    ax.set_ylabel("validation MPJPE (mm)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "curves.png", dpi=120)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
