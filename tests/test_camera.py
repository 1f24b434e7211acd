import numpy as np
import pytest

from snappose3d.camera import Camera, load_h36m_cameras, normalize_screen, project, unnormalize_screen

REAL_CAMERAS = [("S1", "54138969"), ("S5", "54138969"), ("S7", "55011271"), ("S8", "55011271")]


def test_real_frames_project_within_one_pixel(h36m_dir, real_frames):
    cams = load_h36m_cameras(h36m_dir / "cameras.pkl")
    names = [str(n) for n in real_frames["imgname"]]
    pinhole_worst = 0.0
    for i, key in enumerate(REAL_CAMERAS):
        assert key[1] in names[i]
        cam = cams[key]
        xyz = real_frames["S"][i, :, :3]
        part = real_frames["part"][i, :, :2]
        err = np.linalg.norm(cam.project(xyz) - part, axis=-1)
        assert err.max() < 1.0
        pinhole_worst = max(pinhole_worst, np.abs(cam.project(xyz, distort=False) - part).max())
    assert pinhole_worst > 2.0  # the distortion matters: the pinhole alone is off by more


def test_distortion_terms_hand_case():
    # x/z = 0.1, y/z = 0.2: r2 = 0.05; radial = 1 + 0.1 * 0.05 = 1.005;
    # tan = p1*y + p2*x = 0.01*0.2 + 0.02*0.1 = 0.004; x' = 0.1*1.009 + p2*r2 = 0.1009 + 0.001
    uv = project(np.array([0.1, 0.2, 1.0]), f=[100, 100], c=[0, 0], k=[0.1, 0, 0], p=[0.01, 0.02])
    np.testing.assert_allclose(uv, [100 * (0.1 * 1.009 + 0.02 * 0.05), 100 * (0.2 * 1.009 + 0.01 * 0.05)])


def test_world_camera_round_trip():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    cam = Camera(R=q, T=np.array([1.0, -2.0, 1.5]), f=np.array([1000.0, 1000]), c=np.array([500.0, 500]))
    x = rng.normal(size=(5, 17, 3))
    np.testing.assert_allclose(cam.camera_to_world(cam.world_to_camera(x)), x, atol=1e-12)
    # The camera centre is the camera-frame origin.
    np.testing.assert_allclose(cam.world_to_camera(cam.T), 0, atol=1e-12)


def test_h36m_camera_convention_upright(h36m_dir):
    # X_cam = R.T (X - T): world up must point up in the image (camera -y), with little roll.
    for cam in load_h36m_cameras(h36m_dir / "cameras.pkl").values():
        up_cam = cam.world_to_camera(cam.T + np.array([0, 0, 1.0]))
        assert up_cam[1] < -0.9
        assert abs(up_cam[0]) < 0.15


def test_screen_normalisation():
    xy = np.array([[0.0, 0.0], [1000.0, 1002.0], [500.0, 501.0]])
    n = normalize_screen(xy, 1000, 1002)
    np.testing.assert_allclose(n[0], [-1, -1.002])
    np.testing.assert_allclose(n[1], [1, 1.002])
    np.testing.assert_allclose(n[2], [0, 0], atol=1e-12)
    np.testing.assert_allclose(unnormalize_screen(n, 1000, 1002), xy)


def test_missing_camera_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="cameras.pkl"):
        load_h36m_cameras(tmp_path / "cameras.pkl")


def test_root_position_recovers_a_projected_pose_and_its_spread():
    from snappose3d.camera import root_position

    rng = np.random.default_rng(3)
    pose = rng.normal(0, 0.3, (2, 17, 3))
    pose -= pose[:, :1]
    truth = np.array([[0.4, -0.3, 4.0], [-1.0, 0.2, 7.5]])
    f, c = np.array([1100.0, 1090.0]), np.array([512.0, 500.0])
    placed = pose + truth[:, None]
    uv = placed[..., :2] / placed[..., 2:3] * f + c  # pinhole, by hand
    same = np.repeat(pose[:, None], 4, axis=1)
    root, spread = root_position(pose, same, uv, f, c)
    np.testing.assert_allclose(root, truth, atol=1e-9)
    np.testing.assert_allclose(spread, 0.0, atol=1e-9)
    # A hypothesis 10 % larger is placed 10 % farther (depth from size): the spread of two
    # such hypotheses in z is half their depth difference.
    scaled = np.stack([pose, pose * 1.1], axis=1)
    _, spread = root_position(pose, scaled, uv, f, c)
    np.testing.assert_allclose(spread[:, 2], 0.05 * truth[:, 2], rtol=0.02)


def test_rotation_between_opposite_vectors_is_half_a_turn():
    from snappose3d.camera import rotation_between

    a = np.array([[0.0, 0.0, 1.0], [0.6, 0.8, 0.0]])
    r = rotation_between(a, -a)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", r, a), -a, atol=1e-12)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0)
