"""Pose coverage: recombined, bent and tilted poses keep their bones and their limits."""
import numpy as np
import pytest

from snappose3d.data.synthesis.coverage import (FLEXION_DEG, LIMBS, CoverageModel, axis_angle, canonical, heading,
                                      hip_flexion, rarity_weights, recombine, swing_legs, turn_limbs)
from snappose3d.data.synthesis.stream import PoseStream, SynthesisConfig
from snappose3d.skeleton import BONES, PARENTS


def bone_lengths(p):
    return np.stack([np.linalg.norm(p[..., c, :] - p[..., q, :], axis=-1) for q, c in BONES], -1)


def flexion(p, ball, hinge, end):
    u, v = p[:, hinge] - p[:, ball], p[:, end] - p[:, hinge]
    cos = (u * v).sum(-1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def standing(n=1):
    """A T-less standing pose, z up, facing -y (right hip at -x... worked out by hand)."""
    p = np.zeros((17, 3))
    p[1], p[4] = [0.1, 0, 0], [-0.1, 0, 0]  # r_hip at +x: heading 0
    p[2], p[5] = [0.1, 0, -0.45], [-0.1, 0, -0.45]
    p[3], p[6] = [0.1, 0, -0.9], [-0.1, 0, -0.9]
    p[7], p[8], p[9], p[10] = [0, 0, 0.25], [0, 0, 0.5], [0, -0.05, 0.6], [0, 0, 0.72]
    p[14], p[11] = [0.18, 0, 0.5], [-0.18, 0, 0.5]
    p[15], p[12] = [0.18, 0, 0.22], [-0.18, 0, 0.22]
    p[16], p[13] = [0.18, 0, -0.03], [-0.18, 0, -0.03]
    return np.repeat(p[None], n, 0)


def random_poses(rng, n):
    """Standing poses with every bone's direction jittered (lengths kept): bent, varied limbs."""
    base = standing(n)
    out = base.copy()
    for j in range(1, 17):
        v = base[:, j] - base[:, PARENTS[j]]
        length = np.linalg.norm(v, axis=-1, keepdims=True)
        d = v / length + rng.normal(0, 0.8, (n, 3))
        out[:, j] = out[:, PARENTS[j]] + d / np.linalg.norm(d, axis=-1, keepdims=True) * length
    return out


def test_axis_angle_turns_x_onto_y_about_z():
    r = axis_angle(np.array([[0.0, 0, 1]]), np.array([np.pi / 2]))
    np.testing.assert_allclose(r[0] @ [1.0, 0, 0], [0, 1, 0], atol=1e-12)


def test_heading_of_a_pose_turned_by_30_degrees_is_30():
    p = standing()
    turned = np.einsum("ij,nkj->nki", axis_angle(np.array([[0.0, 0, 1]]), np.radians([30.0]))[0], p)
    assert heading(p)[0] == pytest.approx(0.0)
    assert np.degrees(heading(turned)[0]) == pytest.approx(30.0)


def test_recombine_keeps_the_legs_and_puts_the_partner_torso_on_them_facing_the_same_way():
    legs = standing()
    torso = standing()
    torso[0, 14:17, 1] -= [0.0, 0.28, 0.53]  # the right arm reaching forward (-y)
    torso[0, 15:17, 2] = 0.5  # ... horizontal
    # The partner faces 90 degrees away: its reach must come out along this pose's -y again.
    r90 = axis_angle(np.array([[0.0, 0, 1]]), np.radians([90.0]))[0]
    partner = np.einsum("ij,nkj->nki", r90, torso)
    out = recombine(legs, partner)
    np.testing.assert_allclose(out[:, :7], legs[:, :7], atol=1e-12)
    np.testing.assert_allclose(out[:, 7:], torso[:, 7:], atol=1e-12)


def test_turned_limbs_keep_their_bones_and_knees_and_elbows_stay_within_their_range():
    rng = np.random.default_rng(0)
    poses = random_poses(rng, 500)
    out = turn_limbs(rng, poses, limb_deg=30.0, hinge_deg=35.0)
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(poses), atol=1e-9)
    np.testing.assert_allclose(out[:, :2], poses[:, :2], atol=1e-12)  # the pelvis and hips do not move
    for limb in LIMBS:
        before, after = flexion(poses, *limb), flexion(out, *limb)
        bent = before > 10.0
        assert np.all(after[bent] >= FLEXION_DEG[0] - 1e-6) and np.all(after[bent] <= max(FLEXION_DEG[1], before.max()) + 1e-6)
        assert np.abs(after - before)[bent].max() <= 35.0 + 1e-6
        assert np.abs(after - before)[bent].mean() > 5.0  # they do move


