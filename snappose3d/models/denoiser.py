"""The SnapPose3D denoiser: Pose-to-Context then Joint-to-Joint attention.

Shapes: B frames (or frames x hypotheses), J joints, C context channels, d = ``dim``.
The context (B, C, J, d) is computed once per frame by :meth:`Denoiser.encode_context`
and reused for every diffusion step. The noisy pose (B, J, 3) is projected to d and
appended as one more channel (c = C + 1); a timestep embedding is added. Pose-to-Context
attention treats each channel as a token of size J*d; Joint-to-Joint attention treats
each joint as a token of size c*d; a linear head maps every joint to 3 values (the
noise). The deterministic twin (``objective = "regression"``) has no noisy channel and
no timestep, and its head gives the 3D pose itself.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from .config import ModelConfig


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding of (B,) integer timesteps -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


def _encoder(width: int, heads: int, layers: int, cfg: ModelConfig) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(width, heads, int(width * cfg.mlp_ratio), cfg.dropout,
                                       activation="gelu", batch_first=True, norm_first=True)
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


class Denoiser(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        d, j = cfg.dim, cfg.num_joints
        self.diffusion = cfg.objective == "diffusion"
        self.channels = cfg.context_channels + (1 if self.diffusion else 0)
        if cfg.uses_pose:
            self.pose2d_proj = nn.Linear(2, d)
        if cfg.visibility:
            self.mask_token = nn.Parameter(torch.zeros(d))
        self.joint_embed = nn.Parameter(torch.zeros(1, 1, j, d))
        self.channel_embed = nn.Parameter(torch.zeros(1, self.channels, 1, d))
        if self.diffusion:
            self.noisy_proj = nn.Linear(3, d)
            self.time_mlp = nn.Sequential(nn.Linear(d, d * 4), nn.GELU(), nn.Linear(d * 4, d))
        self.p2c = _encoder(j * d, cfg.p2c_heads, cfg.p2c_layers, cfg)
        j2j_width = self.channels * d
        heads = cfg.j2j_heads if j2j_width % cfg.j2j_heads == 0 else 1
        self.j2j = _encoder(j2j_width, heads, cfg.j2j_layers, cfg)
        self.norm = nn.LayerNorm(j2j_width)
        self.head = nn.Linear(j2j_width, 3)
        nn.init.normal_(self.joint_embed, std=0.02)
        nn.init.normal_(self.channel_embed, std=0.02)

    def encode_context(self, pose_2d: torch.Tensor, visible: torch.Tensor | None = None,
                       visual: torch.Tensor | None = None) -> torch.Tensor:
        """(B, J, 2) screen-normalised 2D [, (B, J) bool visibility] [, (B, L, J, d) visual
        channels from the image branch] -> (B, C, J, d): the pose channel first (unless the
        model is context-only), then the visual ones. A hidden joint's coordinates are
        ignored (they may be NaN): its pose-channel entry is the learned mask token."""
        channels = []
        if self.cfg.uses_pose:
            channels.append(self._pose_channel(pose_2d, visible))
        if visual is not None:
            channels.append(visual)
        ctx = torch.cat(channels, dim=1) if channels else None
        if ctx is None or ctx.shape[1] != self.cfg.context_channels:
            got = 0 if ctx is None else ctx.shape[1]
            raise ValueError(f"model expects {self.cfg.context_channels} context channels ({self.cfg.context}), got {got}")
        return ctx

    def _pose_channel(self, pose_2d: torch.Tensor, visible: torch.Tensor | None) -> torch.Tensor:
        if visible is not None and not bool(visible.all()):
            if not self.cfg.visibility:
                raise ValueError("this model was trained without a visibility mask and needs every joint visible")
            hidden = ~visible.bool()[..., None]
            proj = self.pose2d_proj(pose_2d.masked_fill(hidden, 0.0))
            return torch.where(hidden, self.mask_token.to(proj.dtype), proj)[:, None]
        return self.pose2d_proj(pose_2d)[:, None]

    def forward(self, context: torch.Tensor, x_t: torch.Tensor | None = None,
                t: torch.Tensor | None = None) -> torch.Tensor:
        """context (B, C, J, d), x_t (B, J, 3), t (B,) -> (B, J, 3) predicted noise
        (or, for the twin, called with context alone, the scaled 3D pose)."""
        b, _, j, d = context.shape
        tokens = context
        if self.diffusion:
            tokens = torch.cat([context, self.noisy_proj(x_t)[:, None]], dim=1)
            tokens = tokens + self.time_mlp(timestep_embedding(t, d))[:, None, None, :]
        tokens = tokens + self.joint_embed + self.channel_embed
        c = tokens.shape[1]
        tokens = self.p2c(tokens.reshape(b, c, j * d)).reshape(b, c, j, d)
        tokens = tokens.permute(0, 2, 1, 3).reshape(b, j, c * d)
        return self.head(self.norm(self.j2j(tokens)))


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
