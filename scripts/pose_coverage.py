"""How far each test pose lies from its nearest training pose, and how the error follows it.

Every pose (a test set's, the training stream's) is put on one body (the mean of
``bodies.REFERENCE_BODIES``: bone lengths do not count) and expressed in its torso's frame
(``bodies.torso_frames``: where it faces and how it is tilted do not count either: the
virtual cameras cover those). Pose2Sim's reference (MediaPipe's layout) lacks the spine,
thorax and head: its distances are over the joints it has (:func:`articulation`), and its
hips are MediaPipe's, not Human3.6M's, which adds to them. A test pose's distance to the training poses is the RMS
joint distance (mm) to the nearest of ``--train-poses`` poses drawn from the stream's
pools, as each config draws them: ``general`` (the pools as they are) and each
``--config`` (e.g. ``general_coverage``: rarity weights, recombined, bent and tilted poses).
With ``--model``, each test frame's P-MPJPE (median of H = 20, K = 2) is binned by that
distance. The sets are the generalization table's (a)-(d) (``scripts/generalization_table.py``,
made by ``scripts/make_generalization_sets.py``).

    python scripts/pose_coverage.py --out docs/results/coverage --config general,general_coverage \
        --model general=snappose3d/weights/snappose3d_general.safetensors [--train-poses 300000]

Writes ``OUT/results.md`` and ``OUT/results.json``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from generalization_table import SETS  # noqa: E402  the same sets, paths and strides

from snappose3d import provenance  # noqa: E402
from snappose3d.data.bodies import REFERENCE_BODIES, SEGMENTS, torso_frames, retarget  # noqa: E402
from snappose3d.skeleton import BONES, NUM_JOINTS, PARENTS  # noqa: E402

SET_NAMES = {"a": "(a) Bandai held-out", "b": "(b) real frames", "c": "(c) Pose2Sim", "d": "(d) H36M S9/S11"}
BINS_MM = (0.0, 50.0, 75.0, 100.0, 150.0, np.inf)
CHUNK = 4096


def mean_body() -> np.ndarray:
    """(16,) bone lengths (m) of the mean reference body."""
    seg = np.exp(np.log(np.asarray(list(REFERENCE_BODIES.values()))).mean(0))
    names = list(SEGMENTS)
    return np.array([seg[next(i for i, s in enumerate(names) if b in SEGMENTS[s])] for b in BONES])


def articulation(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 17, 3) poses in any frame, NaN where a joint is missing -> (N, 17, 3) float32
    metres on the mean body, root at the origin, in the torso's frame, and (N, 17) which
    joints count. A missing spine, thorax or head (MediaPipe's layout has none) is put where
    the body's other joints place it (thorax: between the shoulders; spine: between it and the
    pelvis; head: one neck_nose-thorax length past the nose) so that the joints below it can
    be placed, and does not count; nor does a joint below any other missing joint."""
    p = np.array(pose, np.float64)
    missing = np.isnan(p).any(-1)
    thorax = np.where(missing[:, 8, None], (p[:, 11] + p[:, 14]) / 2, p[:, 8])
    p[:, 8] = thorax
    p[:, 7] = np.where(missing[:, 7, None], (p[:, 0] + thorax) / 2, p[:, 7])
    p[:, 10] = np.where(missing[:, 10, None], 2 * p[:, 9] - thorax, p[:, 10])
    counts = ~missing
    for j in range(1, NUM_JOINTS):  # parents come first: a joint counts only if its parents do
        counts[:, j] &= counts[:, PARENTS[j]] | np.isin(PARENTS[j], (7, 8))
    p = retarget(np.nan_to_num(p), np.broadcast_to(mean_body(), (len(p), len(BONES))))
    p = p - p[:, :1]
    return np.einsum("nji,nkj->nki", torso_frames(p), p).astype(np.float32), counts


def nearest_rms_mm(test: np.ndarray, counts: np.ndarray, train: np.ndarray) -> np.ndarray:
    """(N, 17, 3) test poses, (N, 17) the joints that count, (M, 17, 3) train poses -> (N,) the
    RMS distance (mm) over the joints that count of each test pose to its nearest train pose."""
    out = np.empty(len(test))
    for pattern in np.unique(counts, axis=0):  # one search per set of joints counted
        rows = np.flatnonzero((counts == pattern).all(1))
        tr = train[:, pattern].reshape(len(train), -1).astype(np.float64)
        t2 = (tr ** 2).sum(-1)
        for s in range(0, len(rows), CHUNK):
            x = test[rows[s:s + CHUNK]][:, pattern].reshape(len(rows[s:s + CHUNK]), -1).astype(np.float64)
            d2 = (x ** 2).sum(-1)[:, None] + t2[None] - 2 * x @ tr.T
            out[rows[s:s + CHUNK]] = np.sqrt(np.maximum(d2.min(1), 0.0) / pattern.sum()) * 1000
    return out


