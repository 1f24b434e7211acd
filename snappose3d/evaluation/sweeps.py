"""MPJPE against the number of hypotheses H, the number of DDIM steps K and the number of hidden joints."""
from __future__ import annotations

import time

import numpy as np

from .. import aggregation as agg
from ..camera import rotate_rows
from ..data.readers.h36m import rows_inputs
from ..data.rows import Rows
from ..metrics import mpjpe, p_mpjpe
from ..models.lifter import Lifter
from ..skeleton import hide_random_joints, impute_from_ancestors
from .core import sample_all

H_VALUES = (1, 2, 5, 10, 20, 50, 100, 200)
K_VALUES = (1, 2, 5, 10, 20, 50)


def sweep_hypotheses(lifter: Lifter, x: np.ndarray, gt_mm: np.ndarray, hs=H_VALUES, steps: int = 20,
                     seed: int = 0, visible: np.ndarray | None = None) -> dict:
    """MPJPE of A, M and B (pose oracle) for the first h of max(hs) hypotheses of each frame
    (one run: the first h of a seeded draw are a draw of h). ``gt_mm`` in the lifter's frame."""
    hyps = sample_all(lifter, x, max(hs), steps, seed, batch_size=max(1, 2048 // max(hs)), desc="H sweep",
                      visible=visible) * 1000
    out = {"H": list(hs), "steps": steps, "average": [], "median": [], "best_pose": []}
    for h in hs:
        sub = hyps[:, :h]
        out["average"].append(float(np.nanmean(mpjpe(agg.average(sub), gt_mm))))
        out["median"].append(float(np.nanmean(mpjpe(agg.median(sub), gt_mm))))
        out["best_pose"].append(float(np.nanmean(mpjpe(agg.best_pose(sub, gt_mm), gt_mm))))
    return out


def sweep_steps(lifter: Lifter, x: np.ndarray, gt_mm: np.ndarray, ks=K_VALUES, hypotheses: int = 20,
                seed: int = 0, visible: np.ndarray | None = None) -> dict:
    """MPJPE (median aggregation) and sampling seconds per frame for each K; ``gt_mm`` in the lifter's frame."""
    out = {"K": list(ks), "hypotheses": hypotheses, "median": [], "seconds_per_frame": []}
    for k in ks:
        t0 = time.perf_counter()
        hyps = sample_all(lifter, x, hypotheses, k, seed, desc=f"K = {k}", visible=visible) * 1000
        out["seconds_per_frame"].append((time.perf_counter() - t0) / max(len(x), 1))
        out["median"].append(float(np.nanmean(mpjpe(agg.median(hyps), gt_mm))))
    return out


def lift_rows(lifter: Lifter, rows: Rows, hypotheses: int, steps: int, seed: int, desc: str) -> np.ndarray:
    """(N, H, 17, 3) camera-frame metres for ``rows``, normalised as the lifter's config says
    and turned back from its frame."""
    pose_2d, rot = rows_inputs(rows, lifter.config.model.input_norm)
    return rotate_rows(sample_all(lifter, pose_2d, hypotheses, steps, seed, desc=desc, visible=rows.visible), rot)


def sweep_hidden(lifter: Lifter, rows: Rows, gt_mm: np.ndarray, counts: tuple[int, ...], hypotheses: int,
                 steps: int, seed: int = 0, hyps_visible_mm: np.ndarray | None = None,
                 baseline: Lifter | None = None) -> dict:
    """MPJPE (M) with exactly k random joints of every frame hidden, k in ``counts``: over
    all joints, over the hidden ones and over the visible ones; and the hypotheses' mean
    per-joint spread (``aggregation.joint_spread``) at hidden and at visible joints. The same
    joints are drawn for every model (a generator seeded with (seed, k)); the input is
    normalised anew for each k, so a hidden joint takes no part in it. ``rows`` as
    :func:`lift_rows` reads them, ``gt_mm`` camera frame. ``hyps_visible_mm``: hypotheses
    already sampled with every joint visible (same seed, camera frame), reused for k = 0.
    ``baseline``: a lifter without the mask, fed each hidden joint at its nearest visible
    ancestor's 2D (``skeleton.impute_from_ancestors``), scored on the same frames and joints."""
    out = {"hidden": list(counts), "hypotheses": hypotheses, "steps": steps, "mpjpe": [], "p_mpjpe": [],
           "mpjpe_hidden_joints": [], "mpjpe_visible_joints": [], "spread_hidden_joints": [],
           "spread_visible_joints": [], "baseline_mpjpe": []}
    n, j = rows.keypoints_2d.shape[:2]
    for k in counts:
        rng = np.random.default_rng([seed, k])
        visible = hide_random_joints(rng, np.full(n, k), j)
        if k == 0 and hyps_visible_mm is not None:
            hyps = hyps_visible_mm
        else:
            hyps = lift_rows(lifter, rows.replace(visible=visible), hypotheses, steps, seed, f"{k} hidden") * 1000
        pose, spread = agg.median(hyps), agg.joint_spread(hyps)  # spread: (N, J) mm
        err = np.linalg.norm(pose - gt_mm, axis=-1)  # (N, J)
        out["mpjpe"].append(float(err.mean()))
        out["p_mpjpe"].append(float(np.mean(p_mpjpe(pose, gt_mm))))
        out["mpjpe_hidden_joints"].append(float(err[~visible].mean()) if k else float("nan"))
        out["mpjpe_visible_joints"].append(float(err[visible].mean()))
        out["spread_hidden_joints"].append(float(spread[~visible].mean()) if k else float("nan"))
        out["spread_visible_joints"].append(float(spread[visible].mean()))
        if baseline is not None:
            filled = rows.replace(keypoints_2d=impute_from_ancestors(rows.keypoints_2d, visible))
            base = agg.median(lift_rows(baseline, filled, hypotheses, steps, seed, f"baseline {k}") * 1000)
            out["baseline_mpjpe"].append(float(np.linalg.norm(base - gt_mm, axis=-1).mean()))
    return out
