"""Where are the people? The root's camera-frame position (``LiftResult.root_camera``) against
the truth, measured in one run.

    python scripts/measure_root.py --data ../shared/data/h36m --pose2sim runs/pose2sim/reference.npz \\
        --out docs/results/root [--stride 100]

Human3.6M S9/S11 (every ``stride``-th frame of the 4 cameras; the 2D is the mocap through the
real cameras, with their distortion, the solve is a pinhole): root position error (mm) and
depth error (% of the true depth) of
  * the lifter's root with the real intrinsics,
  * the same with the assumed field of view (no intrinsics, as ``predict`` without
    ``--intrinsics``),
  * a baseline that assumes a fixed body height: every person's head-to-ankles height is
    the mean of the training subjects (S1, S5, S6, S7, S8), the depth is f times that over
    the 2D head-to-ankles length, the pelvis pixel back-projected at that depth.
Pose2Sim multi-person videos (the triangulated reference of ``scripts/pose2sim_reference.py``;
MediaPipe 2D, each view's calibrated intrinsics): the distance between the two people against
the triangulated one, for every frame and view where both are lifted.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from snappose3d import SnapPose3D, provenance
from snappose3d.inference.api import DEFAULT_ONNX
from snappose3d.data.readers.h36m import TEST_SUBJECTS, TRAIN_SUBJECTS, H36MMocap
from snappose3d.skeleton import JOINT_NAMES

J = {n: i for i, n in enumerate(JOINT_NAMES)}
ANKLES = [J["l_ankle"], J["r_ankle"]]


def head_to_ankles(points: np.ndarray) -> np.ndarray:
    """(..., 17, D) -> (...): the distance from the head to the ankles' midpoint."""
    return np.linalg.norm(points[..., J["head"], :] - points[..., ANKLES, :].mean(-2), axis=-1)


def errors(est: np.ndarray, truth: np.ndarray) -> dict:
    err = np.linalg.norm(est - truth, axis=-1) * 1000
    depth = np.abs(est[:, 2] - truth[:, 2]) / truth[:, 2] * 100
    return {"root_mm_mean": float(err.mean()), "root_mm_median": float(np.median(err)),
            "depth_pct_mean": float(depth.mean()), "depth_pct_median": float(np.median(depth))}


def human36m(model: SnapPose3D, data: Path, stride: int) -> dict:
    train = H36MMocap(data, subjects=TRAIN_SUBJECTS).views(TRAIN_SUBJECTS, stride=stride * 5)
    height = float(head_to_ankles(train.pose_3d).mean())
    mocap = H36MMocap(data, subjects=TEST_SUBJECTS)
    rows = mocap.views(TEST_SUBJECTS, stride=stride)
    ours, assumed, base = (np.zeros((len(rows), 3)) for _ in range(3))
    for key in sorted(set(zip(rows.extra["subject"], rows.extra["camera"]))):
        sel = (rows.extra["subject"] == key[0]) & (rows.extra["camera"] == key[1])
        cam = mocap.camera(*key)
        k2d, wh = rows.keypoints_2d[sel].astype(float), tuple(float(v) for v in rows.image_size[sel][0])
        ours[sel] = model.lift(k2d, wh, intrinsics=(cam.f, cam.c), test_flip=False).root_camera
        assumed[sel] = model.lift(k2d, wh, test_flip=False).root_camera
        base[sel] = fixed_height(k2d, cam.f, cam.c, height)
    truth = rows.extra["root_camera"].astype(float)
    return {"frames": int(len(truth)), "stride": stride, "training_head_to_ankles_m": height,
            "lifter_real_intrinsics": errors(ours, truth), "lifter_assumed_fov": errors(assumed, truth),
            "fixed_height_baseline": errors(base, truth)}


def fixed_height(k2d: np.ndarray, f: np.ndarray, c: np.ndarray, height: float) -> np.ndarray:
    """The baseline's root (N, 3) m: depth f * height / (2D head-to-ankles px), pelvis pixel back-projected."""
    z = f.mean(-1) * height / head_to_ankles(k2d)
    return np.concatenate([(k2d[:, 0] - c) / f * z[:, None], z[:, None]], axis=1)


