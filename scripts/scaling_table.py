"""The scaling study's table and curves: validation MPJPE against training samples for runs of
several widths and budgets (their ``log.csv``), beside each width's lifting speed
(``bench_scaling.py``'s JSON), and the held-out sets' P-MPJPE of their checkpoints against
training samples and against speed (``generalization_table.py``'s ``table.json``).

    python scripts/scaling_table.py --out docs/results/scaling --speed docs/results/scaling/speed.json \
        --run general_d8=RUNS/general_d8/log.csv --run general=snappose3d/weights/snappose3d_general.log.csv \
        --run general_d32=RUNS/general_d32/log.csv \
        --sets general_d32@48=docs/results/scaling/sets_d32_e48/table.json ...

``--run NAME=LOG``: a run of config NAME (its width and samples per epoch from the config
file). The validation MPJPE is the training's own (``trainer.validate``: 1,000 frames of the
held-out Human3.6M S8 sequences, the mean of H = 5 hypotheses at K = 5), logged every
``val_every`` epochs. ``--sets NAME@EPOCH=TABLE[#MODEL]``: run NAME's checkpoint after EPOCH
epochs, scored in TABLE under the model name MODEL (default NAME). The speed of a run is its
width's row in the speed JSON (the config's own row, else the row of the same width). Writes
``<out>/results.md``, ``<out>/curves.png`` and, with ``--sets``, ``<out>/sets.png``; a run
still going is shown as far as it has come.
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


# The held-out sets, in generalization_table.py's keys and order.
SET_NAMES = {"a": "(a) Bandai held-out", "b": "(b) real frames", "m": "(b') real, MediaPipe 2D",
             "c": "(c) Pose2Sim", "l": "(c) Pose2Sim, limb joints", "d": "(d) H36M S9/S11"}
SPEED_TICKS = (10, 20, 50, 100, 200, 500)  # poses/s on the log axis


def read_sets(spec: str, runs: dict) -> dict:
    """One ``--sets NAME@EPOCH=TABLE[#MODEL]``: the run, the samples seen and the P-MPJPE /
    MPJPE (mm, median) on every set the table holds."""
    head, path = spec.split("=", 1)
    name, epoch = head.split("@")
    path, _, model = path.partition("#")
    if name not in runs:
        raise SystemExit(f"--sets {spec}: no --run {name}")
    table = json.loads(Path(path).read_text())
    model = model or name
    scores = {k: (v[model]["p_mpjpe_M"], v[model]["mpjpe_M"]) for k, v in table["sets"].items() if model in v}
    if not scores:
        raise SystemExit(f"--sets {spec}: {path} holds no model {model!r}")
    return {"run": name, "epoch": int(epoch), "samples": int(epoch) * runs[name]["samples_per_epoch"],
            "scores": scores, "table": path}


def speed_row(speed: dict, name: str, dim: int) -> dict:
    """The speed JSON's row of config ``name``, else of its width (the speed depends on the network alone)."""
    rows = speed["rows"]
    return next((r for r in rows if r["config"] == name), next((r for r in rows if r["dim"] == dim), {}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--speed", type=Path, required=True, help="the JSON of benchmarks/bench_scaling.py")
    ap.add_argument("--run", action="append", required=True, help="NAME=LOG.csv, NAME a config")
    ap.add_argument("--sets", action="append", default=[],
                    help="NAME@EPOCH=TABLE.json[#MODEL]: run NAME's checkpoint after EPOCH epochs on the held-out sets")
    args = ap.parse_args()
    speed = json.loads(args.speed.read_text())
    runs = {}
    for item in args.run:
        name, log = item.split("=", 1)
        config = load_config(name)
        rows, train_speed = read_log(Path(log), config.train.samples_per_epoch)
        runs[name] = {"dim": config.model.dim, "epochs": config.train.epochs, "rows": rows,
                      "samples_per_epoch": config.train.samples_per_epoch, "train_speed": train_speed, "log": log,
                      "speed": speed_row(speed, name, config.model.dim)}
    by_checkpoint: dict[tuple[str, int], dict] = {}  # one checkpoint's sets may come from several tables
    for spec in args.sets:
        pt = read_sets(spec, runs)
        have = by_checkpoint.setdefault((pt["run"], pt["epoch"]), {**pt, "scores": {}, "tables": []})
        have["scores"].update(pt["scores"])
        have["tables"].append(pt["table"])
    points = list(by_checkpoint.values())
    epochs = sorted({r["epoch"] for run in runs.values() for r in run["rows"]})
    lines = ["# Scaling: width and budget against training samples and speed", "",
             f"`{provenance.record()['command']}`", "",
             "Validation MPJPE (mm, the training's own: 1,000 frames of the held-out Human3.6M S8 sequences, "
             "the mean of H = 5 hypotheses at K = 5) after each number of epochs (of the samples per epoch "
             "shown), and the lifting speed of each width (`benchmarks/bench_scaling.py`: ONNX Runtime, "
             "H = 20, K = 2, random weights, poses/s).", "",
             "| config | d | parameters | batched poses/s | B = 1 poses/s | training samples/s | samples/epoch | "
             + " | ".join(f"{e} ep." for e in epochs) + " |",
             "|---|---:|---:|---:|---:|---:|---:|" + "---:|" * len(epochs)]
    for name, run in runs.items():
        s = run["speed"]
        by_epoch = {r["epoch"]: r["val_mpjpe_mm"] for r in run["rows"]}
        lines.append(f"| {name} | {run['dim']} | {s.get('parameters', 0):,} | {s.get('batched_poses_per_s', float('nan')):.1f} | "
                     f"{s.get('b1_poses_per_s', float('nan')):.1f} | {run['train_speed']:.0f} | "
                     f"{run['samples_per_epoch']:,} | "
                     + " | ".join(f"{by_epoch[e]:.1f}" if e in by_epoch else "-" for e in epochs) + " |")
    lines += ["", "Logs: " + ", ".join(f"{n}: `{r['log']}` ({len(r['rows'])} of {r['epochs'] // 10} validations)"
                                       for n, r in runs.items()), ""]
    keys = [k for k in SET_NAMES if any(k in pt["scores"] for pt in points)]
    if points:
        lines += ["Held-out sets: P-MPJPE / MPJPE (mm, the median of H = 20 at K = 2, without the test flip) of "
                  "each run's checkpoint after the epochs shown.", "",
                  "| config | epoch | samples (M) | " + " | ".join(SET_NAMES[k] for k in keys) + " | tables |",
                  "|---|---:|---:|" + "---:|" * len(keys) + "---|"]
        for pt in sorted(points, key=lambda q: (list(runs).index(q["run"]), q["epoch"])):
            cells = [f"{pt['scores'][k][0]:.1f} / {pt['scores'][k][1]:.1f}" if k in pt["scores"] else "-" for k in keys]
            lines.append(f"| {pt['run']} | {pt['epoch']} | {pt['samples'] / 1e6:.2f} | " + " | ".join(cells)
                         + " | " + ", ".join(f"`{t}`" for t in pt["tables"]) + " |")
        lines.append("")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.md").write_text("\n".join(lines))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for name, run in runs.items():
        ax.plot([r["samples"] / 1e6 for r in run["rows"]], [r["val_mpjpe_mm"] for r in run["rows"]], "o-",
                label=f"{name} (d = {run['dim']})")
    ax.set_xlabel("training samples (millions)")
    ax.set_ylabel("validation MPJPE (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "curves.png", dpi=120)
    if points:
        plot_sets(points, runs, keys, args.out / "sets.png")
    print("\n".join(lines))


def plot_sets(points: list[dict], runs: dict, keys: list[str], path: Path) -> None:
    """Each set's P-MPJPE against training samples (top row, one line a run) and against the
    batched lifting speed (bottom row, each run's latest checkpoint)."""
    import matplotlib.ticker
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(keys), figsize=(3 * len(keys), 5.5), squeeze=False)
    for col, k in enumerate(keys):
        for name in runs:
            pts = sorted((q for q in points if q["run"] == name and k in q["scores"]), key=lambda q: q["samples"])
            if not pts:
                continue
            line, = axes[0, col].plot([q["samples"] / 1e6 for q in pts], [q["scores"][k][0] for q in pts], "o-",
                                      label=name)
            fast = runs[name]["speed"].get("batched_poses_per_s")
            if fast:
                axes[1, col].plot([fast], [pts[-1]["scores"][k][0]], "o", color=line.get_color())
        axes[0, col].set_title(SET_NAMES[k], fontsize=9)
        axes[0, col].set_xlabel("training samples (M)", fontsize=8)
        axes[1, col].set_xlabel("poses/s, batched (log)", fontsize=8)
        axes[1, col].set_xscale("log")
        axes[1, col].set_xticks(SPEED_TICKS)
        axes[1, col].xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        axes[1, col].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        for row in (0, 1):
            axes[row, col].grid(alpha=0.3)
            axes[row, col].tick_params(labelsize=7)
    axes[0, 0].set_ylabel("P-MPJPE (mm)")
    axes[1, 0].set_ylabel("P-MPJPE, latest (mm)")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="lower center", ncol=len(runs), fontsize=7)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
