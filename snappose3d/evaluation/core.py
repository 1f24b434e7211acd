"""Scoring hypotheses against ground truth: every aggregation, every metric, per group.

Groups are the 15 actions for Human3.6M and the sequences for 3DHP and generic npz:
frame-weighted within a group, with the mean over groups and the mean over frames beside
them (:func:`snappose3d.metrics.per_group`).
"""
from __future__ import annotations

import numpy as np

from .. import aggregation as agg
from ..metrics import auc, mpjpe, p_mpjpe, pck, per_group
from ..models.flip_test import sample_with_flip
from ..models.lifter import Lifter

METRICS = {"mpjpe": mpjpe, "p_mpjpe": p_mpjpe, "pck": pck, "auc": auc}
ORACLE_ROWS = ("best_pose", "best_joint")


def sample_all(lifter: Lifter, x: np.ndarray, hypotheses: int, steps: int, seed: int,
               batch_size: int = 64, desc: str = "sampling", visible: np.ndarray | None = None,
               test_flip: bool = False) -> np.ndarray:
    """(N, 17, 2) normalised 2D [, (N, 17) bool visibility] -> (N, H, 17, 3) metres, batched
    with a progress bar; ``test_flip``: half of them from the mirrored 2D (models.flip_test)."""
    def sample(xs: np.ndarray, count: int, s: int, vis: np.ndarray | None, mirrored: bool) -> np.ndarray:
        vis = None if vis is None or vis.all() else vis
        return lifter.sample_numpy(xs, count, steps, s, batch_size, progress=desc, visible=vis)

    if test_flip:
        return sample_with_flip(sample, x, hypotheses, seed, visible)
    return sample(x, hypotheses, seed, visible, False)


def score(hyps_mm: np.ndarray, gt_mm: np.ndarray, groups: np.ndarray, metrics=("mpjpe", "p_mpjpe"),
          rows=("average", "median", "random", "best_pose", "best_joint"), seed: int = 0,
          uv: np.ndarray | None = None, f: np.ndarray | None = None, c: np.ndarray | None = None,
          visible: np.ndarray | None = None, k: np.ndarray | None = None,
          p: np.ndarray | None = None) -> dict:
    """{metric: {row: :func:`~snappose3d.metrics.per_group`}}; ``reprojection`` is added when
    intrinsics ``f``, ``c`` (N, 2) and the pixel input ``uv`` are given (``visible`` (N, J):
    the joints it may use; ``k`` (N, 3), ``p`` (N, 2): the distortion of the camera that
    gave ``uv``, where it has one)."""
    rows = list(rows) + (["reprojection"] if f is not None else [])
    out: dict = {m: {} for m in metrics}
    for row in rows:
        pose = agg.aggregate(hyps_mm, row, gt=gt_mm, seed=seed, uv=uv, f=f, c=c, visible=visible, k=k, p=p)
        for m in metrics:
            out[m][row] = per_group(METRICS[m](pose, gt_mm), groups)
    return out


RECALLS = tuple(np.round(np.linspace(0.1, 1.0, 10), 2))


def confidence_curve(hyps_mm: np.ndarray, gt_mm: np.ndarray, fractions=RECALLS) -> dict:
    """MPJPE (median aggregation) of the most confident fraction of frames, against recall;
    Spearman rank correlation between confidence and error; MPJPE at 90 % against 100 %."""
    conf = agg.confidence(hyps_mm)
    err = mpjpe(agg.median(hyps_mm), gt_mm)
    order = np.argsort(conf)
    curve = [float(np.nanmean(err[order[:max(1, int(round(r * len(err))))]])) for r in fractions]
    ranks = [np.argsort(np.argsort(v)).astype(np.float64) for v in (conf, err)]
    rho = float(np.corrcoef(*ranks)[0, 1]) if len(err) > 1 else float("nan")
    at90 = float(np.nanmean(err[order[:max(1, int(round(0.9 * len(err))))]]))
    return {"recall": [float(r) for r in fractions], "mpjpe_mm": curve, "spearman": rho,
            "mpjpe_at_90": at90, "mpjpe_at_100": float(np.nanmean(err))}
