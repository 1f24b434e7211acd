"""Person crops for the image branch: a box from the 2D pose, an affine warp, a flip.

Pixel convention (as OpenCV's warpAffine): integer coordinates are pixel centres, x right,
y down. A crop is ``CROP_SIZE`` = (height, width) = 256 x 192 by default (the official
HRNet input), taken around the box of the 2D joints enlarged by ``BOX_PADDING`` and widened
or heightened to the crop's aspect ratio; the box comes from the 2D pose alone (no 3D
ground truth in the wild). The 2 x 3 affine ``A`` maps image pixels to crop pixels, so
``to_crop(joints, A)`` are the joints in the crop. Images are RGB uint8 (H, W, 3) until
:func:`normalize_image` makes them ImageNet-normalised float32 (3, H, W).
"""
from __future__ import annotations

import numpy as np

from ..checks import InputError
from ..skeleton import FLIP_PERM

CROP_SIZE: tuple[int, int] = (256, 192)  # (height, width) of the official HRNet-W32 256x192 input
BOX_PADDING = 1.25  # box around the joints, as HRNet and H36M-Toolbox enlarge it
IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)


def read_image(path) -> np.ndarray:
    """An RGB uint8 (H, W, 3) image; a missing or unreadable file is an error naming it."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        raise FileNotFoundError(f"cannot read image: {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def pose_box(joints_px: np.ndarray, crop_size: tuple[int, int] = CROP_SIZE,
             visible: np.ndarray | None = None, padding: float = BOX_PADDING) -> tuple[np.ndarray, np.ndarray]:
    """(J, 2) pixels -> (centre (2,), size (2,) width, height) of the crop box in pixels."""
    pts = np.asarray(joints_px, dtype=np.float64)
    if visible is not None:
        pts = pts[np.asarray(visible, bool)]
    pts = pts[np.isfinite(pts).all(-1)]
    if len(pts) < 2:
        raise InputError("a crop box needs at least 2 finite visible joints")
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    w, h = np.maximum(hi - lo, 1.0) * padding
    aspect = crop_size[1] / crop_size[0]
    w, h = (h * aspect, h) if w < h * aspect else (w, w / aspect)
    return centre, np.array([w, h])


def crop_affine(centre: np.ndarray, size: np.ndarray, crop_size: tuple[int, int] = CROP_SIZE) -> np.ndarray:
    """(2, 3) affine taking image pixels to crop pixels: the box fills the crop."""
    out_h, out_w = crop_size
    s = out_w / size[0]  # same scale in y, since the box has the crop's aspect
    return np.array([[s, 0.0, (out_w - 1) / 2 - s * centre[0]],
                     [0.0, s, (out_h - 1) / 2 - s * centre[1]]])


def to_crop(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """(..., 2) image pixels -> (..., 2) crop pixels."""
    p = np.asarray(points, dtype=np.float64)
    return p @ affine[:, :2].T + affine[:, 2]


def crop_person(image: np.ndarray, joints_px: np.ndarray, crop_size: tuple[int, int] = CROP_SIZE,
                visible: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Crop (H, W, 3) ``image`` around the 2D pose -> (crop (h, w, 3), affine (2, 3));
    outside the image the crop is black."""
    import cv2  # here, not at the top: configs import CROP_SIZE, and they should not load OpenCV

    centre, size = pose_box(joints_px, crop_size, visible)
    affine = crop_affine(centre, size, crop_size)
    crop = cv2.warpAffine(image, affine, (crop_size[1], crop_size[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
    return crop, affine


def flip_crop(crop: np.ndarray, joints_crop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror a crop and its (J, 2) crop-pixel joints, swapping left and right joints, as
    :func:`snappose3d.skeleton.flip_joints` mirrors the pose."""
    width = crop.shape[1]
    j = np.asarray(joints_crop, dtype=np.float64)[list(FLIP_PERM)]
    j[:, 0] = width - 1 - j[:, 0]
    return np.ascontiguousarray(crop[:, ::-1]), j


def grid_coords(joints_crop: np.ndarray, crop_size: tuple[int, int] = CROP_SIZE) -> np.ndarray:
    """Crop pixels -> [-1, 1] coordinates of ``torch.nn.functional.grid_sample``
    (``align_corners=False``: -1 and 1 are the outer edges of the crop)."""
    h, w = crop_size
    j = np.asarray(joints_crop, dtype=np.float64)
    return np.stack([(j[..., 0] + 0.5) / w * 2 - 1, (j[..., 1] + 0.5) / h * 2 - 1], axis=-1)


def branch_inputs(image: np.ndarray, joints_px: np.ndarray, crop_size: tuple[int, int] = CROP_SIZE,
                  visible: np.ndarray | None = None, mirror: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """What the image branch takes for one person: the normalised crop (3, h, w) float32 and
    the (J, 2) joints in its grid coordinates; ``mirror`` flips both (:func:`flip_crop`).
    Hidden joints (``visible`` False) do not shape the box; their grid entries are the
    crop position of pixel (0, 0)."""
    crop, affine = crop_person(image, joints_px, crop_size, visible)
    pts = np.asarray(joints_px, dtype=np.float64)
    if visible is not None:
        pts = np.where(np.asarray(visible, bool)[:, None], pts, 0.0)
    joints = to_crop(pts, affine)
    if mirror:
        crop, joints = flip_crop(crop, joints)
    return normalize_image(crop), grid_coords(joints, crop_size).astype(np.float32)


def normalize_image(crop: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB uint8 -> (3, H, W) float32, ImageNet mean and std."""
    x = (np.asarray(crop, dtype=np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
    return np.ascontiguousarray(x.transpose(2, 0, 1))
