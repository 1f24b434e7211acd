"""Human3.6M in VideoPose3D's npz layout, which most users of lifting code already hold.

* ``data_3d_h36m.npz``: ``positions_3d``, a pickled dict {subject 'S1': {action 'Directions 1':
  (F, 32, 3) float32 world metres, z up}} (17-joint arrays, already cut, are taken too).
* ``data_2d_h36m_<name>.npz``: ``positions_2d`` {subject: {action: [4 arrays (F2, K, 2 or 3)
  px]}}, cameras in the order of :data:`CAMERA_IDS`, an optional third channel a confidence;
  ``metadata`` {'layout_name', 'num_joints', 'keypoints_symmetry'}. ``layout_name`` is 'h36m'
  (K = 17) or another layout of :data:`snappose3d.skeleton.LAYOUTS` that gives every joint
  (e.g. 'coco', detectron's keypoints), converted into the Human3.6M order.

World to camera uses the real extrinsics of ``cameras.pkl``; the 32 joints are cut to the 17
of the skeleton (:data:`H36M17_FROM_32`). As VideoPose3D's own code does, a 2D longer than the
3D is cut to the 3D length, and a 2D shorter than it is an error.
"""
from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import numpy as np

from ...camera import Camera, load_h36m_cameras
from ...skeleton import LAYOUTS, convert, convert_scores
from .h36m import CAMERA_IDS, canonical_action
from ..rows import Rows

H36M17_FROM_32 = (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)
# 2D layouts a lifter can take: those of skeleton.LAYOUTS that leave no joint missing.
SUPPORTED_LAYOUTS = tuple(name for name, spec in LAYOUTS.items() if not spec.missing)


