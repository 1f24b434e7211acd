"""BVH reader (hand-computed FK) and the Bandai Namco Research Motion Dataset 1 loader."""
from __future__ import annotations

import gzip

import numpy as np
import pytest

from conftest import SHARED, need
from snappose3d.data.readers.bvh import forward_kinematics, parse_bvh, read_bvh

BANDAI = SHARED / "bandai_motion_1"

TINY = """HIERARCHY
ROOT root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT a
  {
    OFFSET 1 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT b
    {
      OFFSET 0 2 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 3 0 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0   0 0 0    0 2 0 0 0 0
10 20 30 90 0 0   90 90 0    0 5 0 90 0 0
"""

# Worked by hand. Active right-handed 90 deg rotations:
#   Rz90 (x, y, z) = (-y, x, z);  Rx90 (x, y, z) = (x, -z, y);  Ry90 (x, y, z) = (z, y, -x).
# Frame 0 (all rotations 0; b's position channels equal its OFFSET):
#   root (0,0,0); a = (1,0,0); b = a + (0,2,0) = (1,2,0); b_end = b + (3,0,0) = (4,2,0).
# Frame 1: root at (10,20,30), W_root = Rz90.
#   a = root + Rz90 (1,0,0) = (10,20,30) + (0,1,0) = (10,21,30);
#   a's channels are X then Y: R_a = Rx90 Ry90, W_a = Rz90 Rx90 Ry90.
#   b's position channels replace its OFFSET: t_b = (0,5,0).
#     Ry90 (0,5,0) = (0,5,0); Rx90 -> (0,0,5); Rz90 -> (0,0,5); b = (10,21,35).
#   R_b = Rz90 (Z X Y with X = Y = 0), W_b = W_a Rz90.
#     b_end: Rz90 (3,0,0) = (0,3,0); Ry90 -> (0,3,0); Rx90 -> (0,0,3); Rz90 -> (0,0,3);
#     b_end = (10,21,38).
# (Multiplying a's rotations in the reverse order would put b at (10,26,30); ignoring b's
# rotation would put b_end at (7,21,35); so the test tells these conventions apart.)
TINY_EXPECTED = np.array([
    [[0, 0, 0], [1, 0, 0], [1, 2, 0], [4, 2, 0]],
    [[10, 20, 30], [10, 21, 30], [10, 21, 35], [10, 21, 38]],
], dtype=float)