def pose2sim(model: SnapPose3D, path: Path, height: float) -> dict:
    from snappose3d.data.readers.pose2sim import reference_rows

    rows = reference_rows(path)
    est = np.full((len(rows), 3), np.nan)
    for i in range(len(est)):  # each row has its own view's intrinsics
        res = model.lift(rows.keypoints_2d[i:i + 1].astype(float), tuple(float(v) for v in rows.image_size[i]),
                         visible=rows.visible[i:i + 1], intrinsics=(rows.f[i], rows.c[i]), test_flip=False)
        est[i] = res.root_camera[0]
    base = fixed_height(rows.keypoints_2d.astype(float), rows.f, rows.c, height)
    pairs = {}
    for i, key in enumerate(zip(rows.frame, rows.group, rows.extra["person"])):
        pairs.setdefault(key[:2], {})[int(key[2])] = i
    both = np.array([(people[0], people[1]) for people in pairs.values() if len(people) == 2])
    root = rows.extra["root_camera"]
    ref = np.linalg.norm(root[both[:, 0]] - root[both[:, 1]], axis=-1)
    out = {"pairs": int(len(both)), "reference_distance_m_median": float(np.median(ref))}
    for name, roots in (("lifter", est), ("fixed_height_baseline", base)):
        err = np.abs(np.linalg.norm(roots[both[:, 0]] - roots[both[:, 1]], axis=-1) - ref)
        out[name] = {"distance_error_mm_mean": float(err.mean() * 1000),
                     "distance_error_mm_median": float(np.median(err) * 1000),
                     "distance_error_pct_median": float(np.median(err / ref) * 100)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--pose2sim", type=Path, default=None, help="reference.npz of scripts/pose2sim_reference.py")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--stride", type=int, default=100)
    opts = ap.parse_args()
    model = SnapPose3D.load()
    data = [opts.data] + ([opts.pose2sim] if opts.pose2sim is not None else [])
    res = {"provenance": provenance.record(models={"model": (DEFAULT_ONNX, None)}, data=data),
           "model": "shipped (general), ONNX Runtime, H = 20, K = 2, median",
           "human36m": human36m(model, opts.data, opts.stride)}
    if opts.pose2sim is not None:
        res["pose2sim"] = pose2sim(model, opts.pose2sim, res["human36m"]["training_head_to_ankles_m"])
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps(res, indent=2))
    h = res["human36m"]
    lines = [f"Human3.6M S9/S11, {h['frames']} frames (stride {h['stride']}): root error mm (mean / median), "
             "depth error % (mean / median)", "",
             "| | root mm mean | median | depth % mean | median |", "|---|---:|---:|---:|---:|"]
    for key, label in (("lifter_real_intrinsics", "lifter, real intrinsics"),
                       ("lifter_assumed_fov", "lifter, assumed 60 deg field of view"),
                       ("fixed_height_baseline", f"fixed height ({h['training_head_to_ankles_m']:.3f} m head to ankles),"
                                                 " real intrinsics")):
        e = h[key]
        lines.append(f"| {label} | {e['root_mm_mean']:.0f} | {e['root_mm_median']:.0f} | {e['depth_pct_mean']:.1f} | "
                     f"{e['depth_pct_median']:.1f} |")
    if "pose2sim" in res:
        p = res["pose2sim"]
        lines += ["", f"Pose2Sim, {p['pairs']} frame-views with both people lifted: error of the distance between "
                      f"them (triangulated: median {p['reference_distance_m_median']:.2f} m)", "",
                  "| | mm mean | median | % median |", "|---|---:|---:|---:|"]
        for key, label in (("lifter", "lifter, calibrated intrinsics"), ("fixed_height_baseline", "fixed height")):
            e = p[key]
            lines.append(f"| {label} | {e['distance_error_mm_mean']:.0f} | {e['distance_error_mm_median']:.0f} | "
                         f"{e['distance_error_pct_median']:.1f} |")
    (opts.out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
