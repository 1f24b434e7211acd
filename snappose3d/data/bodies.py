"""Bodies: a distribution of skeletons built from real people, and retargeting onto them.

A pose keeps its joint rotations and takes new bone lengths. In the 17-joint tree every
bone vector is the sum of the mocap segments between its two joints, each turned by the
rotations above it; scaling all of them by one factor scales the bone vector by it. So
rebuilding the pose from the root with each bone's *direction* kept and its *length*
replaced (:func:`retarget`) is forward kinematics with the new bones: nothing is
stretched, and bone lengths are exactly the new ones in every frame.

The lengths come from :class:`BodyModel`: one of the reference bodies (real people's
measured segment lengths, :data:`REFERENCE_BODIES`), scaled as a whole (stature), then per
segment group (legs, arms, torso, head, shoulder width, hip width), then per side (a small
left/right asymmetry), each factor log-normal and clipped; the segments are clipped to the
human ranges of :data:`SEGMENT_RANGES_M` before the asymmetry, which may take a bone up to
1.5 % beyond them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import rotation_between
from ..skeleton import BONES, LEFT, NUM_JOINTS, PARENTS, RIGHT, ROOT, THORAX

# The ten symmetric segments, each a list of (parent, child) bones of ``skeleton.BONES``.
SEGMENTS: dict[str, tuple[tuple[int, int], ...]] = {
    "hip_width": ((0, 1), (0, 4)),  # pelvis to each hip: half the hip width
    "thigh": ((1, 2), (4, 5)),
    "shin": ((2, 3), (5, 6)),
    "lower_torso": ((0, 7),),  # pelvis to spine
    "upper_torso": ((7, 8),),  # spine to thorax
    "neck": ((8, 9),),  # thorax to neck/nose
    "head": ((9, 10),),
    "shoulder_width": ((8, 11), (8, 14)),  # thorax to each shoulder
    "upper_arm": ((11, 12), (14, 15)),
    "forearm": ((12, 13), (15, 16)),
}
SEGMENT_NAMES = tuple(SEGMENTS)
# The segment groups that vary together (the body's proportions).
GROUPS: dict[str, tuple[str, ...]] = {
    "legs": ("thigh", "shin"), "arms": ("upper_arm", "forearm"), "torso": ("lower_torso", "upper_torso"),
    "head": ("neck", "head"), "shoulders": ("shoulder_width",), "hips": ("hip_width",),
}
_BONE_INDEX = {b: i for i, b in enumerate(BONES)}
# Segment of each of the 16 bones, and which bones are on the left side.
BONE_SEGMENT = np.array([next(i for i, s in enumerate(SEGMENTS.values()) if b in s) for b in BONES])
BONE_IS_LEFT = np.array([b[1] in LEFT for b in BONES])
BONE_IS_RIGHT = np.array([b[1] in RIGHT for b in BONES])

# Human ranges (metres) of each segment in this skeleton's joint definitions, from adult
# anthropometry (statures about 1.45 to 2.05 m, Winter's segment ratios) widened by 15 %:
# a sample outside them is clipped, so no body is implausible.
SEGMENT_RANGES_M: dict[str, tuple[float, float]] = {
    "hip_width": (0.085, 0.19), "thigh": (0.33, 0.56), "shin": (0.32, 0.54),
    "lower_torso": (0.17, 0.32), "upper_torso": (0.19, 0.33), "neck": (0.08, 0.16),
    "head": (0.085, 0.15), "shoulder_width": (0.11, 0.22), "upper_arm": (0.22, 0.36),
    "forearm": (0.19, 0.32),
}

# Measured segment lengths (metres, left/right averaged) of real people, in SEGMENT_NAMES
# order, from the 3D of ../shared/data: the four real Human3.6M frames (subjects S1, S5, S7,
# S8, their own bodies) and the four real MPI-INF-3DHP frames (S4, S8, TS1, TS2). 3DHP's
# neck and head joints are defined otherwise (its head is the top of the skull), so those
# two segments of the 3DHP bodies take the Human3.6M mean (0.116, 0.115 m). Reproduce
# with ``scripts/measure_bodies.py``.
REFERENCE_BODIES: dict[str, tuple[float, ...]] = {
    "h36m_S1": (0.133, 0.443, 0.454, 0.233, 0.257, 0.121, 0.115, 0.151, 0.279, 0.252),
    "h36m_S5": (0.119, 0.428, 0.442, 0.224, 0.254, 0.117, 0.115, 0.143, 0.265, 0.249),
    "h36m_S7": (0.136, 0.449, 0.438, 0.226, 0.255, 0.107, 0.115, 0.140, 0.276, 0.247),
    "h36m_S8": (0.147, 0.452, 0.439, 0.261, 0.251, 0.120, 0.115, 0.169, 0.290, 0.244),
    "3dhp_S4": (0.125, 0.380, 0.355, 0.232, 0.235, 0.116, 0.115, 0.142, 0.305, 0.235),
    "3dhp_S8": (0.130, 0.405, 0.371, 0.247, 0.259, 0.116, 0.115, 0.148, 0.320, 0.247),
    "3dhp_TS1": (0.139, 0.554, 0.428, 0.262, 0.293, 0.116, 0.115, 0.172, 0.342, 0.259),
    "3dhp_TS2": (0.137, 0.503, 0.395, 0.257, 0.284, 0.116, 0.115, 0.159, 0.331, 0.251),
    # The one Bandai rig: its limbs; its hips, torso and head are defined otherwise, so
    # those take the Human3.6M means.
    "bandai": (0.134, 0.391, 0.410, 0.236, 0.254, 0.116, 0.115, 0.151, 0.243, 0.223),
}


@dataclass(frozen=True)
class BodyModel:
    """Log-normal spreads (standard deviations of the log factor) and their clips."""

    stature_sd: float = 0.06  # about +-10 cm of stature at one sd
    stature_clip: float = 0.16  # log factor: 0.85 .. 1.17 times the reference body
    group_sd: float = 0.06
    group_clip: float = 0.15
    asymmetry_sd: float = 0.01
    asymmetry_clip: float = 0.03

    def sample(self, rng: np.random.Generator, n: int,
               references: dict[str, tuple[float, ...]] = REFERENCE_BODIES) -> np.ndarray:
        """(n, 16) bone lengths in metres, in ``skeleton.BONES`` order."""
        ref = np.log(np.asarray(list(references.values()), dtype=np.float64))  # (R, 10)
        seg = ref[rng.integers(len(ref), size=n)]
        seg = seg + _clipped_normal(rng, (n, 1), self.stature_sd, self.stature_clip)
        group = _clipped_normal(rng, (n, len(GROUPS)), self.group_sd, self.group_clip)
        for g, members in enumerate(GROUPS.values()):
            for name in members:
                seg[:, SEGMENT_NAMES.index(name)] += group[:, g]
        lo, hi = (np.log([SEGMENT_RANGES_M[s][i] for s in SEGMENT_NAMES]) for i in (0, 1))
        bones = np.clip(seg, lo, hi)[:, BONE_SEGMENT]  # (n, 16)
        # Asymmetry: a left bone and its right twin differ by a factor exp(+-a).
        a = _clipped_normal(rng, (n, len(BONES)), self.asymmetry_sd, self.asymmetry_clip)
        twin = np.array([_BONE_INDEX[_mirror(b)] for b in BONES])
        a = np.where(BONE_IS_LEFT, a, np.where(BONE_IS_RIGHT, -a[:, twin], 0.0))
        return np.exp(bones + a / 2)


def _mirror(bone: tuple[int, int]) -> tuple[int, int]:
    swap = {**dict(zip(LEFT, RIGHT)), **dict(zip(RIGHT, LEFT))}
    return swap.get(bone[0], bone[0]), swap.get(bone[1], bone[1])


def _clipped_normal(rng: np.random.Generator, shape, sd: float, clip: float) -> np.ndarray:
    return np.clip(rng.normal(0.0, sd, shape), -clip, clip)


def retarget(pose: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(..., 17, 3) pose, (..., 16) bone lengths -> (..., 17, 3) pose with those bones.

    Every bone keeps its direction; the root keeps its position. A zero-length bone of the
    input (no direction) stays zero length. Returns a new array.
    """
    pose = np.asarray(pose, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    out = np.empty_like(pose)
    out[..., 0, :] = pose[..., 0, :]
    for j in range(1, NUM_JOINTS):  # parents come before children in the H36M order
        p = PARENTS[j]
        v = pose[..., j, :] - pose[..., p, :]
        norm = np.linalg.norm(v, axis=-1, keepdims=True)
        unit = np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)
        out[..., j, :] = out[..., p, :] + unit * lengths[..., _BONE_INDEX[(p, j)], None]
    return out


