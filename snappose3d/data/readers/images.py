"""Image datasets with 3D ground truth, in the layout H36M-Toolbox produces.

Layout (``ROOT`` is what ``--data`` names)::

    ROOT/images/s_01_act_02_subact_01_ca_01/s_01_act_02_subact_01_ca_01_000001.jpg
    ROOT/annot/h36m_<split>.pkl      e.g. h36m_train.pkl, h36m_validation.pkl

Each pickle is a list of dicts, one per image. The keys read here:

- ``image``: the path under ``ROOT/images``;
- ``joints_2d``: (17, 2) pixels in that image;
- ``joints_3d_camera``: (17, 3) camera frame, mm; or, without it, ``joints_3d`` (17, 3)
  world mm and ``camera`` with ``R`` (3, 3) world-to-camera and ``T`` (3, 1) the camera
  centre in world mm, so that X_cam = R (X - T), H36M-Toolbox's convention;
- ``width``, ``height`` (optional, our extension): the image size, so that the 2D can be
  normalised without opening the image; without them the size is read from the image
  file's header when first needed;
- ``action`` (optional): H36M-Toolbox's action id (2..16), which groups the scores.

Other keys (``subject``, ``camera``, ``center``, ``scale``, ...) are not needed and not
read. The joint order is Human3.6M's (``layout="h36m"``) or any layout of
:mod:`snappose3d.skeleton` (``layout="3dhp"`` for MPI-INF-3DHP records, whose 17 joints
come in the 3DHP order); it is converted to Human3.6M's on reading.

:class:`ImageFrames` is a torch Dataset: each item is one frame with its crop (read and
cropped in the data-loader worker), the 2D pose, the root-relative 3D pose in metres,
and, when flipping is on, a mirror of all of them in half of the items.
"""
from __future__ import annotations

import copy
import pickle
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from ...camera import normalize_screen
from ...skeleton import LAYOUTS, convert, flip_joints
from ..crops import CROP_SIZE, branch_inputs, read_image
from ..rows import Rows


def annotation_path(root: str | Path, split: str) -> Path:
    return Path(root) / "annot" / f"h36m_{split}.pkl"


def mirrored(seed: int, epoch: int, rows: np.ndarray) -> np.ndarray:
    """Which ``rows`` are flipped in ``epoch``: one draw per (seed, epoch, row), so that an
    image model and a pose-only model trained on the same dataset see the same flips."""
    return np.array([np.random.default_rng([seed, epoch, int(r)]).random() < 0.5 for r in rows], dtype=bool)


def image_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of an image file from its header (the pixels are not decoded)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.size
    except (OSError, ValueError) as exc:
        raise FileNotFoundError(f"cannot read image: {path} ({exc})") from exc


def load_records(root: str | Path, split: str, layout: str = "h36m") -> dict[str, np.ndarray]:
    """The annotations of ``split`` as arrays: ``image`` (N,) paths, ``k2d`` (N, 17, 2)
    pixels, ``p3d`` (N, 17, 3) root-relative camera metres, ``root`` (N, 3) camera metres,
    ``wh`` (N, 2) image sizes (NaN where the records do not give them), ``action``,
    ``subject`` ('S9'; '' where not given) and ``subaction`` (0 where not given)."""
    path = annotation_path(root, split)
    if not path.is_file():
        raise FileNotFoundError(f"annotation file not found: {path}")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown joint layout {layout!r} (known: {', '.join(LAYOUTS)})")
    with path.open("rb") as fh:
        records = pickle.load(fh)
    if not isinstance(records, list) or not records:
        raise ValueError(f"{path}: expected a non-empty list of per-image dicts")
    need = LAYOUTS[layout].num_joints
    k2d, cam3d, wh, names, actions, subjects, subactions = [], [], [], [], [], [], []
    for i, r in enumerate(records):
        try:
            j2 = np.asarray(r["joints_2d"], np.float64)
            if "joints_3d_camera" in r:
                j3 = np.asarray(r["joints_3d_camera"], np.float64)
            else:
                R = np.asarray(r["camera"]["R"], np.float64)
                T = np.asarray(r["camera"]["T"], np.float64).reshape(3)
                j3 = (np.asarray(r["joints_3d"], np.float64) - T) @ R.T
            names.append(str(r["image"]))
        except KeyError as exc:
            raise ValueError(f"{path}: record {i} lacks {exc}") from exc
        except (TypeError, ValueError, IndexError) as exc:
            raise ValueError(f"{path}: record {i} is malformed: {exc}") from exc
        if j2.ndim != 2 or j2.shape[0] != need or j2.shape[1] < 2 or j3.shape != (need, 3):
            raise ValueError(f"{path}: record {i} has joints {j2.shape} / {j3.shape}, expected {need} joints ({layout})")
        j2 = j2[:, :2]
        if not (np.isfinite(j2).all() and np.isfinite(j3).all()):
            raise ValueError(f"{path}: record {i} ({names[-1]}) holds NaN or infinite joints")
        k2d.append(j2)
        cam3d.append(j3)
        wh.append((r.get("width", np.nan), r.get("height", np.nan)))
        actions.append(_action_name(r.get("action")))
        subjects.append(f"S{int(r['subject'])}" if isinstance(r.get("subject"), (int, np.integer)) else
                        str(r.get("subject", "")))
        subactions.append(int(r.get("subaction", 0)))
    k2d = convert(np.stack(k2d), layout)
    xc = convert(np.stack(cam3d), layout) / 1000.0
    return {"image": np.array(names), "k2d": k2d, "p3d": xc - xc[:, :1], "root": xc[:, 0],
            "wh": np.asarray(wh, np.float64), "action": np.array(actions), "subject": np.array(subjects),
            "subaction": np.array(subactions, dtype=np.int64)}


