"""Checks of user input, in one place: the API, predict's keypoint files and the datasets of
evaluate and train call these, so that one input is judged alike wherever it comes in.

Each raises ValueError with a message that names the problem (the argument or array, the
first frame and joint at fault, the value found). Positions are pixels: keypoints far
outside the image, or a whole pose smaller than a pixel or two, are almost surely in
another unit (normalised to [0, 1], or of another image) and are refused.
"""
from __future__ import annotations

import numbers
import warnings

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from .skeleton import JOINT_NAMES

# Keypoints may leave the image (a cropped limb) but not by more than this fraction of its size.
FAR_OUTSIDE = 0.5
# A pose whose visible keypoints span less than this many pixels (both ways) is no pose in
# pixels: normalised coordinates span at most 1.
MIN_EXTENT_PX = 2.0


def count(name: str, value: object, minimum: int = 1) -> int:
    """An integer option (hypotheses, steps, batch sizes, seeds): ``value`` as an int >= ``minimum``."""
    whole = isinstance(value, numbers.Integral) or (isinstance(value, numbers.Real) and float(value).is_integer())
    if isinstance(value, bool) or not whole or int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def array(name: str, value: ArrayLike, shape: tuple, dtype: DTypeLike = np.float64) -> np.ndarray:
    """``value`` as an array of ``shape`` (None: any length on that axis)."""
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} is not a numeric array ({exc})") from exc
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    return a


def pairs(name: str, value: ArrayLike, frames: int, unit: str = "(x, y) px") -> np.ndarray:
    """One pair of numbers for every frame, or one per frame: (2,) or (N, 2) -> (N, 2) float64."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be {unit} or one per frame, got {value!r}") from exc
    if a.shape not in ((2,), (frames, 2)):
        raise ValueError(f"{name} must be {unit} or ({frames}, 2), got shape {a.shape}")
    return np.broadcast_to(a, (frames, 2)).copy()


def image_sizes(wh: ArrayLike, frames: int, name: str = "image_size") -> np.ndarray:
    """(w, h) or (N, 2) image sizes in pixels -> (N, 2) float64, every one finite and positive."""
    a = pairs(name, wh, frames, "(width, height) px")
    bad = ~(np.isfinite(a) & (a > 0)).all(1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name} must be positive finite pixels, got {a[i].tolist()} (frame {i})")
    return a


def keypoints(k2d: np.ndarray, wh: np.ndarray, visible: np.ndarray) -> None:
    """(N, 17, 2) pixel keypoints in the Human3.6M order, with their (N, 2) image sizes and
    (N, 17) visibility: finite where visible, within FAR_OUTSIDE of the image, and a pose
    at least MIN_EXTENT_PX across."""
    bad = ~np.isfinite(k2d).all(-1) & visible
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(f"keypoints_2d holds NaN or infinite values at a visible joint (first at frame {i}, "
                         f"joint {JOINT_NAMES[j]}); hide it with visible= or give its position")
    with np.errstate(invalid="ignore"):
        lo, hi = -wh[:, None] * FAR_OUTSIDE, wh[:, None] * (1 + FAR_OUTSIDE)
        far = ((k2d < lo) | (k2d > hi)).any(-1) & visible
    if far.any():
        i, j = np.argwhere(far)[0]
        raise ValueError(f"keypoint far outside the {wh[i, 0]:g} x {wh[i, 1]:g} image (frame {i}, joint "
                         f"{JOINT_NAMES[j]}: {k2d[i, j].round(1).tolist()} px); are the coordinates in pixels?")
    pts = np.where(visible[..., None], k2d, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a frame hiding every joint: judged elsewhere
        extent = np.nanmax(pts, axis=1) - np.nanmin(pts, axis=1)
    tiny = (np.nan_to_num(extent, nan=np.inf) < MIN_EXTENT_PX).all(-1) & (visible.sum(1) >= 2)
    if tiny.any():
        i = int(np.argmax(tiny))
        raise ValueError(f"the keypoints of frame {i} span only {extent[i, 0]:.2g} x {extent[i, 1]:.2g} px in a "
                         f"{wh[i, 0]:g} x {wh[i, 1]:g} image: are they normalised? Give pixels")


def intrinsics(f: ArrayLike, c: ArrayLike, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Focal lengths and principal points, (2,) or (N, 2) px each -> (N, 2), (N, 2); f > 0."""
    out = []
    for name, v in (("focal length f", f), ("principal point c", c)):
        a = pairs(name, v, frames)
        if not np.isfinite(a).all():
            raise ValueError(f"{name} must be finite, got {a[~np.isfinite(a).all(1)][0].tolist()}")
        if name.startswith("focal") and (a <= 0).any():
            raise ValueError(f"{name} must be positive, got {a[(a <= 0).any(1)][0].tolist()}")
        out.append(a)
    return out[0], out[1]
