"""Pose metrics, vectorised over leading batch dimensions.

Inputs are (..., J, 3) arrays in one unit (the scores come out in that unit: pass
millimetres to get millimetres). A joint with NaN or infinity in either pose is left
out of every score, never counted as zero; a frame with no valid joint scores NaN.
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from .skeleton import PCK_JOINTS

PCK_THRESHOLD_MM = 150.0
AUC_THRESHOLDS_MM = np.arange(0.0, 151.0, 5.0)
# The two overall means of :func:`per_group` (keys beside the group names).
MEAN_OVER_GROUPS, MEAN_OVER_FRAMES = "mean_over_groups", "mean_over_frames"


def joint_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(..., J, 3) x2 -> (..., J) Euclidean distances; NaN where either joint is missing
    (a NaN or infinite coordinate)."""
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    valid = np.isfinite(pred).all(-1) & np.isfinite(gt).all(-1)
    with np.errstate(invalid="ignore"):  # inf - inf, left out below
        return np.where(valid, np.linalg.norm(pred - gt, axis=-1), np.nan)


def mpjpe(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Mean per-joint position error per frame: (..., J, 3) -> (...)."""
    return _nanmean(joint_errors(pred, gt), axis=-1)


def procrustes_align(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Align ``pred`` to ``gt`` per frame by the similarity (scale, rotation, translation)
    that minimises the squared error, reflections excluded. Missing joints of either pose
    (NaN, or infinite: no position either) take no part in the fit and are NaN in the output."""
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    valid = np.isfinite(pred).all(-1) & np.isfinite(gt).all(-1)  # (..., J)
    w = valid[..., None].astype(np.float64)
    n = np.maximum(w.sum(-2, keepdims=True), 1.0)
    p0 = np.where(valid[..., None], pred, 0.0)
    g0 = np.where(valid[..., None], gt, 0.0)
    mu_p = (p0 * w).sum(-2, keepdims=True) / n
    mu_g = (g0 * w).sum(-2, keepdims=True) / n
    pc = (p0 - mu_p) * w
    gc = (g0 - mu_g) * w
    u, s, vt = np.linalg.svd(np.swapaxes(pc, -1, -2) @ gc)  # pc^T gc = U S V^T
    # Fix a reflection by flipping the sign of the weakest direction.
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    s = s.copy()
    s[..., -1] *= d
    u = u.copy()
    u[..., :, -1] *= d[..., None]
    rot = u @ vt
    scale = s.sum(-1) / np.maximum((pc ** 2).sum((-1, -2)), 1e-12)
    aligned = scale[..., None, None] * ((p0 - mu_p) @ rot) + mu_g
    return np.where(valid[..., None], aligned, np.nan)


def p_mpjpe(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """MPJPE after per-frame similarity Procrustes alignment: (..., J, 3) -> (...)."""
    return mpjpe(procrustes_align(pred, gt), gt)


def pck(pred: np.ndarray, gt: np.ndarray, threshold: float = PCK_THRESHOLD_MM,
        joints: Sequence[int] = PCK_JOINTS) -> np.ndarray:
    """Fraction (0..1) of the scored joints within ``threshold`` per frame: -> (...)."""
    err = joint_errors(pred, gt)[..., list(joints)]
    return _nanmean(np.where(np.isnan(err), np.nan, err <= threshold), axis=-1)


def auc(pred: np.ndarray, gt: np.ndarray, thresholds: np.ndarray = AUC_THRESHOLDS_MM,
        joints: Sequence[int] = PCK_JOINTS) -> np.ndarray:
    """Mean PCK over ``thresholds`` (the 3DHP protocol's 0, 5, ..., 150 mm): -> (...)."""
    return np.mean([pck(pred, gt, t, joints) for t in thresholds], axis=0)


def per_group(scores: np.ndarray, groups: Iterable[str]) -> dict[str, float]:
    """Per-group means (frame-weighted within a group, a group being an action or a
    sequence), with two overall means: ``"mean_over_groups"``, the unweighted mean of the
    group means (the per-action average of Human3.6M tables), and ``"mean_over_frames"``,
    the mean over every frame (H36MA's and MPI-INF-3DHP's). NaN frames are left out."""
    scores = np.asarray(scores, dtype=np.float64).ravel()
    groups = np.asarray([str(g) for g in groups])
    if len(groups) != len(scores):
        raise ValueError(f"{len(scores)} scores but {len(groups)} group labels")
    out = {g: float(_nanmean(scores[groups == g], axis=0)) for g in sorted(set(groups.tolist()))}
    out[MEAN_OVER_GROUPS] = float(np.mean(list(out.values()))) if out else float("nan")
    out[MEAN_OVER_FRAMES] = float(_nanmean(scores, axis=0)) if len(scores) else float("nan")
    return out


def _nanmean(x: np.ndarray, axis: int) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    count = (~np.isnan(x)).sum(axis=axis)
    total = np.nansum(x, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)
