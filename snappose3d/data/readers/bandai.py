"""Bandai Namco Research Motion Dataset 1 (CC BY-NC 4.0): 174 BVH clips, 30 fps, cm, y up.

Layout of the dataset folder ``root``: ``data/dataset-1_{content}_{style}_{id}.bvh.gz`` with
``{"content": int, "style": int}`` JSON labels beside them, indexing the lines of
``cfg/content_label.txt`` and ``cfg/style_label.txt`` (``dataset-1_walk`` ...). The archive
also holds the label of a ``dance-long`` clip whose BVH is absent.

World frame. The files are y up; the performer faces file +z (the walk clips move along +z,
the feet point to +z) and their left is file +x. Clips are turned into a z-up world by the
proper rotation ``Rx(+90 deg)`` = ``FILE_TO_WORLD`` (det +1): world ``(x, y, z)`` = file
``(x, -z, y)``. So world x = file x = the performer's left, world -y = the facing direction,
world z = up; the floor is z = 0. Units become metres.

Skeletons. All clips share one rig: every bone OFFSET agrees across the 174 files to 0.04 cm
(thigh 0.391, shin 0.410, upper arm 0.243, forearm 0.223 m); only the Hips OFFSET (overridden
by its position channels) and the End Site OFFSETs (0, or Head 10 cm / hands and toes 5 cm in
11 "normal" clips) differ; :func:`skeleton_table` lists the variants. Each clip is rigid: the
position channels of joints other than Hips equal their OFFSETs
to 1e-5 cm, and the Hips position channels carry the root translation (joint_Root stays 0).
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .bvh import forward_kinematics, read_bvh

HELD_OUT_CONTENTS: tuple[str, ...] = ("bow", "kick", "dance-short", "byebye")

# Proper rotation (det +1) from the file's y-up frame to the z-up world: Rx(+90 deg).
FILE_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
CM = 0.01

# BVH joint for each of the 17 Human3.6M joints (snappose3d.skeleton.JOINT_NAMES order).
# * spine -> Chest: Chest lies 60 % of the way from Hips to Neck and nearer the midpoint of
#   Hips..Neck than Spine (38 %) does (4.9 vs 5.3 cm averaged over all clips; nearer in 89 %).
# * neck_nose and head -> Head are PLACEHOLDERS: the Head joint sits at the top of the neck and
#   the Head End Site has OFFSET 0 0 0, so the data has neither a nose nor a head top. Fit
#   offsets in the Head joint's frame (see :func:`head_rotation`) to place them.
# * l_/r_ follow the BVH _L/_R names, which are the performer's left/right (checked on all
#   clips: UpperLeg_L lies on the left of the facing direction given by the feet).
BANDAI_TO_H36M: tuple[str, ...] = (
    "Hips",  # pelvis
    "UpperLeg_R", "LowerLeg_R", "Foot_R",  # r_hip, r_knee, r_ankle
    "UpperLeg_L", "LowerLeg_L", "Foot_L",  # l_hip, l_knee, l_ankle
    "Chest",  # spine
    "Neck",  # thorax
    "Head",  # neck_nose (placeholder)
    "Head",  # head (placeholder)
    "UpperArm_L", "LowerArm_L", "Hand_L",  # l_shoulder, l_elbow, l_wrist
    "UpperArm_R", "LowerArm_R", "Hand_R",  # r_shoulder, r_elbow, r_wrist
)

_NAME = re.compile(r"dataset-1_(?P<content>[a-z-]+)_(?P<style>[a-z-]+)_(?P<id>\d+)$")


@dataclass(frozen=True, eq=False)
class BandaiClip:
    name: str  # file stem, e.g. "dataset-1_walk_normal_001"
    content: str  # e.g. "walk"
    style: str  # e.g. "normal"
    fps: float
    joints: np.ndarray  # (F, J, 3) metres, z-up world (see module doc)
    rotations: np.ndarray  # (F, J, 3, 3) world rotation of each joint's frame, same world
    names: tuple[str, ...]  # J BVH joint names, End Sites as "<parent>_end"
    parents: tuple[int, ...]  # parent index of each joint, -1 for the root

    def index(self, joint: str) -> int:
        return self.names.index(joint)


def _labels(cfg: Path, kind: str) -> list[str]:
    path = cfg / f"{kind}_label.txt"
    return [line.strip().removeprefix("dataset-1_") for line in path.read_text().splitlines() if line.strip()]


def _stem(path: Path) -> str:
    return path.name.removesuffix(".gz").removesuffix(".bvh")


def load_clip(path: str | Path) -> BandaiClip:
    """Load one clip. Labels come from the JSON beside it (and ``../cfg``) when present, else
    from the file name; a disagreement between the two is an error."""
    path = Path(path)
    stem = _stem(path)
    match = _NAME.match(stem)
    if match is None:
        raise ValueError(f"{path}: name is not dataset-1_{{content}}_{{style}}_{{id}}.bvh[.gz]")
    content, style = match["content"], match["style"]
    label_file, cfg = path.with_name(stem + ".json"), path.parent.parent / "cfg"
    if label_file.is_file() and cfg.is_dir():
        label = json.loads(label_file.read_text())
        c, s = _labels(cfg, "content")[label["content"]], _labels(cfg, "style")[label["style"]]
        if (c, s) != (content, style):
            raise ValueError(f"{path}: JSON labels {c!r}/{s!r} disagree with the file name")
    motion = read_bvh(path)
    pos, rot = forward_kinematics(motion)
    joints = pos @ FILE_TO_WORLD.T * CM
    rotations = FILE_TO_WORLD @ rot
    return BandaiClip(stem, content, style, round(1.0 / motion.frame_time, 3), joints, rotations,
                      motion.names, motion.parents)


def _data_dir(root: Path) -> Path:
    return root / "data" if (root / "data").is_dir() else root


def load_bandai(root: str | Path, contents: Iterable[str] | None = None) -> list[BandaiClip]:
    """All clips under ``root`` (the dataset folder or its ``data/``), sorted by name, optionally
    only those whose content is in ``contents``."""
    data = _data_dir(Path(root))
    paths = sorted(data.glob("dataset-1_*.bvh*"), key=_stem)
    if not paths:
        raise FileNotFoundError(f"no dataset-1_*.bvh[.gz] clips in {data}")
    if contents is not None:
        wanted = set(contents)
        known = {m["content"] for p in paths if (m := _NAME.match(_stem(p)))}
        if wanted - known:
            raise ValueError(f"unknown contents {sorted(wanted - known)}; the data has {sorted(known)}")
        paths = [p for p in paths if (m := _NAME.match(_stem(p))) and m["content"] in wanted]
    return [load_clip(p) for p in paths]


def split_clips(clips: Sequence[BandaiClip]) -> tuple[list[BandaiClip], list[BandaiClip]]:
    """(train, held_out): held-out clips are those of :data:`HELD_OUT_CONTENTS`."""
    held = [c for c in clips if c.content in HELD_OUT_CONTENTS]
    return [c for c in clips if c.content not in HELD_OUT_CONTENTS], held


def raw_h36m_joints(clip: BandaiClip) -> np.ndarray:
    """(F, 17, 3) metres in the H36M order, per :data:`BANDAI_TO_H36M` (neck_nose and head are
    both the Head joint until fitted offsets replace them)."""
    return clip.joints[:, [clip.index(n) for n in BANDAI_TO_H36M]]


def head_rotation(clip: BandaiClip) -> np.ndarray:
    """(F, 3, 3) world rotation of the Head joint: a point with offset ``o`` (metres) in the head
    frame is at ``joints[:, Head] + head_rotation(clip) @ o``."""
    return clip.rotations[:, clip.index("Head")]


def skeleton_table(clips: Sequence[BandaiClip], decimals: int = 4) -> list[dict]:
    """Distinct skeletons and the clips using each. Clips share a skeleton when all their rigid
    bone lengths (parent to child, End Sites included, in frame 0) agree to ``decimals`` m.
    Lengths in metres; ``shoulder_width`` (UpperArm_L..UpperArm_R), ``torso`` (Hips..Neck) and
    ``head_z`` (Head joint above the floor; the data has no head top) depend on the pose, so
    they are medians over the group's clips of frame 0."""
    def dist(c: BandaiClip, a: str, b: str) -> float:
        return float(np.linalg.norm(c.joints[0, c.index(a)] - c.joints[0, c.index(b)]))

    groups: dict[tuple, dict] = {}
    for c in clips:
        bones = tuple(round(float(np.linalg.norm(c.joints[0, j] - c.joints[0, p])), decimals)
                      for j, p in enumerate(c.parents) if p > 0)  # skip the root and its child (Hips)
        g = groups.setdefault(bones, {
            "thigh": dist(c, "UpperLeg_L", "LowerLeg_L"), "shin": dist(c, "LowerLeg_L", "Foot_L"),
            "upper_arm": dist(c, "UpperArm_L", "LowerArm_L"), "forearm": dist(c, "LowerArm_L", "Hand_L"),
            "hip_width": dist(c, "UpperLeg_L", "UpperLeg_R"), "head_end": dist(c, "Head", "Head_end"),
            "clips": [], "_sw": [], "_torso": [], "_head_z": []})
        g["clips"].append(c.name)
        g["_sw"].append(dist(c, "UpperArm_L", "UpperArm_R"))
        g["_torso"].append(dist(c, "Hips", "Neck"))
        g["_head_z"].append(float(c.joints[0, c.index("Head"), 2]))
    out = []
    for g in groups.values():
        row = {k: v for k, v in g.items() if not k.startswith("_")}
        row.update(shoulder_width=float(np.median(g["_sw"])), torso=float(np.median(g["_torso"])),
                   head_z=float(np.median(g["_head_z"])))
        out.append(row)
    return out


