"""Build small image datasets in the H36M-Toolbox layout from the real frames in shared/data."""
from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import numpy as np


def write_toolbox(frames_dir: Path, npz_name: str, out: Path, splits=("train", "validation", "test"),
                  copies: int = 1) -> Path:
    """Copy the real frames of ``frames_dir`` into ``out/images`` and write one pickle per
    split holding every frame ``copies`` times: 2D from ``part`` (px), 3D from ``S`` (m -> mm)."""
    with np.load(frames_dir / npz_name) as z:
        part, S, names = z["part"], z["S"], [str(n) for n in z["imgname"]]
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "annot").mkdir(exist_ok=True)
    records = []
    for i, name in enumerate(names):
        base = Path(name).name
        shutil.copy(frames_dir / base, out / "images" / base)
        records.append({"image": base, "joints_2d": part[i, :, :2].astype(np.float64),
                        "joints_3d_camera": S[i, :, :3].astype(np.float64) * 1000, "subject": i, "action": 2})
    for split in splits:
        with (out / "annot" / f"h36m_{split}.pkl").open("wb") as fh:
            pickle.dump(records * copies, fh)
    return out