def segment_lengths(bone_lengths: np.ndarray) -> np.ndarray:
    """(..., 16) bone lengths -> (..., 10) segment lengths (left/right averaged)."""
    b = np.asarray(bone_lengths, dtype=np.float64)
    return np.stack([b[..., BONE_SEGMENT == s].mean(-1) for s in range(len(SEGMENTS))], -1)


def torso_frames(pose: np.ndarray) -> np.ndarray:
    """(..., 17, 3) -> (..., 3, 3) the torso's frame, columns right (l_hip -> r_hip), forward
    (up x right) and up (pelvis -> thorax, made orthogonal to right): the same formula in
    every dataset, so that directions in it compare across joint definitions."""
    right = pose[..., RIGHT[0], :] - pose[..., LEFT[0], :]
    right = right / np.linalg.norm(right, axis=-1, keepdims=True)
    up = pose[..., THORAX, :] - pose[..., ROOT, :]
    up = up - (up * right).sum(-1, keepdims=True) * right
    up = up / np.linalg.norm(up, axis=-1, keepdims=True)
    return np.stack([right, np.cross(up, right), up], axis=-1)


def mean_directions(pose: np.ndarray, bones=BONES) -> np.ndarray:
    """(N, 17, 3) -> (len(bones), 3): each bone's mean unit direction in the torso frame."""
    frames = torso_frames(pose)
    out = []
    for p, c in bones:
        v = pose[:, c] - pose[:, p]
        v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
        m = np.einsum("nji,nj->ni", frames, v).mean(0)
        out.append(m / np.linalg.norm(m))
    return np.asarray(out)


