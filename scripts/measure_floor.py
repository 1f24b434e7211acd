"""The floor (issue #25, items 1 and 2): the ground plane from people's feet, and depth from
it combined with the bone-length solve, against the truth.

    python scripts/measure_floor.py --data ../shared/data/h36m \\
        --pose2sim runs/pose2sim/reference.npz --out docs/results/floor \\
        [--stride 100] [--cache runs/floor]

Human3.6M S9/S11 (every ``stride``-th frame of every sequence and camera; the true floor is
world z = 0 of cameras.pkl, X_cam = R^T (X_world - T) as snappose3d.camera reads it, checked
on the real frames by tests/test_floor.py; the mocap files hold no absolute placement, so
snappose3d.data.readers.h36m places each frame with its lowest joint on z = 0: real cameras and
motion, a synthetic placement with the feet always on the floor): the floor from the
mocap's own camera-frame feet, from the mocap's root-relative poses placed by the
bone-length solve on their 2D (a perfect lifter), and from the shipped lifter's output
with the true intrinsics and with the assumed field of view; then the root's depth from the
bone-length solve alone, from the floor alone and combined. The 2D is the mocap through
the real cameras (with their distortion; the solves are pinhole), the ankles' speed from the
2D SPEED_WINDOW_S either side. Pose2Sim (MediaPipe 2D, the triangulated reference of
scripts/pose2sim_reference.py (run it first: about five minutes on two cores), world z = 0
the floor): the floor of each view, and the distance between the two people. Synthetic
cameras: known pitch, roll and height, mocap people placed on the floor, their feet fitted
with noise. With ``--cache`` the lifts are kept in that folder and read back on the next run.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from snappose3d import floor as fl
from snappose3d.camera import assumed_intrinsics, estimate_translation

FPS_H36M = 50.0
FPS_POSE2SIM = 60.0
LIFT_THREADS = 1  # the machine is shared: one ONNX Runtime thread


def true_floor(cam) -> tuple[np.ndarray, float]:
    """World z = 0 in a camera's frame: the up normal R^T e_z and the camera's height T_z."""
    return cam.R.T @ np.array([0.0, 0.0, 1.0]), float(cam.T[2])


def floor_errors(floor: fl.Floor, normal: np.ndarray, height: float) -> dict:
    """The errors to the truth (unit ``normal`` (3,), ``height`` m): the normal's angle, the
    camera's pitch and roll (degrees), its height (% of the true height); the fit's stated
    standard deviations, the fitted angles and the contacts kept."""
    angle = float(np.degrees(np.arccos(np.clip(floor.normal @ normal, -1.0, 1.0))))
    truth = fl.Floor(normal, height, np.zeros((4, 4)))
    roll = (floor.roll_deg - truth.roll_deg + 180) % 360 - 180
    return {"normal_deg": angle, "pitch_err_deg": floor.pitch_deg - truth.pitch_deg, "roll_err_deg": roll,
            "height_pct": float((floor.height - height) / height * 100),
            "normal_std_deg": floor.normal_std_deg, "height_std_pct": float(floor.height_std / height * 100),
            "pitch_deg": floor.pitch_deg, "roll_deg": floor.roll_deg, "contacts": floor.contacts}


def h36m_rows(data: Path, stride: int, subjects: tuple[str, ...] | None = None) -> dict[tuple[str, str], dict]:
    """Per (subject, camera): the sampled frames' camera-frame mocap ``pose`` (N, 17, 3), 2D
    ``uv`` (N, 17, 2) px, ankle ``speed`` (N, 2), the ``camera``; frames SPEED_WINDOW_S from
    the ends so that the speed has both sides."""
    from snappose3d.data.readers.h36m import CAMERA_IDS, TEST_SUBJECTS, H36MMocap

    subjects = subjects or TEST_SUBJECTS
    mocap = H36MMocap(data, subjects=subjects)
    w = max(1, int(round(fl.SPEED_WINDOW_S * FPS_H36M)))
    out = {}
    for subject in subjects:
        for cid in CAMERA_IDS:
            cam = mocap.camera(subject, cid)
            parts = {"pose": [], "uv": [], "speed": []}
            for seq in (s for s in mocap.sequences if s.subject == subject):
                frames = np.arange(w, len(seq.world) - w, stride)
                seen = [cam.project(cam.world_to_camera(seq.world[frames + d].astype(np.float64))) for d in (-w, 0, w)]
                parts["pose"].append(cam.world_to_camera(seq.world[frames].astype(np.float64)))
                parts["uv"].append(seen[1])
                # three frames of the track: the middle one's speed has both sides
                parts["speed"].append(fl.foot_speed(np.stack(seen), FPS_H36M)[1])
            out[(subject, cid)] = {**{k: np.concatenate(v) for k, v in parts.items()}, "camera": cam}
    return out


LIFTED = ("pose", "root", "root_std", "hypotheses")


class Lifter:
    """The shipped model (loaded on first use), its results kept under ``cache`` when given:
    {pose (N, 17, 3), root (N, 3), root_std (N, 3), hypotheses (N, H, 17, 3) float32}."""

    def __init__(self, cache: Path | None):
        self.cache, self.model = cache, None

    def __call__(self, name: str, uv: np.ndarray, size: tuple[float, float], **options) -> dict:
        path = None if self.cache is None else self.cache / f"{name}_{len(uv)}.npz"
        if path is not None and path.is_file():
            with np.load(path) as z:
                return {k: z[k] for k in LIFTED}
        if self.model is None:
            from snappose3d import SnapPose3D

            self.model = SnapPose3D.load(threads=LIFT_THREADS)
        t0 = time.time()
        r = self.model.lift(uv, size, test_flip=False, **options)  # its documented figures are without the test flip
        out = {"pose": r.pose_3d, "root": r.root_camera, "root_std": r.root_camera_std,
               "hypotheses": r.hypotheses.astype(np.float32)}
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(path, **out)
        print(f"  lifted {name}: {len(uv)} rows, {time.time() - t0:.0f} s", flush=True)
        return out


def lift_views(views: dict, lift: Lifter) -> None:
    """Adds to each Human3.6M view its ``lifted`` {"true": ..., "assumed": ...} (:class:`Lifter`),
    with the camera's intrinsics and with none (the assumed field of view)."""
    for (subject, cid), v in views.items():
        cam = v["camera"]
        size = (float(cam.width), float(cam.height))
        v["lifted"] = {"true": lift(f"h36m_{subject}_{cid}_true", v["uv"], size, intrinsics=(cam.f, cam.c)),
                       "assumed": lift(f"h36m_{subject}_{cid}_assumed", v["uv"], size)}


