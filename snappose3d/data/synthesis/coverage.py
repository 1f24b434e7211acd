"""Pose coverage: new poses made from the motion pools' frames, for the poses they hold few of.

Users bring sitting, kneeling, crouching, lying, reaching and sports poses; the pools
(Human3.6M's training subjects, the Bandai clips) hold most of their frames standing and
walking. :class:`CoverageModel` changes a share of the stream's root-relative world poses
(z up, metres), before they are retargeted onto a body, so only bone *directions* matter:

- ``recombine``: the upper body (spine and above) of another frame on this frame's legs,
  turned about the vertical so that its hips' heading is this frame's (a sitting pair of
  legs with a reaching torso);
- ``tilt``: the whole body turned off vertical about a random horizontal axis through the
  pelvis (leaning, lying, hands on the floor);
- ``legs``: both legs swung together at the hips, about the trunk's left-right axis, so that
  the flexion of the thighs' mean direction (0 along the trunk, down; positive forward) becomes a value drawn
  from ``legs_deg``, within the hip's range (a long sit, a pike, a deep squat with the knees
  bent: a standing frame's legs at 90 degrees, where ``limbs`` turns them by 30 at most);
- ``limbs``: each limb turned at its ball joint (hip, shoulder) by up to ``limb_deg`` about
  a random axis, and its knee or elbow bent or straightened by up to ``hinge_deg`` in the
  plane it bends in, kept within ``FLEXION_DEG`` (never past straight, never folded flat);
  a limb straighter than ``STRAIGHT_DEG`` has no bending plane and keeps its hinge angle.

:func:`rarity_weights` gives each pool frame a drawing weight that grows as its pose is
rarer (``rare`` the exponent of its inverse neighbour count), so rare poses are drawn more
often. Every function returns new arrays; none draws from ``rng`` when its share is 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...skeleton import LEFT, NUM_JOINTS, PARENTS, RIGHT, ROOT, THORAX
from ..readers.bvh import axis_rotation

UPPER = tuple(range(7, NUM_JOINTS))  # spine and above: the joints recombination takes from the partner
# Each limb as (ball joint, hinge joint, end joint).
LIMBS: tuple[tuple[int, int, int], ...] = ((1, 2, 3), (4, 5, 6), (11, 12, 13), (14, 15, 16))
FLEXION_DEG = (0.0, 150.0)  # the knee's and elbow's range, 0 = straight
HIP_FLEXION_DEG = (-20.0, 120.0)  # the hip's flexion range (extension negative): legs_deg's bounds
STRAIGHT_DEG = 10.0
RARITY_SAMPLE = 20000  # reference frames a frame's neighbours are counted among
RARITY_RADIUS_M = 0.1  # RMS joint distance within which a reference frame is a neighbour
CHUNK = 8192


@dataclass(frozen=True)
class CoverageModel:
    """Shares of the stream's poses given each change, and the changes' ranges (degrees)."""

    recombine: float = 0.0
    tilt: float = 0.0
    tilt_deg: tuple[float, float] = (15.0, 90.0)  # uniform
    legs: float = 0.0
    legs_deg: tuple[float, float] = (-10.0, 110.0)  # uniform: the thighs' mean direction's flexion after the swing
    limbs: float = 0.0
    limb_deg: float = 30.0
    hinge_deg: float = 35.0
    rare: float = 0.0  # drawing weight of a pool frame: (1 + its neighbours) ** -rare (rarity_weights)

    def __post_init__(self) -> None:
        for name in ("recombine", "tilt", "legs", "limbs"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"synthesis.coverage.{name} is a share in [0, 1], got {getattr(self, name)}")
        if not 0.0 <= self.tilt_deg[0] <= self.tilt_deg[1] <= 180.0:
            raise ValueError(f"synthesis.coverage.tilt_deg must be 0 <= low <= high <= 180, got {self.tilt_deg}")
        if not HIP_FLEXION_DEG[0] <= self.legs_deg[0] <= self.legs_deg[1] <= HIP_FLEXION_DEG[1]:
            raise ValueError(f"synthesis.coverage.legs_deg must lie within the hip's range {HIP_FLEXION_DEG} "
                             f"(low <= high), got {self.legs_deg}")
        if self.limb_deg < 0 or self.hinge_deg < 0 or self.rare < 0:
            raise ValueError("synthesis.coverage.limb_deg, hinge_deg and rare must be >= 0")

    @property
    def changes_poses(self) -> bool:
        """Whether :meth:`apply` changes any pose (rarity weights aside)."""
        return self.recombine > 0 or self.legs > 0 or self.limbs > 0 or self.tilt > 0

    def apply(self, rng: np.random.Generator, world: np.ndarray, partners: np.ndarray) -> np.ndarray:
        """(n, 17, 3) poses and (n, 17, 3) partner poses (the upper bodies recombination takes)
        -> (n, 17, 3) changed poses, in the order recombine, legs, limbs, tilt."""
        out = np.array(world, dtype=np.float64)  # a copy: the rows below are changed in place
        n = len(out)
        if self.recombine > 0:
            rows = rng.random(n) < self.recombine
            out[rows] = recombine(out[rows], partners[rows])
        if self.legs > 0:
            rows = rng.random(n) < self.legs
            out[rows] = swing_legs(out[rows], rng.uniform(*self.legs_deg, int(rows.sum())))
        if self.limbs > 0:
            rows = rng.random(n) < self.limbs
            out[rows] = turn_limbs(rng, out[rows], self.limb_deg, self.hinge_deg)
        if self.tilt > 0:
            rows = rng.random(n) < self.tilt
            m = int(rows.sum())
            angle = np.radians(rng.uniform(*self.tilt_deg, m))
            azimuth = rng.uniform(0.0, 2 * np.pi, m)
            axis = np.stack([np.cos(azimuth), np.sin(azimuth), np.zeros(m)], -1)
            out[rows] = np.einsum("nij,nkj->nki", axis_angle(axis, angle), out[rows])
        return out


def heading(pose: np.ndarray) -> np.ndarray:
    """(..., 17, 3) z-up poses -> (...,) the heading (radians about z) of the left-to-right hip axis."""
    right = pose[..., RIGHT[0], :] - pose[..., LEFT[0], :]
    return np.arctan2(right[..., 1], right[..., 0])


def recombine(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(n, 17, 3) poses whose legs and hips are kept, (n, 17, 3) poses whose bones from the
    spine up are put on them, turned about the vertical by the difference of their hips'
    headings. Root-relative in, root-relative out."""
    lower, upper = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    turn = axis_rotation(2, np.degrees(heading(lower) - heading(upper)))
    turned = np.einsum("nij,nkj->nki", turn, upper - upper[:, :1])
    out = lower - lower[:, :1]
    for j in UPPER:  # parents come before children: rebuild the upper body's bones on the kept pelvis
        p = PARENTS[j]
        out[:, j] = out[:, p] + turned[:, j] - turned[:, p]
    return out


