"""Feet that stay put (issue #25, item 4): foot skating of smoothed lifted video, with and
without the planted foot held still (snappose3d.contacts).

    python scripts/measure_skating.py --data ../shared/data/h36m --out docs/results/skating \\
        --cache runs/skating/lifts.npz

Clips: one per ``every``-th Human3.6M sequence (sorted by subject, action, subaction), 250
consecutive frames (5 s at 50 Hz) from its middle, one real camera each (the 4 in turn),
detector-like 2D (``DetectorNoise()`` defaults, independent per frame; flagged joints
hidden), lifted by the shipped model (``SnapPose3D.load()``, H = 20, K = 2, median) with the
camera's true intrinsics, so ``root_camera`` is the bone-length solve through the real
camera. Training clips (S1, S5-S8, every 6th sequence: 23) choose and calibrate; test clips
(S9, S11, every 3rd: 19) only measure. About 6 minutes to lift on one ONNX Runtime thread;
with ``--cache`` the lifts are kept (runs/ is git-ignored) and the rest takes half a minute.

The truth: the mocap's camera-frame joints; its floor is world z = 0. True contacts: an
ankle within TRUE_HEIGHT_M of the floor and moving along it at most TRUE_SPEED. (The mocap's
placement in the room is integrated from per-frame increments, snappose3d.data.readers.h36m: its own
feet slide, by 1.5 mm a frame even on these strict contacts and more while walking.)

Skating: the mean horizontal (world x-y) step, mm per frame, of an ankle over the frame pairs
on which it is in true contact on both frames. Variants: the lifted poses unsmoothed; the
plain smoother (``--smooth`` as predict runs it: pose and root apart, the root's noise the
RMS of its three spreads); the planted smoother with contacts from the smoothed 2D speed (the
library's way, contacts.smooth_with_contacts), with a tight constant hold, with contacts from
the 3D track's speed (no 2D), from the raw 2D speed, and from the truth (oracle); and the
causal path of ``--smooth online`` (contacts.OnlinePlanted on world.OnlineFloor, the floor
fitted from the frames so far): the plain causal filters, the feet held, the true contacts
held. Also: MPJPE
(mm, root-relative, metrics.mpjpe), the camera-frame MPJPE (pose + root against the truth),
the root's error and its velocity error (mm, mm/frame), the ankle's velocity error on the
frames not in true contact (what false contacts cost), and the contacts' precision and
recall against the true ones. Paired differences are over clips (mean +- 1.96 se).

Chosen on the training clips: the planted-velocity sd (contacts.PLANTED_VELOCITY_STD and
_REL), a line through the smoothed pose's ankle-velocity error on the true contacts against
its speed (calibrate); then MAX_PLANTED_SPEED, the lowest skating among the grid's speeds that
leave the root and non-contact ankle velocity errors no worse than the plain smoother's and
the camera-frame MPJPE, averaged over the walking-type and the other clips, no worse by more
than 1 mm (choose); the causal hold's image filter and speed likewise, by the same rule
against the plain causal filters (tune_online). The library's constants are checked against
the choice.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from snappose3d import contacts as ct
from snappose3d import floor as fl
from snappose3d import provenance
from snappose3d.data.readers.h36m import CAMERA_IDS, FPS, TEST_SUBJECTS, TRAIN_SUBJECTS, H36MMocap
from snappose3d.data.synthesis.noise import DetectorNoise
from snappose3d.floor import ANKLES
from snappose3d.metrics import mpjpe
from snappose3d.world import OnlineFloor

SEED = 20260525
HYPOTHESES, STEPS = 20, 2
# True contacts, from the mocap (world z up, the floor z = 0, each frame's lowest joint on it):
# the ankle within TRUE_HEIGHT_M of the floor and moving along it at most TRUE_SPEED (m/s,
# central difference), 4 mm a frame at 50 Hz.
TRUE_HEIGHT_M, TRUE_SPEED = 0.05, 0.2
WALKING = ("walking", "walkdog", "walktogether")
# Tuning grid, training clips only.
SPEED_GRID = (0.1, 0.2, 0.3, 0.4, 0.5)  # body heights / s
SIGMAS_GRID = (0.0, 1.0)
# Calibration of the planted-velocity sd: bins of the smoothed pose's ankle speed relative to
# the root (m/s) on the training clips' true contacts.
CALIBRATION_BINS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 2.0)
# The causal hold's grid (contacts.OnlinePlanted), training clips only.
ONLINE_IMAGE_Q_GRID = (0.1, 0.03, 0.01)  # body heights^2 / s^3
ONLINE_SPEED_GRID = (0.2, 0.3, 0.4)  # body heights / s
TIGHT_VELOCITY_STD = 0.05  # m/s, constant: the "tight hold" variant, for the trade-off
CAMERA_MPJPE_SLACK = 1.0  # mm: the choice may cost the camera-frame MPJPE at most this


def make_clips(mocap: H36MMocap, subjects, length: int, every: int, seed: int) -> dict[str, np.ndarray]:
    """One clip per ``every``-th sequence of ``subjects`` (sorted by subject, action,
    subaction): ``length`` consecutive frames from the middle, one camera (the 4 in turn),
    detector-like 2D (DetectorNoise() defaults, independent per frame; flagged joints
    hidden). Stacked: k2d (C, L, 17, 2) noisy px, k2d_true, visible (C, L, 17), p3d
    (C, L, 17, 3) m root-relative camera frame, root (C, L, 3) m camera frame, world (C, L,
    17, 3) m (z up, the floor z = 0), R (C, 3, 3) camera-to-world, f, c, wh (C, 2), name (C,)."""
    seqs = sorted((s for s in mocap.sequences if s.subject in subjects), key=lambda s: (s.subject, s.action, s.subaction))
    seqs = seqs[::every]
    keys = ("k2d", "k2d_true", "visible", "p3d", "root", "world", "R", "f", "c", "wh", "name")
    out: dict[str, list] = {k: [] for k in keys}
    noise = DetectorNoise()
    for i, seq in enumerate(seqs):
        cid = CAMERA_IDS[i % len(CAMERA_IDS)]
        cam = mocap.camera(seq.subject, cid)
        start = (len(seq.world) - length) // 2
        frames = np.arange(start, start + length)
        rows = mocap.camera_rows(seq, cid, frames)
        rng = np.random.default_rng([seed, i])
        k2d, vis = noise.apply(rng, rows.keypoints_2d, np.ones((length, 17), bool))
        out["k2d"].append(k2d), out["k2d_true"].append(rows.keypoints_2d), out["visible"].append(vis)
        out["p3d"].append(rows.pose_3d), out["root"].append(rows.extra["root_camera"])
        out["world"].append(seq.world[frames]), out["R"].append(cam.R), out["f"].append(cam.f), out["c"].append(cam.c)
        out["wh"].append(rows.image_size[0])
        out["name"].append(f"{seq.subject}/{seq.action}_{seq.subaction} cam {cid} frames {start}-{start + length - 1}")
    return {k: np.asarray(v) for k, v in out.items()}


def lift_clips(model, clips: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The shipped lifter on each clip with the camera's true intrinsics: median pose (C, L,
    17, 3), joint_std (C, L, 17), root_camera (C, L, 3) and its std (C, L, 3), metres; NaN
    where a frame hides more joints than the model takes."""
    c, n = clips["k2d"].shape[:2]
    out = {"pose": np.full((c, n, 17, 3), np.nan), "spread": np.full((c, n, 17), np.nan),
           "root_lift": np.full((c, n, 3), np.nan), "root_std": np.full((c, n, 3), np.nan)}
    for i in range(c):
        ok = (~clips["visible"][i]).sum(1) <= model.max_hidden_joints
        r = model.lift(clips["k2d"][i][ok], tuple(clips["wh"][i]), hypotheses=HYPOTHESES, steps=STEPS,
                       visible=clips["visible"][i][ok], seed=i, test_flip=False,
                       intrinsics=(tuple(clips["f"][i]), tuple(clips["c"][i])))
        out["pose"][i, ok], out["spread"][i, ok] = r.pose_3d, r.joint_std
        out["root_lift"][i, ok], out["root_std"][i, ok] = r.root_camera, r.root_camera_std
    return out


