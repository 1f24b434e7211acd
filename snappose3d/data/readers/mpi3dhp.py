"""MPI-INF-3DHP: the official test annotations and the common npz layout.

Official test set: ``TS1..TS6/annot_data.mat`` (MATLAB v7.3, i.e. HDF5), datasets
``annot2`` (F, 1, 17, 2) px, ``annot3`` and ``univ_annot3`` (F, 1, 17, 3) mm in the camera
frame, ``valid_frame`` (F, 1), ``activity_annotation`` (F, 1). The protocol scores the
valid frames with ``univ_annot3`` (the skeleton rescaled to a universal size).
Npz layout (``data_test_3dhp.npz`` / ``data_train_3dhp.npz`` as P-STMO writes them):
test ``data[TSx] = {data_2d, data_3d, valid}``; train
``data[(subject, sequence)][0][camera] = {data_2d, data_3d}``.
Joints come in the 3DHP order and are converted to the Human3.6M order here.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...skeleton import convert
from ..rows import Rows

TEST_SEQUENCES = ("TS1", "TS2", "TS3", "TS4", "TS5", "TS6")
# Image sizes (width, height) of the capture cameras: the studio test sequences TS1-4 and
# all training sequences are 2048 x 2048, the outdoor TS5 and TS6 1920 x 1080.
IMAGE_SIZE = {"TS5": (1920, 1080), "TS6": (1920, 1080)}
DEFAULT_IMAGE_SIZE = (2048, 2048)


def image_size(sequence: str) -> tuple[int, int]:
    return IMAGE_SIZE.get(sequence, DEFAULT_IMAGE_SIZE)


def _rows(seq: str, k2d: np.ndarray, p3d_mm: np.ndarray, valid: np.ndarray, activity: np.ndarray | None) -> Rows:
    k2d = convert(np.asarray(k2d, dtype=np.float64), "3dhp")
    pose_3d = convert(np.asarray(p3d_mm, dtype=np.float64), "3dhp") / 1000.0
    n = len(k2d)
    return Rows(k2d.astype(np.float32), (pose_3d - pose_3d[:, :1]).astype(np.float32),
                np.tile(np.array(image_size(seq), np.float32), (n, 1)), np.full(n, seq), np.arange(n),
                extra={"valid": np.asarray(valid, dtype=bool).reshape(n),
                       "activity": (np.zeros(n, int) if activity is None
                                    else np.asarray(activity).reshape(n).astype(int))})


def read_annot_mat(path: str | Path, sequence: str) -> Rows:
    """One ``annot_data.mat`` -> :class:`Rows` in the Human3.6M joint order (``pose_3d`` from
    ``univ_annot3``; ``group`` the sequence), with ``valid`` and ``activity`` in ``extra``."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"3DHP annotation file not found: {path}")
    try:
        with h5py.File(path, "r") as f:
            a2 = np.asarray(f["annot2"])[:, 0]
            u3 = np.asarray(f["univ_annot3"])[:, 0]
            valid = np.asarray(f["valid_frame"])
            act = np.asarray(f["activity_annotation"]) if "activity_annotation" in f else None
    except (OSError, KeyError) as exc:
        raise ValueError(f"{path}: not a 3DHP annot_data.mat (MATLAB v7.3) file ({exc})") from exc
    if a2.shape[1:] != (17, 2) or u3.shape[1:] != (17, 3):
        raise ValueError(f"{path}: annot2 {a2.shape} / univ_annot3 {u3.shape} are not (F, 1, 17, 2/3)")
    return _rows(sequence, a2, u3, valid, act)


def load_3dhp_test(root: str | Path, sequences=TEST_SEQUENCES) -> Rows:
    """The official test set under ``root`` (``root/TSx/annot_data.mat``), concatenated."""
    root = Path(root)
    found = [s for s in sequences if (root / s / "annot_data.mat").is_file()]
    if not found:
        raise FileNotFoundError(f"no TS1..TS6/annot_data.mat under {root}")
    return Rows.concatenate([read_annot_mat(root / s / "annot_data.mat", s) for s in found])


def load_3dhp_npz(path: str | Path) -> Rows:
    """``data_test_3dhp.npz`` or ``data_train_3dhp.npz`` -> rows as :func:`read_annot_mat`
    (the training layout has every frame valid; its sequences are named 'S1 Seq1 cam0')."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"3DHP npz not found: {path}")
    try:
        with np.load(path, allow_pickle=True) as z:
            data = z["data"].item()
    except (KeyError, ValueError, OSError) as exc:
        raise ValueError(f"{path}: no 'data' dictionary in it ({exc})") from exc
    parts = []
    for key, item in data.items():
        if isinstance(item, dict):  # test layout
            parts.append(_rows(str(key), item["data_2d"][..., :2], item["data_3d"], item["valid"], None))
        else:  # train layout: [ {camera: {...}} ]
            subject, seq = key
            for cam, anim in item[0].items():
                n = len(anim["data_2d"])
                parts.append(_rows(f"{subject} {seq} cam{cam}", anim["data_2d"][..., :2], anim["data_3d"],
                                   np.ones(n, bool), None))
    if not parts:
        raise ValueError(f"{path}: holds no sequences")
    return Rows.concatenate(parts)