# Bones whose direction is a matter of joint definition (where the dataset puts a hip, a
# shoulder, the nose and the top of the head): they are turned onto Human3.6M's.
DEFINITION_BONES: tuple[tuple[int, int], ...] = ((0, 1), (0, 4), (8, 11), (8, 14), (8, 9), (9, 10))
# The Head joint's frame (columns of head_rotation): 0 points up the head, 1 forward (checked
# on the walk clips: mean dot products 0.99 with the torso's up and 0.98 with its forward).
HEAD_UP, HEAD_FORWARD = 0, 1
# Nose and head top in the Head joint's frame (metres up, forward) before the definitions are
# matched: the data has neither; these put them in front of and above the Head joint.
NOSE_OFFSET_M = (0.04, 0.09)
HEAD_TOP_OFFSET_M = (0.14, 0.03)


def mapped_joints(clips: Sequence[BandaiClip]) -> np.ndarray:
    """All frames of ``clips``, (F, 17, 3) root-relative: the joints of :data:`BANDAI_TO_H36M`,
    with the nose and head top placed in the head frame; Bandai's own definitions otherwise."""
    parts = []
    for clip in clips:
        joints = raw_h36m_joints(clip).astype(np.float64)
        head = head_rotation(clip)
        base = clip.joints[:, clip.index("Head")]
        for j, (up, fwd) in ((9, NOSE_OFFSET_M), (10, HEAD_TOP_OFFSET_M)):
            joints[:, j] = base + up * head[:, :, HEAD_UP] + fwd * head[:, :, HEAD_FORWARD]
        parts.append(joints - joints[:, :1])
    return np.concatenate(parts)


def to_h36m(clips: Sequence[BandaiClip], reference: np.ndarray,
            fit_clips: Sequence[BandaiClip] | None = None) -> np.ndarray:
    """All frames of ``clips`` as (F, 17, 3) root-relative world poses in Human3.6M's joint
    definitions: :func:`mapped_joints`, then :data:`DEFINITION_BONES` turned so that their
    mean directions over ``fit_clips`` (default ``clips``; the training clips, for a held-out
    set, so that both share one mapping) match ``reference`` (Human3.6M poses, (M, 17, 3)).
    Bone lengths stay Bandai's: the bodies of the training stream replace them."""
    from ..bodies import match_definitions

    source = None if fit_clips is None else mapped_joints(fit_clips)
    return match_definitions(mapped_joints(clips), reference, DEFINITION_BONES, source)