def test_a_straight_limb_keeps_its_hinge_angle_and_turns_at_most_limb_deg():
    rng = np.random.default_rng(1)
    p = standing(200)
    out = turn_limbs(rng, p, limb_deg=20.0, hinge_deg=35.0)
    for ball, hinge, end in LIMBS:
        np.testing.assert_allclose(flexion(out, ball, hinge, end), 0.0, atol=1e-5)
        u0, u1 = p[:, hinge] - p[:, ball], out[:, hinge] - out[:, ball]
        angle = np.degrees(np.arccos(np.clip((u0 * u1).sum(-1) / np.linalg.norm(u0, axis=-1) ** 2, -1, 1)))
        assert angle.max() <= 20.0 + 1e-6 and angle.max() > 10.0


def test_tilt_turns_the_body_off_vertical_by_the_drawn_angle():
    rng = np.random.default_rng(2)
    p = standing(400)
    out = CoverageModel(tilt=1.0, tilt_deg=(40.0, 60.0)).apply(rng, p, p)
    up = out[:, 8] - out[:, 0]
    off = np.degrees(np.arccos(up[:, 2] / np.linalg.norm(up, axis=-1)))
    assert off.min() >= 40.0 - 1e-6 and off.max() <= 60.0 + 1e-6
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(p), atol=1e-9)


def test_legs_swung_to_90_degrees_point_forward_level_with_the_hips():
    # standing(): the trunk up +z, the right hip at +x, so forward (up x right) is +y; a thigh
    # at 90 degrees of flexion points along +y with its knee at the hip's height.
    p = standing(3)
    keep = p.copy()
    out = swing_legs(p, np.array([90.0, 90.0, 90.0]))
    np.testing.assert_allclose(out[:, 2], [[0.1, 0.45, 0.0]] * 3, atol=1e-12)
    np.testing.assert_allclose(out[:, 6], [[-0.1, 0.9, 0.0]] * 3, atol=1e-12)
    np.testing.assert_array_equal(out[:, [0, 1, 4] + list(range(7, 17))], p[:, [0, 1, 4] + list(range(7, 17))])
    np.testing.assert_array_equal(p, keep)
    np.testing.assert_allclose(hip_flexion(out)[0], 90.0, atol=1e-9)


def test_swung_legs_reach_the_drawn_mean_flexion_and_keep_their_bones_and_knees():
    rng = np.random.default_rng(8)
    p = random_poses(rng, 300)
    before, right = hip_flexion(p)
    out = CoverageModel(legs=1.0, legs_deg=(-10.0, 60.0)).apply(rng, p, p)
    after, right_after = hip_flexion(out)
    mean = hip_flexion(out, mean=True)[0]
    assert mean.min() >= -10.0 - 1e-9 and mean.max() <= 60.0 + 1e-9
    # One turn for both legs about the trunk's left-right axis, which stays: the thighs'
    # difference in flexion stays (modulo a turn), and so do the bones and the knees' bend.
    np.testing.assert_allclose(right_after, right, atol=1e-12)
    gap = (after[:, 0] - after[:, 1]) - (before[:, 0] - before[:, 1])
    np.testing.assert_allclose((gap + 180.0) % 360.0 - 180.0, 0.0, atol=1e-6)
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(p), atol=1e-9)
    for ball, hinge, end in LIMBS[:2]:
        np.testing.assert_allclose(flexion(out, ball, hinge, end), flexion(p, ball, hinge, end), atol=1e-6)


def test_a_legs_range_past_the_hip_is_refused():
    with pytest.raises(ValueError, match="hip's range"):
        CoverageModel(legs=0.2, legs_deg=(0.0, 150.0))


