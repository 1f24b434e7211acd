"""The one skeleton of the project: the Human3.6M 17-joint layout, and converters into it.

Every array of joints in snappose3d is in this order unless a function says otherwise.
Converters take (..., K, C) arrays in a source layout and return (..., 17, C) arrays
in the Human3.6M layout. A joint the source lacks comes out as NaN; a joint the
source does not hold directly but that is the mean of joints it does hold (a
*derived* joint) is listed in ``LAYOUTS[name].derived`` and in the README.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle",
    "spine", "thorax", "neck_nose", "head",
    "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist",
)
NUM_JOINTS = len(JOINT_NAMES)
ROOT = 0
THORAX = JOINT_NAMES.index("thorax")  # the trunk's top: pelvis -> thorax is the body's up axis
PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15)
BONES: tuple[tuple[int, int], ...] = tuple((p, j) for j, p in enumerate(PARENTS) if p >= 0)
LEFT: tuple[int, ...] = (4, 5, 6, 11, 12, 13)
RIGHT: tuple[int, ...] = (1, 2, 3, 14, 15, 16)
# FLIP_PERM[j] is the joint that takes j's place when the body is mirrored left/right.
FLIP_PERM: tuple[int, ...] = tuple(
    RIGHT[LEFT.index(j)] if j in LEFT else LEFT[RIGHT.index(j)] if j in RIGHT else j
    for j in range(NUM_JOINTS)
)
# The 14 joints scored by the MPI-INF-3DHP protocol (PCK, AUC): head top, neck,
# shoulders, elbows, wrists, hips, knees, ankles. In H36M names: head, thorax, ...
PCK_JOINTS: tuple[int, ...] = (10, 8, 14, 15, 16, 11, 12, 13, 1, 2, 3, 4, 5, 6)


@dataclass(frozen=True)
class Layout:
    """A source joint layout: for each H36M joint, the source joints averaged into it."""

    name: str
    num_joints: int
    sources: tuple[tuple[int, ...], ...]  # len 17; () = missing

    @property
    def derived(self) -> dict[str, tuple[int, ...]]:
        return {JOINT_NAMES[j]: s for j, s in enumerate(self.sources) if len(s) > 1}

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(JOINT_NAMES[j] for j, s in enumerate(self.sources) if not s)


def _layout(name: str, num_joints: int, sources: list) -> Layout:
    srcs = tuple(tuple(s) if isinstance(s, (list, tuple)) else (s,) for s in sources)
    assert len(srcs) == NUM_JOINTS
    return Layout(name, num_joints, srcs)


LAYOUTS: dict[str, Layout] = {
    "h36m": _layout("h36m", 17, list(range(17))),
    # MPI-INF-3DHP 17: 0 head_top 1 neck 2 r_sho 3 r_elb 4 r_wri 5 l_sho 6 l_elb 7 l_wri
    # 8 r_hip 9 r_knee 10 r_ank 11 l_hip 12 l_knee 13 l_ank 14 pelvis 15 spine 16 head.
    "3dhp": _layout("3dhp", 17, [14, 8, 9, 10, 11, 12, 13, 15, 1, 16, 0, 5, 6, 7, 2, 3, 4]),
    # HumanEva-15 (VideoPose3D order): 0 pelvis 1 thorax 2 l_sho 3 l_elb 4 l_wri 5 r_sho
    # 6 r_elb 7 r_wri 8 l_hip 9 l_knee 10 l_ank 11 r_hip 12 r_knee 13 r_ank 14 head.
    # Spine derived as mid pelvis-thorax; neck_nose missing.
    "humaneva": _layout("humaneva", 15,
                        [0, 11, 12, 13, 8, 9, 10, (0, 1), 1, (), 14, 2, 3, 4, 5, 6, 7]),
    # COCO-17: 0 nose 1 l_eye 2 r_eye 3 l_ear 4 r_ear 5 l_sho 6 r_sho 7 l_elb 8 r_elb
    # 9 l_wri 10 r_wri 11 l_hip 12 r_hip 13 l_knee 14 r_knee 15 l_ank 16 r_ank.
    # pelvis = mid hips, thorax = mid shoulders, spine = mean of both hips and both
    # shoulders (the midpoint of pelvis and thorax), head = mid eyes.
    "coco": _layout("coco", 17, [(11, 12), 12, 14, 16, 11, 13, 15, (5, 6, 11, 12), (5, 6),
                                 0, (1, 2), 5, 7, 9, 6, 8, 10]),
    # MediaPipe BlazePose-33: 0 nose, 2 l_eye, 5 r_eye, 11/12 shoulders, 13/14 elbows,
    # 15/16 wrists, 23/24 hips, 25/26 knees, 27/28 ankles (left first). Derived as COCO.
    "mediapipe": _layout("mediapipe", 33, [(23, 24), 24, 26, 28, 23, 25, 27, (11, 12, 23, 24),
                                           (11, 12), 0, (2, 5), 11, 13, 15, 12, 14, 16]),
}


# A joint whose visibility score is below this is hidden from the lifter.
VISIBLE_THRESHOLD = 0.5


def hide_random_joints(rng: np.random.Generator, counts: np.ndarray, num_joints: int = NUM_JOINTS) -> np.ndarray:
    """(N, num_joints) visibility hiding ``counts[i]`` distinct random joints of row i."""
    counts = np.asarray(counts)
    rank = np.argsort(np.argsort(rng.random((len(counts), num_joints)), axis=1), axis=1)  # a permutation a row
    return rank >= counts[:, None]


def impute_from_ancestors(points: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """A naive stand-in for hidden joints, as a baseline: each hidden joint of (N, 17, C)
    ``points`` takes the position of its nearest visible ancestor (``PARENTS``), or the
    mean of the visible joints when none is. Returns a new array."""
    out = np.array(points, dtype=np.float64, copy=True)
    vis = np.asarray(visible, bool)
    for n, j in zip(*np.nonzero(~vis)):
        a = j
        while a != -1 and not vis[n, a]:
            a = PARENTS[a]
        out[n, j] = out[n, a] if a != -1 else out[n, vis[n]].mean(0)
    return out


def convert(points: np.ndarray, layout: str) -> np.ndarray:
    """Convert (..., K, C) points from ``layout`` into the (..., 17, C) H36M layout.

    Missing joints are NaN. The input is never modified.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
    spec = LAYOUTS[layout]
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim < 2 or pts.shape[-2] != spec.num_joints:
        raise ValueError(
            f"layout {layout!r} expects (..., {spec.num_joints}, C) points, got shape {pts.shape}")
    out = np.full(pts.shape[:-2] + (NUM_JOINTS, pts.shape[-1]), np.nan)
    for j, src in enumerate(spec.sources):
        if src:
            out[..., j, :] = pts[..., list(src), :].mean(axis=-2)
    return out


