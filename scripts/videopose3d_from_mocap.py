"""Write the bundled Human3.6M mocap in VideoPose3D's npz layout.

    python scripts/videopose3d_from_mocap.py --data ../shared/data/h36m --out DIR \\
        [--subjects S1,S5,...] [--stride N] [--detector-noise] [--seed 0] [--cache-dir DIR]

writes ``DIR/data_3d_h36m.npz`` (``positions_3d``: {subject: {action: (F, 32, 3) float32
world metres}}), ``DIR/data_2d_h36m_gt.npz`` (``positions_2d``: {subject: {action: [4 x
(F, 17, 2) float32 px]}} in the camera order of ``CAMERA_IDS``, the 17 joints projected
through the real cameras with their distortion, and ``metadata``) and, with
``--detector-noise``, ``DIR/data_2d_h36m_noisy.npz``: the gt 2D through the project's
detector-noise model (``snappose3d.data.synthesis.noise.DetectorNoise``, seeded per sequence and
camera) with a score as a third channel, (F, 17, 3).

The world positions are those of ``H36MMocap``, which places each sequence in the room
(``h36m.place_sequence``): its 17 joints exactly, and the other 15 of the 32 moved by the
same placement (a heading about z and a per-frame shift, recovered from the 17). So
``load_videopose3d`` of these files with ``cameras.pkl`` gives ``H36MMocap.views`` again.
Action names are the official ones of ``metadata.xml``; as in VideoPose3D's file, S11
'Directions' is left out. ``--stride N`` keeps every N-th frame: frame i of a written
sequence is mocap frame i * N. Scores: a joint the noise model keeps visible scores
uniform in [0.6, 1), a hidden one (a gross error it flags) in [0.05, 0.45), so that
``skeleton.VISIBLE_THRESHOLD`` (0.5) gives back its visibility.
"""
from __future__ import annotations

import argparse
import sys
import zlib
from pathlib import Path

import numpy as np

from snappose3d.camera import Camera
from snappose3d.data.readers.h36m import (CAMERA_IDS, ExpmapSkeleton, H36MMocap, Sequence3D, canonical_action, integrate_root,
                                  read_expmap)
from snappose3d.data.synthesis.noise import DetectorNoise
from snappose3d.data.readers.videopose3d import H36M17_FROM_32
from snappose3d.files import AtomicFile, make_folder
from snappose3d.skeleton import LEFT, NUM_JOINTS, RIGHT

SKIPPED = {("S11", "Directions")}  # absent from VideoPose3D's file (a corrupted video)
METADATA = {"layout_name": "h36m", "num_joints": NUM_JOINTS, "keypoints_symmetry": [list(LEFT), list(RIGHT)]}
# The skeleton frame (+y up) to the world (+z up), as in h36m.place_sequence.
TO_WORLD = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
MAX_PLACEMENT_RESIDUAL_M = 1e-4


def mocap_file(root: Path, seq: Sequence3D) -> Path:
    """The expmap file of one placed sequence (``<action>_<n>.txt.gz``, the mocap's own stem)."""
    folder = root / "mocap_expmap" / seq.subject
    found = [p for p in folder.glob(f"*_{seq.subaction}.txt.gz") if _canonical_stem(p) == seq.action]
    if len(found) != 1:
        raise FileNotFoundError(f"no single mocap file for {seq.subject} {seq.name} in {folder}")
    return found[0]


def _canonical_stem(path: Path) -> str:
    return canonical_action(path.name[: -len(".txt.gz")].rpartition("_")[0])


def world32(root: Path, skel: ExpmapSkeleton, seq: Sequence3D, frames: np.ndarray) -> np.ndarray:
    """(len(frames), 32, 3) float32 world metres of ``seq``, placed as ``H36MMocap`` placed its 17.

    The placement is one rotation about the vertical plus a per-frame translation, so it is
    fitted (Kabsch on the root-centred 17 joints, then the mean offset per frame) between
    the unplaced kinematics and the placed 17, and applied to all 32; the 17 are then set to
    the placed ones exactly."""
    values = read_expmap(mocap_file(root, seq))
    if len(values) != len(seq.world):
        raise ValueError(f"{seq.subject} {seq.name}: {len(values)} mocap frames, {len(seq.world)} placed")
    rot, path = integrate_root(values)
    body = (skel.forward(values[frames], rot[frames]) + path[frames, None, :]) @ TO_WORLD.T / 1000.0
    placed = seq.world[frames].astype(np.float64)
    sub = body[:, list(H36M17_FROM_32)]
    a = (sub - sub[:, :1]).reshape(-1, 3)
    b = (placed - placed[:, :1]).reshape(-1, 3)
    u, _, vt = np.linalg.svd(a.T @ b)
    r = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt  # rows: a @ r ~ b
    shift = (placed - sub @ r).mean(1, keepdims=True)
    residual = np.abs(sub @ r + shift - placed).max()
    if residual > MAX_PLACEMENT_RESIDUAL_M:
        raise ValueError(f"{seq.subject} {seq.name}: placement is not a rigid heading + shift "
                         f"(residual {residual * 1000:.2f} mm); has h36m.place_sequence changed?")
    out = body @ r + shift
    out[:, list(H36M17_FROM_32)] = placed
    return out.astype(np.float32)


