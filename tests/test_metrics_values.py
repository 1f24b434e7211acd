"""metrics: values worked out by hand (issue #29, item 2), never produced by the code under test."""
import numpy as np
import pytest

from snappose3d import metrics

# Six joints on the axes, centroid 0: (+-1, 0, 0), (0, +-2, 0), (0, 0, +-3). Their scatter
# G = sum g g^T = diag(2 * 1^2, 2 * 2^2, 2 * 3^2) = diag(2, 8, 18).
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 2, 0], [0, -2, 0], [0, 0, 3], [0, 0, -3]], float)


@pytest.mark.parametrize("axis", [0, 2])
def test_p_mpjpe_of_a_mirrored_pose_takes_the_reflection_branch(axis):
    """pred = the mirror image M g (M = diag with -1 on ``axis``), shifted by (10, 20, 30).

    pc^T gc = M G. Mirror in x: = diag(-2, 8, 18); its SVD has singular values (18, 8, 2) and
    u v^T = M, det -1: the reflection branch flips the weakest direction (x, s = 2), giving
    R = I, singular values (18, 8, -2), scale = (18 + 8 - 2) / (2 + 8 + 18) = 24 / 28 = 6 / 7.
    Mirror in z: = diag(2, 8, -18), u v^T = diag(1, 1, -1); flipping x again gives
    R = diag(-1, 1, -1) (half a turn about y) and the same scale 6 / 7; p @ R maps the
    mirrored (1, 0, 0) to (-1, 0, 0) and (0, 0, -3) to (0, 0, 3), as the x mirror does.
    Either way the aligned joints are 6/7 of (-1, 0, 0), (1, 0, 0), (0, 2, 0), (0, -2, 0),
    (0, 0, 3), (0, 0, -3): errors 1 + 6/7 = 13/7 (x pair), 2 - 12/7 = 2/7 (y pair),
    3 - 18/7 = 3/7 (z pair); mean (2 * 13 + 2 * 2 + 2 * 3) / 7 / 6 = 36 / 42 = 6/7.
    A similarity allowing the reflection would give 0."""
    m = np.ones(3)
    m[axis] = -1
    pred = AXES * m + [10.0, 20.0, 30.0]
    aligned = metrics.procrustes_align(pred, AXES)
    want = 6 / 7 * np.array([[-1, 0, 0], [1, 0, 0], [0, 2, 0], [0, -2, 0], [0, 0, 3], [0, 0, -3]])
    np.testing.assert_allclose(aligned, want, atol=1e-12)
    assert metrics.p_mpjpe(pred, AXES) == pytest.approx(6 / 7, abs=1e-12)
    np.testing.assert_allclose(metrics.joint_errors(aligned, AXES), [13 / 7, 13 / 7, 2 / 7, 2 / 7, 3 / 7, 3 / 7],
                               atol=1e-12)
    # Batched over (2, 3) frames: the same number in every frame; a proper pose scores 0.
    batch = np.broadcast_to(pred, (2, 3, 6, 3))
    np.testing.assert_allclose(metrics.p_mpjpe(batch, np.broadcast_to(AXES, batch.shape)), np.full((2, 3), 6 / 7),
                               atol=1e-12)
    assert metrics.p_mpjpe(AXES * 2 + 5, AXES) == pytest.approx(0.0, abs=1e-12)


def test_procrustes_scale_and_translation_by_hand():
    # pred = half of gt, shifted by (1, 1, 1): the similarity doubles it and moves it back;
    # gt's centroid is (0, 0, 0).
    pred = AXES / 2 + 1
    np.testing.assert_allclose(metrics.procrustes_align(pred, AXES), AXES, atol=1e-12)
    # gt shifted to centroid (5, 0, 0): the aligned pose lands on it.
    np.testing.assert_allclose(metrics.procrustes_align(pred, AXES + [5, 0, 0]), AXES + [5, 0, 0], atol=1e-12)


