"""HRNet image features at 4 resolutions (strides 4, 8, 16, 32), built with timm.

timm's ``hrnet_w32`` (``features_only=True, feature_location=''``) has the same module
names as the official pose HRNet (``pose_hrnet_w32_256x192.pth``, Sun et al. 2019), so
the official state dict maps onto it key for key, with two exceptions:

- ``final_layer.*`` (the official 17-heatmap 1x1 conv head) has no counterpart and is
  dropped;
- the official last stage-4 module fuses into the highest resolution only
  (``multi_scale_output=False``), while timm's also fuses into the three coarser ones
  (``stage4.2.fuse_layers.{1,2,3}.*``). Those layers would stay random, so they are
  removed here: level 0 is the official fused stride-4 output, levels 1..3 are the
  coarser branch outputs of that module taken *before* its fuse.

With that, :func:`load_official_hrnet` loads an official checkpoint with no missing and
no unexpected backbone keys. The backbone is frozen by default (``requires_grad`` off,
batch-norm statistics fixed), as the paper trains only what follows it.
"""
from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

# The official checkpoint's keypoint head: ignored when loading.
OFFICIAL_HEAD_PREFIX = "final_layer."


class HRNetBackbone(nn.Module):
    """(B, 3, H, W) ImageNet-normalised images -> 4 maps (B, C_l, H / 4 / 2^l, W / 4 / 2^l)."""

    def __init__(self, name: str = "hrnet_w32", frozen: bool = True):
        super().__init__()
        import timm

        net = timm.create_model(name, pretrained=False, features_only=True, feature_location="",
                                out_indices=(1, 2, 3, 4))
        last = net.stage4[-1]
        last.fuse_layers = last.fuse_layers[:1]  # keep only the fuse into stride 4 (official layout)
        self.net = net
        self.channels: tuple[int, ...] = tuple(net.feature_info.channels())
        self.frozen = frozen
        if frozen:
            self.requires_grad_(False)

    def train(self, mode: bool = True) -> "HRNetBackbone":
        # A frozen backbone keeps its batch-norm statistics even while the rest trains.
        return super().train(mode and not self.frozen)

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        n = self.net
        x = n.act1(n.bn1(n.conv1(images)))
        x = n.act2(n.bn2(n.conv2(x)))
        x = n.layer1(x)
        xl = [t(x) for t in n.transition1]
        yl = n.stage2(xl)
        xl = [t(yl[-1]) if not isinstance(t, nn.Identity) else yl[i] for i, t in enumerate(n.transition2)]
        yl = n.stage3(xl)
        xl = [t(yl[-1]) if not isinstance(t, nn.Identity) else yl[i] for i, t in enumerate(n.transition3)]
        for module in n.stage4[:-1]:
            xl = module(list(xl))  # timm's module writes into the list it is given
        last = n.stage4[-1]
        branches = [b(x) for b, x in zip(last.branches, xl)]
        fused = sum(f(branches[j]) for j, f in enumerate(last.fuse_layers[0]))
        return [last.fuse_act(fused), *branches[1:]]


def official_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """An official pose-HRNet checkpoint's tensors, unwrapped from ``{'state_dict': ...}``
    and from DataParallel's ``module.`` prefix."""
    obj = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise ValueError(f"{path}: not a state dict of tensors")
    return {k[len("module."):] if k.startswith("module.") else k: v for k, v in obj.items()}


def load_official_hrnet(backbone: HRNetBackbone, path: str | Path) -> None:
    """Load ``pose_hrnet_w32_256x192.pth`` (or another official pose-HRNet of the same
    width) into ``backbone``; any missing, unexpected or mis-shaped key is an error."""
    sd = {k: v for k, v in official_state_dict(path).items() if not k.startswith(OFFICIAL_HEAD_PREFIX)}
    ours = backbone.net.state_dict()
    missing = sorted(set(ours) - set(sd))
    unexpected = sorted(set(sd) - set(ours))
    shapes = sorted(k for k in set(ours) & set(sd) if ours[k].shape != sd[k].shape)
    if missing or unexpected or shapes:
        def show(keys: list[str]) -> str:
            return ", ".join(keys[:5]) + (f" (+{len(keys) - 5} more)" if len(keys) > 5 else "")
        raise ValueError(f"{path}: not an official pose-HRNet of this width: missing [{show(missing)}], "
                         f"unexpected [{show(unexpected)}], shape mismatch [{show(shapes)}]")
    backbone.net.load_state_dict(sd, strict=True)
