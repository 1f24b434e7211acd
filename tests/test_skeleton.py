import numpy as np
import pytest

from snappose3d.skeleton import (BONES, FLIP_PERM, JOINT_NAMES, LAYOUTS, LEFT, PARENTS, RIGHT, bone_lengths,
                                 convert, convert_scores, flip_joints)


def test_one_consistent_skeleton():
    assert len(JOINT_NAMES) == len(PARENTS) == 17
    assert len(BONES) == 16
    for j, p in enumerate(PARENTS):
        assert p < j  # parents come first: forward traversal works
    for left, right in zip(LEFT, RIGHT):
        assert JOINT_NAMES[left].replace("l_", "") == JOINT_NAMES[right].replace("r_", "")
    assert [FLIP_PERM[FLIP_PERM[j]] for j in range(17)] == list(range(17))


def test_flip_mirrors_and_swaps_without_mutating():
    pts = np.random.default_rng(0).normal(size=(2, 17, 3))
    before = pts.copy()
    out = flip_joints(pts)
    np.testing.assert_array_equal(pts, before)
    np.testing.assert_allclose(out[:, 4, 0], -pts[:, 1, 0])  # l_hip takes the mirrored r_hip
    np.testing.assert_allclose(out[:, 4, 1:], pts[:, 1, 1:])
    np.testing.assert_allclose(flip_joints(out), pts)


def test_3dhp_order_maps_into_h36m():
    src = np.arange(17, dtype=float)[:, None].repeat(2, 1)  # joint i holds value i
    out = convert(src, "3dhp")
    assert list(out[:, 0].astype(int)) == [14, 8, 9, 10, 11, 12, 13, 15, 1, 16, 0, 5, 6, 7, 2, 3, 4]


def test_coco_derives_and_documents():
    rng = np.random.default_rng(1)
    coco = rng.normal(size=(3, 17, 2))
    out = convert(coco, "coco")
    np.testing.assert_allclose(out[:, 0], (coco[:, 11] + coco[:, 12]) / 2)  # pelvis = mid hips
    np.testing.assert_allclose(out[:, 8], (coco[:, 5] + coco[:, 6]) / 2)  # thorax = mid shoulders
    np.testing.assert_allclose(out[:, 7], (out[:, 0] + out[:, 8]) / 2)  # spine = mid pelvis-thorax
    np.testing.assert_allclose(out[:, 13], coco[:, 9])  # l_wrist
    np.testing.assert_allclose(out[:, 16], coco[:, 10])  # r_wrist
    assert set(LAYOUTS["coco"].derived) == {"pelvis", "spine", "thorax", "head"}
    assert not np.isnan(out).any()


def test_humaneva_marks_missing_joint():
    he = np.random.default_rng(2).normal(size=(15, 3))
    out = convert(he, "humaneva")
    assert np.isnan(out[9]).all()  # neck_nose: HumanEva has none
    assert LAYOUTS["humaneva"].missing == ("neck_nose",)
    np.testing.assert_allclose(out[1], he[11])  # r_hip
    np.testing.assert_allclose(out[14], he[5])  # r_shoulder


def test_mediapipe_left_right():
    mp = np.random.default_rng(3).normal(size=(33, 2))
    out = convert(mp, "mediapipe")
    np.testing.assert_allclose(out[11], mp[11])  # l_shoulder
    np.testing.assert_allclose(out[14], mp[12])  # r_shoulder
    np.testing.assert_allclose(out[6], mp[27])  # l_ankle
    sc = convert_scores(np.linspace(0, 1, 33), "mediapipe")
    assert sc[0] == pytest.approx(min(23, 24) / 32)  # derived pelvis takes the weaker hip


def test_convert_errors():
    with pytest.raises(ValueError, match="unknown layout"):
        convert(np.zeros((17, 2)), "openpose")
    with pytest.raises(ValueError, match=r"expects \(\.\.\., 33, C\)"):
        convert(np.zeros((17, 2)), "mediapipe")


def test_bone_lengths_hand_case():
    pts = np.zeros((17, 3))
    pts[1] = [3, 4, 0]  # r_hip 5 from the pelvis
    lengths = bone_lengths(pts)
    assert lengths[BONES.index((0, 1))] == pytest.approx(5.0)
    assert lengths[BONES.index((1, 2))] == pytest.approx(5.0)  # r_knee at the origin


def test_impute_from_ancestors_takes_the_nearest_visible_ancestor():
    from snappose3d.skeleton import JOINT_NAMES, impute_from_ancestors

    j = {n: i for i, n in enumerate(JOINT_NAMES)}
    pts = np.arange(17 * 2, dtype=float).reshape(1, 17, 2)
    vis = np.ones((1, 17), bool)
    vis[0, [j["l_wrist"], j["l_elbow"], j["pelvis"]]] = False
    out = impute_from_ancestors(pts, vis)
    assert np.array_equal(out[0, j["l_wrist"]], pts[0, j["l_shoulder"]])  # elbow hidden too: the shoulder
    assert np.array_equal(out[0, j["l_elbow"]], pts[0, j["l_shoulder"]])
    assert np.array_equal(out[0, j["pelvis"]], pts[0, vis[0]].mean(0))  # the root has no ancestor
    assert np.array_equal(out[vis], pts[vis]) and pts[0, j["l_wrist"], 0] == 26  # input untouched