def pct_errors(est: np.ndarray, truth: np.ndarray) -> dict:
    """Depth errors, % of the true depth: mean and median over the finite rows, and how many."""
    e = np.abs(est - truth) / truth * 100
    e = e[np.isfinite(e)]
    return {"mean": float(e.mean()), "median": float(np.median(e)), "rows": int(e.size)}


def z_rms(est: np.ndarray, std: np.ndarray, truth: np.ndarray) -> float:
    """RMS of error / stated standard deviation: 1 for an honest one, below 1 for a cautious one."""
    z = (est - truth) / std
    return float(np.sqrt(np.nanmean(z ** 2)))


def summary(per_view: list[dict], keys: tuple[str, ...] = ("normal_deg", "pitch_err_deg", "roll_err_deg", "height_pct")
            ) -> dict:
    """Mean and largest absolute value over the views of the given floor errors."""
    return {**{f"{k}_mean_abs": float(np.mean([abs(v[k]) for v in per_view])) for k in keys},
            **{f"{k}_max_abs": float(np.max([abs(v[k]) for v in per_view])) for k in keys}}


def single_image_errors(poses: np.ndarray, normal: np.ndarray, height: float) -> dict:
    """floor_from_image on every row alone (one person): median |errors| over the rows."""
    errs = [floor_errors(fl.floor_from_image(p[None]), normal, height) for p in poses]
    return {k: float(np.median([abs(e[k]) for e in errs]))
            for k in ("normal_deg", "pitch_err_deg", "roll_err_deg", "height_pct", "normal_std_deg", "height_std_pct")}


