"""The Python API: ``SnapPose3D.load().lift(keypoints_2d, image_size=(w, h))``."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import aggregation as agg
from ..camera import normalize_screen
from ..models.checkpoint import load_lifter
from ..models.lifter import Lifter
from ..skeleton import JOINT_NAMES, LAYOUTS, convert

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "snappose3d_cpu.safetensors"
DEFAULT_TWIN_WEIGHTS = WEIGHTS_DIR / "snappose3d_cpu_twin.safetensors"
# Keypoints may leave the image (a cropped limb) but not by more than this fraction of its
# size: beyond it the input is almost surely in another unit (normalised, or another image).
FAR_OUTSIDE = 0.5


@dataclass(frozen=True)
class LiftResult:
    """Lifted poses; 3D in metres, camera frame (x right, y down, z forward), root-relative."""

    pose_3d: np.ndarray  # (N, 17, 3)
    hypotheses: np.ndarray  # (N, H, 17, 3)
    joint_std: np.ndarray  # (N, 17) metres
    confidence: np.ndarray  # (N,) mean per-coordinate variance, m^2 (lower = surer)
    joint_names: tuple[str, ...] = JOINT_NAMES


class SnapPose3D:
    """A loaded lifter with input checking, batching, aggregation and confidence."""

    def __init__(self, lifter: Lifter):
        self.lifter = lifter.eval()

    @classmethod
    def load(cls, path: str | Path | None = None) -> "SnapPose3D":
        """The shipped model, or a checkpoint written by ``snappose3d train``."""
        return cls(load_lifter(DEFAULT_WEIGHTS if path is None else path))

    @property
    def is_diffusion(self) -> bool:
        return self.lifter.diffusion is not None

    def lift(self, keypoints_2d: np.ndarray, image_size: tuple[float, float], hypotheses: int = 20,
             steps: int = 20, aggregation: str = "median", seed: int = 0, layout: str = "h36m",
             intrinsics: tuple[tuple[float, float], tuple[float, float]] | None = None,
             batch_size: int = 256) -> LiftResult:
        """Lift (N, K, 2) pixel keypoints in ``layout`` (default the H36M 17-joint order).

        ``image_size`` is (width, height) in pixels. ``aggregation`` is average, median,
        random or (with ``intrinsics=((fx, fy), (cx, cy))``) reprojection. The same seed
        gives the same hypotheses on the same machine.
        """
        k2d = self._check_keypoints(keypoints_2d, layout)
        w, h = self._check_size(image_size)
        far = (k2d[..., 0] < -w * FAR_OUTSIDE) | (k2d[..., 0] > w * (1 + FAR_OUTSIDE)) | \
              (k2d[..., 1] < -h * FAR_OUTSIDE) | (k2d[..., 1] > h * (1 + FAR_OUTSIDE))
        if far.any():
            i, j = np.argwhere(far)[0]
            raise ValueError(f"keypoint far outside the {w:g} x {h:g} image (frame {i}, joint {JOINT_NAMES[j]}: "
                             f"{k2d[i, j].round(1).tolist()} px); are the coordinates in pixels?")
        if aggregation not in agg.AGGREGATIONS or aggregation in ("best_pose", "best_joint"):
            raise ValueError(f"aggregation must be one of average, median, random, reprojection; got {aggregation!r}")
        if aggregation == "reprojection" and intrinsics is None:
            raise ValueError("aggregation='reprojection' needs intrinsics=((fx, fy), (cx, cy))")
        if int(hypotheses) < 1 or int(steps) < 1:
            raise ValueError(f"hypotheses and steps must be >= 1, got {hypotheses} and {steps}")
        x = normalize_screen(k2d, w, h)
        hyps = self.lifter.sample_numpy(x, int(hypotheses), int(steps), int(seed), batch_size)
        f = c = None
        if intrinsics is not None:
            f, c = (np.asarray(v, dtype=np.float64) for v in intrinsics)
        pose = agg.aggregate(hyps, aggregation, seed=seed, uv=k2d, f=f, c=c)
        return LiftResult(pose_3d=pose, hypotheses=hyps, joint_std=agg.joint_spread(hyps),
                          confidence=agg.confidence(hyps))

    @staticmethod
    def _check_keypoints(keypoints_2d: np.ndarray, layout: str) -> np.ndarray:
        if layout not in LAYOUTS:
            raise ValueError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
        try:
            k = np.asarray(keypoints_2d, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"keypoints_2d is not a numeric array: {exc}") from exc
        n_src = LAYOUTS[layout].num_joints
        if k.ndim != 3 or k.shape[1:] != (n_src, 2):
            raise ValueError(f"keypoints_2d must have shape (N, {n_src}, 2) for layout {layout!r}, got {k.shape}")
        if not np.isfinite(k).all():
            bad = np.argwhere(~np.isfinite(k).all(-1))[0]
            raise ValueError(f"keypoints_2d holds NaN or infinite values (first at frame {bad[0]}, joint {bad[1]})")
        k = convert(k, layout)
        if np.isnan(k).any():
            missing = [JOINT_NAMES[j] for j in np.flatnonzero(np.isnan(k[0]).any(-1))]
            raise ValueError(f"layout {layout!r} lacks joints the lifter needs: {', '.join(missing)}")
        return k

    @staticmethod
    def _check_size(image_size) -> tuple[float, float]:
        try:
            w, h = (float(v) for v in image_size)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"image_size must be (width, height), got {image_size!r}") from exc
        if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
            raise ValueError(f"image_size must be two positive numbers, got {image_size!r}")
        return w, h
