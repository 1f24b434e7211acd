"""Pose2Sim's multi-person sample: Qualisys calibration, OpenCV-model projection,
multi-view triangulation, a MediaPipe wrapper that keeps all 33 landmarks, and the
reference npz written by ``scripts/pose2sim_reference.py``.

Conventions: Qualisys' ``transform`` holds the camera centre (x, y, z, mm) and a matrix
M whose ROWS are the camera's own axes in world coordinates, for a camera that looks
down its -z axis with y up (OpenGL-like). The OpenCV camera (x right, y down, z forward)
is that one turned by pi about x, so the world-to-camera rotation is
``diag(1, -1, -1) @ M``; as a :class:`~snappose3d.camera.Camera` (columns are the camera
axes) ``R = M.T @ diag(1, -1, -1)``. Checked: with this reading every camera looks at
the lab's centre with image-down pointing world-down, and triangulated MediaPipe
landmarks reproject within ~10 px (median); reading M's columns as the axes, or not
flipping, makes the cameras look away from the room.

Intrinsics are in 1/64 pixel; distortion is the Brown-Conrady model as OpenCV writes it
(k1, k2, p1, p2, k3 on normalised coordinates), which is how Pose2Sim itself converts
these files (not verified against the data: the radial terms of both models are the same,
and with these small p (< 1e-3) Human3.6M's tangential model, ``snappose3d.camera.project``,
which lacks OpenCV's factors of 2, differs by under ~1 px at the image corners). We
project and undistort with cv2 here.
"""
from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ...camera import Camera
from ..rows import Rows

QUALISYS_SUBPIXEL = 64.0  # Qualisys stores centre and focal length in 1/64 pixel
# Turns Qualisys' camera frame (y up, looking down -z) into OpenCV's (y down, looking down +z).
_FLIP_YZ = np.diag([1.0, -1.0, -1.0])


# ----------------------------------------------------------------------------- calibration
def load_qca_calibration(path: str | Path) -> dict[str, Camera]:
    """Read a Qualisys ``.qca.txt`` (XML) calibration: {serial: Camera}, metres and pixels.

    Pixels are those of the ``fov_video`` window (the principal point is shifted by its
    left/top corner). ``k`` = (k1, k2, k3), ``p`` = (p1, p2) in OpenCV's model: project with
    :func:`project_points`, not ``Camera.project``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Qualisys calibration not found: {path}")
    return parse_qca(path.read_text())


def parse_qca(text: str) -> dict[str, Camera]:
    """:func:`load_qca_calibration` on the XML text itself."""
    root = ET.fromstring(text)
    cams: dict[str, Camera] = {}
    for tag in root.iter("camera"):
        name = tag.get("serial", str(len(cams)))
        try:
            tr, intr, fov = tag.find("transform").attrib, tag.find("intrinsic").attrib, tag.find("fov_video").attrib
        except AttributeError as exc:
            raise ValueError(f"camera {name}: needs transform, intrinsic and fov_video") from exc
        m = np.array([[float(tr[f"r{i}{j}"]) for j in (1, 2, 3)] for i in (1, 2, 3)])
        t = np.array([float(tr[a]) for a in "xyz"]) / 1000.0  # mm -> m
        left, top = float(fov["left"]), float(fov["top"])
        f = np.array([float(intr["focalLengthU"]), float(intr["focalLengthV"])]) / QUALISYS_SUBPIXEL
        c = np.array([float(intr["centerPointU"]), float(intr["centerPointV"])]) / QUALISYS_SUBPIXEL - (left, top)
        k = np.array([float(intr.get(f"radialDistortion{i}", 0.0)) for i in (1, 2, 3)])
        p = np.array([float(intr.get(f"tangentalDistortion{i}", 0.0)) for i in (1, 2)])
        cams[name] = Camera(R=m.T @ _FLIP_YZ, T=t, f=f, c=c, k=k, p=p,
                            width=int(float(fov["right"]) - left + 1), height=int(float(fov["bottom"]) - top + 1),
                            name=name)
    if not cams:
        raise ValueError("no <camera> in this calibration")
    return cams


def shifted(cam: Camera, offset: np.ndarray) -> Camera:
    """The camera with its principal point moved by ``offset`` (2,) px."""
    return Camera(cam.R, cam.T, cam.f, cam.c + np.asarray(offset, float), cam.k, cam.p, cam.width, cam.height, cam.name)


# ----------------------------------------------------------------------------- projection
def _cv_dist(cam: Camera) -> np.ndarray:
    return np.array([cam.k[0], cam.k[1], cam.p[0], cam.p[1], cam.k[2]], dtype=np.float64)


def project_points(cam: Camera, x_world: np.ndarray) -> np.ndarray:
    """(..., 3) world metres -> (..., 2) pixels with OpenCV's distortion model. NaN stays NaN."""
    import cv2

    x = np.asarray(x_world, dtype=np.float64)
    flat = x.reshape(-1, 3)
    out = np.full((len(flat), 2), np.nan)
    ok = np.isfinite(flat).all(1)
    if ok.any():
        rvec = cv2.Rodrigues(np.ascontiguousarray(cam.R.T))[0]
        tvec = -cam.R.T @ cam.T
        uv, _ = cv2.projectPoints(flat[ok].reshape(-1, 1, 3), rvec, tvec, cam.intrinsics, _cv_dist(cam))
        out[ok] = uv.reshape(-1, 2)
    return out.reshape(x.shape[:-1] + (2,))