def human36m(data: Path, stride: int, lift: Lifter) -> dict:
    views = h36m_rows(data, stride)
    lift_views(views, lift)
    floors = {k: [] for k in ("mocap_feet", "mocap_bone_length", "lifter_true", "lifter_assumed", "lifter_assumed_focal")}
    single = {"mocap": [], "lifter_true": []}
    depth = {k: ([], []) for k in ("bone_true", "floor_true", "combined_true", "bone_assumed", "combined_assumed",
                                   "bone_assumed_focal", "combined_assumed_focal")}
    calib = {"bone": [], "floor": []}
    focal, focal_mocap = [], []
    for (subject, cid), v in views.items():
        cam = v["camera"]
        normal, height = true_floor(cam)
        pose, uv, speed = v["pose"], v["uv"], v["speed"]
        truth = pose[:, 0, 2]
        tag = {"subject": subject, "camera": cid, "frames": int(len(uv))}
        rel = pose - pose[:, :1]
        placed = rel + estimate_translation(rel, uv, cam.f, cam.c)[:, None]
        floors["mocap_feet"].append({**tag, **floor_errors(fl.floor_from_video(pose, speed), normal, height)})
        floors["mocap_bone_length"].append({**tag, **floor_errors(fl.floor_from_video(placed, speed), normal, height)})
        lt, la = v["lifted"]["true"], v["lifted"]["assumed"]
        ft = fl.floor_from_video(lt["pose"] + lt["root"][:, None], speed)
        floors["lifter_true"].append({**tag, **floor_errors(ft, normal, height)})
        single["mocap"].append(single_image_errors(pose, normal, height))
        single["lifter_true"].append(single_image_errors(lt["pose"] + lt["root"][:, None], normal, height))
        pt = fl.place_on_floor(ft, lt["pose"], lt["root"], lt["root_std"], uv, cam.f, cam.c, lt["hypotheses"])
        for key, est in (("bone_true", pt.depth_bone), ("floor_true", pt.depth_floor), ("combined_true", pt.root[:, 2])):
            depth[key][0].append(est)
            depth[key][1].append(truth)
        calib["bone"].append(((pt.depth_bone - truth) / pt.std_bone))
        calib["floor"].append(((pt.depth_floor - truth) / pt.std_floor))
        # The assumed field of view: the floor in the stretched space, then the focal length from it.
        fa, _ = assumed_intrinsics(np.array([cam.width, cam.height], dtype=np.float64))
        fs = fl.floor_from_video(la["pose"] + la["root"][:, None], speed)
        floors["lifter_assumed"].append({**tag, **floor_errors(fs, normal, height)})
        ps = fl.place_on_floor(fs, la["pose"], la["root"], la["root_std"], uv, fa, cam.c, la["hypotheses"])
        est = fl.focal_from_floor(la["pose"], uv, fa, cam.c, speed)
        focal.append({**tag, **focal_view(est, cam)})
        # The same with the mocap's own bodies (exact root-relative poses): what the data, not the lifter, gives.
        focal_mocap.append({**tag, **focal_view(fl.focal_from_floor(rel, uv, fa, cam.c, speed), cam)})
        floors["lifter_assumed_focal"].append({**tag, **floor_errors(est.floor, normal, height)})
        turned, root = fl.replace_with_focal(la["pose"], uv, fa, est.focal, cam.c)
        hyp = None  # the hypotheses were turned with the assumed rays: the spread of their offset is kept as is
        pf = fl.place_on_floor(est.floor, turned, root, la["root_std"] * est.focal[0] / fa[0], uv, est.focal, cam.c, hyp)
        for key, e in (("bone_assumed", ps.depth_bone), ("combined_assumed", ps.root[:, 2]),
                       ("bone_assumed_focal", pf.depth_bone), ("combined_assumed_focal", pf.root[:, 2])):
            depth[key][0].append(e)
            depth[key][1].append(truth)
        print(f"  Human3.6M {subject} {cid}: floor {floors['lifter_true'][-1]['normal_deg']:.2f} deg, focal "
              f"{focal[-1]['error_pct']:+.1f} %", flush=True)
    return {"stride": stride, "rows": int(sum(len(v["uv"]) for v in views.values())),
            "floor": {k: {"views": v, **summary(v)} for k, v in floors.items()},
            "single_image": {k: {k2: float(np.mean([e[k2] for e in v])) for k2 in v[0]} for k, v in single.items()},
            "depth_pct": {k: pct_errors(np.concatenate(a), np.concatenate(b)) for k, (a, b) in depth.items()},
            "depth_z_rms": {k: float(np.sqrt(np.nanmean(np.concatenate(v) ** 2))) for k, v in calib.items()},
            "focal": focal_block(focal), "focal_mocap": focal_block(focal_mocap)}


def focal_view(est: fl.FocalEstimate, cam) -> dict:
    """One view's focal length from the floor against the camera's true one."""
    return {"focal_px": float(est.focal[0]), "true_px": float(cam.f[0]),
            "error_pct": float((est.focal[0] / cam.f[0] - 1) * 100), "stated_std_pct": est.rel_std * 100}


def focal_block(views: list[dict]) -> dict:
    """The views' focal errors with their mean and largest absolute value."""
    return {"views": views, "error_pct_mean_abs": float(np.mean([abs(f["error_pct"]) for f in views])),
            "error_pct_max_abs": float(np.max([abs(f["error_pct"]) for f in views]))}


MP_ANKLES = (27, 28)  # MediaPipe's ankles in the triangulated reference