def _load_dicts(path: Path, keys: tuple[str, ...]) -> list[dict]:
    """The pickled dicts stored under ``keys`` in the npz at ``path``."""
    if not path.is_file():
        raise FileNotFoundError(f"VideoPose3D file not found: {path}")
    try:
        z = np.load(path, allow_pickle=True)
    except (OSError, EOFError, ValueError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a readable npz file ({exc})") from exc
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: not an npz archive of named arrays")
    with z:
        files = list(z.files)
        try:
            out = {k: z[k] for k in keys if k in files}
        except (OSError, EOFError, ValueError, pickle.UnpicklingError, AttributeError, ImportError) as exc:
            raise ValueError(f"{path}: its arrays cannot be read ({exc})") from exc
    missing = [k for k in keys if k not in out]
    if missing:
        raise ValueError(f"{path}: no {missing[0]!r} in it (keys: {', '.join(files) or 'none'})")
    out = [v.item() if v.dtype == object and v.ndim == 0 else v for v in (out[k] for k in keys)]
    for k, v in zip(keys, out):
        if not isinstance(v, dict):
            raise ValueError(f"{path}: {k!r} is not a dictionary (got {type(v).__name__})")
    return out


def _layout(meta: dict, path: Path) -> str:
    name = meta.get("layout_name")
    if name is None:
        raise ValueError(f"{path}: metadata has no 'layout_name'")
    if name not in SUPPORTED_LAYOUTS:
        raise ValueError(f"{path}: unknown layout_name {name!r} in metadata; supported: {', '.join(SUPPORTED_LAYOUTS)}")
    if "num_joints" in meta and int(meta["num_joints"]) != LAYOUTS[name].num_joints:
        raise ValueError(f"{path}: metadata num_joints {meta['num_joints']} does not fit layout {name!r} "
                         f"({LAYOUTS[name].num_joints} joints)")
    return name


def _world17(world: object, path: Path, where: str) -> np.ndarray:
    w = np.asarray(world, dtype=np.float64)
    if w.ndim != 3 or w.shape[1] not in (32, 17) or w.shape[2] != 3 or not len(w):
        raise ValueError(f"{path}: {where} has shape {w.shape}, expected (F, 32, 3) world metres")
    return w[:, list(H36M17_FROM_32)] if w.shape[1] == 32 else w


def _keypoints(k: object, layout: str, frames: int, path: Path, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    """One camera's 2D cut to ``frames``: (frames, 17, 2) px and (frames, 17) scores or None."""
    a = np.asarray(k, dtype=np.float64)
    joints = LAYOUTS[layout].num_joints
    if a.ndim != 3 or a.shape[1] != joints or a.shape[2] not in (2, 3):
        raise ValueError(f"{path}: {where} has shape {a.shape}, expected (F, {joints}, 2) or (F, {joints}, 3) "
                         f"for layout {layout!r}")
    if len(a) < frames:
        raise ValueError(f"{path}: {where} has {len(a)} frames of 2D, fewer than the {frames} of the 3D")
    a = a[:frames]
    score = convert_scores(a[..., 2], layout) if a.shape[2] == 3 else None
    return convert(a[..., :2], layout), score


def camera_file(path_3d: str | Path, cameras: str | Path | None = None) -> Path:
    """The ``cameras.pkl`` that goes with a 3D file: ``cameras`` if given, else the one beside it."""
    return Path(cameras) if cameras is not None else Path(path_3d).parent / "cameras.pkl"


def load_videopose3d(path_3d: str | Path, path_2d: str | Path,
                     cameras: str | Path | dict[tuple[str, str], Camera] | None = None,
                     subjects: list[str] | tuple[str, ...] | None = None) -> Rows:
    """Every frame of every (subject, action, camera) of ``subjects`` (None: all of the 3D file)
    as :class:`Rows` like :meth:`H36MMocap.views` gives, in the files' subject and action order
    and then :data:`CAMERA_IDS` order: the file's 2D in the Human3.6M joint order, the 3D in
    the camera frame (m, root-relative), the camera's intrinsics and distortion, ``group``
    the action (a key of ``h36m.ACTIONS``), ``frame`` 0-based in the file's sequence; in
    ``extra`` ``root_camera`` (N, 3) m, ``subject``, ``seq`` (the file's action name, e.g.
    'Directions 1'), ``camera`` (id) and, where the 2D has a third channel, ``score`` (N, 17).
    ``cameras`` is the path of ``cameras.pkl`` (None: :func:`camera_file`) or its dict from
    :func:`snappose3d.camera.load_h36m_cameras`. Every action of the 3D file must be in the
    2D file; 2D actions without 3D are left out.
    """
    path_3d, path_2d = Path(path_3d), Path(path_2d)
    if not isinstance(cameras, dict):
        cameras = camera_file(path_3d, cameras)
    cams = load_h36m_cameras(cameras) if isinstance(cameras, (str, Path)) else cameras
    cam_source = str(cameras) if isinstance(cameras, (str, Path)) else "the cameras given"
    (pos3d,) = _load_dicts(path_3d, ("positions_3d",))
    pos2d, meta = _load_dicts(path_2d, ("positions_2d", "metadata"))
    layout = _layout(meta, path_2d)
    wanted = list(pos3d) if subjects is None else list(subjects)
    for path, d in ((path_3d, pos3d), (path_2d, pos2d)):
        absent = [s for s in wanted if s not in d]
        if absent:
            raise ValueError(f"{path}: subjects {', '.join(absent)} absent (it holds {', '.join(map(str, d)) or 'none'})")
    parts: list[Rows] = []
    for subject in wanted:
        for action, world in pos3d[subject].items():
            where = f"{subject}/{action}"
            if action not in pos2d[subject]:
                raise ValueError(f"{path_2d}: {where} is in {path_3d.name} but has no 2D")
            views = pos2d[subject][action]
            if not isinstance(views, (list, tuple)) or len(views) != len(CAMERA_IDS):
                got = len(views) if isinstance(views, (list, tuple)) else type(views).__name__
                raise ValueError(f"{path_2d}: {where} must be a list of {len(CAMERA_IDS)} camera arrays, got {got}")
            try:
                name = canonical_action(action)
            except ValueError as exc:
                raise ValueError(f"{path_3d}: {where}: {exc}") from exc
            w = _world17(world, path_3d, where)
            n = len(w)
            for cid, k in zip(CAMERA_IDS, views):
                if (subject, cid) not in cams:
                    raise ValueError(f"camera {cid} of {subject} is not in {cam_source} (needed by {where})")
                cam = cams[(subject, cid)]
                k2d, score = _keypoints(k, layout, n, path_2d, f"{where} camera {cid}")
                if parts and ("score" in parts[0].extra) != (score is not None):
                    raise ValueError(f"{path_2d}: {where} camera {cid} has {np.shape(k)[-1]} channels where earlier "
                                     "arrays have " + ("3" if "score" in parts[0].extra else "2") + ": mixed scores")
                xc = cam.world_to_camera(w)
                extra = {"root_camera": xc[:, 0].astype(np.float32), "subject": np.full(n, subject),
                         "seq": np.full(n, action), "camera": np.full(n, cid)}
                if score is not None:
                    extra["score"] = score.astype(np.float32)
                # The 2D is in the real image, so the camera's distortion holds for it (the
                # reprojection aggregation projects through it).
                parts.append(Rows.from_camera(cam, k2d.astype(np.float32), (xc - xc[:, :1]).astype(np.float32),
                                              np.full(n, name), np.arange(n), extra))
    if not parts:
        raise ValueError(f"{path_3d}: no sequences for subjects {', '.join(wanted) or 'none'}")
    return Rows.concatenate(parts).check(f"{path_2d}")
