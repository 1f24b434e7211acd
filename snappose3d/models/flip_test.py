"""Test-time flip: ask the lifter of the 2D and of its mirror image, and mirror that answer back.

A lifter trained with horizontal flips (the paper's recipe) has seen every pose and its
mirror, but answers the two slightly differently; half the hypotheses from each cancels what it
learned one-sided, and their spread then includes that disagreement. The mirror is the one
training uses (:func:`snappose3d.skeleton.flip_joints` on the lifter's inputs and outputs: x
negated in the lifter's own frame, left and right joints swapped), so it holds for every input
normalisation. With one hypothesis (a deterministic twin) the two poses are averaged.

Measured with ``scripts/generalization_table.py --test-flip`` (docs/results.md, the
generalization section's test-flip table).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..skeleton import FLIP_PERM, flip_joints

# sample(x (N, 17, 2), hypotheses, seed, visible (N, 17) bool or None, mirrored) -> (N, h, 17, 3)
# in the lifter's frame; ``mirrored`` tells the caller to mirror what else it feeds (image crops).
Sample = Callable[[np.ndarray, int, int, "np.ndarray | None", bool], np.ndarray]


def sample_with_flip(sample: Sample, x: np.ndarray, hypotheses: int, seed: int,
                     visible: np.ndarray | None = None) -> np.ndarray:
    """(N, H, 17, 3) hypotheses in the lifter's frame of the inputs ``x`` (N, 17, 2): the first
    H - H // 2 of ``x`` as it is (seed ``seed``), the rest of its mirror image, mirrored back
    (seed ``seed + 1``); for H = 1, the mean of the two. ``visible`` (N, 17) is mirrored with
    the joints."""
    x = np.asarray(x, dtype=np.float64)
    mirrored_visible = None if visible is None else np.asarray(visible, bool)[:, list(FLIP_PERM)]
    mirrored_x = flip_joints(x)
    if hypotheses == 1:
        direct = sample(x, 1, seed, visible, False)
        return (direct + flip_joints(sample(mirrored_x, 1, seed, mirrored_visible, True))) / 2
    half = hypotheses // 2
    direct = sample(x, hypotheses - half, seed, visible, False)
    return np.concatenate([direct, flip_joints(sample(mirrored_x, half, seed + 1, mirrored_visible, True))], axis=1)