def pose2sim(path: Path, lift: Lifter) -> dict:
    """Each view's floor from its lifted people (calibrated intrinsics), and the distance
    between the two people: bone-length solve alone, with the view's video floor, with the
    floor of each image alone (both people's feet), and with the calibration's own floor
    (world z = 0 raised to the people's ankle plane, exactly known: what the depth from the
    floor gives where the floor is right)."""
    from snappose3d.data.readers.pose2sim import load_reference, reference_rows

    ref = load_reference(path)
    rows = reference_rows(path)
    # The people stand on the lab floor (world z = 0) or on a force-plate platform on it: the
    # ankle plane is the median height of the triangulated lower ankle over frames and people.
    ankle_z = np.nanmin(ref["world_3d"][..., list(MP_ANKLES), 2], axis=-1)
    ankle_level = float(np.nanmedian(ankle_z))
    per_person_level = [float(np.nanmedian(ankle_z[:, p])) for p in range(ankle_z.shape[1])]
    frames, people = int(rows.frame.max()) + 1, int(rows.extra["person"].max()) + 1
    views, views_plain = [], []
    dist = {"bone": [], "video_floor": [], "video_floor_plain": [], "sized": [], "image_floor": [], "known_floor": [],
            "truth": []}
    depth = {k: ([], []) for k in ("bone", "video_floor", "video_floor_plain", "sized", "known_floor")}
    for name in sorted(set(rows.group)):
        sel = np.flatnonzero(rows.group == name)
        cam = ref["cameras"][name]
        normal, height = true_floor(cam)
        k2d, vis = rows.keypoints_2d[sel].astype(np.float64), rows.visible[sel]
        out = lift(f"pose2sim_{name}", k2d, (float(cam.width), float(cam.height)), visible=vis,
                   intrinsics=(cam.f, cam.c))
        frame, person = rows.frame[sel], rows.extra["person"][sel]
        # The 2D tracks (frames, people, 17, 2), NaN where hidden, for the ankles' speed.
        tracks = np.full((frames, people, 17, 2), np.nan)
        tracks[frame, person] = np.where(vis[..., None], k2d, np.nan)
        speed = fl.foot_speed(tracks, FPS_POSE2SIM)[frame, person]
        placed = out["pose"] + out["root"][:, None]
        floor = fl.floor_from_video(placed, speed, people=person)  # each person's size free
        plain = fl.floor_from_video(placed, speed)  # every contact taken as independent
        views.append({"view": name, **floor_errors(floor, normal, height - ankle_level),
                      "height_pct_to_world_floor": float((floor.height - height) / height * 100),
                      "size_factors": list(floor.scales.values())})
        views_plain.append({"view": name, **floor_errors(plain, normal, height - ankle_level)})
        pl = fl.place_on_floor(floor, out["pose"], out["root"], out["root_std"], k2d, cam.f, cam.c, out["hypotheses"],
                               vis)
        pp = fl.place_on_floor(plain, out["pose"], out["root"], out["root_std"], k2d, cam.f, cam.c, out["hypotheses"],
                               vis)
        known = fl.place_on_floor(fl.Floor(normal, height - ankle_level, np.zeros((4, 4))), out["pose"], out["root"],
                                  out["root_std"], k2d, cam.f, cam.c, out["hypotheses"], vis)
        truth = rows.extra["root_camera"][sel].astype(np.float64)
        # What predict does: each person scaled about the camera by the size the floor fit gave them.
        sized = out["root"] * np.array([floor.scales.get(q, 1.0) for q in person.tolist()])[:, None]
        for key, est in (("bone", pl.depth_bone), ("video_floor", pl.root[:, 2]), ("video_floor_plain", pp.root[:, 2]),
                         ("sized", sized[:, 2]), ("known_floor", known.root[:, 2])):
            depth[key][0].append(est)
            depth[key][1].append(truth[:, 2])
        for f in range(frames):
            both = [np.flatnonzero((frame == f) & (person == p)) for p in range(people)]
            if people != 2 or any(len(b) != 1 for b in both):
                continue
            i, j = both[0][0], both[1][0]
            dist["truth"].append(np.linalg.norm(truth[i] - truth[j]))
            dist["bone"].append(np.linalg.norm(out["root"][i] - out["root"][j]))
            dist["video_floor"].append(np.linalg.norm(pl.root[i] - pl.root[j]))
            dist["video_floor_plain"].append(np.linalg.norm(pp.root[i] - pp.root[j]))
            dist["sized"].append(np.linalg.norm(sized[i] - sized[j]))
            dist["known_floor"].append(np.linalg.norm(known.root[i] - known.root[j]))
            try:  # the floor of this image alone: both people's feet and up axes
                one = fl.floor_from_image(placed[[i, j]])
                pi = fl.place_on_floor(one, out["pose"][[i, j]], out["root"][[i, j]], out["root_std"][[i, j]],
                                       k2d[[i, j]], cam.f, cam.c, out["hypotheses"][[i, j]], vis[[i, j]])
                dist["image_floor"].append(np.linalg.norm(pi.root[0] - pi.root[1]))
            except fl.FloorError:
                dist["image_floor"].append(np.nan)
        print(f"  Pose2Sim {name}: floor {views[-1]['normal_deg']:.2f} deg, height {views[-1]['height_pct']:+.1f} %",
              flush=True)
    ref_d = np.asarray(dist.pop("truth"))
    out = {"ankle_level_m": ankle_level, "ankle_level_per_person_m": per_person_level, "pairs": int(len(ref_d)),
           "reference_distance_m_median": float(np.median(ref_d)),
           "floor": {"views": views, **summary(views)}, "floor_plain": {"views": views_plain, **summary(views_plain)},
           "depth_pct": {k: pct_errors(np.concatenate(a), np.concatenate(b)) for k, (a, b) in depth.items()}}
    for key, d in dist.items():
        err = np.abs(np.asarray(d) - ref_d)
        out[f"distance_{key}"] = {"error_mm_median": float(np.nanmedian(err) * 1000),
                                  "error_pct_median": float(np.nanmedian(err / ref_d) * 100),
                                  "error_pct_mean": float(np.nanmean(err / ref_d) * 100)}
    return out


