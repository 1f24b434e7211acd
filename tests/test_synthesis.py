"""Bodies, virtual cameras, detector noise and input normalisation (the "mixed" training data)."""
import numpy as np
import pytest

from snappose3d.camera import ASSUMED_FOV_DEG, assumed_intrinsics, normalize_inputs, normalize_screen, project
from snappose3d.data.bodies import (BONE_IS_LEFT, SEGMENT_NAMES, SEGMENT_RANGES_M, BodyModel, retarget,
                                    segment_lengths)
from snappose3d.data.synthesis.noise import DetectorNoise, body_frame
from snappose3d.data.synthesis.views import NEAR_M, CameraModel, sample_views
from snappose3d.skeleton import BONES, LEFT, RIGHT, bone_lengths

# A standing T-ish pose, world z up, root at the origin (metres): built by hand.
STAND = np.array([
    [0, 0, 0], [-0.13, 0, 0], [-0.13, 0, -0.44], [-0.13, 0, -0.88], [0.13, 0, 0], [0.13, 0, -0.44],
    [0.13, 0, -0.88], [0, 0, 0.23], [0, 0, 0.48], [0, -0.05, 0.59], [0, 0, 0.7], [0.15, 0, 0.46],
    [0.43, 0, 0.46], [0.68, 0, 0.46], [-0.15, 0, 0.46], [-0.43, 0, 0.46], [-0.68, 0, 0.46]], float)


def test_bodies_stay_in_human_ranges_and_nearly_symmetric():
    model = BodyModel()
    b = model.sample(np.random.default_rng(0), 20000)
    seg = segment_lengths(b)
    slack = np.exp(model.asymmetry_clip / 2)
    for i, name in enumerate(SEGMENT_NAMES):
        lo, hi = SEGMENT_RANGES_M[name]
        assert seg[:, i].min() >= lo / slack - 1e-9 and seg[:, i].max() <= hi * slack + 1e-9, name
    left = np.flatnonzero(BONE_IS_LEFT)
    for li in left:
        p, c = BONES[li]
        twin = BONES.index((p if p not in LEFT else RIGHT[LEFT.index(p)], RIGHT[LEFT.index(c)]))
        ratio = b[:, li] / b[:, twin]
        assert np.abs(np.log(ratio)).max() <= model.asymmetry_clip + 1e-9
        assert np.abs(np.log(ratio)).mean() > 0.002  # asymmetric at all
    # Stature varies: leg length (thigh + shin) spread of several percent, not a single body.
    legs = seg[:, 1] + seg[:, 2]
    assert 0.05 < legs.std() / legs.mean() < 0.2


def test_retarget_sets_bone_lengths_and_keeps_directions():
    rng = np.random.default_rng(1)
    pose = STAND + rng.normal(0, 0.05, STAND.shape)
    pose -= pose[:1]
    lengths = BodyModel().sample(rng, 1)[0]
    before = pose.copy()
    out = retarget(pose, lengths)
    assert np.array_equal(pose, before)  # input untouched
    np.testing.assert_allclose(bone_lengths(out), lengths, atol=1e-12)
    for p, c in BONES:
        u = (pose[c] - pose[p]) / np.linalg.norm(pose[c] - pose[p])
        v = (out[c] - out[p]) / np.linalg.norm(out[c] - out[p])
        assert u @ v == pytest.approx(1.0, abs=1e-12)
    # Own lengths give the pose back.
    np.testing.assert_allclose(retarget(pose, bone_lengths(pose)), pose, atol=1e-12)


def test_retarget_by_hand():
    # Pelvis at origin, r_hip 0.1 m along -x, r_knee 0.4 m below: doubling the hip bone moves
    # the hip to -0.2 and carries the knee with it (worked by hand).
    pose = np.zeros((17, 3))
    pose[1] = [-0.1, 0, 0]
    pose[2] = [-0.1, 0, -0.4]
    lengths = bone_lengths(pose)
    lengths[0] = 0.2
    out = retarget(pose, lengths)
    np.testing.assert_allclose(out[1], [-0.2, 0, 0])
    np.testing.assert_allclose(out[2], [-0.2, 0, -0.4])


