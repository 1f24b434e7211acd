"""A lifter: the denoiser, its diffusion, and the one call that goes from 2D to 3D hypotheses."""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..diffusion.sampler import PoseDiffusion
from .config import Config
from .denoiser import Denoiser


class Lifter(nn.Module):
    """Wraps a :class:`Denoiser`; the twin (regression) gives one hypothesis per frame."""

    def __init__(self, config: Config):
        super().__init__()
        self.config = config
        self.denoiser = Denoiser(config.model)
        self.diffusion = PoseDiffusion(config.model) if self.denoiser.diffusion else None

    def forward(self, pose_2d: torch.Tensor, pose_3d: torch.Tensor, generator: torch.Generator | None = None,
                visible: torch.Tensor | None = None) -> torch.Tensor:
        """The training loss (forward is the loss so that DDP can wrap the lifter)."""
        return self.loss(pose_2d, pose_3d, generator, visible)

    def loss(self, pose_2d: torch.Tensor, pose_3d: torch.Tensor, generator: torch.Generator | None = None,
             visible: torch.Tensor | None = None) -> torch.Tensor:
        """Training loss: MSE on the noise or the clean pose (diffusion, by ``prediction_type``)
        or MPJPE in metres (twin). ``visible``
        (B, J) bool hides joints of the 2D input; the 3D target keeps them all."""
        ctx = self.denoiser.encode_context(pose_2d, visible)
        if self.diffusion is not None:
            return self.diffusion.loss(self.denoiser, ctx, pose_3d, generator)
        pred = self.denoiser(ctx) / self.config.model.pose_scale
        return torch.linalg.norm(pred - pose_3d, dim=-1).mean()

    @torch.no_grad()
    def sample(self, pose_2d: torch.Tensor, hypotheses: int = 20, steps: int = 20,
               generator: torch.Generator | None = None, return_trajectory: bool = False,
               visible: torch.Tensor | None = None):
        """(B, J, 2) screen-normalised 2D [, (B, J) bool visibility] -> (B, H, J, 3)
        root-relative camera-frame metres."""
        ctx = self.denoiser.encode_context(pose_2d, visible)
        if self.diffusion is None:
            pose = root_relative((self.denoiser(ctx) / self.config.model.pose_scale)[:, None])
            return (pose, pose[None]) if return_trajectory else pose
        out = self.diffusion.sample(self.denoiser, ctx, hypotheses, steps, generator, return_trajectory)
        if return_trajectory:
            return root_relative(out[0]), root_relative(out[1])
        return root_relative(out)

    def sample_numpy(self, pose_2d: np.ndarray, hypotheses: int, steps: int, seed: int = 0,
                     batch_size: int = 64, progress: str | None = None,
                     visible: np.ndarray | None = None) -> np.ndarray:
        """:meth:`sample` over a (N, J, 2) array [and (N, J) bool visibility] in batches of
        ``batch_size`` frames, one generator seeded with ``seed`` for the whole pass:
        (N, H, J, 3) float64 metres. ``progress`` labels a progress bar (None: no bar)."""
        from tqdm import tqdm

        gen = torch.Generator().manual_seed(int(seed))
        starts = range(0, len(pose_2d), batch_size)
        if progress is not None:
            starts = tqdm(starts, desc=progress, unit="batch", leave=False)
        x = np.asarray(pose_2d, dtype=np.float32)
        vis = None if visible is None else torch.from_numpy(np.asarray(visible, dtype=bool))
        out = [self.sample(torch.from_numpy(x[i:i + batch_size]), hypotheses, steps, gen,
                           visible=None if vis is None else vis[i:i + batch_size]).float().numpy() for i in starts]
        j = self.config.model.num_joints
        return np.concatenate(out).astype(np.float64) if out else np.zeros((0, hypotheses, j, 3))


def root_relative(poses: torch.Tensor) -> torch.Tensor:
    """The training targets have the root at the origin; make the outputs exactly so."""
    return poses - poses[..., :1, :]
