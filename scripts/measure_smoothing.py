"""Does the lifter's spread help to smooth video? Kalman/RTS smoothing of lifted Human3.6M clips.

    python scripts/measure_smoothing.py --data ../shared/data/h36m --out docs/results/smoothing

Clips: one per mocap sequence, consecutive frames at 50 Hz from the middle of the
sequence, seen by one real camera (the 4 cameras in turn over the sequences), with
detector-like 2D (``DetectorNoise()``, its default parameters, drawn independently per
frame; the joints it flags are hidden from the lifter). Lifted by the shipped model
(``SnapPose3D.load()``, H = 20, K = 2, median). A frame hiding more joints than the model
takes is not lifted: a missing measurement (NaN).

1. Sweep, on the TRAINING subjects only (S1, S5, S6, S7, S8; every other sequence): the
   process noise q (and, for the spread-driven smoother, the spread floor) of each
   variant, offline and online, chosen by the lowest MPJPE.
2. Test, on S9 and S11 (every sequence), with the parameters chosen in 1: (a) the
   lifted poses, (b) the smoother with a constant noise (each clip's mean spread; b' per
   joint), (c) the smoother with the spread-driven noise. MPJPE (mm, root-relative, as
   metrics.mpjpe) and acceleration error (mm/frame^2: mean over joints of |predicted -
   true second difference|, as in Kanazawa et al. 2019 / VIBE), on every frame (accel:
   every interior frame) of every clip. Paired differences are over clips (mean +- 1.96 se).
   The q sweep on the test clips is reported too, only to show whether the conclusion
   depends on q: nothing is chosen on it.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from snappose3d import provenance, smoothing
from snappose3d.data.readers.h36m import CAMERA_IDS, FPS, TEST_SUBJECTS, TRAIN_SUBJECTS, H36MMocap
from snappose3d.data.synthesis.noise import DetectorNoise, body_frame
from snappose3d.inference.api import DEFAULT_ONNX, SnapPose3D
from snappose3d.metrics import mpjpe

SEED = 20260512
HYPOTHESES, STEPS = 20, 2
Q_GRID = tuple(float(f"{q:.3g}") for q in 10.0 ** np.arange(-3.0, 2.01, 0.25))  # m^2/s^3
FLOOR_GRID = (0.001, 0.0025, 0.005, 0.01, 0.02)  # m, a sensitivity check only: the floor stays MIN_SPREAD
GROSS = 0.25  # a frame with a 2D joint off by more than s / 4: a gross error or a swap
VARIANTS = {"b": "constant noise (mean spread)", "b'": "constant noise per joint", "c": "spread-driven noise"}


def make_clips(mocap: H36MMocap, subjects, length: int, every: int, seed: int) -> dict[str, np.ndarray]:
    """Stacked clips: k2d (C, L, 17, 2) noisy px, visible, gross (C, L), p3d (C, L, 17, 3) m, wh (C, 2)."""
    seqs = sorted((s for s in mocap.sequences if s.subject in subjects), key=lambda s: (s.subject, s.action, s.subaction))
    seqs = seqs[::every]
    out: dict[str, list] = {k: [] for k in ("k2d", "visible", "gross", "p3d", "wh", "name")}
    noise = DetectorNoise()
    for i, seq in enumerate(seqs):
        cam = CAMERA_IDS[i % len(CAMERA_IDS)]
        start = (len(seq.world) - length) // 2
        rows = mocap.camera_rows(seq, cam, np.arange(start, start + length))
        rng = np.random.default_rng([seed, i])
        k2d, vis = noise.apply(rng, rows.keypoints_2d, np.ones((length, 17), bool))
        size = body_frame(rows.keypoints_2d.astype(np.float64))[0]
        out["gross"].append((np.linalg.norm(k2d - rows.keypoints_2d, axis=-1).max(-1) > GROSS * size))
        out["k2d"].append(k2d), out["visible"].append(vis), out["p3d"].append(rows.pose_3d)
        out["wh"].append(rows.image_size[0])
        out["name"].append(f"{seq.subject}/{seq.action}_{seq.subaction} cam {cam} frames {start}-{start + length - 1}")
    return {k: np.asarray(v) for k, v in out.items()}


def lift_clips(model: SnapPose3D, clips: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Median pose (C, L, 17, 3) and joint_std (C, L, 17), metres; NaN where a frame is not lifted."""
    c, n = clips["k2d"].shape[:2]
    pose, spread = np.full((c, n, 17, 3), np.nan), np.full((c, n, 17), np.nan)
    for i in range(c):
        ok = (~clips["visible"][i]).sum(1) <= model.max_hidden_joints
        r = model.lift(clips["k2d"][i][ok], tuple(clips["wh"][i]), hypotheses=HYPOTHESES, steps=STEPS,
                       visible=clips["visible"][i][ok], seed=i, test_flip=False)
        pose[i, ok], spread[i, ok] = r.pose_3d, r.joint_std
    return pose, spread