def test_virtual_cameras_keep_the_body_in_front_and_follow_their_ranges():
    model = CameraModel()
    rng = np.random.default_rng(2)
    world = np.repeat(STAND[None], 5000, 0)
    v = sample_views(rng, world, model)
    dist = np.linalg.norm(v.centre, axis=-1)
    assert dist.min() >= model.distance_m[0] - 1e-9 and dist.max() <= model.distance_m[1] + 1e-9
    np.testing.assert_allclose(np.linalg.norm(v.root_camera, axis=-1), dist, rtol=1e-9)  # root at the distance
    assert (v.root_camera[:, 2] > 0).all()  # the root in front of every camera
    assert (np.einsum("nij,nik->njk", v.rotation, v.rotation) - np.eye(3)).__abs__().max() < 1e-9
    assert np.allclose(np.linalg.det(v.rotation), 1.0)
    elev = np.degrees(np.arcsin(v.centre[:, 2] / dist))
    assert elev.max() <= model.elevation_deg[1] + 1.0 + 1e-6
    assert (v.centre[:, 2] >= STAND[:, 2].min() + model.min_camera_height_m - 1e-9).all()  # above the floor
    fov = np.degrees(2 * np.arctan(v.image_size.max(-1) / 2 / v.f[:, 0]))
    assert fov.min() >= model.fov_deg[0] - 1e-6 and fov.max() <= model.fov_deg[1] + 1e-6
    # Upright: world up seen in the camera points up the image (-y) within the roll clip plus the aim.
    up_cam = v.rotation[:, 2, :]  # world z in camera axes = third row of R
    tilt = np.degrees(np.arctan2(np.abs(up_cam[:, 0]), -up_cam[:, 1]))
    assert np.median(tilt) < model.roll_clip_deg
    # The root lands in the margin box; 2D is the pinhole projection of the camera-frame 3D.
    root_px = v.keypoints_2d[:, 0]
    size = v.image_size
    assert (root_px >= model.root_margin * size - 1e-6).all() and (root_px <= (1 - model.root_margin) * size + 1e-6).all()
    cam = v.pose_3d + v.root_camera[:, None]
    for i in range(0, 5000, 997):
        np.testing.assert_allclose(project(cam[i], v.f[i], v.c[i]), v.keypoints_2d[i], atol=1e-6)
    # Visible means inside the image and in front.
    inside = (v.keypoints_2d >= 0).all(-1) & (v.keypoints_2d < v.image_size[:, None]).all(-1) & (cam[..., 2] > NEAR_M)
    assert np.array_equal(inside, v.visible)
    assert 0.5 < v.visible.all(1).mean() < 1.0  # mostly whole bodies, some cut by the border
    # Both orientations of image.
    assert (v.image_size[:, 0] > v.image_size[:, 1]).any() and (v.image_size[:, 0] < v.image_size[:, 1]).any()


def _person(n, rng):
    world = np.repeat(STAND[None], n, 0)
    v = sample_views(rng, world, CameraModel(distance_m=(3.0, 3.0), root_margin=0.4))
    return v.keypoints_2d, v.visible