def test_tiny_bvh_parse_and_fk(tmp_path):
    path = tmp_path / "tiny.bvh.gz"
    with gzip.open(path, "wt") as f:
        f.write(TINY)
    m = read_bvh(path)
    assert m.names == ("root", "a", "b", "b_end")
    assert m.parents == (-1, 0, 1, 2)
    assert [len(c) for c in m.channels] == [6, 3, 6, 0]
    assert m.values.shape == (2, 15) and m.frame_time == 0.5
    np.testing.assert_array_equal(m.offsets, [[0, 0, 0], [1, 0, 0], [0, 2, 0], [3, 0, 0]])
    pos, rot = forward_kinematics(m)
    np.testing.assert_allclose(pos, TINY_EXPECTED, atol=1e-12)
    # b_end's frame: world axes of W_b = Rz90 Rx90 Ry90 Rz90; its local x is world z.
    np.testing.assert_allclose(rot[1, 3] @ [1, 0, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(rot[0], np.broadcast_to(np.eye(3), (4, 3, 3)), atol=1e-12)
    plain = tmp_path / "tiny.bvh"
    plain.write_text(TINY)
    np.testing.assert_array_equal(read_bvh(plain).values, m.values)


@pytest.mark.parametrize("old, new, line", [
    ("OFFSET 1 0 0", "OFFSET 1 0", 8),  # 2 numbers
    ("OFFSET 1 0 0", "OFFSET 1 zero 0", 8),
    ("CHANNELS 3 Xrotation", "CHANNELS 2 Xrotation", 9),  # count mismatch
    ("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 3 Xrotation Yrotation Wrotation", 9),
    ("HIERARCHY", "HIERARCHI", 1),
    ("MOTION", "MOTIONS", 21),
    ("Frames: 2", "Frames: 3", 22),
    ("Frame Time: 0.5", "Frame Time: fast", 23),
    ("0 0 0 0 0 0   0 0 0    0 2 0 0 0 0", "0 0 0 0 0 0   0 0 0    0 2 0 0 0", 24),  # 14 values
    ("90 90 0 ", "90 x 0 ", 25),
    ("        OFFSET 3 0 0\n", "", 16),  # End Site without OFFSET (reported at its '}')
    ("JOINT b", "JOINT", 10),
])
def test_malformed_bvh_raises(old, new, line):
    assert old in TINY
    with pytest.raises(ValueError, match=rf"line {line}:"):
        parse_bvh(TINY.replace(old, new, 1), "tiny.bvh")


@pytest.mark.parametrize("old, new", [
    (TINY, ""),  # empty
    (TINY[TINY.index("MOTION"):], ""),  # no MOTION section
    ("}\nMOTION", "MOTION"),  # HIERARCHY not closed
    ("    {\n      OFFSET 0 2 0", "      OFFSET 0 2 0"),  # JOINT without "{"
    ("0 0 0 0 0 0   0 0 0    0 2 0 0 0 0\n", ""),  # fewer frames than announced
])
def test_truncated_bvh_raises(old, new):
    assert old in TINY
    with pytest.raises(ValueError, match="line [0-9]+:"):
        parse_bvh(TINY.replace(old, new, 1))


def test_unreadable_file_raises(tmp_path):
    bad = tmp_path / "x.bvh.gz"
    bad.write_bytes(b"not gzip")
    with pytest.raises(ValueError, match="cannot read"):
        read_bvh(bad)


# ---------------------------------------------------------------- real data


@pytest.fixture(scope="module")
def clips():
    need(BANDAI / "data", "Bandai Namco motion dataset 1")
    from snappose3d.data.readers.bandai import load_bandai

    return load_bandai(BANDAI)


def test_every_clip_loads(clips):
    files = sorted(p.name.removesuffix(".bvh.gz") for p in (BANDAI / "data").glob("*.bvh.gz"))
    assert [c.name for c in clips] == files and len(clips) == 174
    for c in clips:
        f, j = c.joints.shape[:2]
        assert f > 0 and j == len(c.names) == 27 and c.rotations.shape == (f, j, 3, 3)
        assert c.fps == 30.0 and np.isfinite(c.joints).all()
        assert c.name == f"dataset-1_{c.content}_{c.style}_{c.name[-3:]}"
        np.testing.assert_allclose(np.linalg.det(c.rotations), 1.0, atol=1e-9)


def test_held_out_split(clips):
    from snappose3d.data.readers.bandai import HELD_OUT_CONTENTS, load_bandai, split_clips

    train, held = split_clips(clips)
    expected = sorted(p.name.removesuffix(".bvh.gz") for p in (BANDAI / "data").glob("*.bvh.gz")
                      if p.name.split("_")[1] in HELD_OUT_CONTENTS)
    assert [c.name for c in held] == expected and len(held) == 32
    assert not {c.content for c in train} & set(HELD_OUT_CONTENTS)
    assert len(train) + len(held) == len(clips)
    assert [c.name for c in load_bandai(BANDAI, contents=["kick", "dance-short"])] == [
        "dataset-1_dance-short_normal_001", "dataset-1_kick_normal_001"]
    with pytest.raises(ValueError, match="unknown contents"):
        load_bandai(BANDAI, contents=["moonwalk"])


def test_rigid_skeleton(clips):
    for c in clips:
        bones = np.linalg.norm(c.joints[:, 2:] - c.joints[:, list(c.parents[2:])], axis=-1)  # below Hips
        assert np.ptp(bones, axis=0).max() < 1e-6, c.name


def test_z_up_and_left_on_left(clips):
    from snappose3d.data.readers.bandai import head_rotation, raw_h36m_joints

    by_name = {c.name: c for c in clips}
    walk = by_name["dataset-1_walk_normal_001"]
    i = walk.index
    assert walk.joints[0, i("Head"), 2] > walk.joints[0, i("Hips"), 2] + 0.3
    assert walk.joints[0, i("Hips"), 2] > max(walk.joints[0, i("Foot_L"), 2], walk.joints[0, i("Foot_R"), 2]) + 0.6
    assert abs(walk.joints[..., 2].min()) < 0.01  # floor at z = 0
    # The walk goes along world -y (file +z), the documented facing direction.
    step = walk.joints[-1, i("Hips")] - walk.joints[0, i("Hips")]
    assert step[1] < -5 and abs(step[0]) < 0.5 and abs(step[2]) < 0.1
    up = np.array([0.0, 0.0, 1.0])
    for c in clips:
        j, i = c.joints, c.index
        hips = j[:, i("UpperLeg_L")] - j[:, i("UpperLeg_R")]
        # Facing from the feet planted on the floor: the left hip lies on up x facing.
        for side in "LR":
            planted = j[:, i(f"Toes_{side}"), 2] < 0.06
            facing = (j[:, i(f"Toes_{side}")] - j[:, i(f"Foot_{side}")])[planted]
            left = np.cross(up, facing)
            assert ((left * hips[planted]).sum(-1) > 0).mean() > 0.8, (c.name, side)
        if c.content in ("walk", "run", "dash"):  # facing from the direction of travel
            travel = j[-1, i("Hips")] - j[0, i("Hips")]
            left = np.cross(up, travel)
            cos = left @ hips.mean(0) / np.linalg.norm(left) / np.linalg.norm(hips.mean(0))
            assert cos > 0.9, c.name
    h36m = raw_h36m_joints(walk)
    assert h36m.shape == (len(walk.joints), 17, 3)
    np.testing.assert_array_equal(h36m[:, 4], walk.joints[:, i("UpperLeg_L")])
    np.testing.assert_array_equal(h36m[:, 10], walk.joints[:, i("Head")])
    # The mapping's left joints (l_hip, l_shoulder) lie at world +x relative to the right ones
    # in the first walk frame, where the walker faces -y.
    assert h36m[0, 4, 0] > h36m[0, 1, 0] and h36m[0, 11, 0] > h36m[0, 14, 0]
    rot = head_rotation(walk)
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)


def test_retargeted_frames_have_human36m_joint_definitions(clips, h36m_dir, cache_dir):
    """The definition bones of the mapped clips point, on average in the torso frame, where
    Human3.6M's do (hips on the pelvis line, shoulders, nose, head top), within 1 degree; the
    limbs keep Bandai's rigid lengths."""
    from snappose3d.data.readers.bandai import DEFINITION_BONES, raw_h36m_joints, to_h36m
    from snappose3d.data.bodies import mean_directions
    from snappose3d.data.readers.h36m import H36MMocap, training_poses
    from snappose3d.skeleton import bone_lengths

    mocap = H36MMocap(h36m_dir, subjects=["S1"], cache_dir=cache_dir)
    reference = training_poses(mocap, ["S1"])[::20]
    clips = clips[:20]
    mapped = to_h36m(clips, reference)
    raw = np.concatenate([raw_h36m_joints(c) for c in clips])
    angle = np.degrees(np.arccos(np.clip((mean_directions(mapped, DEFINITION_BONES)
                                          * mean_directions(reference, DEFINITION_BONES)).sum(-1), -1, 1)))
    assert angle.max() < 1.0
    before = np.degrees(np.arccos(np.clip((mean_directions(raw - raw[:, :1], DEFINITION_BONES[:4])
                                           * mean_directions(reference, DEFINITION_BONES[:4])).sum(-1), -1, 1)))
    assert before.max() > 10.0  # Bandai's own hips and shoulders were defined otherwise
    np.testing.assert_allclose(mapped[:, 0], 0.0, atol=1e-12)
    limbs = [1, 2, 4, 5, 11, 12, 14, 15]  # thighs, shins, upper arms, forearms (BONES indices)
    np.testing.assert_allclose(bone_lengths(mapped)[:, limbs], bone_lengths(raw)[:, limbs], atol=1e-9)
