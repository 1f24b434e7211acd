"""From H hypotheses to one pose, and how much the hypotheses agree.

All functions take hypotheses (N, H, J, 3) (any unit; the outputs share it) and
never modify their inputs. ``best_pose`` and ``best_joint`` are oracles: they need
the ground truth and exist for analysis, as in the paper's tables.
"""
from __future__ import annotations

import numpy as np

from . import checks
from .camera import estimate_translation, project

AGGREGATIONS = ("average", "median", "random", "best_pose", "best_joint", "reprojection")
SHORT_NAMES = {"average": "A", "median": "M", "random": "R", "best_pose": "B", "best_joint": "B-joint",
               "reprojection": "Reproj"}


def average(h: np.ndarray) -> np.ndarray:
    return np.mean(h, axis=1)


def median(h: np.ndarray) -> np.ndarray:
    """Per-coordinate median over the hypotheses."""
    return np.median(h, axis=1)


def random_choice(h: np.ndarray, seed: int = 0) -> np.ndarray:
    """One hypothesis per frame, drawn uniformly with a seeded generator."""
    pick = np.random.default_rng(seed).integers(h.shape[1], size=h.shape[0])
    return h[np.arange(h.shape[0]), pick]


def best_pose(h: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Oracle: the hypothesis with the lowest MPJPE to ``gt`` (N, J, 3)."""
    err = np.nanmean(np.linalg.norm(h - gt[:, None], axis=-1), axis=-1)  # (N, H)
    return h[np.arange(h.shape[0]), np.argmin(err, axis=1)]


def best_joint(h: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Oracle: for every joint, the hypothesis whose joint is closest to ``gt``."""
    err = np.linalg.norm(h - gt[:, None], axis=-1)  # (N, H, J)
    pick = np.argmin(np.nan_to_num(err, nan=np.inf), axis=1)  # (N, J)
    return np.take_along_axis(h, pick[:, None, :, None], axis=1)[:, 0]


def reprojection(h: np.ndarray, uv: np.ndarray, f: np.ndarray, c: np.ndarray,
                 visible: np.ndarray | None = None, k: np.ndarray | None = None,
                 p: np.ndarray | None = None) -> np.ndarray:
    """Joint-wise choice by reprojection: place the mean hypothesis in the camera by
    :func:`estimate_translation`, then for each joint keep the hypothesis whose joint
    projects closest to the 2D input ``uv`` (N, J, 2) pixels; ``f``, ``c`` pixels, (2,) or (N, 2).
    ``k`` (radial, (3,) or (N, 3)) and ``p`` (tangential, (2,) or (N, 2)) are the distortion
    of the camera that gave ``uv`` (Human3.6M's ground-truth 2D has it): the hypotheses are
    projected through the same model as the 2D they are compared to.
    A joint hidden by ``visible`` (N, J) has no 2D to match: it takes the median."""
    n = h.shape[0]
    f, c = checks.intrinsics(f, c, n)  # f = 0 or NaN would make every error NaN: hypothesis 0
    t = estimate_translation(h.mean(1), uv, f[:, None], c[:, None], visible)  # (N, 3)
    placed = h + t[:, None, None, :]
    per_frame = {}
    for name, v, size in (("k", k, 3), ("p", p, 2)):
        if v is not None:  # (N, 1, 1, size): one camera per frame, broadcast over H and J
            per_frame[name] = np.broadcast_to(np.asarray(v, dtype=np.float64), (n, size))[:, None, None]
    proj = project(placed, f[:, None, None], c[:, None, None], **per_frame)  # (N, H, J, 2)
    err = np.linalg.norm(proj - uv[:, None], axis=-1)  # (N, H, J)
    pick = np.argmin(np.nan_to_num(err, nan=np.inf), axis=1)
    chosen = np.take_along_axis(h, pick[:, None, :, None], axis=1)[:, 0]
    if visible is None:
        return chosen
    return np.where(np.asarray(visible, bool)[..., None], chosen, median(h))


def aggregate(h: np.ndarray, method: str, gt: np.ndarray | None = None, seed: int = 0,
              uv: np.ndarray | None = None, f: np.ndarray | None = None, c: np.ndarray | None = None,
              visible: np.ndarray | None = None, k: np.ndarray | None = None,
              p: np.ndarray | None = None) -> np.ndarray:
    """Dispatch by name (one of ``AGGREGATIONS``); ``visible`` and the distortion ``k``,
    ``p`` only matter to reprojection."""
    if method == "average":
        return average(h)
    if method == "median":
        return median(h)
    if method == "random":
        return random_choice(h, seed)
    if method in ("best_pose", "best_joint"):
        if gt is None:
            raise ValueError(f"aggregation {method!r} is an oracle and needs the ground truth")
        return best_pose(h, gt) if method == "best_pose" else best_joint(h, gt)
    if method == "reprojection":
        if uv is None or f is None or c is None:
            raise ValueError("aggregation 'reprojection' needs the 2D input and intrinsics (f, c)")
        return reprojection(h, uv, f, c, visible, k, p)
    raise ValueError(f"unknown aggregation {method!r}; known: {', '.join(AGGREGATIONS)}")


def confidence(h: np.ndarray) -> np.ndarray:
    """The paper's uncertainty: mean per-coordinate variance over the H hypotheses, (N,),
    in the input unit squared. Lower means the hypotheses agree more."""
    return np.var(h, axis=1).mean(axis=(-1, -2))


def joint_spread(h: np.ndarray) -> np.ndarray:
    """Per-joint spread (N, J): root of the mean per-coordinate variance, in the input unit."""
    return np.sqrt(np.var(h, axis=1).mean(axis=-1))
