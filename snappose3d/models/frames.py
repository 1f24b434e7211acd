"""Sampling an image dataset (:class:`snappose3d.data.readers.images.ImageFrames`) in batches."""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from ..data.readers.images import ImageFrames
from .lifter import Lifter


def frame_inputs(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The keyword arguments of :meth:`Lifter.sample` / :meth:`Lifter.loss` in a batch."""
    return {k: batch[k] for k in ("images", "crop_joints") if k in batch}


@torch.no_grad()
def sample_frames(lifter: Lifter, frames: ImageFrames, hypotheses: int, steps: int, seed: int = 0,
                  batch_size: int = 64, workers: int = 0, desc: str | None = None) -> np.ndarray:
    """(N, H, 17, 3) float64 metres for every frame of ``frames``, in order; one generator
    seeded with ``seed`` for the whole pass (as :meth:`Lifter.sample_numpy`), on the lifter's device."""
    # Pinned batches copy to a GPU without waiting; Lifter.sample moves them and brings the result back.
    loader = DataLoader(frames, batch_size=batch_size, shuffle=False, num_workers=workers,
                        pin_memory=lifter.device.type == "cuda")
    gen = torch.Generator().manual_seed(int(seed))  # on the CPU: the same noise on any device
    out = [lifter.sample(b["pose_2d"], hypotheses, steps, gen, **frame_inputs(b)).float().numpy()
           for b in tqdm(loader, desc=desc, unit="batch", leave=False, disable=desc is None)]
    j = lifter.config.model.num_joints
    return np.concatenate(out).astype(np.float64) if out else np.zeros((0, hypotheses, j, 3))