def run(pose: np.ndarray, spread: np.ndarray, variant: str, q: float, floor: float, online: bool) -> np.ndarray:
    """Smooth every clip: clips of one length go through as one (L, C * 17, 3) video."""
    c, n, j = spread.shape
    if variant == "a":
        return pose
    if variant in ("b", "b'"):
        spread = np.stack([smoothing.constant_spread(s, per_joint=variant == "b'") for s in spread])
    x = pose.transpose(1, 0, 2, 3).reshape(n, c * j, 3)
    s = spread.transpose(1, 0, 2).reshape(n, c * j)
    out = smoothing.smooth(x, s, FPS, process_noise=q, online=online, min_spread=floor)
    out = out.reshape(n, c, j, 3).transpose(1, 0, 2, 3)
    return out - out[:, :, :1]  # root-relative, as the lifted poses


def scores(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame MPJPE (C, L) mm and per interior frame accel error (C, L - 2) mm/frame^2."""
    pred, gt = pred * 1000.0, gt * 1000.0
    acc = lambda x: x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]  # noqa: E731
    return mpjpe(pred, gt), np.nanmean(np.linalg.norm(acc(pred) - acc(gt), axis=-1), axis=-1)


def summary(pred: np.ndarray, gt: np.ndarray, gross: np.ndarray) -> dict[str, float]:
    e, a = scores(pred, gt)
    return {"mpjpe_mm": float(np.nanmean(e)), "accel_mm_per_frame2": float(np.nanmean(a)),
            "mpjpe_gross_frames_mm": float(np.nanmean(e[gross])), "mpjpe_other_frames_mm": float(np.nanmean(e[~gross]))}


def evaluate(pose, spread, gt, variant: str, q: float, floor: float, online: bool) -> dict[str, float]:
    e, a = scores(run(pose, spread, variant, q, floor, online), gt)
    return {"q": q, "min_spread": floor, "mpjpe_mm": float(np.nanmean(e)), "accel_mm_per_frame2": float(np.nanmean(a))}


def sweep(pose, spread, gt, online: bool) -> dict[str, list[dict]]:
    """Every variant at every q of the grid, with the library's spread floor."""
    return {v: [evaluate(pose, spread, gt, v, q, smoothing.MIN_SPREAD, online) for q in Q_GRID] for v in VARIANTS}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data/h36m"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/smoothing"))
    ap.add_argument("--test-length", type=int, default=128, help="frames per test clip (50 Hz)")
    ap.add_argument("--train-length", type=int, default=80, help="frames per training clip (50 Hz)")
    ap.add_argument("--threads", type=int, default=2, help="ONNX Runtime threads")
    ap.add_argument("--cache", type=Path, help="npz of the lifted clips: read if present, else written")
    opts = ap.parse_args()
    t0 = time.time()
    if opts.cache and opts.cache.is_file():
        z = np.load(opts.cache, allow_pickle=False)
        sets = {p: {k[len(p) + 1:]: z[k] for k in z.files if k.startswith(p + "_")} for p in ("train", "test")}
    else:
        mocap = H36MMocap(opts.data)
        model = SnapPose3D.load(threads=opts.threads)
        sets = {"train": make_clips(mocap, TRAIN_SUBJECTS, opts.train_length, 2, SEED),
                "test": make_clips(mocap, TEST_SUBJECTS, opts.test_length, 1, SEED + 1)}
        for p, clips in sets.items():
            t = time.time()
            clips["pose"], clips["spread"] = lift_clips(model, clips)
            print(f"{p}: lifted {clips['pose'].shape[0]} x {clips['pose'].shape[1]} frames in {time.time() - t:.0f} s")
        if opts.cache:
            opts.cache.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(opts.cache, **{f"{p}_{k}": v for p, c in sets.items() for k, v in c.items()})
    tr, te = sets["train"], sets["test"]

    chosen: dict[str, dict[str, dict]] = {}
    train_sweep, floor_check = {}, {}
    for mode, online in (("offline", False), ("online", True)):
        train_sweep[mode] = sweep(tr["pose"], tr["spread"], tr["p3d"], online)
        chosen[mode] = {v: min(rows, key=lambda r: r["mpjpe_mm"]) for v, rows in train_sweep[mode].items()}
        floor_check[mode] = [evaluate(tr["pose"], tr["spread"], tr["p3d"], "c", chosen[mode]["c"]["q"], fl, online)
                             for fl in FLOOR_GRID]
    test, diffs = {}, {}
    for mode, online in (("offline", False), ("online", True)):
        preds = {"a": te["pose"]}
        preds |= {v: run(te["pose"], te["spread"], v, p["q"], p["min_spread"], online) for v, p in chosen[mode].items()}
        test[mode] = {v: summary(p, te["p3d"], te["gross"]) for v, p in preds.items()}
        per_clip = {v: [np.nanmean(x, axis=1) for x in scores(p, te["p3d"])] for v, p in preds.items()}
        diffs[mode] = {}
        for other in ("b", "b'"):
            for k, name in enumerate(("mpjpe_mm", "accel_mm_per_frame2")):
                d = per_clip["c"][k] - per_clip[other][k]
                diffs[mode][f"c-{other} {name}"] = [float(d.mean()), float(1.96 * d.std(ddof=1) / np.sqrt(len(d)))]
    test_sweep = {mode: sweep(te["pose"], te["spread"], te["p3d"], online)
                  for mode, online in (("offline", False), ("online", True))}
    wins = {f"{mode} {k}": sum(c[k] < b[k] for b, c in zip(rows["b"], rows["c"]))
            for mode, rows in test_sweep.items() for k in ("mpjpe_mm", "accel_mm_per_frame2")}
    acc = lambda x: x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]  # noqa: E731
    still = float(np.linalg.norm(acc(te["p3d"] * 1000.0), axis=-1).mean())  # accel error of a prediction without any

    frames = int(np.isfinite(te["spread"][..., 1]).sum())
    result = {
        "provenance": provenance.record(models={"model": (DEFAULT_ONNX, None)}, data=[opts.data]),
        "seconds": round(time.time() - t0, 1),
        "model": DEFAULT_ONNX.name, "hypotheses": HYPOTHESES, "steps": STEPS, "aggregation": "median",
        "noise": "DetectorNoise() defaults, independent per frame; flagged joints hidden",
        "fps": FPS, "q_unit": "m^2/s^3 (acceleration spectral density)", "q_grid": list(Q_GRID), "floor_grid": list(FLOOR_GRID),
        "library_defaults": {"process_noise": smoothing.DEFAULT_PROCESS_NOISE, "min_spread": smoothing.MIN_SPREAD,
                             "online_process_noise": smoothing.DEFAULT_ONLINE_PROCESS_NOISE},
        "train": {"subjects": list(TRAIN_SUBJECTS), "clips": len(tr["name"]), "frames_per_clip": int(tr["pose"].shape[1]),
                  "frames": int(tr["pose"].shape[0] * tr["pose"].shape[1]), "clip_names": [str(n) for n in tr["name"]]},
        "test": {"subjects": list(TEST_SUBJECTS), "clips": len(te["name"]), "frames_per_clip": int(te["pose"].shape[1]),
                 "frames": int(te["pose"].shape[0] * te["pose"].shape[1]), "frames_lifted": frames,
                 "gross_frames": int(te["gross"].sum()), "clip_names": [str(n) for n in te["name"]]},
        "chosen_on_train": chosen, "test_results": test, "test_paired_differences_mean_ci95": diffs,
        "test_q_values_where_c_beats_b": {m: f"{w} of {len(Q_GRID)}" for m, w in wins.items()},
        "test_true_accel_mm_per_frame2": still,
        "train_sweep": train_sweep, "train_floor_check_c": floor_check, "test_sweep_not_used_for_choice": test_sweep,
    }
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    (opts.out / "table.md").write_text(table(result))
    print(table(result))