def match_definitions(pose: np.ndarray, reference: np.ndarray, bones, source: np.ndarray | None = None) -> np.ndarray:
    """Turn ``bones`` of (N, 17, 3) ``pose`` so that the mean directions in the torso frame of
    ``source`` (K, 17, 3) poses of the same dataset (default: ``pose`` itself) become
    ``reference``'s (M, 17, 3): a fixed rotation per bone in that frame, which maps one
    dataset's joint definitions (where a hip or shoulder joint sits) onto another's. Fit on
    a whole dataset, not on one motion, the rotations carry no trace of what the motion does.
    Lengths are kept, and every joint below a turned bone moves with it. Returns a new array."""
    src = mean_directions(pose if source is None else source, bones)
    ref = mean_directions(reference, bones)
    turn = {b: rotation_between(s[None], r[None])[0] for b, s, r in zip(bones, src, ref)}
    frames = torso_frames(pose)
    out = np.asarray(pose, dtype=np.float64).copy()
    vectors = {(p, c): pose[:, c] - pose[:, p] for p, c in BONES}
    for b, q in turn.items():  # in the torso frame: v' = F q F^T v
        local = np.einsum("nji,nj->ni", frames, vectors[b])
        vectors[b] = np.einsum("nij,nj->ni", frames, local @ q.T)
    for j in range(1, NUM_JOINTS):
        out[:, j] = out[:, PARENTS[j]] + vectors[(PARENTS[j], j)]
    return out
