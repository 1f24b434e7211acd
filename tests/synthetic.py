"""Small training sets made from the bundled demo poses, so that model tests need no external data."""
from pathlib import Path

import numpy as np

from snappose3d.camera import normalize_screen, project

ASSET = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "demo_h36m.npz"


def synthetic_arrays(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """n views of the 4 demo poses, turned about the vertical axis, placed 5 m in front of a
    1000 x 1000 pinhole camera (f = 1150 px): the layout of ``prepare_arrays``."""
    rng = np.random.default_rng(seed)
    base = np.load(ASSET)["pose_3d"].astype(np.float64)
    pick = rng.integers(len(base), size=n)
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 2], rot[:, 1, 1], rot[:, 2, 0], rot[:, 2, 2] = c, s, 1, -s, c  # about camera y
    y = np.einsum("nij,nkj->nki", rot, base[pick])
    cam = y + np.array([0, 0, 5.0]) + rng.normal(scale=[0.5, 0.2, 0.5], size=(n, 1, 3))
    k2d = project(cam, f=[1150, 1150], c=[500, 500])
    x = normalize_screen(k2d, 1000, 1000).astype(np.float32)
    return {"x": x, "y": (y - y[:, :1]).astype(np.float32), "frame": np.arange(n),
            "subject": np.full(n, "S1"), "seq": np.full(n, "Synthetic 1")}
