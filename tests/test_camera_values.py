"""camera: values worked out by hand (issue #29, item 2), never produced by the code under test."""
import pickle

import numpy as np
import pytest

from snappose3d import camera

F = np.array([1000.0, 1100.0])
C = np.array([500.0, 400.0])
# A root-relative pose of 6 joints (m) and where its root is in the camera (m).
POSE = np.array([[0, 0, 0], [0.2, 0.1, 0.05], [-0.2, 0.1, -0.05], [0, -0.5, 0.1], [0.3, -0.4, 0.2],
                 [-0.1, 0.6, -0.1]])
T = np.array([0.3, -0.2, 5.0])


def _pinhole(x):
    """The pinhole written out: u = fx X / Z + cx, v = fy Y / Z + cy (independent of camera.project)."""
    return np.stack([F[0] * x[:, 0] / x[:, 2] + C[0], F[1] * x[:, 1] / x[:, 2] + C[1]], axis=-1)


def test_estimate_translation_recovers_it_exactly_with_hidden_joints():
    uv = _pinhole(POSE + T)
    # Hand check of joint 1: X = 0.5, Y = -0.1, Z = 5.05: u = 1000 * 0.5 / 5.05 + 500 = 599.00990...,
    # v = 1100 * -0.1 / 5.05 + 400 = 378.21782...
    assert uv[1, 0] == pytest.approx(500 + 500 / 5.05) and uv[1, 1] == pytest.approx(400 - 110 / 5.05)
    visible = np.array([True, False, True, True, False, True])
    uv[~visible] = np.nan  # hidden joints may be NaN: they take no part
    t = camera.estimate_translation(POSE[None], uv[None], F, C, visible[None])
    np.testing.assert_allclose(t[0], T, rtol=0, atol=1e-9)
    # Every joint visible (no mask): the same translation.
    t = camera.estimate_translation(POSE[None], _pinhole(POSE + T)[None], F, C)
    np.testing.assert_allclose(t[0], T, rtol=0, atol=1e-9)
    # Per-frame intrinsics (N, 1, 2), two frames with two translations.
    t2 = np.array([-0.4, 0.1, 3.0])
    uv2 = np.stack([_pinhole(POSE + T), _pinhole(POSE + t2)])
    t = camera.estimate_translation(np.stack([POSE, POSE]), uv2, np.tile(F, (2, 1, 1)), np.tile(C, (2, 1, 1)))
    np.testing.assert_allclose(t, [T, t2], rtol=0, atol=1e-9)


def test_root_position_of_identical_hypotheses_has_no_spread():
    uv = _pinhole(POSE + T)[None]
    hyp = np.stack([POSE, POSE, POSE])[None]  # (1, 3, J, 3)
    root, sd = camera.root_position(POSE[None], hyp, uv, F, C, np.ones((1, 6), bool))
    np.testing.assert_allclose(root[0], T, atol=1e-9)
    np.testing.assert_allclose(sd, 0.0, atol=1e-9)
    # Two hypotheses, the pose at half and at double size: depths 5 / 2 ... their sd is half
    # their difference. A pose scaled by s projects like the pose at depth s * z: the
    # translations are s * T (root at the origin), so tz = 2.5 and 10: sd (10 - 2.5) / 2 = 3.75.
    hyp = np.stack([POSE / 2, POSE * 2])[None]
    _, sd = camera.root_position(POSE[None], hyp, uv, F, C)
    assert sd[0, 2] == pytest.approx(3.75, abs=1e-9)


def test_project_pinhole_and_distortion_by_hand():
    x = np.array([[0.5, -0.25, 2.0]])  # x / z = 0.25, y / z = -0.125
    # Plain: u = 1000 * 0.25 + 500 = 750, v = 1100 * -0.125 + 400 = 262.5.
    np.testing.assert_allclose(camera.project(x, F, C), [[750, 262.5]])
    # k1 = 0.1 only: r^2 = 0.0625 + 0.015625 = 0.078125, radial 1.0078125:
    # u = 1000 * 0.25 * 1.0078125 + 500 = 751.953125, v = 1100 * -0.125 * 1.0078125 + 400 = 261.42578125.
    np.testing.assert_allclose(camera.project(x, F, C, k=[0.1, 0, 0]), [[751.953125, 261.42578125]])
    # k2 = 1 only: radial 1 + r^4 = 1.006103515625; k3 = 1 only: 1 + r^6 = 1.000476837158203125.
    np.testing.assert_allclose(camera.project(x, F, C, k=[0, 1, 0])[0, 0], 250 * 1.006103515625 + 500)
    np.testing.assert_allclose(camera.project(x, F, C, k=[0, 0, 1])[0, 0], 250 * 1.000476837158203125 + 500)
    # p = (p1, p2) = (0.01, 0.02): tan = p1 y + p2 x = -0.00125 + 0.005 = 0.00375;
    # x' = 0.25 * 1.00375 + p2 r^2 = 0.2509375 + 0.0015625 = 0.2525;
    # y' = -0.125 * 1.00375 + p1 r^2 = -0.12546875 + 0.00078125 = -0.1246875.
    np.testing.assert_allclose(camera.project(x, F, C, p=[0.01, 0.02]), [[752.5, 400 - 137.15625]])
    cam = camera.Camera(R=np.eye(3), T=np.zeros(3), f=F, c=C, k=np.array([0.1, 0, 0]))
    np.testing.assert_allclose(cam.project(x), [[751.953125, 261.42578125]])
    np.testing.assert_allclose(cam.project(x, distort=False), [[750, 262.5]])
    np.testing.assert_array_equal(cam.intrinsics, [[1000, 0, 500], [0, 1100, 400], [0, 0, 1]])
    # A (2, 1) column of f is one camera's, flattened.
    np.testing.assert_allclose(camera.project(x, F.reshape(2, 1), C.reshape(2, 1)), [[750, 262.5]])


