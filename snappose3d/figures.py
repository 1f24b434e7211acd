"""Every figure in one module: a lifted pose beside its 2D (the demo's and the evaluation's
panels), predict's pictures, and an evaluation's sweeps, confidence curve and DDIM steps.
Plain arrays in (poses in metres, camera frame; 2D in pixels), files or RGB arrays out.
predict's pictures (:func:`render_people`, every frame of a video) are drawn with OpenCV, in
milliseconds where a matplotlib figure took a few hundred (``benchmarks/bench_predict.py``);
matplotlib is imported only by the figures that use it.
"""
from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np

from .skeleton import BONES, JOINT_NAMES, LEFT, RIGHT

# Bone colours of every figure, picture and viewer page: matplotlib's tab:blue (left), tab:red
# (right) and grey 0.3 (the centre line).
SIDE_COLOURS = {"left": "#1f77b4", "right": "#d62728", "centre": "#4d4d4d"}
# predict's pictures: the longer side at most this (720p for a 1080p input; encoding a 1080p
# MP4 frame costs twice as much; and twice the viewer's frames, which are then this halved, an
# exact and fast resize), the 3D panel a square of PANEL_SIDE of the picture's shorter
# side in its top-right corner, over the frame whitened by PANEL_VEIL.
PICTURE_MAX_SIDE = 1280  # px
PANEL_SIDE = 0.45
PANEL_VEIL = 0.75
# The panel's fixed view, from the front left and above (yaw about the vertical, pitch above
# the horizon, radians), orthographic, framed on FLOOR_M below the root to HEAD_ROOM_M above it,
# with a floor grid of GRID_M squares GRID_MARGIN_M wider than the people and 2 GRID_DEPTH_M deep.
PANEL_YAW, PANEL_PITCH = -0.45, 0.3
FLOOR_M, HEAD_ROOM_M = 0.9, 0.9  # about an adult's pelvis height, and room for the head above it
GRID_M, GRID_MARGIN_M, GRID_DEPTH_M = 0.5, 0.25, 0.75
# Line widths, radii and text scale for a picture whose shorter side is UNIT_PX, in proportion otherwise.
UNIT_PX = 720
BONE_PX, JOINT_PX, TEXT_SCALE = 3, 3, 0.8
NOT_LIFTED_MARK = "2D only"  # after the number of a person found but not lifted
# RGB: the joints' dots, the hypotheses (faint), the floor grid, a person not lifted (dimmed),
# the labels' box, the panel's caption.
JOINT_RGB, HYPOTHESIS_RGB, GRID_RGB = (34, 34, 34), (165, 165, 165), (200, 200, 200)
NOT_LIFTED_RGB, LABEL_RGB, CAPTION_RGB = (190, 190, 190), (0, 0, 0), (60, 60, 60)


