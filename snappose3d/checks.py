"""Checks of user input, in one place: the API, predict's keypoint files and the datasets of
evaluate and train call these, so that one input is judged alike wherever it comes in.

Each raises :class:`InputError` (a ValueError) with a message that names the problem (the argument or array, the
first frame and joint at fault, the value found). Positions are pixels: keypoints far
outside the image, or a whole pose smaller than a pixel or two, are almost surely in
another unit (normalised to [0, 1], or of another image) and are refused.
"""
from __future__ import annotations

import numbers
import warnings

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from .skeleton import JOINT_NAMES, bone_lengths

# Keypoints may leave the image (a cropped limb) but not by more than this fraction of its size.
FAR_OUTSIDE = 0.5
# A pose whose visible keypoints span less than this many pixels (both ways) is no pose in
# pixels: normalised coordinates span at most 1.
MIN_EXTENT_PX = 2.0
# A focal length is refused when the field of view it gives along the image's longer side is
# outside these degrees: narrower than any telephoto lens, or wider than a pinhole camera can
# see (fisheye images need undistorting first). 1e-9 px or 1e12 px are focal lengths in
# another unit (metres, or a matrix read wrongly).
MIN_FOV_DEG, MAX_FOV_DEG = 0.5, 170.0
# 3D poses are metres: a person's median bone (Human3.6M's 16, adults about 0.25 m) outside
# these is in another unit (millimetres give about 250).
MEDIAN_BONE_M = (0.05, 1.0)


class InputError(ValueError):
    """Input refused for what it is (a shape, a unit, a camera, an option), with a message that
    names it: the caller's to fix, never a fault of the code. A run over many people or
    files may record it for the one at fault and go on; any other error stops the run."""


def count(name: str, value: object, minimum: int = 1) -> int:
    """An integer option (hypotheses, steps, batch sizes, seeds): ``value`` as an int >= ``minimum``."""
    whole = isinstance(value, numbers.Integral) or (isinstance(value, numbers.Real) and float(value).is_integer())
    if isinstance(value, bool) or not whole or int(value) < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def array(name: str, value: ArrayLike, shape: tuple, dtype: DTypeLike = np.float64) -> np.ndarray:
    """``value`` as an array of ``shape`` (None: any length on that axis)."""
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not a numeric array ({exc})") from exc
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name} must have shape {want}, got {a.shape}")
    return a


