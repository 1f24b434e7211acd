"""snappose3d: single-frame 3D human pose estimation by diffusion (SnapPose3D)."""
from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["SnapPose3D", "LiftResult", "__version__"]


def __getattr__(name: str):
    # Lazy, so that `snappose3d --help` and the geometry modules do not import torch.
    if name in ("SnapPose3D", "LiftResult"):
        from .inference import api
        return getattr(api, name)
    raise AttributeError(name)
