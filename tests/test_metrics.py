import numpy as np
import pytest

from snappose3d.metrics import auc, mpjpe, p_mpjpe, pck, per_group, procrustes_align


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_mpjpe_hand_worked_three_joints():
    gt = np.zeros((3, 3))
    pred = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 2.0], [1.0, 2.0, 2.0]])  # errors 5, 2, 3
    assert mpjpe(pred, gt) == pytest.approx(10 / 3)


def test_p_mpjpe_recovers_known_similarity():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(4, 17, 3)) * 300
    rot = _rotation([1, 2, 3], 0.7)
    pred = 1.7 * gt @ rot.T + np.array([10.0, -40.0, 250.0])
    assert mpjpe(pred, gt).min() > 100
    np.testing.assert_allclose(p_mpjpe(pred, gt), 0, atol=1e-9)


def test_p_mpjpe_does_not_reflect():
    gt = np.random.default_rng(1).normal(size=(17, 3)) * 200
    mirrored = gt * np.array([-1, 1, 1])
    assert p_mpjpe(mirrored, gt) > 10  # a reflection is not a rotation


def test_p_mpjpe_hand_case():
    gt = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    pred = gt.copy()
    pred[0, 0] = 2.0
    # By hand: pred's centroid is (0.25, 0, 0); the mirror symmetry in y makes the best
    # rotation the identity; scale = <pc, gt> / |pc|^2 = (1.75 + 1.25 + 2) / 6.75.
    pc = pred - [0.25, 0, 0]
    aligned = pc * (5 / 6.75)
    expected = np.mean(np.linalg.norm(aligned - gt, axis=1))
    assert p_mpjpe(pred, gt) == pytest.approx(expected, abs=1e-12)
    assert expected == pytest.approx(0.2519, abs=1e-4)


def test_pck_auc_known_distances():
    gt = np.zeros((17, 3))
    pred = np.zeros((17, 3))
    # MPI-INF-3DHP's PCK scores 14 joints: head, neck (thorax), shoulders, elbows, wrists, hips,
    # knees and ankles, not the pelvis, spine or nose (named here, not taken from the code).
    from snappose3d.skeleton import JOINT_NAMES
    scored = ["head", "thorax", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist",
              "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle"]
    for i, name in enumerate(scored):  # errors 0, 10, ..., 130 mm along x
        pred[JOINT_NAMES.index(name), 0] = 10.0 * i
    for name in ("pelvis", "spine", "neck_nose"):  # not scored: however wrong
        pred[JOINT_NAMES.index(name), 0] = 1000.0
    assert pck(pred, gt, 150) == pytest.approx(1.0)
    assert pck(pred, gt, 45) == pytest.approx(5 / 14)  # 0, 10, 20, 30, 40
    # AUC over t = 0..150 step 5: mean over t of #(10 i <= t) / 14, computed directly.
    expected = np.mean([sum(10 * i <= t for i in range(14)) / 14 for t in range(0, 151, 5)])
    assert auc(pred, gt) == pytest.approx(expected)


def test_missing_joints_left_out():
    gt = np.zeros((2, 3, 3))
    pred = np.array([[[3.0, 4, 0], [np.nan, 0, 0], [1.0, 0, 0]], [[2.0, 0, 0]] * 3])
    np.testing.assert_allclose(mpjpe(pred, gt), [3.0, 2.0])  # (5 + 1) / 2, not (5 + 0 + 1) / 3
    aligned = procrustes_align(pred, gt)
    assert np.isnan(aligned[0, 1]).all() and not np.isnan(aligned[0, 0]).any()


def test_per_group_means():
    scores = np.array([10.0, 20.0, 30.0, 100.0, np.nan])
    actions = ["walking", "walking", "walking", "eating", "eating"]
    out = per_group(scores, actions)
    assert out["walking"] == pytest.approx(20.0)  # frame-weighted within an action
    assert out["eating"] == pytest.approx(100.0)  # the NaN frame is left out
    assert out["mean_over_groups"] == pytest.approx((20.0 + 100.0) / 2)
    assert out["mean_over_frames"] == pytest.approx((10 + 20 + 30 + 100) / 4)
    with pytest.raises(ValueError, match="5 scores but 4 group labels"):
        per_group(scores, actions[:4])


def test_infinite_joint_is_missing_not_an_svd_failure():
    # An infinite coordinate (a division by a zero depth upstream) has no position: it takes no
    # part in the fit, as a NaN, instead of stopping the whole evaluation with LinAlgError.
    rng = np.random.default_rng(2)
    gt = rng.normal(size=(17, 3)) * 300
    pred = 0.5 * gt @ _rotation([0, 0, 1], 0.4).T + 20.0
    broken = pred.copy()
    broken[5, 1] = np.inf
    aligned = procrustes_align(broken, gt)
    assert np.isnan(aligned[5]).all()
    keep = np.arange(17) != 5
    np.testing.assert_allclose(aligned[keep], gt[keep], atol=1e-9)  # the other 16 still fit exactly
    assert p_mpjpe(broken, gt) == pytest.approx(0.0, abs=1e-9)
    errors = np.linalg.norm(pred - gt, axis=1)
    assert mpjpe(broken, gt) == pytest.approx(errors[keep].mean())  # 16 joints, not inf
