"""Measure MediaPipe's 2D error, per H36M joint, in the person's body frame.

    python scripts/measure_detector_noise.py --out docs/results/detector_noise \
        [--data ../shared/data] [--reference runs/pose2sim/reference.npz]

Sources: the 4 real Human3.6M frames and the 4 real MPI-INF-3DHP frames (true 2D =
the datasets' own joints, so systematic offsets there are joint-DEFINITION differences),
and every Pose2Sim view (true 2D = reprojection of MediaPipe's own 4-view triangulation,
``scripts/pose2sim_reference.py``, so it measures per-view jitter, not definition offsets).

Units: fraction of the person's 2D size s = max side of the true joints' bounding box.
Body frame: ``down`` = unit(true thorax -> true pelvis); ``out`` = perpendicular to it,
towards the body's right (true l_hip -> r_hip) for right and centre joints and towards
the left for left joints. ``sd`` is the per-axis standard deviation after removing the
mean, sqrt((var_down + var_out) / 2). Gross error: |error| > 0.25 s. Swap: a left joint
nearer the true right joint than its own, or vice versa.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from snappose3d import provenance
from snappose3d.skeleton import JOINT_NAMES, LEFT, RIGHT, LAYOUTS, convert, convert_scores

GROSS = 0.25
MPI_TO_H36M = LAYOUTS["3dhp"].sources  # same index list as the brief: [14, 8, 9, ...]
PELVIS, THORAX, R_HIP, L_HIP = (JOINT_NAMES.index(n) for n in ("pelvis", "thorax", "r_hip", "l_hip"))


def image_samples(data: Path) -> dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """{source: [(mp (17, 2), mp scores (17,), true (17, 2) NaN where not labelled), ...]}."""
    import cv2

    from snappose3d.inference.detection.mediapipe_reference import MediaPipeLandmarks

    det = MediaPipeLandmarks(max_people=2)
    out: dict[str, list] = {"h36m": [], "3dhp": []}
    specs = [("h36m", data / "h36m/real_frames", ["test_h36m_body3d.npz"], None),
             ("3dhp", data / "3dhp/real_frames", ["test_3dhp_train.npz", "test_3dhp_test.npz"],
              [s[0] for s in MPI_TO_H36M])]
    for src, folder, files, order in specs:
        for fn in files:
            if not (folder / fn).is_file():
                print(f"  {src}: {folder / fn} not found, skipped")
                continue
            z = np.load(folder / fn)
            for name, part in zip(z["imgname"], z["part"]):
                part = part if order is None else part[order]
                true = np.where(part[:, 2:3] > 0, part[:, :2], np.nan)
                img = cv2.imread(str(folder / Path(str(name)).name))
                if img is None:
                    print(f"  {src}: cannot read {name}, skipped")
                    continue
                people = det(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
                if not people:
                    print(f"  {src}: no person found in {name}")
                    continue
                cands = [(convert(p.image, "mediapipe"), convert_scores(p.visibility, "mediapipe")) for p in people]
                # The annotated person: the detection nearest the true joints.
                mp, sc = min(cands, key=lambda c: np.nanmedian(np.linalg.norm(c[0] - true, axis=-1)))
                out[src].append((mp, sc, true))
    det.close()
    return out


def pose2sim_samples(ref_path: Path) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    from snappose3d.data.readers.pose2sim import load_reference, project_points

    ref = load_reference(ref_path)
    cams = list(ref["cameras"].values())
    world17 = convert(ref["world_3d"], "mediapipe")  # (F, P, 17, 3): derived joints as means in 3D
    mp17 = convert(ref["mp_2d"], "mediapipe")  # (F, P, V, 17, 2)
    sc17 = convert_scores(np.nan_to_num(ref["mp_score"]), "mediapipe")
    out = []
    F, P, V = ref["mp_2d"].shape[:3]
    for v, cam in enumerate(cams):
        true_v = project_points(cam, world17)  # (F, P, 17, 2)
        for f in range(F):
            for p in range(P):
                if np.isfinite(mp17[f, p, v]).any() and np.isfinite(true_v[f, p]).sum() > 20:
                    out.append((mp17[f, p, v], sc17[f, p, v], true_v[f, p]))
    return out


def body_errors(samples: list) -> dict[str, np.ndarray]:
    """Per sample and joint: down/out error components (fraction of s), |error|/s, swap flags, scores."""
    mp = np.stack([s[0] for s in samples])
    sc = np.stack([s[1] for s in samples])
    tr = np.stack([s[2] for s in samples])
    size = np.nanmax(np.nanmax(tr, 1) - np.nanmin(tr, 1), -1)[:, None, None]  # (N, 1, 1)
    down = tr[:, PELVIS] - tr[:, THORAX]
    down /= np.linalg.norm(down, axis=-1, keepdims=True)
    right = tr[:, R_HIP] - tr[:, L_HIP]
    right -= (right * down).sum(-1, keepdims=True) * down
    right /= np.linalg.norm(right, axis=-1, keepdims=True)
    sign = np.ones(len(JOINT_NAMES))
    sign[list(LEFT)] = -1.0  # left joints: "out" points to the body's left
    out_axis = sign[None, :, None] * right[:, None, :]  # (N, 17, 2)
    e = (mp - tr) / size
    partner = np.arange(len(JOINT_NAMES))
    partner[list(LEFT)], partner[list(RIGHT)] = RIGHT, LEFT
    own = np.linalg.norm(mp - tr, axis=-1)
    other = np.linalg.norm(mp - tr[:, partner], axis=-1)
    lr = np.zeros(len(JOINT_NAMES), bool)
    lr[list(LEFT + RIGHT)] = True
    return {"down": (e * down[:, None]).sum(-1), "out": (e * out_axis).sum(-1), "abs": np.linalg.norm(e, axis=-1),
            "swap": np.where(lr[None] & np.isfinite(own) & np.isfinite(other), other < own, False),
            "lr": lr[None] & np.isfinite(own) & np.isfinite(other), "score": sc}


def summarise(err: dict[str, np.ndarray]) -> dict:
    d, o, a = err["down"], err["out"], err["abs"]
    ok = np.isfinite(d) & np.isfinite(o)
    mean_d = [float(np.mean(d[ok[:, j], j])) if ok[:, j].any() else None for j in range(d.shape[1])]
    mean_o = [float(np.mean(o[ok[:, j], j])) if ok[:, j].any() else None for j in range(d.shape[1])]
    sd = []
    for j in range(d.shape[1]):
        m = ok[:, j]
        sd.append(float(np.sqrt((np.var(d[m, j]) + np.var(o[m, j])) / 2)) if m.sum() > 1 else None)
    gross = a[ok] > GROSS
    return {"offset_down": mean_d, "offset_out": mean_o, "sd": sd,
            "gross_rate": float(gross.mean()) if gross.size else None,
            "gross_rate_per_joint": [float((a[ok[:, j], j] > GROSS).mean()) if ok[:, j].any() else None
                                     for j in range(d.shape[1])],
            "swap_rate": float(err["swap"][err["lr"]].mean()) if err["lr"].any() else None,
            "samples": int(len(d)), "joints_measured": int(ok.sum())}


def score_split(err: dict[str, np.ndarray]) -> dict:
    """MediaPipe scores of joints with small (< 0.1 s) vs gross (> 0.25 s) errors, and the gross
    rate above a few score thresholds: to pick a visibility threshold."""
    ok = np.isfinite(err["abs"])
    a, s = err["abs"][ok], err["score"][ok]
    q = [5, 10, 25, 50, 75, 90]

    def pct(x: np.ndarray) -> dict:
        return {f"p{k}": float(np.percentile(x, k)) for k in q} | {"n": int(x.size)} if x.size else {"n": 0}

    thresholds = {}
    for t in (0.0, 0.3, 0.5, 0.7, 0.9, 0.95):
        m = s >= t
        thresholds[str(t)] = {"kept": float(m.mean()), "gross_rate": float((a[m] > GROSS).mean()) if m.any() else None}
    return {"small": pct(s[a < 0.1]), "gross": pct(s[a > GROSS]), "by_threshold": thresholds}


def fmt(x: float | None) -> str:
    """A signed fraction of s as a percentage."""
    return "—" if x is None else f"{x * 100:+.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("docs/results/detector_noise"))
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    ap.add_argument("--reference", type=Path, default=Path("runs/pose2sim/reference.npz"))
    args = ap.parse_args(argv)
    t0 = time.time()
    sources = image_samples(args.data)
    if args.reference.is_file():
        sources["pose2sim"] = pose2sim_samples(args.reference)
    else:
        print(f"  pose2sim: {args.reference} not found (run scripts/pose2sim_reference.py), skipped")
    sources = {k: v for k, v in sources.items() if v}
    if not sources:
        print("no data found", file=sys.stderr)
        return 2
    errs = {k: body_errors(v) for k, v in sources.items()}
    pooled_err = {k: np.concatenate([e[k] for e in errs.values()]) for k in next(iter(errs.values()))}
    # The pooled means weight every source EQUALLY (Pose2Sim has ~100x more samples than the
    # 8 real frames, and measures jitter only); the spread and rates are over all samples.
    per = {k: summarise(e) for k, e in errs.items()}
    pooled = summarise(pooled_err)
    for key in ("offset_down", "offset_out"):
        pooled[key] = [float(np.mean([p[key][j] for p in per.values() if p[key][j] is not None]))
                       for j in range(len(JOINT_NAMES))]
    data = [args.data / "h36m" / "real_frames", args.data / "3dhp" / "real_frames"]
    result = {"provenance": provenance.record(data=data + ([args.reference] if args.reference.is_file() else [])),
              "unit": "fraction of person size", "joints": list(JOINT_NAMES), **pooled,
              "per_source": per, "frames": {k: len(v) for k, v in sources.items()},
              "score_vs_error": {"pooled": score_split(pooled_err)} | {k: score_split(e) for k, e in errs.items()},
              "notes": {"h36m/3dhp": "true 2D = dataset joints: offsets include joint-definition differences",
                        "pose2sim": "true 2D = reprojection of MediaPipe's own 4-view triangulation: jitter only; "
                                    "frames counts person-views",
                        "pooled": "offsets: mean of the per-source means; sd, rates: all samples pooled",
                        "sd": "per-axis sd after removing the mean: sqrt((var_down + var_out) / 2)"}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "measured.json").write_text(json.dumps(result, indent=1))

    cmd = "python scripts/measure_detector_noise.py " + " ".join(sys.argv[1:])
    lines = ["# MediaPipe 2D error per joint (H36M 17 joints)", "", f"Made by `{cmd}` ({time.time() - t0:.0f} s).", "",
             "Units: % of the person's 2D size s (max side of the true joints' box). `down`: along true "
             "thorax -> pelvis; `out`: perpendicular, towards the body's right for right/centre joints, "
             "its left for left joints. sd: per-axis, mean removed. gross: |error| > 0.25 s.", "",
             "H36M / 3DHP truth is the datasets' own joints (offsets = definition differences, 4 frames each: "
             "very few samples); Pose2Sim truth is MediaPipe's own triangulation (jitter only).", ""]
    names = list(per)
    head = "| joint | " + " | ".join(f"{n} down | {n} out | {n} sd" for n in names + ["pooled"]) + " |"
    lines += [head, "|" + "---|" * (1 + 3 * (len(names) + 1))]
    for j, jn in enumerate(JOINT_NAMES):
        cells = []
        for r in [per[n] for n in names] + [pooled]:
            cells += [fmt(r["offset_down"][j]), fmt(r["offset_out"][j]),
                      "—" if r["sd"][j] is None else f"{r['sd'][j] * 100:.1f}"]
        lines.append(f"| {jn} | " + " | ".join(cells) + " |")
    lines += ["", "| source | samples | gross rate | swap rate |", "|---|---|---|---|"]
    for n, r in list(per.items()) + [("pooled", pooled)]:
        swap = "—" if r["swap_rate"] is None else f"{r['swap_rate']:.3f}"
        lines.append(f"| {n} | {r['samples']} | {r['gross_rate']:.3f} | {swap} |")
    ss = result["score_vs_error"]["pooled"]
    lines += ["", "MediaPipe score (pooled) of joints with small (< 0.1 s) vs gross (> 0.25 s) errors:", "",
              "| errors | n | p5 | p10 | p25 | p50 | p75 | p90 |", "|---|---|---|---|---|---|---|---|"]
    for k in ("small", "gross"):
        d = ss[k]
        lines.append(f"| {k} | {d['n']} | " + " | ".join(f"{d.get(f'p{q}', float('nan')):.2f}"
                                                       for q in (5, 10, 25, 50, 75, 90)) + " |")
    lines += ["", "| score >= | kept | gross rate |", "|---|---|---|"]
    for t, d in ss["by_threshold"].items():
        gross = "—" if d["gross_rate"] is None else f"{d['gross_rate']:.3f}"
        lines.append(f"| {t} | {d['kept']:.3f} | {gross} |")
    (args.out / "measured.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