def load_sets(data: Path, cache: Path | None, length: int, threads: int) -> dict[str, dict[str, np.ndarray]]:
    """The training (tuning) and test clips, lifted; read from ``cache`` if it is there."""
    if cache and cache.is_file():
        z = np.load(cache, allow_pickle=False)
        return {p: {k[len(p) + 1:]: z[k] for k in z.files if k.startswith(p + "_")} for p in ("train", "test")}
    from snappose3d.inference.api import SnapPose3D

    mocap = H36MMocap(data)
    model = SnapPose3D.load(threads=threads)
    sets = {"train": make_clips(mocap, TRAIN_SUBJECTS, length, 6, SEED),
            "test": make_clips(mocap, TEST_SUBJECTS, length, 3, SEED + 1)}
    for p, clips in sets.items():
        t = time.time()
        clips |= lift_clips(model, clips)
        print(f"{p}: lifted {clips['pose'].shape[0]} x {clips['pose'].shape[1]} frames in {time.time() - t:.0f} s")
    if cache:
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(cache, **{f"{p}_{k}": v for p, c in sets.items() for k, v in c.items()})
    return sets


def true_ankles(world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(L, 17, 3) world m (z up, floor z = 0) -> the ankles' height (L, 2) m and speed along
    the floor (L, 2) m/s (central differences; one-sided at the ends)."""
    a = world[:, list(ANKLES)]
    xy = a[..., :2]
    v = np.empty(a.shape[:2])
    v[1:-1] = np.linalg.norm(xy[2:] - xy[:-2], axis=-1) / 2 * FPS
    v[0], v[-1] = np.linalg.norm(xy[1] - xy[0], axis=-1) * FPS, np.linalg.norm(xy[-1] - xy[-2], axis=-1) * FPS
    return a[..., 2], v


def true_contacts(world: np.ndarray) -> np.ndarray:
    """(L, 2) bool: ankles within TRUE_HEIGHT_M of the floor moving along it at most TRUE_SPEED."""
    height, speed = true_ankles(world)
    return (height < TRUE_HEIGHT_M) & (speed < TRUE_SPEED)


class Clip:
    """One lifted clip with what every variant shares: the truth, the plain smoother's track,
    the floor fitted to it and the contact signals."""

    def __init__(self, s: dict[str, np.ndarray], i: int):
        self.name = str(s["name"][i])
        self.action = self.name.split("/")[1].rsplit("_", 1)[0]
        self.R = s["R"][i]
        self.truth_cam = s["p3d"][i] + s["root"][i][:, None]
        self.p3d, self.root_true = s["p3d"][i], s["root"][i]
        self.contacts = true_contacts(s["world"][i])
        self.true_height, self.true_speed = true_ankles(s["world"][i])
        self.pose, self.std, self.root, self.root_std = s["pose"][i], s["spread"][i], s["root_lift"][i], s["root_std"][i]
        self.k2d, self.visible = s["k2d"][i], s["visible"][i]
        self.pose_s, self.plain_root = ct.smooth_planted(self.pose, self.std, self.root, self.root_std, FPS, None)
        cam = self.pose_s + self.plain_root[:, None]
        self.speed = {"image": ct.image_foot_speed(s["k2d"][i], FPS, s["visible"][i]),
                      "image_raw": fl.foot_speed(np.where(s["visible"][i][..., None], s["k2d"][i], np.nan), FPS)}
        self.floor = fl.floor_from_video(cam, self.speed["image"])
        self.speed["3d"] = ct.contact_speed(cam, self.floor, FPS)
        true_up = self.R.T @ np.array([0.0, 0.0, 1.0])
        self.floor_normal_err_deg = float(np.degrees(np.arccos(np.clip(self.floor.normal @ true_up, -1, 1))))

    def detect(self, speed: str = "image", max_speed: float = ct.MAX_PLANTED_SPEED,
               sigmas: float = ct.CONTACT_SIGMAS) -> np.ndarray:
        """Contacts on the plain smoother's track, with the speed of ``speed``: "image"
        (contacts.image_foot_speed), "image_raw" (floor.foot_speed of the unsmoothed 2D) or
        "3d" (contacts.contact_speed of the track)."""
        return ct.foot_contacts(self.pose_s + self.plain_root[:, None], self.std, self.floor, FPS,
                                speed=self.speed[speed], max_speed=max_speed, sigmas=sigmas)

    def planted_root(self, contacts: np.ndarray | None, velocity_std: float = ct.PLANTED_VELOCITY_STD,
                     velocity_rel: float = ct.PLANTED_VELOCITY_REL) -> np.ndarray:
        if contacts is None:
            return self.plain_root
        return ct.smooth_root(self.root, self.root_std, FPS, self.pose_s, contacts, None, velocity_std, velocity_rel)

    def online(self, hold: bool, oracle: bool = False, **options) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """The clip streamed through contacts.OnlinePlanted (``options``: its parameters) as
        ``predict --smooth online`` runs it: with ``hold``, on the floor fitted so far
        (world.OnlineFloor, from the raw lifts), or with ``oracle`` the true contacts held;
        without either, no floor (the plain causal filters). Returns root, the contacts held
        and pose (the order of :meth:`scores`)."""
        track, floor = ct.OnlinePlanted(FPS, **options), OnlineFloor(FPS) if hold else None
        steps = []
        for t in range(len(self.pose)):
            f = None if floor is None else floor.add({0: (self.pose[t] + self.root[t], self.k2d[t])})
            scale = 1.0 if f is None else (f.scales or {}).get(0, 1.0)
            steps.append(track.update(self.pose[t], self.std[t], self.root[t], self.root_std[t], self.k2d[t],
                                      self.visible[t], f, scale, self.contacts[t] if oracle else None))
        pose, root, held = (np.stack(x) for x in zip(*steps))
        return root, held if hold or oracle else None, pose

    def scores(self, root: np.ndarray, detected: np.ndarray | None, pose: np.ndarray | None = None) -> dict:
        """Per clip: sums and counts of each metric (pooled over clips by :func:`pool`)."""
        pose = self.pose_s if pose is None else pose
        cam = pose + root[:, None]
        world = cam[:, list(ANKLES)] @ self.R.T  # the camera's rotation to world: z up
        truth = self.truth_cam[:, list(ANKLES)] @ self.R.T
        both = self.contacts[1:] & self.contacts[:-1]  # (L - 1, 2): in contact on both frames
        step = np.linalg.norm(np.diff(world[..., :2], axis=0), axis=-1) * 1000
        step_true = np.linalg.norm(np.diff(truth[..., :2], axis=0), axis=-1) * 1000
        foot_vel_err = np.linalg.norm(np.diff(world - truth, axis=0), axis=-1) * 1000
        root_vel_err = np.linalg.norm(np.diff(root - self.root_true, axis=0), axis=-1) * 1000
        out = {"skating": (step[both].sum(), both.sum()), "skating_truth": (step_true[both].sum(), both.sum()),
               "foot_vel_err_contact": (foot_vel_err[both].sum(), both.sum()),
               "foot_vel_err_other": (foot_vel_err[~both].sum(), (~both).sum()),
               "root_vel_err": (root_vel_err.sum(), len(root_vel_err)),
               "mpjpe": (np.nansum(mpjpe(pose * 1000, self.p3d * 1000)), len(pose)),
               "mpjpe_camera": (np.nansum(mpjpe(cam * 1000, self.truth_cam * 1000)), len(pose)),
               "root_err": (np.linalg.norm(root - self.root_true, axis=-1).sum() * 1000, len(root))}
        if detected is not None:
            c = self.contacts
            false = detected & ~c
            out["false_contacts_on_the_floor"] = (int((false & (self.true_height < TRUE_HEIGHT_M)).sum()),
                                                  int(false.sum()))
            out["false_contacts_true_speed"] = (float(self.true_speed[false].sum()), int(false.sum()))
            out["tp"], out["fp"], out["fn"] = (int((detected & c).sum()), 1), (int((detected & ~c).sum()), 1), \
                (int((~detected & c).sum()), 1)
            out["detected"] = (int(detected.sum()), detected.size)
        return out


def pool(per_clip: list[dict]) -> dict[str, float]:
    """Metrics pooled over clips (sum over count); precision and recall of the contacts."""
    keys = per_clip[0].keys()
    out = {k: float(sum(d[k][0] for d in per_clip) / max(sum(d[k][1] for d in per_clip), 1))
           for k in keys if k not in ("tp", "fp", "fn")}
    if "tp" in keys:
        tp, fp, fn = (sum(d[k][0] for d in per_clip) for k in ("tp", "fp", "fn"))
        out["precision"], out["recall"] = tp / max(tp + fp, 1), tp / max(tp + fn, 1)
    return out


def calibrate(clips: list[Clip]) -> dict:
    """The planted-velocity sd against the speed: on the true contacts of ``clips``, the
    per-axis RMS error (m/s) of the smoothed pose's ankle velocity relative to the root
    against the true one, in bins of its speed, and the line a + b * speed through the bins
    (least squares, weighted by their frames)."""
    err, speed = [], []
    for c in clips:
        rel = c.pose_s[:, list(ANKLES)] - c.pose_s[:, [0]]
        rel_true = c.p3d[:, list(ANKLES)] - c.p3d[:, [0]]
        v, v_true = np.gradient(rel, axis=0) * FPS, np.gradient(rel_true, axis=0) * FPS
        err.append((v - v_true)[c.contacts]), speed.append(np.linalg.norm(v, axis=-1)[c.contacts])
    e, s = np.concatenate(err), np.concatenate(speed)
    bins = []
    for lo, hi in zip(CALIBRATION_BINS[:-1], CALIBRATION_BINS[1:]):
        k = (s >= lo) & (s < hi)
        if k.sum():
            bins.append({"from": lo, "to": hi, "frames": int(k.sum()), "speed": float(s[k].mean()),
                         "rms_per_axis": float(np.sqrt((e[k] ** 2).mean()))})
    w = np.sqrt([b["frames"] for b in bins])
    x = np.stack([np.ones(len(bins)), [b["speed"] for b in bins]], 1)
    a, b = np.linalg.lstsq(x * w[:, None], np.array([b["rms_per_axis"] for b in bins]) * w, rcond=None)[0]
    return {"bins": bins, "velocity_std": float(a), "velocity_rel": float(b)}


def stance_leg_speed(clips: list[Clip]) -> dict[str, dict[str, float]]:
    """Mean speed (m/s) of the ankles relative to the root on the true contacts, true and as
    the smoothed lifted pose has it, for the walking-type clips and the others."""
    out = {}
    for g in ("walking", "other"):
        true, lifted = [], []
        for c in clips:
            if (c.action in WALKING) != (g == "walking"):
                continue
            rel = c.pose_s[:, list(ANKLES)] - c.pose_s[:, [0]]
            rel_true = c.p3d[:, list(ANKLES)] - c.p3d[:, [0]]
            lifted.append(np.linalg.norm(np.gradient(rel, axis=0) * FPS, axis=-1)[c.contacts])
            true.append(np.linalg.norm(np.gradient(rel_true, axis=0) * FPS, axis=-1)[c.contacts])
        out[g] = {"true": float(np.concatenate(true).mean()), "lifted": float(np.concatenate(lifted).mean())}
    return out


def tune(clips: list[Clip]) -> list[dict]:
    """The training grid: skating and the costs of false contacts at each (max speed,
    sigmas), contacts from the image speed, the library's planted-velocity sd; with the
    per-clip paired change of the camera-frame MPJPE against the plain smoother (mean, 95 %
    half-width)."""
    rows = []
    plain = {"plain": [c.scores(c.plain_root, None) for c in clips]}
    for max_speed in SPEED_GRID:
        for sigmas in SIGMAS_GRID:
            det = [c.detect("image", max_speed, sigmas) for c in clips]
            per = plain | {"planted": [c.scores(c.planted_root(d), d) for c, d in zip(clips, det)]}
            rows.append({"max_speed": max_speed, "sigmas": sigmas} | pool(per["planted"])
                        | {"mpjpe_camera_change_by_group": camera_change_by_motion(clips, per["planted"], per["plain"]),
                           "mpjpe_camera_change_ci95": paired(per, "planted", "plain", "mpjpe_camera")})
    return rows


def tune_online(clips: list[Clip]) -> tuple[list[dict], dict[str, float]]:
    """The causal hold's training grid (contacts.OnlinePlanted on world.OnlineFloor): each
    (image filter process noise, max speed), scored as :func:`tune`'s rows against the plain
    causal filters; and the plain filters' pooled scores."""
    plain = [c.scores(*c.online(False)) for c in clips]
    rows = []
    for image_q in ONLINE_IMAGE_Q_GRID:
        for max_speed in ONLINE_SPEED_GRID:
            held = [c.scores(*c.online(True, image_process_noise=image_q, max_speed=max_speed)) for c in clips]
            rows.append({"image_process_noise": image_q, "max_speed": max_speed, "sigmas": ct.CONTACT_SIGMAS}
                        | pool(held) | {"mpjpe_camera_change_by_group": camera_change_by_motion(clips, held, plain)})
    return rows, pool(plain)


def camera_change_by_motion(clips: list[Clip], held: list[dict], plain: list[dict]) -> dict[str, float]:
    """The camera-frame MPJPE of ``held`` minus that of ``plain`` (per-clip scores of ``clips``),
    pooled over the walking-type clips and over the others."""
    out = {}
    for group in ("walking", "other"):
        idx = [i for i, c in enumerate(clips) if (c.action in WALKING) == (group == "walking")]
        out[group] = pool([held[i] for i in idx])["mpjpe_camera"] - pool([plain[i] for i in idx])["mpjpe_camera"]
    return out


def choose(rows: list[dict], plain: dict[str, float]) -> dict:
    """The lowest skating among the settings (at the library's CONTACT_SIGMAS, not tuned: the
    other value is a sensitivity check) whose root velocity error and non-contact foot
    velocity error are no worse than the plain smoother's, and whose camera-frame MPJPE is
    not worse by more than CAMERA_MPJPE_SLACK in the mean of the two motion groups' changes
    (walking-type clips and the others, weighed alike: the standing clips, most of them, gain
    from a hold while the walking ones pay for it, and would hide that cost)."""
    rows = [r for r in rows if r["sigmas"] == ct.CONTACT_SIGMAS]
    ok = [r for r in rows if r["root_vel_err"] <= plain["root_vel_err"] and
          r["foot_vel_err_other"] <= plain["foot_vel_err_other"] and
          np.mean(list(r["mpjpe_camera_change_by_group"].values())) <= CAMERA_MPJPE_SLACK]
    return min(ok or rows, key=lambda r: r["skating"])


VARIANTS = {
    "plain": "--smooth alone (pose and root smoothed apart, as predict does)",
    "planted": "contacts held; speed: the smoothed 2D (contacts.image_foot_speed), the library's way",
    "planted_tight": f"as planted, a constant planted-velocity sd of {TIGHT_VELOCITY_STD} m/s (a tighter hold)",
    "planted_3d": "contacts held; speed: the smoothed 3D track's along the floor (contacts.contact_speed, no 2D)",
    "planted_image_raw": "contacts held; speed: the raw 2D's (floor.foot_speed, unsmoothed)",
    "oracle": "contacts held: the true (mocap) contacts",
    "online": "--smooth online alone (causal: pose and root filtered apart)",
    "online_planted": "--smooth online, contacts held (causal: the floor so far, world.OnlineFloor; "
                      "contacts.OnlinePlanted)",
    "online_oracle": "--smooth online, the true (mocap) contacts held (causal)",
}


def run_variants(clips: list[Clip]) -> tuple[dict[str, dict], dict[str, list[dict]]]:
    per: dict[str, list[dict]] = {v: [] for v in VARIANTS}
    for c in clips:
        per["plain"].append(c.scores(c.plain_root, None))
        for v, speed in (("planted", "image"), ("planted_3d", "3d"), ("planted_image_raw", "image_raw")):
            d = c.detect(speed)
            per[v].append(c.scores(c.planted_root(d), d))
            if v == "planted":
                per["planted_tight"].append(c.scores(c.planted_root(d, TIGHT_VELOCITY_STD, 0.0), d))
        per["oracle"].append(c.scores(c.planted_root(c.contacts), c.contacts))
        per["online"].append(c.scores(*c.online(False)))
        per["online_planted"].append(c.scores(*c.online(True)))
        per["online_oracle"].append(c.scores(*c.online(False, oracle=True)))
    raw = [c.scores(c.root, None, c.pose) for c in clips]
    return {"raw (no smoothing)": pool(raw)} | {v: pool(p) for v, p in per.items()}, per


def paired(per: dict[str, list[dict]], a: str, b: str, key: str) -> list[float]:
    """Per-clip mean of ``key`` for a minus b over the clips where both have it: mean and 95 % half-width."""
    d = np.array([x[key][0] / x[key][1] - y[key][0] / y[key][1] for x, y in zip(per[a], per[b]) if x[key][1]])
    return [float(d.mean()), float(1.96 * d.std(ddof=1) / np.sqrt(len(d)))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data/h36m"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/skating"))
    ap.add_argument("--length", type=int, default=250, help="frames per clip (50 Hz)")
    ap.add_argument("--threads", type=int, default=1, help="ONNX Runtime threads")
    ap.add_argument("--cache", type=Path, help="npz of the lifted clips: read if present, else written")
    opts = ap.parse_args()
    t0 = time.time()
    sets = load_sets(opts.data, opts.cache, opts.length, opts.threads)
    train = [Clip(sets["train"], i) for i in range(len(sets["train"]["name"]))]
    test = [Clip(sets["test"], i) for i in range(len(sets["test"]["name"]))]

    train_plain = pool([c.scores(c.plain_root, None) for c in train])
    calibration = calibrate(train)
    grid = tune(train)
    chosen = choose(grid, train_plain) | {k: round(calibration[k], 2) for k in ("velocity_std", "velocity_rel")}
    defaults = {"max_speed": ct.MAX_PLANTED_SPEED, "sigmas": ct.CONTACT_SIGMAS,
                "velocity_std": ct.PLANTED_VELOCITY_STD, "velocity_rel": ct.PLANTED_VELOCITY_REL}
    online_grid, online_plain = tune_online(train)
    online_chosen = choose(online_grid, online_plain)
    online_defaults = {"image_process_noise": ct.ONLINE_IMAGE_PROCESS_NOISE, "max_speed": ct.ONLINE_MAX_PLANTED_SPEED}
    train_results, _ = run_variants(train)
    test_results, per = run_variants(test)
    groups = {}
    for name, keep in (("walking", lambda c: c.action in WALKING), ("other", lambda c: c.action not in WALKING)):
        idx = [i for i, c in enumerate(test) if keep(c)]
        groups[name] = {"clips": len(idx)} | {v: pool([per[v][i] for i in idx]) for v in VARIANTS}
    per_clip = [{"clip": c.name, "floor_normal_err_deg": round(c.floor_normal_err_deg, 2),
                 "true_contact_fraction": round(float(c.contacts.mean()), 3)}
                | {f"skating_{v}": round(per[v][i]["skating"][0] / max(per[v][i]["skating"][1], 1), 3)
                   for v in VARIANTS}
                for i, c in enumerate(test)]
    plain, planted = test_results["plain"], test_results["planted"]
    result = {
        "provenance": provenance.record(data=[opts.data]),
        "seconds": round(time.time() - t0, 1),
        "model": "SnapPose3D.load() (shipped)", "hypotheses": HYPOTHESES, "steps": STEPS, "aggregation": "median",
        "intrinsics": "the true camera's (root_camera by the bone-length solve)",
        "noise": "DetectorNoise() defaults, independent per frame; flagged joints hidden",
        "fps": FPS, "frames_per_clip": opts.length,
        "true_contacts": {"height_m": TRUE_HEIGHT_M, "speed_m_per_s": TRUE_SPEED},
        "train": {"subjects": list(TRAIN_SUBJECTS), "clips": [c.name for c in train]},
        "test": {"subjects": list(TEST_SUBJECTS), "clips": [c.name for c in test]},
        "library_defaults": defaults, "chosen_on_train": {k: chosen[k] for k in defaults},
        "defaults_are_the_choice": all(defaults[k] == chosen[k] for k in defaults),
        "train_calibration": calibration, "test_calibration_check": calibrate(test),
        "stance_leg_speed_m_per_s": {"train": stance_leg_speed(train), "test": stance_leg_speed(test)},
        "train_results": train_results, "test_results": test_results, "test_groups": groups,
        "test_paired_planted_minus_plain_per_clip_mean_ci95": {
            k: paired(per, "planted", "plain", k) for k in ("skating", "mpjpe", "mpjpe_camera", "root_vel_err",
                                                            "foot_vel_err_other")},
        "targets": {"skating_reduction_pct": 100 * (1 - planted["skating"] / plain["skating"]),
                    "skating_reduction_met": bool(planted["skating"] <= 0.5 * plain["skating"]),
                    "mpjpe_change_mm": planted["mpjpe"] - plain["mpjpe"],
                    "mpjpe_met": bool(planted["mpjpe"] - plain["mpjpe"] <= 1.0)},
        "online": {"library_defaults": online_defaults,
                   "chosen_on_train": {k: online_chosen[k] for k in online_defaults},
                   "defaults_are_the_choice": all(online_defaults[k] == online_chosen[k] for k in online_defaults),
                   "train_plain": online_plain, "train_grid": online_grid,
                   "test_paired_held_minus_plain_per_clip_mean_ci95": {
                       k: paired(per, "online_planted", "online", k) for k in ("skating", "mpjpe", "mpjpe_camera")},
                   "skating_reduction_pct": 100 * (1 - test_results["online_planted"]["skating"]
                                                   / test_results["online"]["skating"])},
        "test_per_clip": per_clip,
        "train_grid": grid,
    }
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    (opts.out / "results.md").write_text(report(result))
    print(report(result))