def test_procrustes_leaves_out_missing_joints():
    # Joint 0 of pred is NaN and joint 5 of gt is infinite: the fit uses joints 1..4 only.
    # Those are (-1,0,0), (0,+-2,0), (0,0,3) of AXES, centroid (-1/4, 0, 3/4); pred = 3 x gt
    # on them, so the aligned pose equals gt there, and joints 0 and 5 come out NaN.
    pred = AXES * 3
    pred[0] = np.nan
    gt = AXES.copy()
    gt[5] = np.inf
    out = metrics.procrustes_align(pred, gt)
    assert np.isnan(out[[0, 5]]).all()
    np.testing.assert_allclose(out[1:5], AXES[1:5], atol=1e-12)
    assert metrics.p_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-12)


def test_mpjpe_and_nan_frames_by_hand():
    gt = np.zeros((2, 3, 3))
    pred = np.zeros((2, 3, 3))
    pred[0, 0] = [3, 4, 0]  # 5
    pred[0, 1] = [0, 0, 1]  # 1
    pred[0, 2] = [np.nan, 0, 0]  # missing: left out, not 0: mean (5 + 1) / 2 = 3
    pred[1] = np.nan  # no valid joint: NaN
    out = metrics.mpjpe(pred, gt)
    assert out[0] == 3.0 and np.isnan(out[1])
    errs = metrics.joint_errors(pred, gt)
    assert errs[0, 0] == 5.0 and errs[0, 1] == 1.0 and np.isnan(errs[0, 2])


def test_pck_boundary_and_auc_by_hand():
    # Two scored joints (0 and 1): errors 150 and 150.001 mm. PCK at 150: 150 <= 150 counts,
    # 150.001 does not: 1/2.
    gt = np.zeros((3, 3))
    pred = np.array([[150.0, 0, 0], [150.001, 0, 0], [0, 0, 0]])
    assert metrics.pck(pred, gt, 150.0, joints=(0, 1)) == 0.5
    assert metrics.pck(pred, gt, joints=(0, 1)) == 0.5  # the default threshold is 150 mm
    # Joint 2 (error 0) with joint 1: thresholds 0, 5, ..., 150 (31 of them): joint 2 is within
    # all 31, joint 1 within none: AUC = (31 + 0) / 2 / 31 = 1/2; joints 0 and 2:
    # joint 0 within only 150 (1 of 31): (31 + 1) / 62 = 16/31.
    assert metrics.auc(pred, gt, joints=(1, 2)) == pytest.approx(0.5)
    assert metrics.auc(pred, gt, joints=(0, 2)) == pytest.approx(16 / 31)
    assert len(metrics.AUC_THRESHOLDS_MM) == 31 and metrics.AUC_THRESHOLDS_MM[-1] == 150.0
    # A missing scored joint is left out: joint 1 NaN -> PCK of joint 0 alone = 1.
    pred[1] = np.nan
    assert metrics.pck(pred, gt, 150.0, joints=(0, 1)) == 1.0


def test_per_group_means_by_hand():
    # a: 1, 3 and a NaN frame, left out (mean 2); b: 10. Over groups (2 + 10) / 2 = 6; over
    # frames (1 + 10 + 3) / 3 = 14/3.
    out = metrics.per_group([1.0, 10.0, 3.0, np.nan], ["a", "b", "a", "a"])
    assert out["a"] == 2.0 and out["b"] == 10.0
    assert out[metrics.MEAN_OVER_GROUPS] == 6.0
    assert out[metrics.MEAN_OVER_FRAMES] == pytest.approx(14 / 3)
    out = metrics.per_group(np.array([[1.0, 10.0], [3.0, 4.0]]), ["a", "b", "a", "a"])
    # a: 1, 3, 4 -> 8/3; b: 10; groups (8/3 + 10) / 2 = 19/3; frames 18 / 4 = 4.5.
    assert out["a"] == pytest.approx(8 / 3) and out["b"] == 10.0
    assert out[metrics.MEAN_OVER_GROUPS] == pytest.approx(19 / 3)
    assert out[metrics.MEAN_OVER_FRAMES] == 4.5
    assert list(out) == ["a", "b", metrics.MEAN_OVER_GROUPS, metrics.MEAN_OVER_FRAMES]
    with pytest.raises(ValueError, match="^3 scores but 2 group labels$"):
        metrics.per_group([1.0, 2.0, 3.0], ["a", "b"])
    empty = metrics.per_group([], [])
    assert np.isnan(empty[metrics.MEAN_OVER_GROUPS]) and np.isnan(empty[metrics.MEAN_OVER_FRAMES])