def test_zero_shares_change_nothing_and_the_input_is_not_modified():
    rng = np.random.default_rng(3)
    p = random_poses(rng, 50)
    keep = p.copy()
    out = CoverageModel(recombine=0.5, limbs=0.5, tilt=0.5).apply(rng, p, random_poses(rng, 50))
    np.testing.assert_array_equal(p, keep)
    assert 0 < (np.abs(out - p).max((1, 2)) > 1e-9).sum() < 50
    assert np.array_equal(CoverageModel().apply(rng, p, p), p)


def test_shares_outside_zero_to_one_are_refused():
    with pytest.raises(ValueError, match="share"):
        CoverageModel(tilt=1.5)


def test_canonical_poses_do_not_depend_on_heading_or_position():
    p = standing()
    moved = np.einsum("ij,nkj->nki", axis_angle(np.array([[0.0, 0, 1]]), np.radians([123.0]))[0], p) + [1.0, 2.0, 0.3]
    np.testing.assert_allclose(canonical(moved), canonical(p), atol=1e-12)


def test_rare_poses_weigh_by_their_inverse_neighbour_count():
    rng = np.random.default_rng(4)
    common = standing(3000) + rng.normal(0, 0.005, (3000, 17, 3))  # all within 0.1 m RMS of each other
    rare = random_poses(rng, 300)  # each far from every other
    w = rarity_weights(np.concatenate([common, rare]), power=1.0)
    # Every frame is a reference frame here (fewer than RARITY_SAMPLE): a common one has 3000
    # neighbours (itself included), a rare one 1, so the weights are 1/3001 and 1/2, normalised.
    z = 3000 / 3001 + 300 / 2
    np.testing.assert_allclose(w[:3000], 1 / 3001 / z, rtol=1e-9)
    np.testing.assert_allclose(w[3000:], 1 / 2 / z, rtol=1e-9)
    np.testing.assert_allclose(rarity_weights(common, power=0.0), 1 / 3000)


def test_the_stream_draws_rare_frames_more_often_with_rare_weights():
    rng = np.random.default_rng(5)
    pool = np.concatenate([standing(5000), random_poses(rng, 500)]).astype(np.float32)
    plain = PoseStream({"h36m": pool}, SynthesisConfig(pools={"h36m": 1.0}))
    weighted = PoseStream({"h36m": pool}, SynthesisConfig(pools={"h36m": 1.0}, coverage=CoverageModel(rare=1.0)))
    share = []
    for stream in (plain, weighted):
        frames = stream.frames(np.random.default_rng(6), 20000)
        share.append(np.mean(np.abs(frames - standing()).max((1, 2)) > 1e-6))
    assert share[0] == pytest.approx(500 / 5500, abs=0.01)
    # The 5000 copies weigh 1/5001 each, the 500 others 1/2 each.
    assert share[1] == pytest.approx(250 / (250 + 5000 / 5001), abs=0.005)


def test_the_stream_changes_its_poses_by_its_coverage_model_before_bodies_and_cameras():
    rng = np.random.default_rng(7)
    pool = standing(100).astype(np.float32)
    plain = PoseStream({"h36m": pool}, SynthesisConfig(pools={"h36m": 1.0}))
    tilted = PoseStream({"h36m": pool}, SynthesisConfig(
        pools={"h36m": 1.0}, coverage=CoverageModel(tilt=1.0, tilt_deg=(80.0, 90.0))))
    for stream, lo, hi in ((plain, 0.0, 1e-6), (tilted, 80.0, 90.0)):
        p = stream.poses(rng, 300)
        up = p[:, 8] - p[:, 0]
        off = np.degrees(np.arccos(np.clip(up[:, 2] / np.linalg.norm(up, axis=-1), -1, 1)))
        assert off.min() >= lo - 1e-4 and off.max() <= hi + 1e-4
    s = tilted.sample(rng, 200)  # lying bodies still make whole samples: 2D, visibility, 3D
    assert np.isfinite(s.keypoints_2d[s.visible]).all() and np.isfinite(s.pose_3d).all()
