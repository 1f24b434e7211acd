"""Where `predict` puts people, and how well it poses them, end to end: the Pose2Sim
multi-person views.

    python scripts/measure_predict_world.py --videos ../shared/samples/pose2sim_multiperson/videos \\
        --reference runs/pose2sim/reference.npz --out docs/results/floor/predict_pose2sim [--test-flip] \
        [--model large]

Each view's video goes through ``snappose3d predict`` (the shipped ``--model``, default
``general``, and the detector, the defaults, ``--no-pictures --no-viewer``) with the view's calibrated intrinsics and again
without (the assumed field of view). Each person found in a frame is matched to a person of
the triangulated reference (``scripts/pose2sim_reference.py``) by their 2D joints (the
reference's MediaPipe 2D in that view, a mean distance under MATCH_FRACTION of the person's
2D height). For every frame where both people are matched: the error of the distance
between their roots (pelvis) against the triangulated one, from the bone-length roots
(``root_camera``) and from the roots placed with the floor (``root_floor``), and the error of
each root's depth (% of the true depth). And for every person-frame matched where MediaPipe's
world landmarks of that view exist too: the P-MPJPE of ``pose_3d`` and of MediaPipe's world
landmarks against the triangulated pose on the limb joints (``pose2sim.LIMB_JOINTS``; the
reference's hips are MediaPipe's), the mean over each view's person-frames, then over the views.
Without ``--test-flip`` predict runs with ``--no-test-flip``, as the documented distances were made.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from snappose3d import provenance
from snappose3d.data.readers.pose2sim import LIMB_JOINTS, load_reference
from snappose3d.inference import DEFAULT_MODEL, SHIPPED_MODELS
from snappose3d.inference.api import shipped_weights
from snappose3d.metrics import p_mpjpe
from snappose3d.skeleton import ROOT, convert

MATCH_FRACTION = 0.2  # a predicted person is the reference person whose 2D lies this close (of their height)


def predict_view(video: Path, out: Path, intrinsics: tuple[np.ndarray, np.ndarray] | None, test_flip: bool,
                 model: str) -> dict:
    cmd = ["snappose3d", "predict", str(video), "--out", str(out), "--no-pictures", "--no-viewer", "--model", model]
    if not test_flip:
        cmd.append("--no-test-flip")
    if intrinsics is not None:
        cmd += ["--intrinsics", ",".join(f"{v:.4f}" for v in (*intrinsics[0], *intrinsics[1]))]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return json.loads((out / f"{video.stem}.json").read_text())


def match(people: list[dict], ref_2d: np.ndarray) -> dict[int, dict]:
    """Reference person index -> the predicted person record matched to them (lifted only)."""
    out: dict[int, dict] = {}
    for p in people:
        if p["pose_3d"] is None:
            continue
        k = np.array(p["keypoints_2d"], dtype=float)
        gaps = [np.linalg.norm(k - r, axis=-1) for r in ref_2d]
        cost = [g[np.isfinite(g)].mean() if np.isfinite(g).any() else np.nan for g in gaps]  # nobody there: NaN
        best = int(np.nanargmin(cost)) if np.isfinite(cost).any() else -1
        if best < 0:
            continue
        height = np.nanmax(ref_2d[best][:, 1]) - np.nanmin(ref_2d[best][:, 1])
        if cost[best] < MATCH_FRACTION * height and best not in out:
            out[best] = p
    return out


def measure(doc: dict, ref: dict, view: int) -> dict:
    ref_2d = convert(ref["mp_2d"][:, :, view], "mediapipe")  # (F, P, 17, 2)
    truth_pose = convert(ref["camera_3d"][:, :, view], "mediapipe")  # (F, P, 17, 3)
    truth = truth_pose[:, :, ROOT]  # (F, P, 3)
    mediapipe = convert(ref["mp_world"][:, :, view], "mediapipe")
    limbs = list(LIMB_JOINTS)
    dist = {"truth": [], "bones": [], "floor": []}
    pose = {"ours": [], "mediapipe": []}  # P-MPJPE mm on the limb joints, the same person-frames
    depth = {"bones": [], "floor": []}
    for frame in doc["frames"]:
        f = frame["index"]
        if f >= len(ref_2d):
            continue
        found = match(frame["people"], ref_2d[f])
        for q, p in found.items():
            if not np.isfinite(truth[f, q]).all():
                continue
            gt, mp = truth_pose[f, q, limbs] * 1000, mediapipe[f, q, limbs] * 1000
            if np.isfinite(gt).all() and np.isfinite(mp).all():
                pose["ours"].append(float(p_mpjpe(np.array(p["pose_3d"])[limbs] * 1000, gt)))
                pose["mediapipe"].append(float(p_mpjpe(mp, gt)))
            z = truth[f, q, 2]
            depth["bones"].append(abs(p["root_camera"][2] - z) / z)
            if p.get("root_floor"):
                depth["floor"].append(abs(p["root_floor"]["root_camera"][2] - z) / z)
        if len(found) == 2 and np.isfinite(truth[f, :2]).all():
            a, b = found[0], found[1]
            dist["truth"].append(np.linalg.norm(truth[f, 0] - truth[f, 1]))
            dist["bones"].append(np.linalg.norm(np.subtract(a["root_camera"], b["root_camera"])))
            if a.get("root_floor") and b.get("root_floor"):
                dist["floor"].append(np.linalg.norm(np.subtract(a["root_floor"]["root_camera"],
                                                                b["root_floor"]["root_camera"])))
    return {"dist": dist, "depth": depth, "pose": pose, "world": doc["world"] is not None}


def summarise(parts: list[dict]) -> dict:
    out = {"pairs": int(sum(len(p["dist"]["truth"]) for p in parts)), "views_with_world": sum(p["world"] for p in parts)}
    truth = np.concatenate([p["dist"]["truth"] for p in parts])
    for key in ("bones", "floor"):
        est = [np.asarray(p["dist"][key]) for p in parts]
        if all(len(e) == len(p["dist"]["truth"]) for e, p in zip(est, parts)) and len(truth):
            rel = np.abs(np.concatenate(est) - truth) / truth
            out[f"distance_{key}_pct_median"] = float(np.median(rel) * 100)
            out[f"distance_{key}_pct_mean"] = float(np.mean(rel) * 100)
        d = np.concatenate([p["depth"][key] for p in parts]) if any(p["depth"][key] for p in parts) else np.array([])
        out[f"depth_{key}_pct_mean"] = float(d.mean() * 100) if len(d) else None
        out[f"depth_{key}_rows"] = int(len(d))
    views = [p["pose"] for p in parts if p["pose"]["ours"]]
    out["pose_rows"] = int(sum(len(v["ours"]) for v in views))
    for key in ("ours", "mediapipe"):
        out[f"p_mpjpe_limbs_{key}"] = float(np.mean([np.mean(v[key]) for v in views])) if views else None
    out["per_view"] = [{k: float(np.median(np.abs(np.asarray(p["dist"][k]) - p["dist"]["truth"]) / p["dist"]["truth"]) * 100)
                        if len(p["dist"][k]) == len(p["dist"]["truth"]) and len(p["dist"]["truth"]) else None
                        for k in ("bones", "floor")} for p in parts]
    return out


def _fmt(r: dict, key: str) -> str:  # one decimal, or '-' where not measured
    return f"{r[key]:.1f}" if r.get(key) is not None else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--videos", type=Path, required=True, help="the Pose2Sim views' videos (cam01.mp4 ...)")
    ap.add_argument("--reference", type=Path, required=True, help="reference.npz of scripts/pose2sim_reference.py")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--test-flip", action="store_true", help="predict's default test flip (without: --no-test-flip)")
    ap.add_argument("--model", default=DEFAULT_MODEL, choices=SHIPPED_MODELS, help="the shipped model predict runs")
    opts = ap.parse_args()
    ref = load_reference(opts.reference)
    names = list(ref["cameras"])
    weights = shipped_weights(opts.model).with_suffix(".onnx")  # what predict runs on the CPU
    res = {"provenance": {**provenance.record(models={"model": (weights, None)}, data=[opts.videos, opts.reference]),
                          "command": provenance.command_line()}}
    with tempfile.TemporaryDirectory() as tmp:
        for label, calibrated in (("calibrated intrinsics", True), ("assumed field of view", False)):
            parts = []
            for v, name in enumerate(names):
                cam = ref["cameras"][name]
                doc = predict_view(opts.videos / f"{name}.mp4", Path(tmp) / label.replace(" ", "_") / name,
                                   (cam.f, cam.c) if calibrated else None, opts.test_flip, opts.model)
                parts.append(measure(doc, ref, v))
                print(f"  {label} {name}: {len(parts[-1]['dist']['truth'])} pairs", flush=True)
            res[label] = summarise(parts)
    opts.out.parent.mkdir(parents=True, exist_ok=True)
    opts.out.with_suffix(".json").write_text(json.dumps(res, indent=2))
    lines = [f"    {res['provenance']['command']}", "",
             "`snappose3d predict` on the four Pose2Sim views (defaults, `--no-pictures --no-viewer`); truth: the "
             "triangulated reference. Distance between the two people's roots, error % of the triangulated distance "
             "(median / mean, frames where both are found); root depth error % (mean).", "",
             "| intrinsics | frame pairs | views with a floor | distance, bone-length roots | distance, roots placed "
             "with the floor | depth %, bone-length | depth %, with the floor | per view (bones -> floor, median %) |",
             "|---|---:|---:|---:|---:|---:|---:|---|"]
    for label in ("calibrated intrinsics", "assumed field of view"):
        r = res[label]
        per = ", ".join(f"{v['bones']:.1f} -> {v['floor']:.1f}" if v["bones"] is not None and v["floor"] is not None
                        else "-" for v in r["per_view"])
        lines.append(f"| {label} | {r['pairs']} | {r['views_with_world']} | {_fmt(r, 'distance_bones_pct_median')} / "
                     f"{_fmt(r, 'distance_bones_pct_mean')} | {_fmt(r, 'distance_floor_pct_median')} / "
                     f"{_fmt(r, 'distance_floor_pct_mean')} | {_fmt(r, 'depth_bones_pct_mean')} | "
                     f"{_fmt(r, 'depth_floor_pct_mean')} | {per} |")
    flip = "with" if opts.test_flip else "without"
    lines += ["", f"The poses ({flip} the test flip): P-MPJPE (mm) on the 10 limb joints against the triangulated "
              "pose, `pose_3d` and MediaPipe's world landmarks of the same person-frames (mean over each view's, "
              "then over the views).", "",
              "| intrinsics | person-frames | predict | MediaPipe world landmarks | predict below MediaPipe |",
              "|---|---:|---:|---:|---:|"]
    for label in ("calibrated intrinsics", "assumed field of view"):
        r = res[label]
        ours, mp = r["p_mpjpe_limbs_ours"], r["p_mpjpe_limbs_mediapipe"]
        below = f"{100 * (1 - ours / mp):.1f} %" if ours is not None else "-"
        lines.append(f"| {label} | {r['pose_rows']} | {_fmt(r, 'p_mpjpe_limbs_ours')} | "
                     f"{_fmt(r, 'p_mpjpe_limbs_mediapipe')} | {below} |")
    opts.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
