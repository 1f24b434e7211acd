"""Diffusion over 3D poses: DDPM noising for training (diffusers' scheduler), DDIM for
sampling H hypotheses in K steps (:mod:`.ddim`, shared with the ONNX Runtime lifter).

The H hypotheses of a frame form one batch with the frame's context repeated, so the
context (the expensive part once images are in) is computed once per frame and reused
for every step. DDIM runs with eta = 0, so a hypothesis is a deterministic function of
its starting noise: the seeded generator makes sampling reproducible.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import torch
from diffusers import DDPMScheduler

from .ddim import DDIM, sample_loop

Denoiser = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]  # (context, x_t, t) -> prediction


class DiffusionConfig(Protocol):
    """What the diffusion needs of a model configuration (``models.config.ModelConfig`` has it)."""

    train_timesteps: int
    beta_schedule: str
    prediction_type: str
    diffusion_loss: str
    pose_scale: float

    def sampler(self, steps: int) -> DDIM: ...


class PoseDiffusion:
    """Training loss and sampler of a denoiser for one model configuration."""

    def __init__(self, cfg: DiffusionConfig):
        self.cfg = cfg
        self.train_scheduler = DDPMScheduler(num_train_timesteps=cfg.train_timesteps,
                                             beta_schedule=cfg.beta_schedule, clip_sample=False,
                                             prediction_type=cfg.prediction_type)

    def loss(self, model: Denoiser, context: torch.Tensor, pose_3d: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """The loss on the noise (or, with prediction_type "sample", on the clean pose) at a random
        timestep per sample: the MSE, or with diffusion_loss "mpjpe" the mean joint distance
        in metres. pose_3d (B, J, 3) metres."""
        x0 = pose_3d * self.cfg.pose_scale
        # Drawn where the generator is (the trainer's stay on the CPU), then moved: the same
        # seed gives the same noise and timesteps on any device.
        at = _draw_device(generator)
        noise = torch.randn(x0.shape, generator=generator, dtype=torch.float32, device=at).to(x0.device)
        t = torch.randint(0, self.cfg.train_timesteps, (x0.shape[0],), generator=generator, device=at).to(x0.device)
        x_t = self.train_scheduler.add_noise(x0, noise, t)
        target = noise if self.cfg.prediction_type == "epsilon" else x0
        pred = model(context, x_t, t).float()  # in fp32 under autocast too
        if self.cfg.diffusion_loss == "mpjpe":
            return torch.linalg.norm(pred - target, dim=-1).mean() / self.cfg.pose_scale
        return torch.mean((pred - target) ** 2)

    @torch.no_grad()
    def sample(self, model: Denoiser, context: torch.Tensor, hypotheses: int, steps: int,
               generator: torch.Generator | None = None, return_trajectory: bool = False,
               noise: torch.Tensor | None = None):
        """context (B, C, J, d) -> hypotheses (B, H, J, 3) in metres, from ``noise`` (B, H, J, 3)
        or, without it, from noise drawn with ``generator``.

        With ``return_trajectory`` also returns the predicted clean pose after every
        step, (K, B, H, J, 3).
        """
        if hypotheses < 1 or steps < 1:
            raise ValueError(f"hypotheses and steps must be >= 1, got {hypotheses} and {steps}")
        b, _, j, _ = context.shape
        ctx = context.repeat_interleave(hypotheses, dim=0)
        if noise is None:
            noise = torch.randn((b, hypotheses, j, 3), generator=generator, dtype=torch.float32,
                                device=_draw_device(generator))
        # x and the DDIM update stay fp32 when the model runs under bf16 autocast.
        x = noise.reshape(b * hypotheses, j, 3).to(device=context.device, dtype=torch.float32)
        steps_x0: list[torch.Tensor] = []
        x = sample_loop(lambda x_t, t: model(ctx, x_t, torch.full((b * hypotheses,), t, device=context.device)).float(),
                        x, self.cfg.sampler(steps), steps_x0 if return_trajectory else None)
        poses = x.reshape(b, hypotheses, j, 3) / self.cfg.pose_scale
        if return_trajectory:
            return poses, torch.stack(steps_x0).reshape(len(steps_x0), b, hypotheses, j, 3) / self.cfg.pose_scale
        return poses


def _draw_device(generator: torch.Generator | None) -> torch.device:
    """Where random draws with ``generator`` are made: its own device (the CPU without one)."""
    return generator.device if generator is not None else torch.device("cpu")