# --- issue #29: the survivors of the first mutation runs -------------------------------------
LONG = np.longdouble
needs_long = pytest.mark.skipif(np.finfo(LONG).eps == np.finfo(np.float64).eps,
                                reason="np.longdouble is float64 on this platform")


@needs_long
def test_extended_precision_inputs_are_computed_in_float64():
    # joint_errors: (3, 4, 0) -> 5, in float64 whatever the inputs' dtype.
    a, b = np.array([[3.0, 4.0, 0.0]]), np.zeros((1, 3))
    for p, g in ((a.astype(LONG), b), (a, b.astype(LONG))):
        e = metrics.joint_errors(p, g)
        assert e.dtype == np.float64 and e[0] == 5.0
    # procrustes_align: NumPy's SVD has no extended precision, so the inputs must be float64
    # by then. gt = pred shifted by (10, 20, 30): aligned = gt.
    gt = AXES + [10.0, 20.0, 30.0]
    for p, g in ((AXES.astype(LONG), gt), (AXES, gt.astype(LONG))):
        out = metrics.procrustes_align(p, g)
        assert out.dtype == np.float64
        np.testing.assert_allclose(out, gt, atol=1e-12)


def test_joint_errors_of_infinite_joints_warn_nothing():
    import warnings

    # inf - inf is NaN (an "invalid" operation) inside, but the joint is reported missing, silently.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = metrics.joint_errors(np.array([[np.inf, 0, 0], [3.0, 4.0, 0]]), np.array([[np.inf, 0, 0], [0.0, 0, 0]]))
    assert np.isnan(e[0]) and e[1] == 5.0


def test_procrustes_of_one_valid_joint_and_of_a_small_pose():
    # One valid joint: its centroid is itself (divided by its count 1): the centred poses are
    # 0, the scale 0 / 1e-12 = 0, and the aligned joint is the gt centroid, the gt joint itself.
    pred = np.array([[0.0, 0, 0], [np.nan, 0, 0]])
    gt = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    out = metrics.procrustes_align(pred, gt)
    np.testing.assert_allclose(out[0], [1, 2, 3], atol=1e-12)
    assert np.isnan(out[1]).all()
    # pred = AXES / 100 (scatter sum 28 / 10^4 < 1): the scale is 100, aligned = gt exactly
    # (the 1e-12 floor only guards a zero scatter).
    np.testing.assert_allclose(metrics.procrustes_align(AXES / 100, AXES), AXES, atol=1e-9)


def test_pck_and_auc_per_frame_by_hand():
    # Two frames, joints 0 and 1 scored. Frame 0 errors 0 and 0: PCK(150) 1, AUC 1. Frame 1
    # errors 200 and 0: PCK 1/2; AUC: joint 0 within no threshold, joint 1 within all 31: 1/2.
    gt = np.zeros((2, 2, 3))
    pred = np.zeros((2, 2, 3))
    pred[1, 0] = [200.0, 0, 0]
    np.testing.assert_array_equal(metrics.pck(pred, gt, 150.0, joints=(0, 1)), [1.0, 0.5])
    np.testing.assert_allclose(metrics.auc(pred, gt, joints=(0, 1)), [1.0, 0.5])


def test_per_group_of_nothing_warns_nothing():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "Mean of empty slice"
        out = metrics.per_group([], [])
    assert list(out) == [metrics.MEAN_OVER_GROUPS, metrics.MEAN_OVER_FRAMES]
    assert np.isnan(out[metrics.MEAN_OVER_GROUPS]) and np.isnan(out[metrics.MEAN_OVER_FRAMES])
