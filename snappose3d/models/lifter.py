"""A lifter: the denoiser, its diffusion, and the one call that goes from 2D to 3D hypotheses."""
from __future__ import annotations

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

    def forward(self, pose_2d: torch.Tensor, pose_3d: torch.Tensor,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """The training loss (forward is the loss so that DDP can wrap the lifter)."""
        return self.loss(pose_2d, pose_3d, generator)

    def loss(self, pose_2d: torch.Tensor, pose_3d: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """Training loss: MSE on the noise (diffusion) or MPJPE in metres (twin)."""
        ctx = self.denoiser.encode_context(pose_2d)
        if self.diffusion is not None:
            return self.diffusion.loss(self.denoiser, ctx, pose_3d, generator)
        pred = self.denoiser(ctx) / self.config.model.pose_scale
        return torch.linalg.norm(pred - pose_3d, dim=-1).mean()

    @torch.no_grad()
    def sample(self, pose_2d: torch.Tensor, hypotheses: int = 20, steps: int = 20,
               generator: torch.Generator | None = None, return_trajectory: bool = False):
        """(B, J, 2) screen-normalised 2D -> (B, H, J, 3) root-relative camera-frame metres."""
        ctx = self.denoiser.encode_context(pose_2d)
        if self.diffusion is None:
            pose = _root_relative((self.denoiser(ctx) / self.config.model.pose_scale)[:, None])
            return (pose, pose[None]) if return_trajectory else pose
        out = self.diffusion.sample(self.denoiser, ctx, hypotheses, steps, generator, return_trajectory)
        if return_trajectory:
            return _root_relative(out[0]), _root_relative(out[1])
        return _root_relative(out)


def _root_relative(poses: torch.Tensor) -> torch.Tensor:
    """The training targets have the root at the origin; make the outputs exactly so."""
    return poses - poses[..., :1, :]