SYNTHETIC_CAMERAS = 20
SYNTHETIC_PEOPLE = 300  # mocap frames placed in front of each camera
SYNTHETIC_SIZE = (1920, 1080)
SYNTHETIC_FOV_DEG = (45.0, 75.0)  # along the longer side
SYNTHETIC_PITCH_DEG, SYNTHETIC_ROLL_DEG, SYNTHETIC_HEIGHT_M = (5.0, 35.0), (-10.0, 10.0), (1.2, 3.5)
SYNTHETIC_DEPTH_M = (3.0, 10.0)


def synthetic_camera(rng: np.random.Generator):
    """A camera at (0, 0, height) in a world with z up and the floor z = 0, looking along +y,
    pitched down and rolled (as Floor.from_angles has them), with random intrinsics; drawn
    again until a standing person fits in its image at one spot in ten at least."""
    while True:
        cam = _draw_camera(rng)
        if sum(spot_fits(cam, random_spot(cam, rng)) for _ in range(100)) >= 10:
            return cam


def _draw_camera(rng: np.random.Generator):
    from snappose3d.camera import Camera

    pitch, roll = np.radians(rng.uniform(*SYNTHETIC_PITCH_DEG)), np.radians(rng.uniform(*SYNTHETIC_ROLL_DEG))
    x, y = np.array([1.0, 0, 0]), np.array([0, -np.sin(pitch), -np.cos(pitch)])
    z = np.array([0, np.cos(pitch), -np.sin(pitch)])
    axes = np.stack([np.cos(roll) * x - np.sin(roll) * y, np.sin(roll) * x + np.cos(roll) * y, z])
    w, h = SYNTHETIC_SIZE
    f = w / 2 / np.tan(np.radians(rng.uniform(*SYNTHETIC_FOV_DEG)) / 2)
    return Camera(R=axes.T, T=np.array([0, 0, rng.uniform(*SYNTHETIC_HEIGHT_M)]), f=np.array([f, f]),
                  c=np.array([w / 2, h / 2]), width=w, height=h)


# A spot on the floor is used when a standing person there, a box of this half-width and
# height (m), is wholly in the image: chosen before the pose, so that where the camera cannot
# see a standing person whole only crouched ones are not kept (which biases the up axes).
STANDING_BOX_M = (0.4, 1.9)


def in_image(cam, xc: np.ndarray) -> bool:
    """Whether camera-frame points (..., 3) are all in front (z > 0.5 m) and inside the image."""
    uv = xc[..., :2] / xc[..., 2:] * cam.f + cam.c
    return bool((xc[..., 2] > 0.5).all() and (uv >= 0).all() and (uv < [cam.width, cam.height]).all())


def spot_fits(cam, spot: np.ndarray) -> bool:
    """Whether a standing person (STANDING_BOX_M) at world floor point ``spot`` is in the image."""
    r, top = STANDING_BOX_M
    corners = np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (0.0, top)])
    return in_image(cam, cam.world_to_camera(spot + corners))


def random_spot(cam, rng: np.random.Generator) -> np.ndarray:
    """A floor point SYNTHETIC_DEPTH_M ahead of the camera, up to 0.6 times that to the side."""
    forward = cam.R[:, 2] * [1, 1, 0]
    forward /= np.linalg.norm(forward)
    side = np.cross(forward, [0, 0, 1.0])
    d = rng.uniform(*SYNTHETIC_DEPTH_M)
    return cam.T * [1, 1, 0] + forward * d + side * rng.uniform(-0.6, 0.6) * d


def people_in_view(cam, world: np.ndarray, n: int, rng: np.random.Generator, spot: np.ndarray | None = None,
                   sway: float = 0.0) -> np.ndarray:
    """``n`` mocap frames (root-relative world poses, feet on z = 0) turned to a random heading
    and placed on the floor at spots where a standing person fits in the image (spot_fits),
    or within ``sway`` m of a given ``spot``, kept when the whole body is in the image:
    (n, 17, 3) camera frame."""
    out = []
    while len(out) < n:
        here = random_spot(cam, rng) if spot is None else spot + [*rng.uniform(-sway, sway, 2), 0.0]
        if spot is None and not spot_fits(cam, here):
            continue
        pose = world[rng.integers(len(world))]
        a = rng.uniform(0, 2 * np.pi)
        rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        xc = cam.world_to_camera((pose - pose[:1] * [1, 1, 0]) @ rz.T + here)
        if in_image(cam, xc):
            out.append(xc)
    return np.stack(out)


# People standing in place whose size the lifter misjudges (issue #25's Pose2Sim failure):
# SIZED_PEOPLE per camera, SIZED_FRAMES frames each within SIZED_SWAY_M of their spot, each
# person's camera-frame placement scaled about the camera by a factor of s.d. SIZED_STD.
SIZED_PEOPLE, SIZED_FRAMES, SIZED_SWAY_M, SIZED_STD = 3, 60, 0.15, 0.10