@functools.cache
def _pyplot():
    """matplotlib's pyplot on the Agg backend (files, no display), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _bone_colour(child: int) -> str:
    return SIDE_COLOURS["right" if child in RIGHT else "left" if child in LEFT else "centre"]


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    return tuple(int(hex_colour[i:i + 2], 16) for i in (1, 3, 5))


BONE_RGB = [_rgb(_bone_colour(c)) for _, c in BONES]
BONE_ENDS = np.array(BONES)  # (16, 2): each bone's two joints, to index a pose's points by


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
    plt = _pyplot()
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


def shrink(image: np.ndarray, max_side: int) -> np.ndarray:
    """A copy of ``image`` with its longer side cut to ``max_side`` (the aspect kept): averaged
    over whole blocks of pixels first (OpenCV's integer-factor area resize), then bilinear for
    the factor left, under 2 (a general area resize costs a 1080p frame several times more)."""
    h, w = image.shape[:2]
    if max(h, w) <= max_side:
        return image.copy()
    whole = max(h, w) // max_side
    if whole >= 2:
        image = cv2.resize(image, None, fx=1 / whole, fy=1 / whole, interpolation=cv2.INTER_AREA)
        h, w = image.shape[:2]
    scale = max_side / max(h, w)
    if scale < 1:
        image = cv2.resize(image, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_LINEAR)
    return image


def person_number(person: dict, index: int) -> int:
    """The number a person goes by in every output: their ``track``; for a detector that
    numbers no one, their place in the frame (as predict's motion files and the viewer)."""
    return person["track"] if person.get("track") is not None else index


def _points(values) -> np.ndarray:
    """JSON lists (null where unknown) -> a float array, NaN where unknown."""
    return np.array(values, dtype=float)


def _label(canvas: np.ndarray, text: str, x: float, y: float, unit: float) -> None:
    """``text`` in white on a dark box whose lower-left corner is (x, y), kept inside the canvas."""
    scale, thick = TEXT_SCALE * unit, max(1, round(2 * unit))
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    pad = max(1, round(3 * unit))
    x = int(min(max(x, 0), canvas.shape[1] - tw - 2 * pad))
    y = int(min(max(y, th + base + 2 * pad), canvas.shape[0]))
    cv2.rectangle(canvas, (x, y - th - base - 2 * pad), (x + tw + 2 * pad, y), LABEL_RGB, -1)
    cv2.putText(canvas, text, (x + pad, y - base - pad), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thick,
                cv2.LINE_AA)


def _view(world: np.ndarray) -> np.ndarray:
    """Points in the panel's axes (right, up, away from the camera) -> its view: (right, up, depth)."""
    cy, sy, cp, sp = np.cos(PANEL_YAW), np.sin(PANEL_YAW), np.cos(PANEL_PITCH), np.sin(PANEL_PITCH)
    x, y, z = world[..., 0], world[..., 1], world[..., 2]
    x1, z1 = x * cy - z * sy, x * sy + z * cy
    return np.stack([x1, y * cp + z1 * sp, z1 * cp - y * sp], axis=-1)


def _camera_to_panel(points: np.ndarray) -> np.ndarray:
    """Camera-frame points (x right, y down, z forward) -> the panel's axes (right, up, away)."""
    return np.stack([points[..., 0], -points[..., 1], points[..., 2]], axis=-1)


def _panel_poses(person: dict, smoothed: bool, rotation: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """A lifted person's pose (17, 3) and hypotheses (H, 17, 3) or None as the panel draws them,
    in its axes (right, up, away from the camera), m: root-relative. With the world frame's
    ``rotation`` (3, 3, camera to world) and the person's ``pose_3d_world``, upright on the
    floor: their height above it less FLOOR_M; otherwise in the camera's orientation. With
    ``smoothed``, the smoothed pose where the person has one, the hypotheses moved along (their
    spread is the frame's)."""
    raw = _points(person["pose_3d"])
    hyps = None if person.get("hypotheses") is None else _points(person["hypotheses"]) - raw
    smooth = smoothed and person.get("pose_3d_smoothed") is not None
    if rotation is None or person.get("pose_3d_world") is None:
        pose = _camera_to_panel(_points(person["pose_3d_smoothed"]) if smooth else raw)
        return pose, None if hyps is None else pose + _camera_to_panel(hyps)
    world = _points(person["pose_3d_world_smoothed"] if smooth else person["pose_3d_world"])
    root = _points(person["root_world_smoothed"] if smooth else person["root_world"])
    pose = (world - [root[0], root[1], FLOOR_M])[:, [0, 2, 1]]  # world (x, y forward, z up) -> panel
    if hyps is not None:  # spreads of the camera frame turned into the world's, at the person's scale
        scale = (person.get("root_floor") or {}).get("scale", 1.0)
        hyps = pose + (scale * hyps @ np.asarray(rotation, float).T)[..., [0, 2, 1]]
    return pose, hyps


def _draw_2d(canvas: np.ndarray, people: list[dict], scale: float, unit: float) -> None:
    """Each person's visible joints and bones (grey for a person not lifted), and their number at their box."""
    bone, dot = max(1, round(BONE_PX * unit)), max(1, round(JOINT_PX * unit))
    for n, p in enumerate(people):
        k = _points(p["keypoints_2d"]) * scale
        shown = np.isfinite(k).all(axis=1) & np.asarray(p["visible"], bool)
        lifted = p.get("pose_3d") is not None
        xy = np.round(np.nan_to_num(k)).astype(np.int32)
        for (a, b), colour in zip(BONES, BONE_RGB):
            if shown[a] and shown[b]:
                cv2.line(canvas, tuple(xy[a]), tuple(xy[b]), colour if lifted else NOT_LIFTED_RGB, bone, cv2.LINE_AA)
        for j in np.flatnonzero(shown):
            cv2.circle(canvas, tuple(xy[j]), dot, JOINT_RGB if lifted else NOT_LIFTED_RGB, -1, cv2.LINE_AA)
        number = str(person_number(p, n))
        box = p.get("box") or [*np.nanmin(k, axis=0), *np.nanmax(k, axis=0)]
        _label(canvas, number if lifted else f"{number} {NOT_LIFTED_MARK}", box[0] * scale, box[1] * scale, unit)


def _draw_panel(canvas: np.ndarray, people: list[dict], smoothed: bool, unit: float,
                rotation: np.ndarray | None) -> None:
    """The lifted people in 3D, side by side 1 m apart in their left-to-right image order,
    each with their hypotheses as faint lines, in a whitened square at the top right: upright
    on the floor where there is a world frame (``rotation``), else as the camera sees them."""
    h, w = canvas.shape[:2]
    side = round(PANEL_SIDE * min(h, w))
    panel = canvas[:side, w - side:]
    panel[:] = cv2.addWeighted(panel, 1 - PANEL_VEIL, panel, 0, 255 * PANEL_VEIL)
    lifted = sorted(((person_number(p, n), p) for n, p in enumerate(people) if p.get("pose_3d") is not None),
                    key=lambda item: item[1]["box"][0] if item[1].get("box") else 0)
    half = 0.5 * max(1, len(lifted)) + GRID_MARGIN_M  # the grid's half width: room for everyone
    # Framed on the grid and the room above it: the same for every frame with as many people.
    frame = _view(np.array([[x, y, z] for x in (-half, half) for y in (-FLOOR_M, HEAD_ROOM_M)
                            for z in (-GRID_DEPTH_M, GRID_DEPTH_M)]))
    lo, hi = frame[:, :2].min(axis=0), frame[:, :2].max(axis=0)
    fit = 0.92 * side / (hi - lo).max()  # px a metre, with a margin
    centre = (lo + hi) / 2

    def screen(world: np.ndarray) -> np.ndarray:
        v = _view(world)
        return np.round(np.stack([side / 2 + fit * (v[..., 0] - centre[0]), side / 2 - fit * (v[..., 1] - centre[1])],
                                 axis=-1)).astype(np.int32)

    poses = [_panel_poses(p, smoothed, rotation) for _, p in lifted]
    upright = rotation is not None and any(p.get("pose_3d_world") is not None for _, p in lifted)
    # The floor: the world's where there is one; else under the lowest joint drawn (the camera's
    # "down" is rarely the vertical), within the frame.
    ground = -FLOOR_M if upright else max(-FLOOR_M, min((float(np.nanmin(pose[:, 1])) for pose, _ in poses),
                                                        default=-FLOOR_M))
    floor = [np.array([[g, ground, -GRID_DEPTH_M], [g, ground, GRID_DEPTH_M]])
             for g in np.arange(-half, half + 1e-9, GRID_M)]
    floor += [np.array([[-half, ground, g], [half, ground, g]])
              for g in np.arange(-GRID_DEPTH_M, GRID_DEPTH_M + 1e-9, GRID_M)]
    cv2.polylines(panel, [screen(seg) for seg in floor], False, GRID_RGB, 1, cv2.LINE_AA)
    bones, heads = [], []
    for i, (number, (pose, hyps)) in enumerate(zip((n for n, _ in lifted), poses)):
        shift = np.array([i - (len(lifted) - 1) / 2, 0.0, 0.0])
        if hyps is not None:
            cv2.polylines(panel, list(screen(hyps + shift)[:, BONE_ENDS].reshape(-1, 2, 2)), False, HYPOTHESIS_RGB, 1,
                          cv2.LINE_AA)
        q = pose + shift
        xy, depth = screen(q), _view(q)[..., 2]
        bones += [(depth[a] + depth[b], xy[a], xy[b], colour) for (a, b), colour in zip(BONES, BONE_RGB)]
        heads.append((str(number), xy[JOINT_NAMES.index("head")]))
    width = max(1, round(BONE_PX * unit))
    for _, a, b, colour in sorted(bones, key=lambda bone: -bone[0]):  # far to near
        cv2.line(panel, tuple(a), tuple(b), colour, width, cv2.LINE_AA)
    for text, (x, y) in heads:
        _label(panel, text, x + width, y - width, unit)
    if not people:
        caption = "no person found"
    else:
        view = "on the floor" if upright else "camera's view"
        caption = (f"3D{', smoothed' if smoothed else ''}, {view}, 1 m apart; grey: hypotheses "
                   f"({len(lifted)} of {len(people)} lifted)")
    scale, thick, margin = 0.5 * TEXT_SCALE * unit, max(1, round(unit)), round(4 * unit)
    # The whole caption within the panel (Hershey text narrows in steps, not in proportion).
    while cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0] > side - 2 * margin and scale > 0.2:
        scale *= 0.95
    cv2.putText(panel, caption, (margin, side - round(6 * unit)), cv2.FONT_HERSHEY_SIMPLEX, scale, CAPTION_RGB,
                thick, cv2.LINE_AA)


def render_people(image: np.ndarray, people: list[dict], smoothed: bool = False,
                  max_side: int = PICTURE_MAX_SIDE, image_size: tuple[int, int] | None = None,
                  world_rotation: np.ndarray | None = None) -> np.ndarray:
    """predict's picture of a frame, at the frame's aspect ratio (its longer side cut to
    ``max_side``): each person's 2D skeleton and number (their ``track``, :func:`person_number`)
    on the frame, and in its top-right corner a 3D panel of the lifted people side by side, 1 m
    apart in their left-to-right image order, each with their hypotheses as faint lines.
    ``people`` holds the per-person records of ``snappose3d predict`` (``track``, ``box``,
    ``keypoints_2d``, ``visible``, ``pose_3d``, ``hypotheses``; and the world fields); a person
    whose ``pose_3d`` is None (not lifted) is drawn grey, their number marked NOT_LIFTED_MARK.
    With ``smoothed`` the panel shows ``pose_3d_smoothed`` where a person has it. With
    ``world_rotation`` (3, 3: the document's ``world.camera.rotation``, camera to world) the
    people stand upright on the floor (``pose_3d_world``); without, the panel is in the
    camera's orientation. ``image_size`` (width, height): the frame's size the records'
    pixels refer to, where ``image`` is that frame already shrunk (:func:`shrink`); by default
    ``image``'s own. Returns an RGB uint8 image."""
    canvas = shrink(np.ascontiguousarray(image, dtype=np.uint8), max_side)
    unit = min(canvas.shape[:2]) / UNIT_PX
    _draw_2d(canvas, people, canvas.shape[1] / (image.shape[1] if image_size is None else image_size[0]), unit)
    _draw_panel(canvas, people, smoothed, unit, world_rotation)
    return canvas


def plot_h_sweep(sweep: dict, path: Path) -> None:
    plt = _pyplot()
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
    plt = _pyplot()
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
    plt = _pyplot()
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
    plt = _pyplot()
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