def test_noise_jitter_offsets_gross_and_swaps_match_their_parameters():
    rng = np.random.default_rng(3)
    k2d, vis = _person(40000, rng)
    size, down, right = body_frame(k2d)
    jitter = tuple(np.linspace(0.01, 0.03, 17))
    offsets = tuple((0.02 * (j % 3), 0.01 * (j % 2)) for j in range(17))
    plain = DetectorNoise(offsets=offsets, jitter=jitter, clean_fraction=0.0, level=(1.0, 1.0),
                          offset_strength=(1.0, 1.0), gross_rate=0.0, swap_rate=0.0)
    out, out_vis = plain.apply(rng, k2d, vis)
    assert np.array_equal(out_vis, vis)
    err = (out - k2d) / size[:, None, None]
    along_down = (err * down[:, None]).sum(-1)
    along_right = (err * right[:, None]).sum(-1)
    side = np.where(np.isin(np.arange(17), LEFT), -1.0, 1.0)
    np.testing.assert_allclose(along_down.mean(0), [o[0] for o in offsets], atol=1e-3)
    np.testing.assert_allclose(along_right.mean(0) * side, [o[1] for o in offsets], atol=1e-3)
    np.testing.assert_allclose(along_down.std(0), jitter, rtol=0.03)
    # Gross errors and swaps alone: rates as set; clean rows untouched.
    rough = DetectorNoise(offsets=((0.0, 0.0),) * 17, jitter=(0.0,) * 17, clean_fraction=0.25, gross_rate=0.05,
                          gross_hidden=0.5, swap_rate=0.1)
    before = k2d.copy()
    out, out_vis = rough.apply(rng, k2d, vis)
    assert np.array_equal(k2d, before)
    moved = np.linalg.norm(out - k2d, axis=-1) > 1e-6
    untouched = ~moved.any(1)
    assert untouched.mean() == pytest.approx(0.25 + 0.75 * (0.95 ** 17) * 0.9, abs=0.01)
    legs = list(LEFT[:3]) + list(RIGHT[:3])
    arms = list(LEFT[3:]) + list(RIGHT[3:])
    only_group_moved = moved[:, legs].all(1) | moved[:, arms].all(1)
    assert only_group_moved.mean() == pytest.approx(0.75 * 0.1, abs=0.01)
    hidden_rate = (~out_vis & vis).sum() / vis.sum()
    assert hidden_rate == pytest.approx(0.75 * 0.05 * 0.5, abs=0.004)


def test_input_normalisations():
    rng = np.random.default_rng(4)
    k2d = rng.uniform(100, 900, (6, 17, 2))
    wh = np.array([[1000.0, 800.0]] * 6)
    np.testing.assert_allclose(normalize_inputs(k2d, wh, "screen"), normalize_screen(k2d, 1000.0, 800.0))
    # person: the same for any shift and scale, the box spans [-1, 1] on its longer side.
    p = normalize_inputs(k2d, wh, "person")
    np.testing.assert_allclose(normalize_inputs(k2d * 2.5 + 40.0, wh, "person"), p, atol=1e-12)
    span = p.max(1) - p.min(1)
    np.testing.assert_allclose(span.max(-1), 2.0)
    vis = np.ones((6, 17), bool)
    vis[:, 13] = False
    ph = normalize_inputs(np.where(vis[..., None], k2d, 1e6), wh, "person", vis)
    assert (ph[:, 13] == 0).all() and np.abs(ph).max() <= 1.0 + 1e-12  # the hidden joint is not in the box
    # rays: the pinhole inverse, X / Z for a projected point.
    x_cam = np.concatenate([rng.uniform(-1, 1, (6, 17, 2)), rng.uniform(2, 6, (6, 17, 1))], -1)
    f, c = np.array([[1100.0, 1050.0]] * 6), np.array([[510.0, 390.0]] * 6)
    uv = project(x_cam, f[0], c[0])
    np.testing.assert_allclose(normalize_inputs(uv, wh, "rays", f=f, c=c), x_cam[..., :2] / x_cam[..., 2:], atol=1e-12)
    fa, ca = assumed_intrinsics(wh)
    assert np.degrees(2 * np.arctan(500.0 / fa[0, 0])) == pytest.approx(ASSUMED_FOV_DEG)
    np.testing.assert_allclose(ca, wh / 2)
    with pytest.raises(ValueError, match="unknown input normalisation"):
        normalize_inputs(k2d, wh, "pixels")


