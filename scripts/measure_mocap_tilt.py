"""How upright are the Human3.6M bodies as snappose3d.data.readers.h36m places them, and does
the lifter lean real people? (issue #25: the focal-length and floor-pitch biases).

    python scripts/measure_mocap_tilt.py --data ../shared/data/h36m \\
        [--pose2sim runs/pose2sim/reference.npz] --out docs/results/floor/mocap_tilt

The expmap files store the root's rotation as per-frame increments with frame 0 all zero,
so the pelvis's absolute tilt is not recorded; the reader keeps the heading (the increments'
yaw) and leaves the tilt out. Measured here:

1. Against the real frames with camera-frame 3D (``real_frames/test_h36m_body3d.npz``; S5's
   frame is seated and skipped): the rotation that best aligns the rebuilt body at the
   matching mocap frame (searched MATCH_SEARCH frames either side) with the real one in the
   room (through cameras.pkl), and how far that rotation moves the vertical: the tilt the
   rebuilt body is off by. For the reader's placement, for the root increments integrated in
   full (four ways to compose them), and for each sequence turned so that its standing
   frames' mean up axis is vertical.
2. The integrated increments' drift: the up axis (the ankles' midpoint to the thorax) of
   sequences where the person mostly stands, angle to vertical, median and 95th percentile.
3. The reader's bodies' lean in their own frame, per subject (median over sequences of each
   sequence's median): forward (along the facing direction) and sideways (towards the left hip).
4. With ``--pose2sim``: the shipped lifter's forward lean against the triangulated
   reference's, per view (shoulders' midpoint over the ankles', in the room).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from snappose3d.camera import load_h36m_cameras, rotation_between
from snappose3d.data.readers.h36m import ExpmapSkeleton, expmap_to_rotmat, integrate_root, read_expmap
from snappose3d.floor import body_up

# Real frames: (subject, mocap file, camera, the mocap frame near it, index in the npz).
REAL_FRAMES = (("S1", "directions_1", "54138969", 0, 0), ("S7", "greeting_2", "55011271", 394, 2),
               ("S8", "walkingdog_1", "55011271", 24, 3))
MATCH_SEARCH = 30
DRIFT_SEQUENCES = ("S1/walking_1", "S9/walking_1", "S5/eating_1", "S6/posing_1", "S8/directions_1")
# Skeleton frame (+y up) to the room (+z up), column convention (as the reader's).
TO_ROOM = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
STANDING_DEG = 160.0  # knees and hips at least this straight
MIN_STANDING = 25  # frames a sequence needs for its own uprighting
COMPOSITIONS = ("D R", "R D", "D^T R", "R D^T")  # R_t from R_(t-1) and the increment D


def integrate_full(frames: np.ndarray, how: str) -> np.ndarray:
    """(F, 3, 3) root rotations, the increments composed in full, R_0 the identity."""
    r, out = np.eye(3), []
    for d in expmap_to_rotmat(frames[:, 3:6]):
        r = {"D R": d @ r, "R D": r @ d, "D^T R": d.T @ r, "R D^T": r @ d.T}[how]
        out.append(r)
    return np.stack(out)


def tilt_between(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Root-relative (17, 3) room poses a, b: the best rotation a -> b (Kabsch), the angle in
    degrees by which it moves the vertical, and the aligned mean joint distance in mm."""
    a, b = a - a[0], b - b[0]
    u, _, vt = np.linalg.svd(a.T @ b)
    fix = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rot = (u @ fix @ vt).T  # b ~ a @ rot.T
    err = float(np.linalg.norm(a @ rot.T - b, axis=1).mean() * 1000)
    return float(np.degrees(np.arccos(np.clip(rot[2, 2], -1, 1)))), err