def convert_scores(scores: np.ndarray, layout: str) -> np.ndarray:
    """Convert per-joint (..., K) visibility scores; a derived joint takes the minimum of its sources."""
    spec = LAYOUTS[layout]
    sc = np.asarray(scores, dtype=np.float64)
    out = np.zeros(sc.shape[:-1] + (NUM_JOINTS,))
    for j, src in enumerate(spec.sources):
        if src:
            out[..., j] = sc[..., list(src)].min(axis=-1)
    return out


def flip_joints(points: np.ndarray) -> np.ndarray:
    """Mirror a (..., 17, C) array left/right: negate x and swap left and right joints."""
    out = np.array(points, dtype=np.result_type(points, np.float32), copy=True)[..., FLIP_PERM, :]
    out[..., 0] = -out[..., 0]
    return out


def root_relative(poses):
    """(..., J, 3) numpy or torch -> the same with the root at the origin (as the training targets)."""
    return poses - poses[..., ROOT:ROOT + 1, :]


def bone_lengths(points: np.ndarray) -> np.ndarray:
    """(..., 17, 3) -> (..., 16) lengths of ``BONES`` in the input's unit."""
    p = np.asarray(points)
    parent = [b[0] for b in BONES]
    child = [b[1] for b in BONES]
    return np.linalg.norm(p[..., child, :] - p[..., parent, :], axis=-1)