def hip_flexion(pose: np.ndarray, mean: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(n, 17, 3) poses -> each thigh's flexion (n, 2) degrees (right, left: 0 along the trunk
    pointing down, positive forward, in the trunk's sagittal plane) or, with ``mean``, the
    flexion of the two thighs' mean direction (n,); and the trunk's unit left-to-right axis
    (n, 3) about which it is measured."""
    up = pose[:, THORAX] - pose[:, ROOT]
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    right = pose[:, RIGHT[0]] - pose[:, LEFT[0]]
    right -= (right * up).sum(-1, keepdims=True) * up
    right /= np.linalg.norm(right, axis=-1, keepdims=True)
    forward = np.cross(up, right)
    thighs = pose[:, [RIGHT[1], LEFT[1]]] - pose[:, [RIGHT[0], LEFT[0]]]  # (n, 2, 3)
    thighs /= np.linalg.norm(thighs, axis=-1, keepdims=True)
    if mean:  # one direction: no wrap-around between two angles near +-180
        thighs = thighs.sum(1, keepdims=True)
    flexion = np.degrees(np.arctan2((thighs * forward[:, None]).sum(-1), -(thighs * up[:, None]).sum(-1)))
    return (flexion[:, 0] if mean else flexion), right


def swing_legs(pose: np.ndarray, target_deg: np.ndarray) -> np.ndarray:
    """(n, 17, 3) poses, (n,) degrees -> (n, 17, 3): both legs turned at their hips about the
    trunk's left-right axis by one angle, so that the flexion of the thighs' mean direction
    (:func:`hip_flexion`) becomes ``target_deg``; the knees keep their bend, the hips and the
    upper body stay."""
    out = np.asarray(pose, np.float64).copy()
    flexion, right = hip_flexion(out, mean=True)
    # Turning about +right moves a thigh that points down towards the front (flexion).
    turn = axis_angle(right, np.radians(target_deg - flexion))
    for hip, knee, ankle in (RIGHT[:3], LEFT[:3]):
        for j in (knee, ankle):
            out[:, j] = out[:, hip] + np.einsum("nij,nj->ni", turn, out[:, j] - out[:, hip])
    return out


def turn_limbs(rng: np.random.Generator, pose: np.ndarray, limb_deg: float, hinge_deg: float) -> np.ndarray:
    """(n, 17, 3) -> (n, 17, 3): every limb turned at its ball joint and its hinge bent (module doc)."""
    out = np.asarray(pose, np.float64).copy()
    n = len(out)
    for ball, hinge, end in LIMBS:
        upper = out[:, hinge] - out[:, ball]
        lower = out[:, end] - out[:, hinge]
        # The hinge: bend in the plane of the two bones, about their normal.
        normal = np.cross(upper, lower)
        size = np.linalg.norm(normal, axis=-1)
        flexion = np.degrees(np.arctan2(size, (upper * lower).sum(-1)))
        bent = flexion > STRAIGHT_DEG
        target = np.clip(flexion + rng.uniform(-hinge_deg, hinge_deg, n), *FLEXION_DEG)
        unit = np.divide(normal, size[:, None], out=np.zeros_like(normal), where=bent[:, None])
        bend = axis_angle(np.where(bent[:, None], unit, [1.0, 0.0, 0.0]), np.radians(np.where(bent, target - flexion, 0.0)))
        lower = np.einsum("nij,nj->ni", bend, lower)
        # The ball joint: the whole limb turned about a random axis.
        axis = rng.normal(size=(n, 3))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        ball_turn = axis_angle(axis, np.radians(rng.uniform(0.0, limb_deg, n)))
        out[:, hinge] = out[:, ball] + np.einsum("nij,nj->ni", ball_turn, upper)
        out[:, end] = out[:, hinge] + np.einsum("nij,nj->ni", ball_turn, lower)
    return out


def axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(n, 3) unit axes, (n,) angles (radians) -> (n, 3, 3) rotations (Rodrigues)."""
    axis = np.asarray(axis, np.float64)
    angle = np.asarray(angle, np.float64)
    k = np.zeros((len(axis), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - np.swapaxes(k, 1, 2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def canonical(pose: np.ndarray) -> np.ndarray:
    """(..., 17, 3) z-up poses -> (..., 51) root-relative, turned about z so that the hips'
    heading is 0: poses that differ only by where they face compare equal."""
    pose = np.asarray(pose, np.float64)
    flat = pose.reshape(-1, NUM_JOINTS, 3)
    turn = axis_rotation(2, -np.degrees(heading(flat)))
    out = np.einsum("nij,nkj->nki", turn, flat - flat[:, :1])
    return out.reshape(*pose.shape[:-2], NUM_JOINTS * 3)


def rarity_weights(frames: np.ndarray, power: float, seed: int = 0) -> np.ndarray:
    """(F, 17, 3) pool frames -> (F,) drawing probabilities, each frame's proportional to
    (1 + the number of RARITY_SAMPLE reference frames within RARITY_RADIUS_M of it) ** -power,
    in :func:`canonical` poses, the radius an RMS distance over the joints: a frame in a pose
    the pool holds thousands of times weighs less than one it holds a few times. ``power`` 0
    gives every frame the same weight."""
    f = len(frames)
    if power == 0:
        return np.full(f, 1.0 / f)
    x = canonical(frames).astype(np.float32)
    ref = x[np.random.default_rng(seed).choice(f, size=min(RARITY_SAMPLE, f), replace=False)]
    r2 = np.float32(RARITY_RADIUS_M ** 2 * NUM_JOINTS)
    ref2 = (ref ** 2).sum(-1)
    count = np.empty(f)
    for s in range(0, f, CHUNK):
        chunk = x[s:s + CHUNK]
        d2 = (chunk ** 2).sum(-1)[:, None] + ref2[None] - 2 * chunk @ ref.T
        count[s:s + CHUNK] = (d2 < r2).sum(1)
    w = (1.0 + count) ** -power
    return w / w.sum()
