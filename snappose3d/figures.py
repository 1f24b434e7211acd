"""Every figure in one module: a lifted pose beside its 2D (the demo's and the evaluation's
panels, predict's pictures), and an evaluation's sweeps, confidence curve and DDIM steps.
Plain arrays in (poses in metres, camera frame; 2D in pixels), files or RGB arrays out."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .skeleton import BONES, JOINT_NAMES, LEFT, RIGHT  # noqa: E402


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


def _segments(poses: np.ndarray) -> np.ndarray:
    """(..., 17, D) -> (n, 2, D) bone segments, for line collections."""
    p = np.asarray(poses).reshape(-1, *poses.shape[-2:])
    return np.concatenate([p[:, [a, b]] for a, b in BONES])


def render_people(image: np.ndarray, people: list[dict], size_in: tuple[float, float] = (12.0, 6.0),
                  dpi: int = 100) -> np.ndarray:
    """The frame with each person's 2D pose and number, beside one 3D view in which the
    lifted people stand 1 m apart in their left-to-right image order, each with the cloud
    of their hypotheses. ``people`` holds the per-person dicts of ``snappose3d predict``
    (``keypoints_2d``, ``visible``, ``pose_3d``, ``hypotheses``; ``pose_3d`` None when not
    lifted). Returns an RGB uint8 image of ``size_in`` x ``dpi`` pixels."""
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    colours = [_bone_colour(c) for _, c in BONES]
    fig = plt.figure(figsize=size_in, dpi=dpi)
    ax = fig.add_axes((0.0, 0.0, 0.5, 1.0))
    ax.imshow(image)
    ax.set_axis_off()
    # (number, person) of the lifted, left to right in the image: their order in the 3D view
    lifted = sorted(((n, p) for n, p in enumerate(people, start=1) if p["pose_3d"] is not None),
                    key=lambda np_: np_[1]["box"][0])
    for n, p in enumerate(people, start=1):
        k = np.array([[np.nan, np.nan] if v is None else v for v in p["keypoints_2d"]], dtype=float)
        k[~np.asarray(p["visible"], bool)] = np.nan  # hidden joints are not drawn
        ax.add_collection(LineCollection(_segments(k), colors=colours, linewidths=2))
        x0, y0 = p["box"][:2]
        ax.text(x0, y0, str(n), color="w", fontsize=12, weight="bold", va="bottom",
                bbox={"facecolor": "k", "alpha": 0.6, "pad": 1})
    ax3 = fig.add_axes((0.5, 0.0, 0.5, 1.0), projection="3d")
    half = max(1.0, 0.5 * len(lifted) + 0.25)
    for i, (number, p) in enumerate(lifted):
        shift = np.array([(i - (len(lifted) - 1) / 2) * 1.0, 0.0, 0.0])
        hyps = _to_plot(np.asarray(p["hypotheses"]) + shift)
        ax3.add_collection3d(Line3DCollection(_segments(hyps), colors="0.6", linewidths=0.5, alpha=0.35))
        pose = _to_plot(np.asarray(p["pose_3d"]) + shift)
        ax3.add_collection3d(Line3DCollection(_segments(pose), colors=colours, linewidths=2.5))
        ax3.text(*pose[JOINT_NAMES.index("head")], str(number), fontsize=12, weight="bold")
    ax3.set_xlim(-half, half)
    ax3.set_ylim(-half, half)
    ax3.set_zlim(-1.0, 1.0)
    ax3.set_box_aspect((2 * half, 2 * half, 2.0))
    ax3.view_init(elev=15, azim=-80)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("depth (m)")
    ax3.set_zlabel("up (m)")
    n_lifted = f"{len(lifted)} of {len(people)} lifted" if len(lifted) != len(people) else f"{len(people)} lifted"
    ax3.set_title(f"3D, root-relative; grey: hypotheses ({n_lifted})" if people else "no person found")
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return rgb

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