def undistort_points(cam: Camera, uv: np.ndarray) -> np.ndarray:
    """(..., 2) pixels -> (..., 2) normalised, undistorted image coordinates (x/z, y/z)."""
    import cv2

    a = np.asarray(uv, dtype=np.float64)
    flat = a.reshape(-1, 2)
    out = np.full_like(flat, np.nan)
    ok = np.isfinite(flat).all(1)
    if ok.any():
        # Iterate more than cv2's default 5 so that the round trip is exact to ~1e-9.
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        out[ok] = cv2.undistortPoints(flat[ok].reshape(-1, 1, 2), cam.intrinsics, _cv_dist(cam),
                                      R=None, P=None, criteria=crit).reshape(-1, 2)
    return out.reshape(a.shape)


# ----------------------------------------------------------------------------- triangulation
def triangulate(cams: list[Camera], uv: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted linear (DLT) triangulation.

    ``uv`` (V, N, 2) pixels of N points in V views (NaN = not seen), ``weights`` (V, N)
    (e.g. visibility; 0 = ignore). Returns (N, 3) world metres, NaN where fewer than two
    views have weight > 0. Works on undistorted normalised coordinates, so each equation
    is in the same units whatever the camera.
    """
    uv = np.asarray(uv, dtype=np.float64)
    V, N = uv.shape[:2]
    w = np.ones((V, N)) if weights is None else np.asarray(weights, dtype=np.float64).copy()
    w = np.where(np.isfinite(uv).all(-1), np.nan_to_num(w), 0.0)
    rows = np.zeros((N, 2 * V, 4))
    for v, cam in enumerate(cams):
        xy = np.nan_to_num(undistort_points(cam, uv[v]))
        P = np.hstack([cam.R.T, (-cam.R.T @ cam.T)[:, None]])  # (3, 4) world -> camera
        rows[:, 2 * v] = w[v, :, None] * (xy[:, 0:1] * P[2] - P[0])
        rows[:, 2 * v + 1] = w[v, :, None] * (xy[:, 1:2] * P[2] - P[1])
    out = np.full((N, 3), np.nan)
    ok = (w > 0).sum(0) >= 2
    if ok.any():
        _, _, vt = np.linalg.svd(rows[ok])
        h = vt[:, -1]
        out[ok] = h[:, :3] / h[:, 3:4]
    return out


def reprojection_errors(cams: list[Camera], x_world: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, 3) world points and (V, N, 2) observations -> (V, N) pixel distances (NaN = unknown)."""
    return np.stack([np.linalg.norm(project_points(c, x_world) - uv[v], axis=-1) for v, c in enumerate(cams)])


def triangulate_robust(cams: list[Camera], uv: np.ndarray, weights: np.ndarray,
                       min_weight: float = 0.3, outlier_px: float = 25.0,
                       outlier_ratio: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`triangulate`, then, per point and one view at a time while three or more views
    remain, drop a view while the worst reprojection error is over ``outlier_px`` and
    leaving one view out divides it by ``outlier_ratio`` or more. The view dropped is the
    one whose removal leaves the smallest worst error: a bad view pulls the DLT point
    towards itself, so the largest residual is not always in the bad view (and a point
    that is merely noisy in every view keeps them all).

    Returns (N, 3) world metres and (V, N) bool: the views each point was made from.
    Views with weight below ``min_weight`` are not used (MediaPipe's guesses of hidden
    landmarks are often far off).
    """
    V = len(cams)
    w = np.where(np.asarray(weights) >= min_weight, weights, 0.0)
    w = np.where(np.isfinite(uv).all(-1), w, 0.0)
    x = triangulate(cams, uv, w)

    def worst_error(xp: np.ndarray, wp: np.ndarray, idx: np.ndarray) -> np.ndarray:
        err = np.where(wp > 0, reprojection_errors(cams, xp, uv[:, idx]), np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: points seen nowhere
            return np.nan_to_num(np.nanmax(err, 0), nan=0.0)

    for _ in range(V - 2):
        idx = np.nonzero((w > 0).sum(0) >= 3)[0]
        worst = worst_error(x[idx], w[:, idx], idx)
        idx, worst = idx[worst > outlier_px], worst[worst > outlier_px]
        if not len(idx):
            break
        # Try leaving out each view in turn; keep the leave-out with the smallest worst error.
        best = np.full(len(idx), np.inf)
        best_view = np.full(len(idx), -1)
        best_x = x[idx].copy()
        for v in range(V):
            wv = w[:, idx].copy()
            wv[v] = 0.0
            xv = triangulate(cams, uv[:, idx], wv)
            e = worst_error(xv, wv, idx)
            better = (w[v, idx] > 0) & (e < best)
            best[better], best_view[better], best_x[better] = e[better], v, xv[better]
        accept = best * outlier_ratio <= worst
        if not accept.any():
            break
        w[best_view[accept], idx[accept]] = 0.0
        x[idx[accept]] = best_x[accept]
    return x, (w > 0) & np.isfinite(x).all(-1)[None]


# ----------------------------------------------------------------------------- reference
REFERENCE_KEYS = ("frames", "world_3d", "camera_3d", "mp_2d", "mp_score", "mp_world", "reproj_err")


def load_reference(path: str | Path) -> dict:
    """Read the npz of ``scripts/pose2sim_reference.py``.

    Returns ``frames`` (F,), ``world_3d`` (F, P, 33, 3) m, ``camera_3d`` (F, P, V, 33, 3) m,
    ``mp_2d`` (F, P, V, 33, 2) px, ``mp_score`` (F, P, V, 33), ``mp_world`` (F, P, V, 33, 3) m,
    ``reproj_err`` (F, P, V, 33) px (NaN = missing), ``used`` (F, P, V, 33) bool where present,
    and ``cameras``: {name: Camera} after the principal-point correction.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Pose2Sim reference not found: {path} (run scripts/pose2sim_reference.py)")
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    missing = [k for k in REFERENCE_KEYS if k not in data]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}")
    names = [str(n) for n in data.pop("camera_names")]
    fields = {k: data.pop(f"camera_{k}") for k in ("R", "T", "f", "c", "k", "p", "width", "height")}
    data["cameras"] = {n: Camera(fields["R"][i], fields["T"][i], fields["f"][i], fields["c"][i], fields["k"][i],
                                 fields["p"][i], int(fields["width"][i]), int(fields["height"][i]), n)
                       for i, n in enumerate(names)}
    return data


# The 14 joints both skeletons define alike (H36M order): the twelve limb joints, the
# pelvis (mid-hips in both) and neck_nose (MediaPipe's nose). Spine, thorax and head are not.
SHARED_JOINTS: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 9, 11, 12, 13, 14, 15, 16)
# The limb joints without the hips: the triangulated hips (and the pelvis between them) are
# MediaPipe's own landmarks, which sit elsewhere on the body than the mocap's hip joints a
# lifter learns, so a score over them favours MediaPipe's 3D. Knees, ankles, shoulders,
# elbows and wrists mark the same places in both skeletons.
LIMB_JOINTS: tuple[int, ...] = (2, 3, 5, 6, 11, 12, 13, 14, 15, 16)
MIN_SCORE = 0.5  # MediaPipe landmarks scoring below this are hidden from the lifter
MAX_HIDDEN = 6