def angle_deg(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The angle at b of the triangles (a, b, c), (N, 3) each, degrees."""
    u, v = a - b, c - b
    cos = (u * v).sum(-1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def standing(p: np.ndarray) -> np.ndarray:
    """(F, 17, 3) poses -> (F,) knees straight and the trunk in line with both thighs."""
    knee = np.minimum(angle_deg(p[:, 1], p[:, 2], p[:, 3]), angle_deg(p[:, 4], p[:, 5], p[:, 6]))
    trunk = p[:, 8] - p[:, 0]
    hip = np.minimum(angle_deg(p[:, 1] + trunk, p[:, 1], p[:, 2]), angle_deg(p[:, 4] + trunk, p[:, 4], p[:, 5]))
    return (knee > STANDING_DEG) & (hip > STANDING_DEG)


def uprighting(skel: ExpmapSkeleton, frames: np.ndarray) -> np.ndarray | None:
    """The row-convention rotation (3, 3) that turns the mean up axis of a sequence's standing
    frames (pelvis frame) onto +y, or None with fewer than MIN_STANDING such frames."""
    p = skel.forward(frames)[:, list(skel.h36m17)]
    keep = standing(p)
    if keep.sum() < MIN_STANDING:
        return None
    up = body_up(p[keep]).mean(0)
    return rotation_between(up / np.linalg.norm(up), np.array([[0.0, 1.0, 0.0]]))[0].T


def room_pose(skel: ExpmapSkeleton, frames: np.ndarray, root_rot: np.ndarray) -> np.ndarray:
    return skel.forward(frames, root_rot)[:, list(skel.h36m17)] @ TO_ROOM.T / 1000.0


def lean_deg(p: np.ndarray, up: np.ndarray, side_from: int, side_to: int, top: tuple[int, ...]) -> tuple:
    """(N, 17, 3) poses with the vertical ``up``: the lean of the ankles' midpoint to the
    midpoint of ``top`` joints, degrees, along the side line's cross with up (in a right-handed
    frame with z up, the way a body faces whose side line runs from its right to its left) and
    towards ``side_to``."""
    u = p[:, list(top)].mean(1) - p[:, [3, 6]].mean(1)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    side = p[:, side_to] - p[:, side_from]
    side = side - (side @ up)[:, None] * up
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    forward = np.cross(side, up)
    return np.degrees(np.arcsin((u * forward).sum(1))), np.degrees(np.arcsin((u * side).sum(1)))


def real_frames(data: Path, skel: ExpmapSkeleton) -> list[dict]:
    cams = load_h36m_cameras(data / "cameras.pkl")
    with np.load(data / "real_frames/test_h36m_body3d.npz", allow_pickle=True) as z:
        s = z["S"][..., :3].astype(np.float64)
    rows = []
    for subject, name, cid, near, i in REAL_FRAMES:
        frames = read_expmap(data / "mocap_expmap" / subject / f"{name}.txt.gz")
        real = cams[(subject, cid)].camera_to_world(s[i])
        heading = integrate_root(frames)[0]
        turn = uprighting(skel, frames)
        variants = {"reader": heading, **{f"full {c}": integrate_full(frames, c) for c in COMPOSITIONS}}
        if turn is not None:
            variants["sequence upright"] = turn[None] @ heading
        span = range(max(0, near - MATCH_SEARCH), min(len(frames), near + MATCH_SEARCH + 1))
        placed = {f: tilt_between(room_pose(skel, frames[f:f + 1], heading[f:f + 1])[0], real) for f in span}
        match = min(span, key=lambda f: placed[f][1])
        row = {"frame": f"{subject} {name} cam {cid}", "mocap_frame": match, "match_mm": placed[match][1],
               "real_up_deg": float(np.degrees(np.arccos(body_up(real[None])[0, 2])))}
        for label, rot in variants.items():
            row[label] = tilt_between(room_pose(skel, frames[match:match + 1], rot[match:match + 1])[0], real)[0]
        rows.append(row)
    return rows


def drift(data: Path, skel: ExpmapSkeleton) -> dict:
    out = {}
    for seq in DRIFT_SEQUENCES:
        frames = read_expmap(data / "mocap_expmap" / f"{seq}.txt.gz")
        row = {}
        for label, rot in {"reader": integrate_root(frames)[0],
                           **{f"full {c}": integrate_full(frames, c) for c in COMPOSITIONS}}.items():
            ang = np.degrees(np.arccos(body_up(skel.forward(frames, rot)[:, list(skel.h36m17)])[:, 1]))
            row[label] = [float(np.median(ang)), float(np.percentile(ang, 95))]
        out[seq] = row
    return out


def subject_lean(data: Path, skel: ExpmapSkeleton, stride: int = 10) -> dict:
    per = {}
    for path in sorted((data / "mocap_expmap").glob("S*/*.txt.gz")):
        p = skel.forward(read_expmap(path)[::stride])[:, list(skel.h36m17)]
        fwd, side = lean_deg(p, np.array([0.0, 1.0, 0.0]), 1, 4, (8,))  # right hip -> left hip, thorax
        # The hips' line turned about up faces backwards for a y-up right-handed frame: check on the nose.
        facing = np.sign(np.median(((p[:, 9] - p[:, 8]) * np.cross(p[:, 4] - p[:, 1], [0, 1.0, 0])).sum(1)))
        per.setdefault(path.parent.name, []).append((float(np.median(fwd * facing)), float(np.median(side))))
    return {s: {"sequences": len(v), "forward_deg": float(np.median([a for a, _ in v])),
                "sideways_deg": float(np.median([b for _, b in v]))} for s, v in sorted(per.items())}


def pose2sim_lean(path: Path) -> dict:
    from snappose3d import SnapPose3D
    from snappose3d.data.readers.pose2sim import load_reference, reference_rows

    ref, rows = load_reference(path), reference_rows(path)
    model = SnapPose3D.load(threads=1)
    out = {}
    for name in sorted(set(rows.group)):
        sel = np.flatnonzero(rows.group == name)
        cam = ref["cameras"][name]
        r = model.lift(rows.keypoints_2d[sel].astype(np.float64), (float(cam.width), float(cam.height)),
                       visible=rows.visible[sel], intrinsics=(cam.f, cam.c), test_flip=False)
        lifted = cam.camera_to_world(r.pose_3d + r.root_camera[:, None])
        truth = cam.camera_to_world(rows.pose_3d[sel].astype(np.float64) + rows.extra["root_camera"][sel][:, None])
        up = np.array([0.0, 0.0, 1.0])
        # Right shoulder (14) to left (11), z up: side x up is the way the body faces.
        f_l, _ = lean_deg(lifted, up, 14, 11, (11, 14))
        f_t, _ = lean_deg(truth, up, 14, 11, (11, 14))
        out[name] = {"rows": int(len(sel)), "lifted_forward_deg": float(np.nanmedian(f_l)),
                     "truth_forward_deg": float(np.nanmedian(f_t)), "difference_deg": float(np.nanmedian(f_l - f_t))}
    return out


def table(res: dict) -> list[str]:
    labels = ["reader", *[f"full {c}" for c in COMPOSITIONS], "sequence upright"]
    lines = ["    python scripts/measure_mocap_tilt.py --data ../shared/data/h36m --pose2sim runs/pose2sim/reference.npz "
             "--out docs/results/floor/mocap_tilt", "",
             "Tilt of the rebuilt body against the real frame (degrees the best alignment moves the vertical):", "",
             "| real frame | mocap frame | aligned error mm | real body's up axis off vertical deg | "
             + " | ".join(labels) + " |", "|---|---:|---:|---:|" + "---:|" * len(labels)]
    for r in res["real_frames"]:
        lines.append(f"| {r['frame']} | {r['mocap_frame']} | {r['match_mm']:.0f} | {r['real_up_deg']:.1f} | "
                     + " | ".join(f"{r[k]:.1f}" if k in r else "-" for k in labels) + " |")
    lines += ["", "Up axis (the ankles' midpoint to the thorax) off vertical, degrees, median / 95th percentile:", "",
              "| sequence | " + " | ".join(labels[:-1]) + " |", "|---|" + "---:|" * (len(labels) - 1)]
    for seq, row in res["drift"].items():
        lines.append(f"| {seq} | " + " | ".join(f"{row[k][0]:.0f} / {row[k][1]:.0f}" for k in labels[:-1]) + " |")
    lines += ["", "The reader's bodies' lean (median over sequences of each one's median), degrees:", "",
              "| subject | sequences | forward | sideways (to the left hip) |", "|---|---:|---:|---:|"]
    for s, row in res["subject_lean"].items():
        lines.append(f"| {s} | {row['sequences']} | {row['forward_deg']:+.1f} | {row['sideways_deg']:+.1f} |")
    if "pose2sim" in res:
        lines += ["", "Pose2Sim, the shipped lifter (calibrated intrinsics) against the triangulated reference: forward "
                  "lean of the shoulders over the ankles in the room, median over the view's rows, degrees:", "",
                  "| view | rows | lifted | reference | lifted - reference |", "|---|---:|---:|---:|---:|"]
        for v, row in res["pose2sim"].items():
            lines.append(f"| {v} | {row['rows']} | {row['lifted_forward_deg']:+.1f} | {row['truth_forward_deg']:+.1f} | "
                         f"{row['difference_deg']:+.1f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="the Human3.6M folder (mocap_expmap/, cameras.pkl, ...)")
    ap.add_argument("--pose2sim", type=Path, default=None, help="reference.npz of scripts/pose2sim_reference.py")
    ap.add_argument("--out", type=Path, required=True)
    opts = ap.parse_args()
    skel = ExpmapSkeleton.load(opts.data / "expmap_skeleton.json")
    res = {"real_frames": real_frames(opts.data, skel), "drift": drift(opts.data, skel),
           "subject_lean": subject_lean(opts.data, skel)}
    if opts.pose2sim is not None:
        res["pose2sim"] = pose2sim_lean(opts.pose2sim)
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps(res, indent=1))
    text = "\n".join(table(res)) + "\n"
    (opts.out / "results.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