def _action_name(action) -> str:
    """H36M-Toolbox's action id (2..16, metadata.xml's order) -> our action key; other
    values are kept as text (3DHP sequences, say)."""
    from .h36m import METADATA_ACTIONS

    if isinstance(action, (int, np.integer)) and 2 <= action < 2 + len(METADATA_ACTIONS):
        return METADATA_ACTIONS[action - 2]
    return str(action)


class ImageFrames(torch.utils.data.Dataset):
    """Frames of one split, for training and evaluation.

    An item is a dict of tensors: ``pose_2d`` (17, 2) screen-normalised, ``pose_3d`` (17, 3)
    root-relative metres, ``index`` (); with ``images`` on also ``images`` (3, H, W) the
    ImageNet-normalised crop and ``crop_joints`` (17, 2) the joints in its grid coordinates.
    With ``flip`` on, a generator seeded by (seed, epoch, index) mirrors half of the items
    (call :meth:`set_epoch` before each epoch); the same seed gives the same items.
    """

    def __init__(self, root: str | Path, split: str, layout: str = "h36m", crop_size: tuple[int, int] = CROP_SIZE,
                 images: bool = True, flip: bool = False, seed: int = 0, rows: Sequence[int] | None = None):
        self.root = Path(root)
        self.records = load_records(root, split, layout)
        self.rows = np.arange(len(self.records["image"])) if rows is None else np.asarray(rows)
        self.crop_size = tuple(crop_size)
        self.images, self.flip, self.seed, self.epoch = images, flip, seed, 0

    def for_model(self, model) -> "ImageFrames":
        """The same frames as ``model`` (a ModelConfig) reads them: its crop size, and crops
        only if it has the image branch."""
        out = copy.copy(self)
        out.images, out.crop_size = model.uses_image, tuple(model.image_size)
        return out

    def sizes(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 2) image sizes, from the records or else the files' headers (cached)."""
        wh = self.records["wh"]
        for i in np.asarray(rows)[np.isnan(wh[rows]).any(1)]:
            wh[i] = image_size(self.image_path(i))
        return wh[rows]

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def subset(self, positions: Sequence[int]) -> "ImageFrames":
        """The same dataset restricted to ``positions`` (indices into this one's rows)."""
        out = copy.copy(self)
        out.rows = self.rows[np.asarray(positions, dtype=np.int64)]
        return out

    def image_path(self, row: int) -> Path:
        return self.root / "images" / self.records["image"][row]

    def __len__(self) -> int:
        return len(self.rows)

    def to_rows(self) -> Rows:
        """The checked :class:`Rows` of this dataset without images (``group`` the action,
        ``frame`` the position in the split; ``subject`` and ``subaction`` in ``extra``)."""
        r = self.records
        extra = {"subject": r["subject"][self.rows], "subaction": r["subaction"][self.rows]}
        return Rows(r["k2d"][self.rows], r["p3d"][self.rows], self.sizes(self.rows), r["action"][self.rows],
                    self.rows, extra=extra).check(f"{self.root} ({len(self.rows)} rows)")

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        row = int(self.rows[i])
        r = self.records
        w, h = self.sizes(np.array([row]))[0]
        k2d, p3d = r["k2d"][row], r["p3d"][row]
        mirror = self.flip and bool(mirrored(self.seed, self.epoch, [row])[0])
        pose_2d = normalize_screen(k2d, w, h)
        if mirror:
            pose_2d, p3d = flip_joints(pose_2d), flip_joints(p3d)
        item = {"pose_2d": torch.from_numpy(np.asarray(pose_2d, np.float32)),
                "pose_3d": torch.from_numpy(np.asarray(p3d, np.float32)), "index": torch.tensor(row)}
        if self.images:
            crop, joints = branch_inputs(read_image(self.image_path(row)), k2d, self.crop_size, mirror=mirror)
            item["images"], item["crop_joints"] = torch.from_numpy(crop), torch.from_numpy(joints)
        return item