def training_poses(config_name: str, data: str, n: int, seed: int) -> np.ndarray:
    """(n, 17, 3) world poses as the config's stream draws them, before bodies and cameras."""
    from snappose3d.models.config import load_config
    from snappose3d.training.trainer import mixed_stream

    config = load_config(config_name)
    return mixed_stream(config, data, None).poses(np.random.default_rng(seed), n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--config", default="general,general_coverage", help="stream configs, comma-separated")
    ap.add_argument("--model", action="append", default=[], help="NAME=WEIGHTS: bin its per-frame P-MPJPE by distance")
    ap.add_argument("--data", default="../shared/data/h36m")
    ap.add_argument("--train-poses", type=int, default=300_000)
    ap.add_argument("--h36m-stride", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    opts = ap.parse_args()
    from snappose3d.evaluation.runner import load_rows

    models = {spec.split("=", 1)[0]: (spec.split("=", 1)[1], None) for spec in opts.model}
    out = {"provenance": provenance.record(models=models, data=[SETS[k][1] for k in "abcd"]),
           "train_poses": opts.train_poses, "sets": {}, "configs": opts.config.split(",")}
    rows_by_set = {}
    for key in "abcd":
        dataset, path, stride = SETS[key]
        rows, _, _ = load_rows(dataset, path, opts.h36m_stride if key == "d" else stride)
        rows_by_set[key] = rows
        out["sets"][key] = {"frames": len(rows), "distance_mm": {}}
    for name in out["configs"]:
        train, _ = articulation(training_poses(name, opts.data, opts.train_poses, opts.seed))
        for key, rows in rows_by_set.items():
            dist = nearest_rms_mm(*articulation(rows.pose_3d), train)
            out["sets"][key]["distance_mm"][name] = dist.tolist()
            print(key, name, f"median {np.median(dist):.1f} p90 {np.percentile(dist, 90):.1f} max {dist.max():.1f}", flush=True)
    for spec in opts.model:
        name, weights = spec.split("=", 1)
        from snappose3d.aggregation import median
        from snappose3d.evaluation.sweeps import lift_rows
        from snappose3d.metrics import p_mpjpe
        from snappose3d.models.checkpoint import load_lifter

        lifter = load_lifter(weights, device="cpu")
        for key, rows in rows_by_set.items():
            hyps = lift_rows(lifter, rows, hypotheses=20, steps=2, seed=0, desc=f"{name} {key}")
            out["sets"][key].setdefault("p_mpjpe_mm", {})[name] = (p_mpjpe(median(hyps), rows.pose_3d) * 1000).tolist()
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps(out, indent=1))
    (opts.out / "results.md").write_text(markdown(out, rows_by_set))
    print((opts.out / "results.md").read_text())


def markdown(out: dict, rows_by_set: dict) -> str:
    configs = out["configs"]
    lines = ["# Distance of each test pose to its nearest training pose", "",
             f"RMS joint distance (mm) on one body, in the torso's frame, to the nearest of "
             f"{out['train_poses']:,} poses drawn by each config's stream "
             "(`scripts/pose_coverage.py`).", "",
             "| set | frames | " + " | ".join(f"{c}: median / 90th pct / max" for c in configs) + " |",
             "|---|---:|" + "---:|" * len(configs)]
    for key, s in out["sets"].items():
        cells = []
        for c in configs:
            d = np.asarray(s["distance_mm"][c])
            cells.append(f"{np.median(d):.0f} / {np.percentile(d, 90):.0f} / {d.max():.0f}")
        lines.append(f"| {SET_NAMES[key]} | {s['frames']} | " + " | ".join(cells) + " |")
    b = out["sets"]["b"]
    lines += ["", "The real frames, one by one (mm):", "", "| frame | " + " | ".join(configs) + " |",
              "|---|" + "---:|" * len(configs)]
    for i, seq in enumerate(rows_by_set["b"].group):
        lines.append(f"| {seq} | " + " | ".join(f"{b['distance_mm'][c][i]:.0f}" for c in configs) + " |")
    models = sorted({m for s in out["sets"].values() for m in s.get("p_mpjpe_mm", {})})
    for m in models:
        edges = [f"{lo:.0f}-{hi:.0f}" if np.isfinite(hi) else f">{lo:.0f}" for lo, hi in zip(BINS_MM[:-1], BINS_MM[1:])]
        lines += ["", f"`{m}`'s P-MPJPE (mm, median of H = 20, K = 2) by the distance to `{configs[0]}`'s "
                  "training poses (frames in brackets):", "", "| set | " + " | ".join(edges) + " |",
                  "|---|" + "---:|" * len(edges)]
        for key, s in out["sets"].items():
            d, e = np.asarray(s["distance_mm"][configs[0]]), np.asarray(s["p_mpjpe_mm"][m])
            cells = []
            for lo, hi in zip(BINS_MM[:-1], BINS_MM[1:]):
                sel = (d >= lo) & (d < hi)
                cells.append(f"{e[sel].mean():.0f} ({sel.sum()})" if sel.any() else "-")
            lines.append(f"| {SET_NAMES[key]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