def test_world_and_camera_frames_by_hand():
    # R's columns are the camera axes in world coordinates: camera x = world y, camera y =
    # world z, camera z = world x; camera centre T = (1, 2, 3).
    r = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float)
    cam = camera.Camera(R=r, T=np.array([1.0, 2.0, 3.0]), f=F, c=C)
    # World (2, 4, 6) - T = (1, 2, 3) -> camera (world y, world z, world x) = (2, 3, 1).
    np.testing.assert_allclose(cam.world_to_camera([2.0, 4.0, 6.0]), [2, 3, 1])
    np.testing.assert_allclose(cam.camera_to_world([2.0, 3.0, 1.0]), [2, 4, 6])


def test_screen_normalisation_by_hand():
    # w = 1000, h = 500: x / 1000 * 2 - 1, y / 1000 * 2 - 0.5.
    xy = np.array([[250.0, 125.0], [1000.0, 500.0]])
    np.testing.assert_allclose(camera.normalize_screen(xy, 1000, 500), [[-0.5, -0.25], [1.0, 0.5]])
    np.testing.assert_allclose(camera.unnormalize_screen([[-0.5, -0.25], [1.0, 0.5]], 1000, 500), xy)


def test_assumed_intrinsics_by_hand():
    # 60 degrees across the longer side 640: f = 320 / tan(30 deg) = 320 * sqrt(3) = 554.2562...
    f, c = camera.assumed_intrinsics(np.array([[640.0, 480.0], [300.0, 900.0]]))
    np.testing.assert_allclose(f, [[320 * 3 ** 0.5] * 2, [450 * 3 ** 0.5] * 2])
    np.testing.assert_allclose(c, [[320, 240], [150, 450]])


