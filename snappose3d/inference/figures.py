"""Pictures of lifted poses: the 2D input beside the 3D pose and its cloud of hypotheses."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..skeleton import BONES, LEFT, RIGHT  # noqa: E402


def _bone_colour(child: int) -> str:
    return "tab:red" if child in RIGHT else "tab:blue" if child in LEFT else "0.3"


def _to_plot(p: np.ndarray) -> np.ndarray:
    """Camera frame (x right, y down, z forward) -> plot axes (x, depth, up)."""
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def draw_2d(ax, k2d: np.ndarray, image_size: tuple[float, float], image: np.ndarray | None = None) -> None:
    if image is not None:
        ax.imshow(image)
    for p, c in BONES:
        ax.plot(*k2d[[p, c]].T, color=_bone_colour(c), lw=2)
    ax.scatter(*k2d.T, s=8, c="k", zorder=3)
    ax.set_xlim(0, image_size[0])
    ax.set_ylim(image_size[1], 0)
    ax.set_aspect("equal")
    ax.set_title("2D input (px)")


def draw_3d(ax, pose: np.ndarray, hypotheses: np.ndarray | None = None, gt: np.ndarray | None = None,
            title: str = "3D (m)") -> None:
    if hypotheses is not None:
        for hyp in _to_plot(hypotheses):
            for p, c in BONES:
                ax.plot(*hyp[[p, c]].T, color="0.6", lw=0.5, alpha=0.35)
    if gt is not None:
        g = _to_plot(gt)
        for p, c in BONES:
            ax.plot(*g[[p, c]].T, color="tab:green", lw=1.5, ls="--")
    q = _to_plot(pose)
    for p, c in BONES:
        ax.plot(*q[[p, c]].T, color=_bone_colour(c), lw=2.5)
    r = 1.0
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_zlim(-r, r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x")
    ax.set_ylabel("depth")
    ax.set_zlabel("up")
    ax.set_title(title)


def save_panels(path: str | Path, k2d: np.ndarray, image_size, pose: np.ndarray, hypotheses: np.ndarray,
                gt: np.ndarray | None = None, labels: list[str] | None = None) -> None:
    """One row per frame: 2D input, then the 3D pose (coloured), hypotheses (grey), ground truth (green dashes)."""
    n = len(k2d)
    fig = plt.figure(figsize=(8, 4 * n))
    for i in range(n):
        ax = fig.add_subplot(n, 2, 2 * i + 1)
        draw_2d(ax, k2d[i], image_size[i] if np.ndim(image_size) == 2 else image_size)
        if labels:
            ax.set_title(labels[i], fontsize=8)
        ax3 = fig.add_subplot(n, 2, 2 * i + 2, projection="3d")
        draw_3d(ax3, pose[i], hypotheses[i], None if gt is None else gt[i],
                title=f"3D, {hypotheses.shape[1]} hypotheses (m)")
        ax3.view_init(elev=15, azim=-70)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
