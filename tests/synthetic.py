"""Small training sets made from the bundled demo poses, so that model tests need no external data."""
from pathlib import Path

import numpy as np

from snappose3d.camera import normalize_screen, project
from snappose3d.data.rows import Rows

ASSET = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "demo_h36m.npz"
IMAGE_SIZE = (1000.0, 1000.0)
FOCAL, CENTRE = (1150.0, 1150.0), (500.0, 500.0)


def synthetic_rows(n: int, seed: int = 0) -> Rows:
    """n views of the 4 demo poses, turned about the vertical axis, placed 5 m in front of a
    1000 x 1000 pinhole camera (f = 1150 px), as training rows (subject S1, one sequence)."""
    rng = np.random.default_rng(seed)
    base = np.load(ASSET)["pose_3d"].astype(np.float64)
    pick = rng.integers(len(base), size=n)
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 2], rot[:, 1, 1], rot[:, 2, 0], rot[:, 2, 2] = c, s, 1, -s, c  # about camera y
    y = np.einsum("nij,nkj->nki", rot, base[pick])
    cam = y + np.array([0, 0, 5.0]) + rng.normal(scale=[0.5, 0.2, 0.5], size=(n, 1, 3))
    k2d = project(cam, f=FOCAL, c=CENTRE)
    return Rows(k2d.astype(np.float32), (y - y[:, :1]).astype(np.float32), np.tile(IMAGE_SIZE, (n, 1)).astype(np.float32),
                np.full(n, "synthetic"), np.arange(n), f=np.tile(FOCAL, (n, 1)), c=np.tile(CENTRE, (n, 1)),
                extra={"subject": np.full(n, "S1"), "seq": np.full(n, "Synthetic 1")})


def synthetic_inputs(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The screen-normalised ``pose_2d`` (n, 17, 2) and ``pose_3d`` (n, 17, 3) of :func:`synthetic_rows`."""
    rows = synthetic_rows(n, seed)
    return normalize_screen(rows.keypoints_2d.astype(np.float64), *IMAGE_SIZE).astype(np.float32), rows.pose_3d