def reference_rows(path: str | Path) -> Rows:
    """Rows for ``snappose3d evaluate --dataset pose2sim``: one per person and view whose
    MediaPipe 2D hides at most MAX_HIDDEN of the 17 joints: MediaPipe's 2D with its
    ``visible``; ``pose_3d`` the triangulated landmarks in that view's camera frame,
    root-relative, NaN outside SHARED_JOINTS; the view's ``f``, ``c``; ``group`` the view's
    name; ``frame`` the frame. In ``extra``: ``baseline_3d`` (N, 17, 3) m, MediaPipe's world
    landmarks of that view (its own metric 3D, hip-centred), NaN likewise; ``seq`` the view;
    ``person``; ``root_camera`` (N, 3) m, the triangulated pelvis in that view's camera frame."""
    from ...skeleton import convert, convert_scores

    ref = load_reference(path)
    cams = ref["cameras"]
    names = list(cams)
    f, p, v = ref["mp_2d"].shape[:3]
    k2d = convert(ref["mp_2d"], "mediapipe")  # (F, P, V, 17, 2)
    score = convert_scores(np.nan_to_num(ref["mp_score"], nan=0.0), "mediapipe")
    p3d = convert(ref["camera_3d"], "mediapipe")
    world = convert(ref["mp_world"], "mediapipe")
    wh = np.array([[cams[n].width, cams[n].height] for n in names], float)
    inside = (k2d >= 0).all(-1) & (k2d[..., 0] < wh[None, None, :, None, 0]) & (k2d[..., 1] < wh[None, None, :, None, 1])
    visible = (score >= MIN_SCORE) & inside & np.isfinite(k2d).all(-1)
    found = np.isfinite(p3d[..., 0, :]).all(-1) & np.isfinite(k2d[..., 0, :]).all(-1)  # person seen in the view
    keep = found & ((~visible).sum(-1) <= MAX_HIDDEN)
    shared = np.zeros(17, bool)
    shared[list(SHARED_JOINTS)] = True
    rel = p3d - p3d[..., :1, :]
    base = world - world[..., :1, :]
    rel[..., ~shared, :] = np.nan
    base[..., ~shared, :] = np.nan
    view = np.broadcast_to(np.arange(v), (f, p, v))[keep]
    return Rows(np.where(visible[..., None], k2d, 0.0)[keep].astype(np.float32), rel[keep].astype(np.float32),
                wh[view].astype(np.float32), np.asarray(names)[view],
                np.broadcast_to(np.arange(f)[:, None, None], (f, p, v))[keep],
                f=np.stack([cams[names[i]].f for i in view]), c=np.stack([cams[names[i]].c for i in view]),
                visible=visible[keep],
                extra={"baseline_3d": base[keep], "seq": np.asarray(names)[view],
                       "person": np.broadcast_to(np.arange(p)[None, :, None], (f, p, v))[keep],
                       "root_camera": p3d[..., 0, :][keep]})


def scored_on(rows: Rows, joints: tuple[int, ...] = LIMB_JOINTS) -> Rows:
    """``reference_rows`` scored on ``joints`` alone: ``pose_3d`` and ``extra["baseline_3d"]``
    NaN elsewhere (a new Rows; the metrics leave NaN joints out, the Procrustes fit too)."""
    drop = np.ones(rows.pose_3d.shape[1], bool)
    drop[list(joints)] = False
    p3d, base = rows.pose_3d.copy(), rows.extra["baseline_3d"].copy()
    p3d[:, drop] = np.nan
    base[:, drop] = np.nan
    return rows.replace(pose_3d=p3d, extra={**rows.extra, "baseline_3d": base})
