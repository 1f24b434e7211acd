"""Figures of an evaluation: the H and K sweeps, the confidence curve, qualitative poses
and the pose after each DDIM step."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..inference.figures import draw_3d  # noqa: E402


def plot_h_sweep(sweep: dict, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for key, label in (("average", "A"), ("median", "M"), ("best_pose", "B (oracle)")):
        ax.plot(sweep["H"], sweep[key], marker="o", label=label)
    ax.set_xscale("log")
    ax.set_xlabel("hypotheses H")
    ax.set_ylabel("MPJPE (mm)")
    ax.set_title(f"MPJPE vs number of hypotheses (K = {sweep['steps']})")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_k_sweep(sweep: dict, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(sweep["K"], sweep["median"], marker="o", color="tab:blue")
    ax.set_xscale("log")
    ax.set_xlabel("DDIM steps K")
    ax.set_ylabel("MPJPE, M (mm)", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(sweep["K"], np.asarray(sweep["seconds_per_frame"]) * 1000, marker="s", color="tab:red")
    ax2.set_ylabel("ms per frame", color="tab:red")
    ax.set_title(f"MPJPE and time vs steps (H = {sweep['hypotheses']})")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_confidence(curve: dict, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(np.asarray(curve["recall"]) * 100, curve["mpjpe_mm"], marker="o")
    ax.set_xlabel("recall: most confident frames kept (%)")
    ax.set_ylabel("MPJPE, M (mm)")
    ax.set_title(f"Confidence vs error (Spearman {curve['spearman']:.2f})")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_ddim_steps(trajectory: np.ndarray, gt: np.ndarray, path: Path) -> None:
    """trajectory (K, H, 17, 3) metres: the clean-pose estimate after each step, one frame."""
    k = trajectory.shape[0]
    cols = min(k, 5)
    rows = int(np.ceil(k / cols))
    fig = plt.figure(figsize=(3 * cols, 3 * rows))
    for i in range(k):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        draw_3d(ax, np.median(trajectory[i], axis=0), trajectory[i], gt, title=f"step {i + 1}/{k}")
        ax.view_init(elev=15, azim=-70)
        ax.set_xticklabels([])
        ax.set_yticklabels([])
        ax.set_zticklabels([])
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)