def sized_people(cam, world: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """SIZED_PEOPLE people of SIZED_FRAMES mocap frames each, on the floor near a spot of
    their own, every one placed too near or too far by their own size factor: (N, 17, 3)
    camera frame and (N,) who each row is."""
    rows, who = [], []
    for k in range(SIZED_PEOPLE):
        scale = 1.0 + rng.normal(0, SIZED_STD)
        spot = random_spot(cam, rng)
        while not spot_fits(cam, spot):
            spot = random_spot(cam, rng)
        for pose in people_in_view(cam, world, SIZED_FRAMES, rng, spot=spot, sway=SIZED_SWAY_M):
            rows.append(pose * scale)
            who.append(k)
    return np.stack(rows), np.asarray(who)


def synthetic(data: Path, seed: int = 0) -> dict:
    """Cameras of known pitch, roll and height with mocap people on their floor: the floor
    from the camera-frame feet (with CONTACT_STD_M noise), from the poses placed by the
    bone-length solve on 2D with FOOT_PIXEL_STD noise, from one person at a time
    (floor_from_image); and the focal length of :func:`floor.focal_from_floor` for people
    lifted exactly by a crop lifter given the assumed field of view."""
    from snappose3d.camera import rotate_rows, view_rotation
    from snappose3d.data.readers.h36m import TEST_SUBJECTS, H36MMocap

    mocap = H36MMocap(data, subjects=TEST_SUBJECTS)
    world = np.concatenate([s.world[::50] for s in mocap.sequences]).astype(np.float64)
    rng = np.random.default_rng(seed)
    res = {k: [] for k in ("feet", "bone_length", "sized_plain", "sized_grouped", "single_image", "focal")}
    for _ in range(SYNTHETIC_CAMERAS):
        cam = synthetic_camera(rng)
        normal, height = true_floor(cam)
        people = people_in_view(cam, world, SYNTHETIC_PEOPLE, rng)
        for key, grouped in (("sized_plain", False), ("sized_grouped", True)):
            placed, who = sized_people(cam, world, np.random.default_rng(rng.integers(1 << 31)))
            res[key].append(floor_errors(fl.floor_from_video(placed, people=who if grouped else None), normal, height))
        feet = people + rng.normal(0, fl.CONTACT_STD_M, people.shape)
        res["feet"].append(floor_errors(fl.floor_from_video(feet), normal, height))
        uv = people[..., :2] / people[..., 2:] * cam.f + cam.c + rng.normal(0, fl.FOOT_PIXEL_STD, people.shape[:-1] + (2,))
        rel = people - people[:, :1]
        placed = rel + estimate_translation(rel, uv, cam.f, cam.c)[:, None]
        res["bone_length"].append(floor_errors(fl.floor_from_video(placed), normal, height))
        res["single_image"].append(single_image_errors(people, normal, height))
        fa, _ = assumed_intrinsics(np.array([cam.width, cam.height], dtype=np.float64))
        n = len(uv)
        q_true = view_rotation(uv, None, "crop", None, np.tile(cam.f, (n, 1)), np.tile(cam.c, (n, 1)))
        q_assumed = view_rotation(uv, None, "crop", None, np.tile(fa, (n, 1)), np.tile(cam.c, (n, 1)))
        lifted = rotate_rows(rotate_rows(rel, np.swapaxes(q_true, 1, 2)), q_assumed)
        est = fl.focal_from_floor(lifted, uv, fa, cam.c)
        res["focal"].append({"error_pct": float((est.focal[0] / cam.f[0] - 1) * 100), "stated_std_pct": est.rel_std * 100,
                             "pitch_deg": -float(np.degrees(np.arcsin(normal[2]))), **floor_errors(est.floor, normal,
                                                                                                     height)})
    out = {"cameras": SYNTHETIC_CAMERAS, "people_per_camera": SYNTHETIC_PEOPLE, "pitch_deg": SYNTHETIC_PITCH_DEG,
           "roll_deg": SYNTHETIC_ROLL_DEG, "height_m": SYNTHETIC_HEIGHT_M, "fov_deg": SYNTHETIC_FOV_DEG,
           **{k: {"views": v, **summary(v)} for k, v in res.items() if k != "focal"}}
    out["focal"] = {**focal_block(res["focal"]), **summary(res["focal"])}
    return out


DEPTH_TARGET_TRUE_PCT, DEPTH_TARGET_ASSUMED_PCT, DISTANCE_TARGET_PCT = 4.0, 8.0, 10.0  # issue #25's targets


def floor_row(label: str, block: dict) -> str:
    views = block["views"]
    stated = np.mean([v["normal_std_deg"] for v in views])
    return (f"| {label} | {len(views)} | {block['normal_deg_mean_abs']:.2f} | {block['normal_deg_max_abs']:.2f} | "
            f"{block['pitch_err_deg_mean_abs']:.2f} | {block['roll_err_deg_mean_abs']:.2f} | "
            f"{block['height_pct_mean_abs']:.1f} | {block['height_pct_max_abs']:.1f} | {stated:.2f} |")


def per_view(block: dict) -> str:
    return ", ".join(f"{v['error_pct']:+.1f}" for v in block["views"])


def table(res: dict) -> list[str]:
    h, lines = res["human36m"], [f"    {res['provenance']['command']}", ""]
    lines += ["Human3.6M: the real cameras and S9/S11 motion, each frame placed with its lowest joint on world z = 0 "
              "(the mocap files hold no position in the room), the 2D its exact projection (no detector noise). "
              "Pose2Sim: MediaPipe 2D, the triangulated reference as truth. Synthetic: cameras of random pitch, roll, "
              "height and field of view, Human3.6M test poses on their floor.", ""]
    lines += ["Floor errors: the normal's angle, the camera's pitch and roll (degrees) and its height's error "
              "(% of the camera height), mean |error| over the views (and the largest); the fit's own stated normal "
              "s.d. (mean).", "",
              "| floor from | views | normal deg mean | max | pitch deg | roll deg | height % mean | max | "
              "stated s.d. deg |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for key, label in (("mocap_feet", "Human3.6M mocap feet (camera frame)"),
                       ("mocap_bone_length", "Human3.6M mocap poses placed by the bone-length solve, true intrinsics"),
                       ("lifter_true", "Human3.6M lifter, true intrinsics"),
                       ("lifter_assumed", "Human3.6M lifter, assumed 60 deg field of view (stretched space)"),
                       ("lifter_assumed_focal", "Human3.6M lifter, assumed field of view, focal from the floor")):
        lines.append(floor_row(label, h["floor"][key]))
    if "pose2sim" in res:
        lines.append(floor_row("Pose2Sim lifter, calibrated intrinsics, each person's size free (truth: the ankle plane)",
                               res["pose2sim"]["floor"]))
        lines.append(floor_row("Pose2Sim lifter, calibrated intrinsics, contacts independent", res["pose2sim"]["floor_plain"]))
    if "synthetic" in res:
        s = res["synthetic"]
        for key, label in (("feet", f"synthetic, camera-frame feet + {fl.CONTACT_STD_M * 100:.0f} cm noise"),
                           ("bone_length", f"synthetic, bone-length solve on 2D + {fl.FOOT_PIXEL_STD:g} px noise"),
                           ("sized_plain", f"synthetic, {SIZED_PEOPLE} people in place, sizes off by s.d. "
                                           f"{SIZED_STD * 100:.0f} %, contacts independent"),
                           ("sized_grouped", f"synthetic, {SIZED_PEOPLE} people in place, sizes off by s.d. "
                                             f"{SIZED_STD * 100:.0f} %, each person's size free"),
                           ("focal", "synthetic, assumed field of view, focal from the floor")):
            lines.append(floor_row(label, s[key]))
    lines += ["", "Single image, one person (floor_from_image: the ankles on the ground and the body's up axis), "
              "median over the frames of |error| (mean over views):", "",
              "| | normal deg | pitch deg | roll deg | height % | stated normal s.d. deg | stated height s.d. % |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    rows = [("Human3.6M mocap", h["single_image"]["mocap"]), ("Human3.6M lifter, true intrinsics",
                                                            h["single_image"]["lifter_true"])]
    if "synthetic" in res:
        views = res["synthetic"]["single_image"]["views"]
        rows.append(("synthetic mocap", {k: float(np.mean([v[k] for v in views])) for k in views[0]}))
    for label, e in rows:
        lines.append(f"| {label} | {e['normal_deg']:.1f} | {e['pitch_err_deg']:.1f} | {e['roll_err_deg']:.1f} | "
                     f"{e['height_pct']:.1f} | {e['normal_std_deg']:.1f} | {e['height_std_pct']:.1f} |")
    lines += ["", "Focal length from the floor (the assumed 60 deg field of view, focal_from_floor), error %:", "",
              "| | views | mean abs | max abs | per view |", "|---|---:|---:|---:|---|"]
    focal_rows = [("Human3.6M lifter", h["focal"]), ("Human3.6M mocap bodies (exact root-relative poses)", h["focal_mocap"])]
    if "synthetic" in res:
        focal_rows.append(("synthetic, exact crop lifter, mocap bodies", res["synthetic"]["focal"]))
    for label, f in focal_rows:
        lines.append(f"| {label} | {len(f['views'])} | {f['error_pct_mean_abs']:.1f} | {f['error_pct_max_abs']:.1f} "
                     f"| {per_view(f)} |")
    d = h["depth_pct"]
    lines += ["", f"Human3.6M S9/S11 root depth error, % of the true depth (mean / median), {h['rows']} rows "
              f"(stride {h['stride']}):", "", "| | true intrinsics | assumed 60 deg field of view |", "|---|---:|---:|",
              f"| bone-length solve alone | {d['bone_true']['mean']:.2f} / {d['bone_true']['median']:.2f} | "
              f"{d['bone_assumed']['mean']:.1f} / {d['bone_assumed']['median']:.1f} |",
              f"| floor alone (rows with a contact: {d['floor_true']['rows']}) | {d['floor_true']['mean']:.2f} / "
              f"{d['floor_true']['median']:.2f} | |",
              f"| bone-length and floor combined | {d['combined_true']['mean']:.2f} / {d['combined_true']['median']:.2f} | "
              f"{d['combined_assumed']['mean']:.1f} / {d['combined_assumed']['median']:.1f} |",
              f"| focal from the floor, bone-length solve | | {d['bone_assumed_focal']['mean']:.1f} / "
              f"{d['bone_assumed_focal']['median']:.1f} |",
              f"| focal from the floor, combined | | {d['combined_assumed_focal']['mean']:.1f} / "
              f"{d['combined_assumed_focal']['median']:.1f} |", "",
              f"Stated depth s.d. against the errors (RMS of error / s.d., 1 = honest): bone-length "
              f"{h['depth_z_rms']['bone']:.2f}, floor {h['depth_z_rms']['floor']:.2f}."]
    if "pose2sim" in res:
        p = res["pose2sim"]
        lines += ["", f"Pose2Sim, {p['pairs']} frame-views with both people lifted (calibrated intrinsics): error of the "
                  f"distance between them (triangulated: median {p['reference_distance_m_median']:.2f} m); root depth "
                  f"error % (mean / median)", "", "| | distance mm median | % median | % mean | depth % |",
                  "|---|---:|---:|---:|---:|"]
        for key, label, dk in (("bone", "bone-length solve alone", "bone"),
                               ("video_floor", "with the view's floor (video, each person's size free)", "video_floor"),
                               ("video_floor_plain", "with the view's floor (video, contacts independent)",
                                "video_floor_plain"),
                               ("sized", "each person scaled by the size the floor fit gave them (predict)", "sized"),
                               ("image_floor", "with each image's own floor (both people's feet)", None),
                               ("known_floor", "with the calibration's floor (known, not estimated)", "known_floor")):
            e = p[f"distance_{key}"]
            dep = f"{p['depth_pct'][dk]['mean']:.1f} / {p['depth_pct'][dk]['median']:.1f}" if dk else ""
            lines.append(f"| {label} | {e['error_mm_median']:.0f} | {e['error_pct_median']:.1f} | "
                         f"{e['error_pct_mean']:.1f} | {dep} |")
        lines += ["", f"The people's ankle plane (median triangulated lower ankle) is {p['ankle_level_m'] * 100:.0f} cm above "
                  f"world z = 0 (per person: {', '.join(f'{v * 100:.0f}' for v in p['ankle_level_per_person_m'])} cm: one "
                  "stands on the force-plate platform)."]
    lines += ["", "Targets:"] + [f"- {t}" for t in targets(res)]
    return lines