def grid_row(g: dict, settings: tuple[str, ...]) -> str:
    """A training grid's table row: its ``settings``, then the scores and the camera-frame
    MPJPE change by motion."""
    c = g["mpjpe_camera_change_by_group"]
    return ("| " + " | ".join(f"{g[k]:g}" for k in settings) + f" | {g['skating']:.2f} | {g['mpjpe_camera']:.1f} | "
            f"{c['walking']:+.1f} | {c['other']:+.1f} | {g['root_vel_err']:.2f} | {g['foot_vel_err_other']:.2f} | "
            f"{g['precision']:.2f} | {g['recall']:.2f} |")


def report(r: dict) -> str:
    te, tr = r["test_results"], r["train_results"]
    plain = te["plain"]
    cal, d = r["train_calibration"], r["library_defaults"]
    t = r["targets"]
    on = r["online"]
    lines = [
        "# Feet that stay put: foot skating with the planted foot held (Human3.6M S9/S11)", "",
        f"Made by `{r['provenance']['command']}` ({r['seconds']:.0f} s from the cached lifts, 2 CPU cores; "
        "lifting them took about 6 minutes on one thread).", "",
        f"Test: {len(r['test']['clips'])} clips of {r['frames_per_clip']} frames (5 s at {r['fps']:g} Hz), every 3rd "
        "S9/S11 sequence, one real camera each; 2D: "
        f"{r['noise']}; lifter: {r['model']}, H = {r['hypotheses']}, K = {r['steps']}, {r['aggregation']}, "
        f"{r['intrinsics']}. True contacts: an ankle under {r['true_contacts']['height_m'] * 100:g} cm above the "
        f"floor moving along it under {r['true_contacts']['speed_m_per_s']:g} m/s (mocap). Skating: an ankle's "
        "horizontal step, mm per frame, over the frame pairs it is in true contact on both.", "",
        "| variant | skating mm/frame | MPJPE mm | camera-frame MPJPE mm | root vel. err. mm/frame | "
        "ankle vel. err. off contact mm/frame | contacts precision / recall |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    names = {"raw (no smoothing)": "lifted, unsmoothed"} | VARIANTS
    for v, x in te.items():
        pr = "" if "precision" not in x else "none found" if not x["detected"] else \
            f"{x['precision']:.2f} / {x['recall']:.2f}"
        lines.append(f"| {names[v]} | {x['skating']:.2f} | {x['mpjpe']:.2f} | {x['mpjpe_camera']:.1f} | "
                     f"{x['root_vel_err']:.2f} | {x['foot_vel_err_other']:.2f} | {pr} |")
    fp = te["planted"]
    legs = r["stance_leg_speed_m_per_s"]
    lines += ["", f"The truth's own skating on the same frames: {plain['skating_truth']:.2f} mm/frame. Of the planted "
              f"variant's contacts that are not true ones, {100 * fp['false_contacts_on_the_floor']:.0f} % have the "
              f"true ankle under {r['true_contacts']['height_m'] * 100:g} cm above the floor, sliding at "
              f"{fp['false_contacts_true_speed']:.2f} m/s on average (the mocap's feet slide: its placement in the "
              "room is integrated, snappose3d.data.readers.h36m). The ankles' speed relative to the root on the true "
              "contacts, true and lifted (smoothed), m/s: " +
              "; ".join(f"{s} {g} {x['true']:.2f} and {x['lifted']:.2f}" for s, gs in legs.items()
                        for g, x in gs.items()) + ".", "",
              "By motion (test; skating mm/frame, camera-frame MPJPE mm):", "",
              "| clips | plain skating | planted skating | change | plain camera MPJPE | planted camera MPJPE | "
              "oracle skating | oracle camera MPJPE |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for g, x in r["test_groups"].items():
        p, q, o = x["plain"], x["planted"], x["oracle"]
        lines.append(f"| {g} ({x['clips']}) | {p['skating']:.2f} | {q['skating']:.2f} | "
                     f"{100 * (q['skating'] / p['skating'] - 1):+.0f} % | {p['mpjpe_camera']:.1f} | "
                     f"{q['mpjpe_camera']:.1f} | {o['skating']:.2f} | {o['mpjpe_camera']:.1f} |")
    diffs = "; ".join(f"{k} {m:+.2f} +- {h:.2f}" for k, (m, h) in
                      r["test_paired_planted_minus_plain_per_clip_mean_ci95"].items())
    lines += ["", f"Paired over test clips, planted minus plain (mean, 95 % half-width): {diffs}.", "",
              "Targets:",
              f"- skating at least 50 % less than --smooth alone: {plain['skating']:.2f} -> "
              f"{te['planted']['skating']:.2f} mm/frame, {t['skating_reduction_pct']:.0f} % less -- "
              f"{'met' if t['skating_reduction_met'] else 'NOT met'}",
              f"- MPJPE not worse by more than 1 mm: {t['mpjpe_change_mm']:+.2f} mm -- "
              f"{'met' if t['mpjpe_met'] else 'NOT met'} (the hold moves the root only: the root-relative pose "
              "is the plain smoother's)",
              f"- the camera-frame MPJPE (not a target, the same 1 mm asked of it): "
              f"{te['planted']['mpjpe_camera'] - plain['mpjpe_camera']:+.2f} mm over all test clips; "
              + ", ".join(f"{g} {x['planted']['mpjpe_camera'] - x['plain']['mpjpe_camera']:+.1f} mm"
                          for g, x in r["test_groups"].items()), "",
              "Online (`--smooth online`: the causal filters, contacts.OnlinePlanted on the floor fitted from the "
              "frames so far, world.OnlineFloor), test:",
              f"- skating {te['online']['skating']:.2f} -> {te['online_planted']['skating']:.2f} mm/frame with the "
              f"feet held, {on['skating_reduction_pct']:.0f} % less (target for the offline path: 50 %); MPJPE "
              f"{te['online_planted']['mpjpe'] - te['online']['mpjpe']:+.2f} mm; camera-frame MPJPE "
              f"{te['online_planted']['mpjpe_camera'] - te['online']['mpjpe_camera']:+.1f} mm; contacts precision / "
              f"recall {te['online_planted']['precision']:.2f} / {te['online_planted']['recall']:.2f}",
              f"- with the true contacts held: {te['online_oracle']['skating']:.2f} mm/frame (offline "
              f"{te['oracle']['skating']:.2f}). A causal filter's root is noisier (root velocity error "
              f"{te['online']['root_vel_err']:.1f} against {plain['root_vel_err']:.1f} mm/frame offline), and each "
              "frame's root measurement still moves a held root, less as the run goes on: no later frame averages it",
              f"- chosen on the training clips (grid: image filter process noise "
              f"{', '.join(f'{x:g}' for x in ONLINE_IMAGE_Q_GRID)}; max speed "
              f"{', '.join(f'{x:g}' for x in ONLINE_SPEED_GRID)}; the offline rule): "
              + ", ".join(f"{k} {v:g}" for k, v in on["chosen_on_train"].items())
              + f"; library defaults {'are' if on['defaults_are_the_choice'] else 'are NOT'} the choice", "",
              "| image filter q | max speed | skating | camera MPJPE | walking | other | root vel. err. | off-contact "
              "ankle vel. err. | precision | recall |", "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [grid_row(g, ("image_process_noise", "max_speed")) for g in on["train_grid"]]
    lines += ["", f"Training clips, the plain causal filters: skating {on['train_plain']['skating']:.2f}, camera MPJPE "
              f"{on['train_plain']['mpjpe_camera']:.1f}, root vel. err. {on['train_plain']['root_vel_err']:.2f}.", "",
              "Chosen on the training clips (S1, S5-S8; 23 clips), never on S9/S11:",
              f"- planted-velocity sd per axis {cal['velocity_std']:.3f} + {cal['velocity_rel']:.3f} x the ankle's "
              "speed relative to the root (m/s): the smoothed pose's ankle-velocity error on the true contacts, "
              "by speed: " + ", ".join(f"{b['speed']:.2f} m/s {b['rms_per_axis']:.3f}" for b in cal["bins"]) +
              " (the test subjects' check: " + f"{r['test_calibration_check']['velocity_std']:.3f} + "
              f"{r['test_calibration_check']['velocity_rel']:.3f} x speed);",
              f"- the contact speed {r['chosen_on_train']['max_speed']:g} body heights/s (grid "
              f"{', '.join(f'{x:g}' for x in SPEED_GRID)}; CONTACT_SIGMAS {d['sigmas']:g} fixed, 0 was a "
              "sensitivity check);",
              f"- library defaults {'are' if r['defaults_are_the_choice'] else 'are NOT'} the choice: "
              + ", ".join(f"{k} {v:g}" for k, v in d.items()) + ".", "",
              "Training grid (contacts from the smoothed 2D speed; camera-frame MPJPE change by motion, mm):", "",
              "| max speed | sigmas | skating | camera MPJPE | walking | other | root vel. err. | off-contact ankle "
              "vel. err. | precision | recall |", "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [grid_row(g, ("max_speed", "sigmas")) for g in r["train_grid"]]
    lines += ["", f"Training clips, plain smoother: skating {tr['plain']['skating']:.2f}, camera MPJPE "
              f"{tr['plain']['mpjpe_camera']:.1f}, root vel. err. {tr['plain']['root_vel_err']:.2f}, off-contact "
              f"ankle vel. err. {tr['plain']['foot_vel_err_other']:.2f}; planted: skating "
              f"{tr['planted']['skating']:.2f}, camera MPJPE {tr['planted']['mpjpe_camera']:.1f}.", "",
              "Per test clip (skating mm/frame; the floor's normal error of floor_from_video on the clip's "
              "smoothed track, degrees):", "",
              "| clip | true contact share | floor deg | plain | planted | oracle |", "|---|---:|---:|---:|---:|---:|"]
    for c in r["test_per_clip"]:
        lines.append(f"| {c['clip']} | {c['true_contact_fraction']:.2f} | {c['floor_normal_err_deg']:.1f} | "
                     f"{c['skating_plain']:.2f} | {c['skating_planted']:.2f} | {c['skating_oracle']:.2f} |")
    lines += ["", NOTES, ""]
    return "\n".join(lines)


NOTES = """Reading it:

- The hold moves the root, never the root-relative pose: MPJPE is the plain smoother's to the last digit. What a
  wrong hold costs shows in the camera frame: a held foot that truly moves drags the body along with it.
- Walking is where the hold pays and costs most. The lifted stance leg sweeps back more slowly than the true one
  (the calibration's error grows with the speed), so a held foot holds the body back: the sd grows with the speed
  to let the root's measurements win there, and the contact speed was chosen so that the walking clips' cost in
  the camera frame stays in view (training: walking and other clips weigh alike). On the test walking clips the
  hold still costs about 1 cm in the camera frame and removes less than half the skating; on the others it
  removes about 70 % and the camera-frame error falls.
- The contacts' precision is low against these true contacts because the mocap's own feet slide (its placement
  is integrated, not measured): most 'false' contacts are frames on which the true ankle is on the floor but
  slides faster than the true-contact speed.
- The speed: the raw 2D's (floor.foot_speed) finds almost no contact under this noise (independent per frame,
  a few per cent of the body), which moves the foot more between frames than a planted foot does; the smoothed
  2D's (contacts.image_foot_speed) does, at the price of spreading a fast swing a quarter second into the stance
  (tests/test_contacts.py); the smoothed 3D track's (no 2D) is noisier still, its root depth jumping.
- The floor of a 5 s clip of one person is off by several degrees (per-clip column): the height test matters
  little here (every mocap frame has a foot on the floor), but the contacts do not lean on it.
"""


if __name__ == "__main__":
    main()