def pairs(name: str, value: ArrayLike, frames: int, unit: str = "(x, y) px") -> np.ndarray:
    """One pair of numbers for every frame, or one per frame: (2,) or (N, 2) -> (N, 2) float64."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be {unit} or one per frame, got {value!r}") from exc
    if a.shape not in ((2,), (frames, 2)):
        raise InputError(f"{name} must be {unit} or ({frames}, 2), got shape {a.shape}")
    return np.broadcast_to(a, (frames, 2)).copy()


def camera_matrix(value: object) -> tuple[tuple[float, float], tuple[float, float]]:
    """((fx, fy), (cx, cy)) px from a 3 x 3 intrinsic matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]
    (skew s ignored); the transpose (MATLAB's convention, cx and cy in the bottom row) is refused
    with a message saying so, rather than read as cx = cy = 0."""
    m = array("the intrinsic matrix", value, (3, 3))
    if not np.isfinite(m).all():
        raise InputError(f"the intrinsic matrix must be finite, got {m.tolist()}")
    if np.allclose(m[:, 2], [0, 0, 1]) and not np.allclose(m[2], [0, 0, 1]):
        raise InputError(f"the intrinsic matrix {m.tolist()} is transposed (MATLAB's convention, cx and cy in "
                         "its bottom row): give its transpose, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
    if not np.allclose(m[2], [0, 0, 1]) or m[1, 0] != 0:
        raise InputError(f"not an intrinsic matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]: {m.tolist()}")
    return (float(m[0, 0]), float(m[1, 1])), (float(m[0, 2]), float(m[1, 2]))


def camera(value: object) -> tuple[np.ndarray, np.ndarray]:
    """One camera's intrinsics, (2,) f and (2,) c px: ((fx, fy), (cx, cy)), a mapping with
    fx, fy, cx and cy, or a 3 x 3 intrinsic matrix (:func:`camera_matrix`)."""
    try:
        if isinstance(value, dict):
            missing = [k for k in ("fx", "fy", "cx", "cy") if k not in value]
            if missing:
                raise InputError(f"as a mapping they need fx, fy, cx and cy (px); {', '.join(missing)} missing")
            f, c = (value["fx"], value["fy"]), (value["cx"], value["cy"])
        elif np.shape(value) == (3, 3):
            f, c = camera_matrix(value)
        elif np.shape(value) == (2, 2):
            f, c = value
        else:
            raise InputError(f"they must be ((fx, fy), (cx, cy)) px, a mapping with fx, fy, cx, cy or a 3 x 3 "
                             f"matrix; got {value!r}")
        f, c = intrinsics(f, c, 1)
    except ValueError as exc:
        raise InputError(f"intrinsics: {exc}") from exc
    return f[0], c[0]


def poses_in_metres(name: str, pose_3d: ArrayLike) -> None:
    """Refuse (N, 17, 3) poses whose median bone length is outside MEDIAN_BONE_M metres, or that
    have no finite bone at all."""
    bones = bone_lengths(np.asarray(pose_3d, dtype=np.float64))
    bones = bones[np.isfinite(bones)]
    if bones.size == 0:
        raise InputError(f"{name} has no finite bone: every pose is NaN")
    median = float(np.median(bones))
    lo, hi = MEDIAN_BONE_M
    if not lo <= median <= hi:
        unit = " (millimetres?)" if median > hi * 100 else ""
        raise InputError(f"{name} must be metres: its median bone is {median:.4g}{unit}, a person's is "
                         f"{lo:g} to {hi:g} m")


def focal_for_image(f: ArrayLike, image_size: tuple[float, float]) -> None:
    """Refuse focal lengths (px) whose field of view along the image's longer side lies outside
    MIN_FOV_DEG to MAX_FOV_DEG."""
    side = max(image_size)
    for fi in np.atleast_1d(np.asarray(f, dtype=np.float64)).ravel():
        fov = float(np.degrees(2 * np.arctan(side / 2 / fi)))
        if not MIN_FOV_DEG <= fov <= MAX_FOV_DEG:
            raise InputError(f"a focal length of {fi:g} px gives a {fov:.3g} degree field of view across this "
                             f"{image_size[0]:g} x {image_size[1]:g} px image (plausible: {MIN_FOV_DEG:g} to "
                             f"{MAX_FOV_DEG:g}); focal lengths are in pixels, for this image's size")


def stated_layout(source: object, stored: str | None, given: str | None) -> str | None:
    """The joint layout of keypoints read from ``source``: ``given``, else the file's own
    (``stored``); refused when both are named and differ (two 17-joint layouts, say COCO's and
    Human3.6M's, would be read silently wrong)."""
    if given is not None and stored is not None and given != stored:
        raise InputError(f"{source}: the file says its keypoints are in layout {stored!r}, but layout "
                         f"{given!r} was given; which is right?")
    return given if given is not None else stored


def principal_point_in_image(c: ArrayLike, image_size: tuple[float, float]) -> None:
    """Refuse a principal point (px) outside the image: the intrinsics are of another image
    (a crop, another resolution) or in another convention (cx, cy given as offsets)."""
    w, h = image_size
    for cx, cy in np.asarray(c, dtype=np.float64).reshape(-1, 2):  # one point, or one per frame
        if 0 <= cx <= w and 0 <= cy <= h:
            continue
        raise InputError(f"the principal point ({cx:g}, {cy:g}) px lies outside the {w:g} x {h:g} px image: are "
                         "the intrinsics of another image size, or cx, cy offsets from the centre?")


def image_sizes(wh: ArrayLike, frames: int, name: str = "image_size") -> np.ndarray:
    """(w, h) or (N, 2) image sizes in pixels -> (N, 2) float64, every one finite and positive."""
    a = pairs(name, wh, frames, "(width, height) px")
    bad = ~(np.isfinite(a) & (a > 0)).all(1)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"{name} must be positive finite pixels, got {a[i].tolist()} (frame {i})")
    return a


def keypoints(k2d: np.ndarray, wh: np.ndarray, visible: np.ndarray) -> None:
    """(N, 17, 2) pixel keypoints in the Human3.6M order, with their (N, 2) image sizes and
    (N, 17) visibility: finite where visible, within FAR_OUTSIDE of the image, and a pose
    at least MIN_EXTENT_PX across."""
    bad = ~np.isfinite(k2d).all(-1) & visible
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(f"keypoints_2d holds NaN or infinite values at a visible joint (first at frame {i}, "
                         f"joint {JOINT_NAMES[j]}); hide it with visible= or give its position")
    with np.errstate(invalid="ignore"):
        lo, hi = -wh[:, None] * FAR_OUTSIDE, wh[:, None] * (1 + FAR_OUTSIDE)
        far = ((k2d < lo) | (k2d > hi)).any(-1) & visible
    if far.any():
        i, j = np.argwhere(far)[0]
        raise InputError(f"keypoint far outside the {wh[i, 0]:g} x {wh[i, 1]:g} image (frame {i}, joint "
                         f"{JOINT_NAMES[j]}: {k2d[i, j].round(1).tolist()} px); are the coordinates in pixels?")
    pts = np.where(visible[..., None], k2d, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a frame hiding every joint: judged elsewhere
        extent = np.nanmax(pts, axis=1) - np.nanmin(pts, axis=1)
    tiny = (np.nan_to_num(extent, nan=np.inf) < MIN_EXTENT_PX).all(-1) & (visible.sum(1) >= 2)
    if tiny.any():
        i = int(np.argmax(tiny))
        raise InputError(f"the keypoints of frame {i} span only {extent[i, 0]:.2g} x {extent[i, 1]:.2g} px in a "
                         f"{wh[i, 0]:g} x {wh[i, 1]:g} image: are they normalised? Give pixels")


def intrinsics(f: ArrayLike, c: ArrayLike, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Focal lengths and principal points, (2,) or (N, 2) px each -> (N, 2), (N, 2); f > 0."""
    out = []
    for name, v in (("focal length f", f), ("principal point c", c)):
        if any(isinstance(x, (bool, np.bool_)) for x in np.asarray(v, dtype=object).ravel()):
            raise InputError(f"{name} must be numbers of pixels, got booleans {v!r}")
        a = pairs(name, v, frames)
        if not np.isfinite(a).all():
            raise InputError(f"{name} must be finite, got {a[~np.isfinite(a).all(1)][0].tolist()}")
        if name.startswith("focal") and (a <= 0).any():
            raise InputError(f"{name} must be positive, got {a[(a <= 0).any(1)][0].tolist()}")
        out.append(a)
    return out[0], out[1]