def targets(res: dict) -> list[str]:
    d = res["human36m"]["depth_pct"]
    out = []
    for key, goal, label in (("combined_true", DEPTH_TARGET_TRUE_PCT, "true intrinsics"),
                             ("combined_assumed_focal", DEPTH_TARGET_ASSUMED_PCT, "assumed field of view")):
        e = d[key]["mean"]
        out.append(f"Human3.6M depth error with {label} <= {goal:g} %: mean {e:.2f} % -- "
                   f"{'met' if e <= goal else f'not met, by {e - goal:.1f} points'}")
    if "pose2sim" in res:
        e = res["pose2sim"]["distance_video_floor"]["error_pct_median"]
        out.append(f"Pose2Sim distance between the people within {DISTANCE_TARGET_PCT:g} % (median): {e:.1f} % -- "
                   f"{'met' if e <= DISTANCE_TARGET_PCT else f'not met, by {e - DISTANCE_TARGET_PCT:.1f} points'}")
    return out


def main() -> None:
    from snappose3d import provenance
    from snappose3d.inference.api import DEFAULT_ONNX

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="shared/data/h36m")
    ap.add_argument("--pose2sim", type=Path, default=None, help="reference.npz of scripts/pose2sim_reference.py")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--stride", type=int, default=100)
    ap.add_argument("--cache", type=Path, default=None, help="a folder to keep the lifts in, and read them back from")
    opts = ap.parse_args()
    t0 = time.time()
    lift = Lifter(opts.cache)
    data = [opts.data] + ([opts.pose2sim] if opts.pose2sim is not None else [])
    res = {"provenance": {**provenance.record(models={"model": (DEFAULT_ONNX, None)}, data=data),
                          "command": provenance.command_line()},
           "model": "shipped (general), ONNX Runtime, H = 20, K = 2, median",
           "human36m": human36m(opts.data, opts.stride, lift)}
    if opts.pose2sim is not None:
        res["pose2sim"] = pose2sim(opts.pose2sim, lift)
    res["synthetic"] = synthetic(opts.data)
    res["targets"] = targets(res)
    res["seconds"] = round(time.time() - t0)
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps(res, indent=2))
    lines = table(res)
    (opts.out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
