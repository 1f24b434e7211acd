"""Triangulated MediaPipe reference for Pose2Sim's 4-view multi-person sample.

    python scripts/pose2sim_reference.py \
        --videos ../shared/samples/pose2sim_multiperson/videos \
        --calibration ../shared/samples/pose2sim_multiperson/calibration/Calib.qca.txt \
        --out runs/pose2sim/reference.npz

Steps: MediaPipe (33 landmarks, several people) on every frame of every view, cached in
``<out stem>_detections.npz`` (``_detections_firstN.npz`` with ``--max-frames N``); people
associated across views per frame by triangulation consistency; a per-view principal-point offset fitted from leave-one-view-out
reprojection residuals; visibility-weighted DLT with per-landmark outlier views dropped;
people kept in a stable order by nearest pelvis in the previous frame. Writes the npz
(see ``snappose3d.data.readers.pose2sim.load_reference``) and ``<out stem>_summary.txt``.
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from snappose3d.camera import Camera
from snappose3d.inference.detection.mediapipe_reference import MediaPipeLandmarks
from snappose3d.data.readers.pose2sim import (load_qca_calibration, project_points,
                                      reprojection_errors, shifted, triangulate, triangulate_robust)

MAX_DET = 4  # detections kept per view and frame
# Landmarks used to associate people across views: shoulders, hips, knees (large, rarely hidden).
CORE = np.array([11, 12, 23, 24, 25, 26])
MIN_VIS = 0.5  # visibility below which a landmark is not used for association / offsets
ASSOC_PX = 60.0  # a view belongs to a person when its core landmarks reproject within this (median)
NEW_TRACK_M = 1.0  # a pelvis farther than this from every track in the previous frame starts a new one


def detect_all(videos: Path, names: list[str], cache: Path, max_frames: int | None = None) -> dict[str, np.ndarray]:
    """(V, F, MAX_DET, 33, ...) MediaPipe output for every view and frame (the first
    ``max_frames`` only, if given), NaN padded; cached."""
    if cache.is_file():
        with np.load(cache) as z:
            return {k: z[k] for k in z.files}
    import cv2

    det = MediaPipeLandmarks(max_people=MAX_DET)
    per_view = []
    for name in names:
        cap = cv2.VideoCapture(str(videos / f"{name}.mp4"))
        frames = []
        t0 = time.time()
        while max_frames is None or len(frames) < max_frames:
            ok, bgr = cap.read()
            if not ok:
                break
            people = det(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            frames.append(people)
        cap.release()
        print(f"  {name}: {len(frames)} frames, {time.time() - t0:.0f} s, "
              f"people per frame {np.bincount([len(p) for p in frames]).tolist()}", flush=True)
        per_view.append(frames)
    det.close()
    F = min(len(f) for f in per_view)
    V = len(names)
    out = {"uv": np.full((V, F, MAX_DET, 33, 2), np.nan), "vis": np.full((V, F, MAX_DET, 33), np.nan),
           "world": np.full((V, F, MAX_DET, 33, 3), np.nan)}
    for v, frames in enumerate(per_view):
        for f in range(F):
            for i, p in enumerate(frames[f][:MAX_DET]):
                out["uv"][v, f, i], out["vis"][v, f, i], out["world"][v, f, i] = p.image, p.visibility, p.world
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(cache, **out)
    return out


def core_error(cams: list[Camera], uv: np.ndarray, vis: np.ndarray) -> float:
    """Median reprojection error (px) of the core landmarks of one candidate (V, 33, ...) group."""
    w = np.where(vis[:, CORE] >= MIN_VIS, vis[:, CORE], 0.0)
    x = triangulate(cams, uv[:, CORE], w)
    err = reprojection_errors(cams, x, uv[:, CORE])
    err = err[(w > 0) & np.isfinite(err)]
    return float(np.median(err)) if err.size else np.inf


def associate(cams: list[Camera], uv: np.ndarray, vis: np.ndarray, max_px: float) -> list[list[int]]:
    """Group one frame's detections across views. ``uv`` (V, D, 33, 2), ``vis`` (V, D, 33).

    Returns groups as lists of V detection indices (-1 = not in that view). Greedy: among all
    choices of one detection (or none) per view, take the one with the most views whose core
    landmarks triangulate within ``max_px``, ties by error; remove it; repeat.
    """
    V, D = uv.shape[:2]
    free = [[d for d in range(D) if np.isfinite(uv[v, d, 0, 0])] for v in range(V)]
    groups = []
    while True:
        best, best_key = None, None
        for combo in itertools.product(*[[-1] + f for f in free]):
            views = [v for v in range(V) if combo[v] >= 0]
            if len(views) < 2:
                continue
            e = core_error([cams[v] for v in views], uv[views, [combo[v] for v in views]],
                           vis[views, [combo[v] for v in views]])
            if e > max_px:
                continue
            key = (-len(views), e)
            if best_key is None or key < best_key:
                best, best_key = combo, key
        if best is None:
            return groups
        groups.append(list(best))
        for v in range(V):
            if best[v] >= 0:
                free[v].remove(best[v])


def fit_offsets(cams: list[Camera], uv: np.ndarray, vis: np.ndarray) -> np.ndarray:
    """(V, 2) px principal-point offsets minimising the robust (soft-L1, 10 px scale)
    reprojection error of confident landmarks seen in 3+ views, the 3D points being
    re-triangulated for each trial offset. ``uv`` (V, N, 2), ``vis`` (V, N).

    A joint fit, because fitting each view alone against the others' triangulation
    oscillates: two biased views (here cam01 and cam03 face each other) pull on each other.
    """
    from scipy.optimize import least_squares

    w = np.where(vis >= 0.7, vis, 0.0)
    keep = (w > 0).sum(0) >= 3
    uv, w = uv[:, keep], w[:, keep]

    def residuals(o: np.ndarray) -> np.ndarray:
        cur = [shifted(c, o[2 * i:2 * i + 2]) for i, c in enumerate(cams)]
        x = triangulate(cur, uv, w)
        r = np.stack([project_points(c, x) - uv[v] for v, c in enumerate(cur)])
        return np.where((w > 0)[..., None], r, 0.0).ravel()

    sol = least_squares(residuals, np.zeros(2 * len(cams)), loss="soft_l1", f_scale=10.0, diff_step=1e-3, x_scale=10.0)
    return sol.x.reshape(len(cams), 2)


def view_errors(cams: list[Camera], uv: np.ndarray, vis: np.ndarray) -> np.ndarray:
    """(V,) median px error of each view against the triangulation from all views (confident landmarks)."""
    w = np.where(vis >= MIN_VIS, vis, 0.0)
    x = triangulate(cams, uv, w)
    err = reprojection_errors(cams, x, uv)
    return np.array([np.nanmedian(err[v][(w[v] > 0) & ((w > 0).sum(0) >= 2)]) for v in range(len(cams))])


def loo_errors(cams: list[Camera], uv: np.ndarray, vis: np.ndarray) -> np.ndarray:
    """(V,) median px error of each view against the triangulation from the other views."""
    out = []
    for v in range(len(cams)):
        others = [u for u in range(len(cams)) if u != v]
        w = np.where(vis[others] >= MIN_VIS, vis[others], 0.0)
        x = triangulate([cams[u] for u in others], uv[others], w)
        ok = (vis[v] >= MIN_VIS) & ((w > 0).sum(0) >= 2)
        out.append(np.nanmedian(np.linalg.norm(uv[v, ok] - project_points(cams[v], x[ok]), axis=-1)))
    return np.array(out)


def grouped(det: dict, groups_per_frame: list[list[list[int]]], V: int) -> tuple[np.ndarray, np.ndarray]:
    """Flatten associated groups into (V, N*33, 2) uv and (V, N*33) vis (NaN / 0 where absent)."""
    uvs, viss = [], []
    for f, groups in enumerate(groups_per_frame):
        for g in groups:
            u = np.full((V, 33, 2), np.nan)
            s = np.zeros((V, 33))
            for v, d in enumerate(g):
                if d >= 0:
                    u[v], s[v] = det["uv"][v, f, d], det["vis"][v, f, d]
            uvs.append(u)
            viss.append(s)
    return np.concatenate(uvs, axis=1), np.concatenate(viss, axis=1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--videos", type=Path, required=True)
    ap.add_argument("--calibration", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("runs/pose2sim/reference.npz"))
    ap.add_argument("--max-frames", type=int, default=None, help="only the first N frames (quick checks)")
    args = ap.parse_args(argv)
    t_start = time.time()
    log: list[str] = []

    def say(msg: str) -> None:
        print(msg, flush=True)
        log.append(msg)

    calib = load_qca_calibration(args.calibration)
    names = sorted(n for n in calib if (args.videos / f"{n}.mp4").is_file())
    if len(names) < 2:
        print(f"need at least two of {sorted(calib)} as <name>.mp4 in {args.videos}", file=sys.stderr)
        return 2
    cams = [calib[n] for n in names]
    V = len(cams)
    say(f"views: {names}")
    # A run of the first N frames detects (and caches) only those.
    part = "" if args.max_frames is None else f"_first{args.max_frames}"
    cache = args.out.with_name(f"{args.out.stem}_detections{part}.npz")
    t0 = time.time()
    det = detect_all(args.videos, names, cache, args.max_frames)
    F = det["uv"].shape[1]
    say(f"detections: {F} frames ({'cached' if time.time() - t0 < 5 else f'{time.time() - t0:.0f} s'})")

    # 1) Association with the calibration as given, a generous threshold (an uncorrected
    #    principal point may be tens of px off); 2) offsets from those groups; 3) again.
    offsets = np.zeros((V, 2))
    before = None
    for it, max_px in enumerate((3 * ASSOC_PX, ASSOC_PX, ASSOC_PX)):
        cur = [shifted(c, o) for c, o in zip(cams, offsets)]
        groups = [associate(cur, det["uv"][:, f], det["vis"][:, f], max_px) for f in range(F)]
        uv, vis = grouped(det, groups, V)
        if before is None:
            before = (view_errors(cur, uv, vis), loo_errors(cur, uv, vis))
        if it < 2:
            offsets = offsets + fit_offsets(cur, uv, vis)
    cams_c = [shifted(c, o) for c, o in zip(cams, offsets)]
    after = (view_errors(cams_c, uv, vis), loo_errors(cams_c, uv, vis))
    say("per-view median reprojection error, px (confident landmarks; all-view DLT | leave-one-view-out):")
    for v, n in enumerate(names):
        say(f"  {n}: before {before[0][v]:6.2f} | {before[1][v]:6.2f}   after {after[0][v]:6.2f} | "
            f"{after[1][v]:6.2f}   principal-point offset ({offsets[v, 0]:+.1f}, {offsets[v, 1]:+.1f}) px")

    # Triangulate each group's 33 landmarks; order persons by nearest pelvis to the previous frame.
    P = max(len(g) for g in groups)
    world = np.full((F, P, 33, 3), np.nan)
    mp_2d = np.full((F, P, V, 33, 2), np.nan)
    mp_score = np.full((F, P, V, 33), np.nan)
    mp_world = np.full((F, P, V, 33, 3), np.nan)
    err = np.full((F, P, V, 33), np.nan)
    used = np.zeros((F, P, V, 33), bool)
    last = np.full((P, 3), np.nan)  # each track's last known pelvis
    from scipy.optimize import linear_sum_assignment

    for f in range(F):
        found = []
        for g in groups[f]:
            u = np.full((V, 33, 2), np.nan)
            s = np.zeros((V, 33))
            wl = np.full((V, 33, 3), np.nan)
            for v, d in enumerate(g):
                if d >= 0:
                    u[v], s[v], wl[v] = det["uv"][v, f, d], det["vis"][v, f, d], det["world"][v, f, d]
            x, use = triangulate_robust(cams_c, u, s)
            found.append((x, u, s, wl, use))
        pel = np.array([np.nanmean(x[[23, 24]], 0) for x, *_ in found]).reshape(-1, 3)
        slots = list(range(len(found)))
        if np.isfinite(last).any() and len(found):
            cost = np.linalg.norm(pel[:, None] - last[None], axis=-1)
            cost = np.where(np.isfinite(cost), cost, 1e6)
            rows, cols = linear_sum_assignment(cost)
            slots = [-1] * len(found)
            for r, c in zip(rows, cols):
                if cost[r, c] < NEW_TRACK_M or not np.isfinite(last[c]).all():
                    slots[r] = c
            free = [c for c in range(P) if c not in slots]
            slots = [s if s >= 0 else free.pop(0) for s in slots]  # P >= persons in any frame
        for (x, u, s, wl, use), slot in zip(found, slots):
            world[f, slot], mp_2d[f, slot], mp_score[f, slot], mp_world[f, slot] = x, u, s, wl
            used[f, slot] = use
            err[f, slot] = np.where(np.isfinite(u[..., 0]), reprojection_errors(cams_c, x, u), np.nan)
            last[slot] = np.nanmean(x[[23, 24]], 0)
    camera_3d = np.stack([c.world_to_camera(world) for c in cams_c], axis=2)  # (F, P, V, 33, 3)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    cam_fields = {f"camera_{k}": np.stack([np.asarray(getattr(c, k), float) for c in cams_c])
                  for k in ("R", "T", "f", "c", "k", "p")}
    np.savez_compressed(args.out, frames=np.arange(F), world_3d=world, camera_3d=camera_3d, mp_2d=mp_2d,
                        mp_score=mp_score, mp_world=mp_world, reproj_err=err, used=used,
                        camera_names=np.array(names), camera_width=np.array([c.width for c in cams_c]),
                        camera_height=np.array([c.height for c in cams_c]),
                        principal_point_offset=offsets, **cam_fields)

    # Summary.
    present = np.isfinite(world[..., 0, 0]) | np.isfinite(world).any(-1).any(-1)
    say(f"persons: {P}; frames with each person triangulated: {present.sum(0).tolist()} of {F}")
    views_per = [[int(np.isfinite(mp_2d[f, p, :, 0, 0]).sum()) for f in range(F)] for p in range(P)]
    say(f"views per person (histogram 0..{V}): {[np.bincount(v, minlength=V + 1).tolist() for v in views_per]}")
    conf = (mp_score >= MIN_VIS) & used
    say(f"reprojection error of landmarks used (vis >= {MIN_VIS}): median {np.nanmedian(err[conf]):.2f} px, "
        f"90th pct {np.nanpercentile(err[conf], 90):.2f} px; per view median "
        f"{[round(float(np.nanmedian(err[:, :, v][conf[:, :, v]])), 2) for v in range(V)]}")
    say(f"landmark views dropped as outliers: {int(((mp_score >= 0.3) & ~used & np.isfinite(err)).sum())}"
        f" of {int((mp_score >= 0.3).sum())}")
    if P and F > 1:
        step = np.linalg.norm(np.diff(np.nanmean(world[:, :, [23, 24]], 2), axis=0), axis=-1)
        say(f"pelvis step between frames: median {np.nanmedian(step) * 100:.1f} cm, max {np.nanmax(step) * 100:.1f} cm"
            " (a large max would be an identity switch)")
        for p in range(P):
            pel = np.nanmean(world[:, p, [23, 24]], 1)
            say(f"  person {p}: mean pelvis {np.round(np.nanmean(pel, 0), 2).tolist()} m, "
                f"height (nose - mean ankle z) {np.nanmedian(world[:, p, 0, 2] - world[:, p, [27, 28], 2].mean(-1)):.2f} m")
    say(f"total time {time.time() - t_start:.0f} s")
    args.out.with_name(args.out.stem + "_summary.txt").write_text(
        "python " + " ".join(sys.argv) + "\n" + "\n".join(log) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
