"""Diffusion over 3D poses with diffusers' schedulers: DDPM noising for training,
DDIM for sampling H hypotheses in K steps.

The H hypotheses of a frame form one batch with the frame's context repeated, so the
context (the expensive part once images are in) is computed once per frame and reused
for every step. DDIM runs with eta = 0, so a hypothesis is a deterministic function of
its starting noise: the seeded generator makes sampling reproducible.
"""
from __future__ import annotations

import torch
from diffusers import DDIMScheduler, DDPMScheduler

from ..models.config import ModelConfig
from ..models.denoiser import Denoiser

CLIP_M = 1.5


class PoseDiffusion:
    """Training loss and sampler for one :class:`Denoiser` configuration."""

    def __init__(self, cfg: ModelConfig):
        self.cfg = cfg
        self.train_scheduler = DDPMScheduler(num_train_timesteps=cfg.train_timesteps,
                                             beta_schedule=cfg.beta_schedule, clip_sample=False,
                                             prediction_type=cfg.prediction_type)

    def sampling_scheduler(self, steps: int) -> DDIMScheduler:
        # A fresh scheduler per call: set_timesteps mutates it, and callers may interleave.
        # The clean-pose estimate is clipped to +-CLIP_M metres (no joint lies farther from the
        # pelvis): at the noisiest steps alpha_bar is tiny and an unclipped estimate can explode.
        sched = DDIMScheduler(num_train_timesteps=self.cfg.train_timesteps, beta_schedule=self.cfg.beta_schedule,
                              clip_sample=True, clip_sample_range=CLIP_M * self.cfg.pose_scale,
                              set_alpha_to_one=True, timestep_spacing="trailing",
                              prediction_type=self.cfg.prediction_type)
        sched.set_timesteps(steps)
        return sched

    def loss(self, model: Denoiser, context: torch.Tensor, pose_3d: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """MSE on the noise (or, with prediction_type "sample", on the clean pose) at a random
        timestep per sample. pose_3d (B, J, 3) metres."""
        x0 = pose_3d * self.cfg.pose_scale
        noise = torch.randn(x0.shape, generator=generator, dtype=x0.dtype, device=x0.device)
        t = torch.randint(0, self.cfg.train_timesteps, (x0.shape[0],), generator=generator, device=x0.device)
        x_t = self.train_scheduler.add_noise(x0, noise, t)
        target = noise if self.cfg.prediction_type == "epsilon" else x0
        return torch.mean((model(context, x_t, t) - target) ** 2)

    @torch.no_grad()
    def sample(self, model: Denoiser, context: torch.Tensor, hypotheses: int, steps: int,
               generator: torch.Generator | None = None, return_trajectory: bool = False):
        """context (B, C, J, d) -> hypotheses (B, H, J, 3) in metres.

        With ``return_trajectory`` also returns the predicted clean pose after every
        step, (K, B, H, J, 3).
        """
        if hypotheses < 1 or steps < 1:
            raise ValueError(f"hypotheses and steps must be >= 1, got {hypotheses} and {steps}")
        b, _, j, _ = context.shape
        ctx = context.repeat_interleave(hypotheses, dim=0)
        x = torch.randn((b * hypotheses, j, 3), generator=generator, dtype=context.dtype).to(context.device)
        sched = self.sampling_scheduler(steps)
        trajectory = []
        for t in sched.timesteps:
            pred = model(ctx, x, t.expand(b * hypotheses).to(context.device))
            out = sched.step(pred, t, x, eta=0.0)
            x = out.prev_sample
            if return_trajectory:
                trajectory.append(out.pred_original_sample.reshape(b, hypotheses, j, 3) / self.cfg.pose_scale)
        poses = x.reshape(b, hypotheses, j, 3) / self.cfg.pose_scale
        if return_trajectory:
            return poses, torch.stack(trajectory)
        return poses