def table(r: dict) -> str:
    te = r["test"]
    lines = [
        "# Smoothing lifted video with the lifter's spread (Human3.6M S9/S11)", "",
        f"Made by `{r['provenance']['command']}` ({r['seconds']:.0f} s, 2 CPU cores).", "",
        f"Test: {te['clips']} clips of {te['frames_per_clip']} consecutive frames at {r['fps']:g} Hz "
        f"({te['frames']} frames, {te['frames_lifted']} lifted), one per S9/S11 sequence, the 4 cameras in turn; "
        f"2D: {r['noise']} ({te['gross_frames']} frames with a gross error or swap > s/4). Lifter: {r['model']}, "
        f"H = {r['hypotheses']}, K = {r['steps']}, median. Accel: mm/frame^2, mean over joints of the norm of the "
        "second-difference error.", "",
        f"Parameters chosen on training clips only ({r['train']['clips']} clips x {r['train']['frames_per_clip']} frames "
        "of S1/S5/S6/S7/S8, lowest MPJPE; q in m^2/s^3).", "",
        "| mode | variant | q | floor (mm) | MPJPE (mm) | accel | MPJPE gross frames | MPJPE other frames |",
        "|---|---|---|---|---|---|---|---|",
    ]
    names = {"a": "(a) no smoothing"} | {v: f"({v}) {n}" for v, n in VARIANTS.items()}
    for mode in ("offline", "online"):
        for v, s in r["test_results"][mode].items():
            p = r["chosen_on_train"][mode].get(v)
            q, fl = (f"{p['q']:g}", f"{p['min_spread'] * 1000:g}") if p else ("-", "-")
            lines.append(f"| {mode} | {names[v]} | {q} | {fl} | {s['mpjpe_mm']:.2f} | {s['accel_mm_per_frame2']:.2f} | "
                         f"{s['mpjpe_gross_frames_mm']:.2f} | {s['mpjpe_other_frames_mm']:.2f} |")
    lines += ["", "Paired over test clips, mean and 95 % half-width (negative: the spread-driven smoother is better):", ""]
    for mode, d in r["test_paired_differences_mean_ci95"].items():
        lines.append(f"- {mode}: " + "; ".join(f"{k} {m:+.2f} +- {h:.2f}" for k, (m, h) in d.items()))
    wins = ", ".join(f"{w} q values ({m.replace('_mm', '').replace('_per_frame2', '')})"
                     for m, w in r["test_q_values_where_c_beats_b"].items())
    d = r["library_defaults"]
    floors = "; ".join(f"{m} " + ", ".join(f"{x['min_spread'] * 1000:g} mm {x['mpjpe_mm']:.2f}" for x in rows)
                       for m, rows in r["train_floor_check_c"].items())
    lines += ["", f"Robustness (test sweep, not used for any choice): at the same q, (c) beats (b) at {wins}.",
              f"Spread floor of (c), training MPJPE at its q: {floors}.",
              f"For scale: the true motion's mean acceleration (the accel error of a pose that never accelerates) is "
              f"{r['test_true_accel_mm_per_frame2']:.2f} mm/frame^2.",
              f"Library defaults (snappose3d.smoothing): process_noise {d['process_noise']:g} offline, "
              f"{d['online_process_noise']:g} online, min_spread {d['min_spread'] * 1000:g} mm.", "",
              "Caveats: the 2D noise is drawn independently per frame, while a real detector's errors persist over "
              "frames, so the gain of any smoother over (a) is optimistic here and its best q likely too small for real "
              "video; the comparison that this measures is (c) against (b). Offline, every smoother's accel error is "
              "close to the true motion's own acceleration: at these q both remove nearly all of it, and accel does "
              "not separate them.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
