"""A lifter: the denoiser, its diffusion, the image branch when the config has one, and
the one call that goes from 2D (and a crop) to 3D hypotheses."""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..diffusion.ddim import sample_batched
from ..diffusion.sampler import PoseDiffusion
from ..skeleton import root_relative
from .config import Config
from .context import ImageContext
from .denoiser import Denoiser
from .device import autocast, to_device


class Lifter(nn.Module):
    """Wraps a :class:`Denoiser`; the twin (regression) gives one hypothesis per frame."""

    def __init__(self, config: Config):
        super().__init__()
        self.config = config
        self.denoiser = Denoiser(config.model)
        self.diffusion = PoseDiffusion(config.model) if self.denoiser.diffusion else None
        self.image_context = ImageContext(config.model) if config.model.uses_image else None

    @property
    def device(self) -> torch.device:
        """Where the weights are (``lifter.to(device)`` moves them)."""
        return next(self.parameters()).device

    def encode(self, pose_2d: torch.Tensor, visible: torch.Tensor | None = None,
               images: torch.Tensor | None = None, crop_joints: torch.Tensor | None = None) -> torch.Tensor:
        """The per-frame context (B, C, J, d): the pose channel and, for an image model, the
        visual channels of (B, 3, H, W) normalised crops sampled at (B, J, 2) grid joints."""
        visual = None
        if self.image_context is not None:
            if images is None or crop_joints is None:
                raise ValueError(f"this model (context {self.config.model.context!r}) needs images and crop_joints")
            visual = self.image_context(images, crop_joints)
        return self.denoiser.encode_context(pose_2d, visible, visual)

    def forward(self, pose_2d: torch.Tensor, pose_3d: torch.Tensor, generator: torch.Generator | None = None,
                visible: torch.Tensor | None = None, images: torch.Tensor | None = None,
                crop_joints: torch.Tensor | None = None) -> torch.Tensor:
        """The training loss (forward is the loss so that DDP can wrap the lifter)."""
        return self.loss(pose_2d, pose_3d, generator, visible, images, crop_joints)

    def loss(self, pose_2d: torch.Tensor, pose_3d: torch.Tensor, generator: torch.Generator | None = None,
             visible: torch.Tensor | None = None, images: torch.Tensor | None = None,
             crop_joints: torch.Tensor | None = None) -> torch.Tensor:
        """Training loss: the diffusion's on the noise or the clean pose (by ``prediction_type``
        and ``diffusion_loss``) or MPJPE in metres (twin). ``visible``
        (B, J) bool hides joints of the 2D input; the 3D target keeps them all."""
        ctx = self.encode(pose_2d, visible, images, crop_joints)
        if self.diffusion is not None:
            return self.diffusion.loss(self.denoiser, ctx, pose_3d, generator)
        pred = self.denoiser(ctx) / self.config.model.pose_scale
        return torch.linalg.norm(pred - pose_3d, dim=-1).mean()

    @torch.no_grad()
    def sample(self, pose_2d: torch.Tensor, hypotheses: int = 20, steps: int = 20,
               generator: torch.Generator | None = None, return_trajectory: bool = False,
               visible: torch.Tensor | None = None, images: torch.Tensor | None = None,
               crop_joints: torch.Tensor | None = None, noise: torch.Tensor | None = None):
        """(B, J, 2) normalised 2D [, (B, J) bool visibility] [, crops and their joints, see
        :meth:`encode`] -> (B, H, J, 3) root-relative camera-frame metres, from ``noise``
        (B, H, J, 3) or noise drawn with ``generator`` (on the generator's device, then moved:
        a CPU generator draws the same noise whatever device the model is on). The context
        (the backbone included) is computed once per frame, for every step. The inputs may be
        on any device; the model runs on its own and the result comes back on ``pose_2d``'s."""
        back, dev = pose_2d.device, self.device
        pose_2d, visible, images, crop_joints = (None if t is None else to_device(t, dev)
                                                 for t in (pose_2d, visible, images, crop_joints))
        with autocast(dev):  # bf16 on a GPU that has it; the DDIM update itself stays in fp32
            ctx = self.encode(pose_2d, visible, images, crop_joints)
            if self.diffusion is None:
                pose = root_relative((self.denoiser(ctx).float() / self.config.model.pose_scale)[:, None]).to(back)
                return (pose, pose[None]) if return_trajectory else pose
            out = self.diffusion.sample(self.denoiser, ctx, hypotheses, steps, generator, return_trajectory, noise)
        if return_trajectory:
            return root_relative(out[0]).to(back), root_relative(out[1]).to(back)
        return root_relative(out).to(back)

    def sample_numpy(self, pose_2d: np.ndarray, hypotheses: int, steps: int, seed: int = 0,
                     batch_size: int = 64, progress: str | None = None,
                     visible: np.ndarray | None = None, images: np.ndarray | None = None,
                     crop_joints: np.ndarray | None = None) -> np.ndarray:
        """:meth:`sample` over a (N, J, 2) array [and (N, J) bool visibility; for an image
        model (N, 3, H, W) normalised crops and (N, J, 2) grid joints] in batches
        (:func:`~snappose3d.diffusion.ddim.sample_batched`, seeded with ``seed``):
        (N, H, J, 3) float64 metres. ``progress`` labels a progress bar (None: no bar)."""
        dev = self.device

        def rows(a, sl, dtype=np.float32):
            return None if a is None else to_device(torch.as_tensor(np.asarray(a[sl], dtype=dtype)), dev)

        def run(sl: slice, noise: np.ndarray) -> np.ndarray:
            out = self.sample(rows(pose_2d, sl), noise.shape[1], steps, visible=rows(visible, sl, bool),
                              images=rows(images, sl), crop_joints=rows(crop_joints, sl),
                              noise=to_device(torch.from_numpy(noise), dev))
            return out.float().cpu().numpy()
        # The twin gives one pose whatever the noise: it is drawn only to keep one code path.
        h = hypotheses if self.diffusion is not None else 1
        return sample_batched(run, len(pose_2d), h, self.config.model.num_joints, seed, batch_size, progress)
