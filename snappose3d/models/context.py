"""Visual context: HRNet features sampled around each joint by Deformable Context Extraction.

Shapes: B frames, J joints, L = 4 feature levels, d = ``dim``. :class:`ImageContext` maps a
(B, 3, H, W) crop and the (B, J, 2) joints in the crop's grid coordinates ([-1, 1], see
:func:`snappose3d.data.crops.grid_coords`) to (B, L, J, d): one context channel per level,
which the denoiser takes beside the pose channel.

Deformable Context Extraction follows Zhao et al. (NeurIPS 2023, "A Single 2D Pose with
Context is Worth Hundreds for 3D Human Pose Estimation") in what it computes per joint:
the joint's 2D location is the reference point; its query predicts, per head, sampling
offsets around that point and softmax weights over the points; values are bilinearly
sampled from a 1x1-projected feature map, weighted, summed and projected to d. Where we
differ, following SnapPose3D's text: Zhao et al. sample every level for one output per
joint (multi-scale deformable attention, several layers); SnapPose3D keeps the levels
apart, so each level here has its own projection, offsets and weights and gives its own
channel, in one layer. The query is the feature at the joint plus a learned joint
embedding (Zhao et al. start from the pose tokens; in SnapPose3D the pose has its own
channel). Offsets are in units of the level's feature cells and start on a ring (as in
deformable DETR), so that an untrained module already looks around the joint.

Reference points use grid_sample's align_corners=False grid, which places cell i of a
stride-s level at input pixel s*i + (s-1)/2; HRNet's strided convolutions centre it at s*i,
so the reference point reads (s-1)/2 px off the joint: a constant shift that the offsets'
learned biases can absorb (README, "The image branch").
"""
from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .backbone import HRNetBackbone
from .config import ModelConfig


def sample_at(maps: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Bilinear samples of (B, C, H, W) ``maps`` at (B, N, 2) grid points -> (B, N, C);
    zero outside the map."""
    out = F.grid_sample(maps, points[:, :, None, :].to(maps.dtype), mode="bilinear",
                        padding_mode="zeros", align_corners=False)
    return out[..., 0].transpose(1, 2)


class DeformableLevel(nn.Module):
    """Deformable sampling of one feature level for J joint queries -> (B, J, d)."""

    def __init__(self, in_channels: int, num_joints: int, dim: int, heads: int, points: int):
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} must be divisible by the {heads} DCE heads")
        self.heads, self.points = heads, points
        self.value = nn.Conv2d(in_channels, dim, 1)
        self.joint_embed = nn.Parameter(torch.zeros(1, num_joints, dim))
        self.norm = nn.LayerNorm(dim)
        self.offsets = nn.Linear(dim, heads * points * 2)
        self.weights = nn.Linear(dim, heads * points)
        self.out = nn.Linear(dim, dim)
        nn.init.normal_(self.joint_embed, std=0.02)
        nn.init.zeros_(self.offsets.weight)
        angle = torch.arange(heads, dtype=torch.float32) * (2 * math.pi / heads)
        ring = torch.stack([angle.cos(), angle.sin()], -1)[:, None, :] * torch.arange(1, points + 1)[None, :, None]
        with torch.no_grad():
            self.offsets.bias.copy_(ring.flatten())
        nn.init.zeros_(self.weights.weight)
        nn.init.zeros_(self.weights.bias)

    def forward(self, features: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
        b, _, h, w = features.shape
        j = joints.shape[1]
        hd, p = self.heads, self.points
        values = self.value(features)  # (B, d, H, W)
        query = self.norm(sample_at(values, joints) + self.joint_embed)  # (B, J, d)
        cell = torch.tensor([2.0 / w, 2.0 / h], device=joints.device, dtype=joints.dtype)
        offsets = self.offsets(query).view(b, j, hd, p, 2) * cell
        where = joints[:, :, None, None, :] + offsets  # (B, J, heads, P, 2)
        weights = self.weights(query).view(b, j, hd, p).softmax(-1)
        d = values.shape[1]
        per_head = values.view(b * hd, d // hd, h, w)
        grid = where.permute(0, 2, 1, 3, 4).reshape(b * hd, j * p, 2)
        sampled = sample_at(per_head, grid).view(b, hd, j, p, d // hd)  # (B, heads, J, P, d/heads)
        mixed = (sampled * weights.permute(0, 2, 1, 3)[..., None]).sum(3)  # (B, heads, J, d/heads)
        return self.out(mixed.permute(0, 2, 1, 3).reshape(b, j, d))


class DeformableContext(nn.Module):
    """One :class:`DeformableLevel` per feature level: L maps -> (B, L, J, d)."""

    def __init__(self, in_channels: Sequence[int], num_joints: int, dim: int, heads: int = 4, points: int = 4):
        super().__init__()
        self.levels = nn.ModuleList(DeformableLevel(c, num_joints, dim, heads, points) for c in in_channels)

    def forward(self, features: Sequence[torch.Tensor], joints: torch.Tensor) -> torch.Tensor:
        if len(features) != len(self.levels):
            raise ValueError(f"expected {len(self.levels)} feature levels, got {len(features)}")
        return torch.stack([lvl(f, joints) for lvl, f in zip(self.levels, features)], dim=1)


class ImageContext(nn.Module):
    """The image branch: backbone, then deformable context extraction."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.backbone = HRNetBackbone(cfg.backbone, frozen=cfg.backbone_frozen)
        self.dce = DeformableContext(self.backbone.channels, cfg.num_joints, cfg.dim, cfg.dce_heads, cfg.dce_points)

    @property
    def num_levels(self) -> int:
        return len(self.backbone.channels)

    def forward(self, images: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) normalised crops, (B, J, 2) grid coordinates -> (B, L, J, d)."""
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be (B, 3, H, W), got {tuple(images.shape)}")
        if joints.shape[0] != images.shape[0] or joints.shape[-1] != 2:
            raise ValueError(f"joints must be (B, J, 2) for {images.shape[0]} images, got {tuple(joints.shape)}")
        return self.dce(self.backbone(images), joints)