def project_views(cams: list[Camera], world17: np.ndarray) -> list[np.ndarray]:
    """(F, 17, 3) world metres -> 4 x (F, 17, 2) float32 px, with each camera's distortion."""
    return [c.project(c.world_to_camera(world17)).astype(np.float32) for c in cams]


def noisy_views(gt: list[np.ndarray], seed: int, name: str) -> list[np.ndarray]:
    """The detector-noise model applied to each camera's gt 2D, with a score channel: (F, 17, 3)."""
    out = []
    for cid, k2d in zip(CAMERA_IDS, gt):
        rng = np.random.default_rng([seed, zlib.crc32(f"{name}/{cid}".encode())])
        k, vis = DetectorNoise().apply(rng, k2d, np.ones(k2d.shape[:2], bool))
        score = np.where(vis, rng.uniform(0.6, 1.0, vis.shape), rng.uniform(0.05, 0.45, vis.shape))
        out.append(np.concatenate([k, score[..., None]], -1).astype(np.float32))
    return out


def save_npz(path: Path, **arrays: object) -> float:
    """Write a compressed npz atomically; its size in MB."""
    with AtomicFile(path) as tmp:
        np.savez_compressed(tmp, **arrays)
    return path.stat().st_size / 1e6


def convert(data: Path, out: Path, subjects: list[str] | None = None, stride: int = 1, detector_noise: bool = False,
            seed: int = 0, cache_dir: Path | None = None) -> dict[str, float]:
    """Write the files (module docstring) into ``out``; their names and sizes in MB."""
    if stride < 1:
        raise ValueError(f"--stride must be >= 1, got {stride}")
    mocap = H36MMocap(data, subjects=subjects, cache_dir=cache_dir)
    absent = sorted(set(subjects or ()) - {s.subject for s in mocap.sequences})
    if absent:
        raise ValueError(f"subjects {', '.join(absent)} have no mocap files under {data / 'mocap_expmap'}")
    skel = ExpmapSkeleton.load(data / "expmap_skeleton.json")
    pos3d: dict[str, dict[str, np.ndarray]] = {}
    gt: dict[str, dict[str, list[np.ndarray]]] = {}
    noisy: dict[str, dict[str, list[np.ndarray]]] = {}
    frames_written = 0
    for seq in sorted(mocap.sequences, key=lambda q: int(q.subject[1:])):  # S1, S5, ..., S11 (stable)
        if (seq.subject, seq.name) in SKIPPED:
            continue
        frames = np.arange(0, len(seq.world), stride)
        w = world32(data, skel, seq, frames)
        pos3d.setdefault(seq.subject, {})[seq.name] = w
        cams = [mocap.camera(seq.subject, c) for c in CAMERA_IDS]
        views = project_views(cams, w[:, list(H36M17_FROM_32)].astype(np.float64))
        gt.setdefault(seq.subject, {})[seq.name] = views
        if detector_noise:
            noisy.setdefault(seq.subject, {})[seq.name] = noisy_views(views, seed, f"{seq.subject}/{seq.name}")
        frames_written += len(frames)
    make_folder(out)
    sizes = {"data_3d_h36m.npz": save_npz(out / "data_3d_h36m.npz", positions_3d=pos3d),
             "data_2d_h36m_gt.npz": save_npz(out / "data_2d_h36m_gt.npz", positions_2d=gt, metadata=METADATA)}
    if detector_noise:
        sizes["data_2d_h36m_noisy.npz"] = save_npz(out / "data_2d_h36m_noisy.npz", positions_2d=noisy,
                                                   metadata=METADATA)
    n_seq = sum(len(v) for v in pos3d.values())
    print(f"{', '.join(pos3d)}: {n_seq} sequences, {frames_written} frames (stride {stride}) x {len(CAMERA_IDS)} cameras")
    for name, mb in sizes.items():
        print(f"  {out / name}: {mb:.1f} MB")
    return sizes


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="the shared/data/h36m folder")
    ap.add_argument("--out", type=Path, required=True, help="folder for the npz files")
    ap.add_argument("--subjects", default=None, help="comma-separated, e.g. S1,S5 (default: all)")
    ap.add_argument("--stride", type=int, default=1, help="keep every N-th frame (default 1)")
    ap.add_argument("--detector-noise", action="store_true", help="also write data_2d_h36m_noisy.npz")
    ap.add_argument("--seed", type=int, default=0, help="seed of the detector noise (default 0)")
    ap.add_argument("--cache-dir", type=Path, default=None, help="H36MMocap's cache (default $SNAPPOSE3D_CACHE)")
    args = ap.parse_args(argv)
    subjects = [s.strip() for s in args.subjects.split(",") if s.strip()] if args.subjects else None
    try:
        convert(args.data, args.out, subjects, args.stride, args.detector_noise, args.seed, args.cache_dir)
    except (ValueError, FileNotFoundError, NotADirectoryError) as exc:
        sys.exit(f"error: {exc}")


if __name__ == "__main__":
    main()
