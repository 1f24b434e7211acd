import numpy as np
import pytest

from snappose3d import aggregation as agg
from snappose3d.camera import estimate_translation


def test_average_median_hand_case():
    h = np.zeros((1, 3, 2, 3))
    h[0, :, 0, 0] = [0.0, 1.0, 10.0]  # joint 0, x over three hypotheses
    assert agg.average(h)[0, 0, 0] == pytest.approx(11 / 3)
    assert agg.median(h)[0, 0, 0] == pytest.approx(1.0)


def test_oracles_pick_the_closest_in_each_frame():
    # Two frames whose best hypotheses differ (frame 0: hypothesis 1, frame 1: hypothesis 0),
    # so a choice made once for the batch would be wrong for one of them.
    gt = np.zeros((2, 2, 3))
    h = np.zeros((2, 2, 2, 3))
    h[0, 0] = [[1.0, 0, 0], [9.0, 0, 0]]  # errors 1, 9: mean 5
    h[0, 1] = [[4.0, 0, 0], [4.0, 0, 0]]  # errors 4, 4: mean 4 -> frame 0's best pose
    h[1, 0] = [[0.0, 2.0, 0], [0.0, 2.0, 0]]  # errors 2, 2: mean 2 -> frame 1's best pose
    h[1, 1] = [[0.0, 0.5, 0], [0.0, 7.0, 0]]  # errors 0.5, 7: mean 3.75
    np.testing.assert_allclose(agg.best_pose(h, gt), np.stack([h[0, 1], h[1, 0]]))
    # Joint by joint: frame 0 takes joint 0 from hypothesis 0 and joint 1 from hypothesis 1,
    # frame 1 the other way round.
    np.testing.assert_allclose(agg.best_joint(h, gt), [[[1.0, 0, 0], [4.0, 0, 0]], [[0.0, 0.5, 0], [0.0, 2.0, 0]]])


def test_random_is_one_of_them_and_seeded():
    h = np.random.default_rng(0).normal(size=(5, 4, 17, 3))
    r = agg.random_choice(h, seed=3)
    for i in range(5):
        assert any(np.array_equal(r[i], h[i, k]) for k in range(4))
    np.testing.assert_array_equal(r, agg.random_choice(h, seed=3))


def test_reprojection_picks_joints_that_match_the_image():
    rng = np.random.default_rng(1)
    gt = rng.normal(scale=0.3, size=(2, 17, 3))
    gt -= gt[:, :1]
    f, c = np.array([1000.0, 1000.0]), np.array([500.0, 500.0])
    placed = gt + np.array([0.2, -0.1, 4.0])
    uv = placed[..., :2] / placed[..., 2:] * f + c
    h = gt[:, None] + rng.normal(scale=0.05, size=(2, 6, 17, 3))
    h[:, 2] = gt  # one hypothesis is exact; the others err joint by joint
    out = agg.reprojection(h, uv, f, c)
    err = np.linalg.norm(out - gt, axis=-1)
    assert np.mean(err < 1e-9) > 0.8  # most joints come from the exact hypothesis
    assert err.mean() < np.linalg.norm(agg.average(h) - gt, axis=-1).mean()
    t = estimate_translation(gt, uv, f, c)
    np.testing.assert_allclose(t, [[0.2, -0.1, 4.0]] * 2, atol=1e-9)


def test_confidence_and_spread():
    h = np.zeros((1, 2, 17, 3))
    h[0, 1, 5, 0] = 2.0  # one coordinate differs by 2 between the two hypotheses: variance 1
    assert agg.confidence(h)[0] == pytest.approx(1 / (17 * 3))
    spread = agg.joint_spread(h)
    assert spread[0, 5] == pytest.approx(np.sqrt(1 / 3))
    assert spread[0, 4] == 0


def test_unknown_and_oracle_errors():
    h = np.zeros((1, 2, 17, 3))
    with pytest.raises(ValueError, match="unknown aggregation"):
        agg.aggregate(h, "mode")
    with pytest.raises(ValueError, match="ground truth"):
        agg.aggregate(h, "best_pose")


def test_reprojection_projects_through_the_distortion_of_the_2d():
    # Human3.6M's 2D comes through each camera's radial and tangential distortion: the
    # hypotheses must be projected the same way before their joints are compared with it.
    rng = np.random.default_rng(3)
    n, hyp, j = 4, 6, 17
    h = rng.normal(0, 0.25, (n, hyp, j, 3))
    h -= h[:, :, :1]
    f, c = np.full((n, 2), 900.0), np.full((n, 2), 500.0)
    k = np.tile([0.25, -0.1, 0.02], (n, 1))
    p = np.tile([0.01, -0.02], (n, 1))
    uv = rng.uniform(250, 750, (n, j, 2))
    t = estimate_translation(h.mean(1), uv, f[:, None], c[:, None])  # as the function places them
    xyz = h + t[:, None, None]
    xy = xyz[..., :2] / xyz[..., 2:]
    r2 = (xy ** 2).sum(-1)
    kk, pp = k[:, None, None], p[:, None, None]
    radial = 1 + kk[..., 0] * r2 + kk[..., 1] * r2 ** 2 + kk[..., 2] * r2 ** 3
    tangential = pp[..., 0] * xy[..., 1] + pp[..., 1] * xy[..., 0]
    u = xy[..., 0] * (radial + tangential) + pp[..., 1] * r2
    v = xy[..., 1] * (radial + tangential) + pp[..., 0] * r2
    distorted = np.stack([u, v], -1) * f[:, None, None] + c[:, None, None]
    pinhole = xy * f[:, None, None] + c[:, None, None]
    picks = {name: np.linalg.norm(proj - uv[:, None], axis=-1).argmin(1) for name, proj in
             (("distorted", distorted), ("pinhole", pinhole))}
    assert (picks["distorted"] != picks["pinhole"]).any()  # the distortion changes some choices
    want = np.take_along_axis(h, picks["distorted"][:, None, :, None], axis=1)[:, 0]
    np.testing.assert_array_equal(agg.reprojection(h, uv, f, c, k=k, p=p), want)
    np.testing.assert_array_equal(agg.reprojection(h, uv, f[0], c[0], k=k[0], p=p[0]), want)  # one camera
    pin = np.take_along_axis(h, picks["pinhole"][:, None, :, None], axis=1)[:, 0]
    np.testing.assert_array_equal(agg.reprojection(h, uv, f, c), pin)
