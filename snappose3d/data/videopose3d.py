"""VideoPose3D's npz layout, which most users of lifting code already hold.

``data_3d_h36m.npz``: ``positions_3d`` = {subject: {action: (F, 32, 3) world metres}}.
``data_2d_h36m_<detector>.npz``: ``positions_2d`` = {subject: {action: [4 x (F, 17, 2) px]}}
in the camera order of :data:`CAMERA_IDS`, and ``metadata``. World to camera uses the
real extrinsics of ``cameras.pkl``; the 32 joints are cut to the 17 of the skeleton.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..camera import Camera
from .h36m import CAMERA_IDS, canonical_action

H36M17_FROM_32 = (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)


def _load_dict(path: Path, key: str) -> dict:
    if not path.is_file():
        raise FileNotFoundError(f"VideoPose3D file not found: {path}")
    try:
        with np.load(path, allow_pickle=True) as z:
            return z[key].item()
    except (KeyError, ValueError, OSError) as exc:
        raise ValueError(f"{path}: no {key!r} dictionary in it ({exc})") from exc


def load_videopose3d(path_3d: str | Path, path_2d: str | Path,
                     cameras: dict[tuple[str, str], Camera]) -> dict[str, np.ndarray]:
    """Rows of every (subject, action, camera) present in both files, as flat arrays
    shaped like :meth:`H36MMocap.views`: ``k2d`` (N, 17, 2) px, ``p3d`` (N, 17, 3) camera
    metres root-relative, ``wh``, ``subject``, ``action`` (canonical), ``seq`` (the file's
    action name), ``camera``, ``frame``."""
    pos3d = _load_dict(Path(path_3d), "positions_3d")
    pos2d = _load_dict(Path(path_2d), "positions_2d")
    parts: dict[str, list] = {k: [] for k in ("k2d", "p3d", "wh", "subject", "action", "seq", "camera", "frame")}
    for subject, actions in pos3d.items():
        for action, world in actions.items():
            if subject not in pos2d or action not in pos2d[subject]:
                continue
            world = np.asarray(world, dtype=np.float64)
            if world.shape[1] == 32:
                world = world[:, list(H36M17_FROM_32)]
            if world.shape[1:] != (17, 3):
                raise ValueError(f"{path_3d}: {subject}/{action} has shape {world.shape}, expected (F, 32 or 17, 3)")
            for cid, k2d in zip(CAMERA_IDS, pos2d[subject][action]):
                cam = cameras[(subject, cid)]
                k2d = np.asarray(k2d, dtype=np.float64)[..., :2]
                n = min(len(k2d), len(world))  # VideoPose3D trims 2D to the 3D length the same way
                xc = cam.world_to_camera(world[:n])
                parts["k2d"].append(k2d[:n].astype(np.float32))
                parts["p3d"].append((xc - xc[:, :1]).astype(np.float32))
                parts["wh"].append(np.tile(np.array([cam.width, cam.height], np.float32), (n, 1)))
                for k, v in (("subject", subject), ("action", canonical_action(action)), ("seq", action), ("camera", cid)):
                    parts[k].append(np.full(n, v))
                parts["frame"].append(np.arange(n))
    if not parts["k2d"]:
        raise ValueError(f"{path_3d} and {path_2d} share no (subject, action)")
    return {k: np.concatenate(v) for k, v in parts.items()}