def test_pose_stream_mixes_pools_and_cameras_and_bounds_hidden_joints():
    from snappose3d.camera import Camera
    from snappose3d.data.synthesis.stream import PoseStream, SynthesisConfig

    # One real camera 4 m from the floor centre, looking along +y, slightly down (built by hand).
    forward = np.array([0.0, 1.0, -0.15]) / np.linalg.norm([0.0, 1.0, -0.15])
    from snappose3d.data.synthesis.views import look_at
    cam = Camera(R=look_at(forward[None])[0], T=np.array([0.0, -4.0, 1.5]), f=np.array([1100.0, 1100.0]),
                 c=np.array([500.0, 500.0]), width=1000, height=1000)
    crouch = STAND.copy()
    crouch[[2, 5], 1] += 0.3  # knees forward
    pools = {"h36m": np.repeat(STAND[None], 50, 0), "bandai": np.repeat(crouch[None], 50, 0)}
    cfg = SynthesisConfig(pools={"h36m": 0.5, "bandai": 0.5}, real_camera_fraction=0.3)
    stream = PoseStream(pools, cfg, [(cam, np.zeros(3))], max_hidden=3)
    a = stream.sample(np.random.default_rng(5), 3000)
    b = stream.sample(np.random.default_rng(5), 3000)
    assert np.array_equal(a.keypoints_2d, b.keypoints_2d) and np.array_equal(a.pose_3d, b.pose_3d)  # seeded
    assert (~a.visible).sum(1).max() <= 3
    np.testing.assert_allclose(a.pose_3d[:, 0], 0.0, atol=1e-12)  # root-relative targets
    real = (a.image_size == (1000, 1000)).all(1) & np.isclose(a.f[:, 0], 1100.0)
    assert 0.2 < real.mean() < 0.4  # the real camera's share (a virtual one is almost never exactly it)
    # Both pools drawn: the standing thigh is vertical in the world, the crouching one not, so
    # the angle between thigh and shin is 0 for one pool and clearly not for the other.
    thigh = a.pose_3d[:, 2] - a.pose_3d[:, 1]
    shin = a.pose_3d[:, 3] - a.pose_3d[:, 2]
    cos = (thigh * shin).sum(-1) / np.linalg.norm(thigh, axis=-1) / np.linalg.norm(shin, axis=-1)
    assert 0.4 < np.mean(cos > 0.999) < 0.6
    with pytest.raises(ValueError, match="no poses"):
        PoseStream({"h36m": pools["h36m"]}, cfg)


def test_crop_normalisation_is_the_person_box_seen_by_a_camera_turned_to_the_person():
    from snappose3d.camera import rotate_rows, view_rotation

    rng = np.random.default_rng(6)
    n = 50
    # Camera-frame poses off the optical axis (to the right and up), 3 to 6 m away.
    centre = np.stack([rng.uniform(0.5, 2.0, n), rng.uniform(-1.0, 0.0, n), rng.uniform(3, 6, n)], -1)
    x_cam = STAND[None] @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]).T + centre[:, None]
    f, c, wh = np.array([[1000.0, 1000.0]] * n), np.array([[640.0, 360.0]] * n), np.array([[1280.0, 720.0]] * n)
    uv = np.stack([project(x_cam[i], f[i], c[i]) for i in range(n)])
    q = view_rotation(uv, wh, "crop", f=f, c=c)
    assert np.allclose(np.einsum("nij,nkj->nik", q, q), np.eye(3))
    # The box centre's ray becomes the optical axis of the virtual camera.
    lo, hi = uv.min(1), uv.max(1)
    ray = np.concatenate([((lo + hi) / 2 - c) / f, np.ones((n, 1))], -1)
    turned = np.einsum("nij,nj->ni", q, ray)
    np.testing.assert_allclose(turned[:, :2] / turned[:, 2:], 0.0, atol=1e-12)
    # Independently: the 3D turned into the virtual camera, projected by a unit pinhole, person-normalised.
    xv = rotate_rows(x_cam, np.swapaxes(q, 1, 2))
    plane = xv[..., :2] / xv[..., 2:]
    expect = normalize_inputs(plane, wh, "person")
    np.testing.assert_allclose(normalize_inputs(uv, wh, "crop", f=f, c=c), expect, atol=1e-9)
    np.testing.assert_allclose(rotate_rows(xv, q), x_cam, atol=1e-12)  # and back
    # Other modes do not turn anything.
    np.testing.assert_allclose(view_rotation(uv, wh, "person"), np.broadcast_to(np.eye(3), (n, 3, 3)))