def test_rotation_between_by_hand():
    # z onto x: a quarter turn about y (z x x = y): [[0, 0, 1], [0, 1, 0], [-1, 0, 0]].
    r = camera.rotation_between(np.array([0.0, 0, 1]), np.array([[1.0, 0, 0]]))
    np.testing.assert_allclose(r[0], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-12)
    # A vector onto itself: the identity; onto its opposite: half a turn, R a = -a, det 1.
    a = np.array([0.6, 0.8, 0.0])
    r = camera.rotation_between(a, np.array([a, -a]))
    np.testing.assert_allclose(r[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(r[1] @ a, -a, atol=1e-12)
    np.testing.assert_allclose(r[1] @ r[1].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r[1]) == pytest.approx(1.0)
    # The half turn's axis is perpendicular to a: (0.6, 0.8, 0) x z = (0.8, -0.6, 0) up to sign,
    # so R = 2 n n^T - I keeps z -> -z.
    np.testing.assert_allclose(r[1] @ [0, 0, 1.0], [0, 0, -1], atol=1e-12)


def test_lifter_inputs_by_hand():
    k = np.array([[[100.0, 200.0], [300.0, 200.0], [200.0, 400.0], [900.0, 900.0]]])
    vis = np.array([[True, True, True, False]])
    wh = np.array([[1000.0, 500.0]])
    # person: box (100, 200)-(300, 400) of the visible joints, centre (200, 300), half of the
    # longer side 100: (-1, -1), (1, -1), (0, 1); the hidden joint comes out 0.
    out, q = camera.lifter_inputs(k, wh, "person", vis)
    np.testing.assert_allclose(out[0], [[-1, -1], [1, -1], [0, 1], [0, 0]])
    np.testing.assert_array_equal(q[0], np.eye(3))
    # screen: x / 1000 * 2 - 1, y / 1000 * 2 - 0.5.
    out = camera.normalize_inputs(k, wh, "screen", vis)
    np.testing.assert_allclose(out[0], [[-0.8, -0.1], [-0.4, -0.1], [-0.6, 0.3], [0, 0]])
    # rays with f = (100, 200), c = (100, 200): ((x - 100) / 100, (y - 200) / 200).
    f, c = np.array([[100.0, 200.0]]), np.array([[100.0, 200.0]])
    out = camera.normalize_inputs(k, wh, "rays", vis, f, c)
    np.testing.assert_allclose(out[0], [[0, 0], [2, 0], [1, 1], [0, 0]])
    # crop, the box centred on the principal point (200, 300): the virtual camera is the real
    # one (Q = I), rays (x - 200) / 100, (y - 300) / 200 = (-1, -0.5), (1, -0.5), (0, 0.5), then
    # person-normalised: centre (0, 0), half max(2, 1) / 2 = 1.
    c = np.array([[200.0, 300.0]])
    out, q = camera.lifter_inputs(k, wh, "crop", vis, np.array([[100.0, 200.0]]), c)
    np.testing.assert_allclose(q[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(out[0], [[-1, -0.5], [1, -0.5], [0, 0.5], [0, 0]], atol=1e-12)
    with pytest.raises(ValueError, match="^unknown input normalisation 'pixels'; known: screen, person, rays, crop$"):
        camera.lifter_inputs(k, wh, "pixels")


def test_view_rotation_turns_the_box_centre_onto_the_axis():
    # Box centre (600, 400) with f = 100, c = (500, 400): ray (1, 0, 1), 45 degrees to the right.
    k = np.array([[[550.0, 350.0], [650.0, 450.0]]])
    q = camera.view_rotation(k, np.array([1000.0, 800.0]), "crop", None, np.array([[100.0, 100.0]]),
                             np.array([[500.0, 400.0]]))
    d = np.array([1.0, 0, 1]) / 2 ** 0.5
    np.testing.assert_allclose(q[0] @ d, [0, 0, 1], atol=1e-12)
    # rotate_rows: a row vector times each frame's matrix; X @ Q.T brings d onto the axis.
    np.testing.assert_allclose(camera.rotate_rows(d[None, None], np.swapaxes(q, 1, 2))[0, 0], [0, 0, 1], atol=1e-12)
    # Assumed intrinsics (None): 1000 x 800 image, c = (500, 400), centre (500, 400) on the axis.
    k = np.array([[[400.0, 300.0], [600.0, 500.0]]])
    np.testing.assert_allclose(camera.view_rotation(k, np.array([1000.0, 800.0]), "crop")[0], np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(camera.view_rotation(k, np.array([1000.0, 800.0]), "rays")[0], np.eye(3))


def test_load_h36m_cameras_fields_and_errors(tmp_path):
    good = {("S1", "54138969"): {"R": np.eye(3), "T": [[1.0], [2.0], [3.0]], "f": [[1145.0], [1144.0]],
                                 "c": [[512.0], [515.0]], "k": [[-0.2], [0.2], [-0.002]], "p": [[-0.0003], [-0.0001]],
                                 "w": 1000, "h": 1002, "id": "54138969"}}
    path = tmp_path / "cameras.pkl"
    path.write_bytes(pickle.dumps(good))
    cam = camera.load_h36m_cameras(path)[("S1", "54138969")]
    np.testing.assert_array_equal(cam.T, [1, 2, 3])
    np.testing.assert_array_equal(cam.f, [1145, 1144])
    np.testing.assert_array_equal(cam.c, [512, 515])
    np.testing.assert_array_equal(cam.k, [-0.2, 0.2, -0.002])
    np.testing.assert_array_equal(cam.p, [-0.0003, -0.0001])
    assert (cam.width, cam.height, cam.name) == (1000, 1002, "54138969")
    del good[("S1", "54138969")]["id"]  # the name defaults to the key's camera id
    path.write_bytes(pickle.dumps(good))
    assert camera.load_h36m_cameras(str(path))[("S1", "54138969")].name == "54138969"
    del good[("S1", "54138969")]["k"]
    path.write_bytes(pickle.dumps(good))
    with pytest.raises(ValueError, match=r"camera \('S1', '54138969'\) lacks field 'k'"):
        camera.load_h36m_cameras(path)
    path.write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(ValueError, match=r"not a Human3.6M cameras.pkl \(a list, not a dict keyed"):
        camera.load_h36m_cameras(path)
    path.write_bytes(b"not a pickle")
    with pytest.raises(ValueError, match="not a readable Human3.6M cameras.pkl"):
        camera.load_h36m_cameras(path)
    with pytest.raises(FileNotFoundError, match="Human3.6M camera file not found"):
        camera.load_h36m_cameras(tmp_path / "none.pkl")
