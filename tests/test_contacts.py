"""snappose3d.contacts (and the velocity pseudo-measurements of snappose3d.smoothing) against
values worked out by hand: a synthetic walker seen by a level camera, with a known stance
phase per foot, and small tracks whose velocities and speeds are written down."""
import numpy as np
import pytest

from snappose3d import contacts as ct
from snappose3d.checks import InputError
from snappose3d.floor import ANKLES, Floor, foot_speed
from snappose3d.smoothing import smooth
from test_smoothing import dense_smoother  # the smoother as one least-squares solve

FPS = 50.0
F_PX, C_PX = 1000.0, 500.0
CAMERA_HEIGHT = 1.5  # m above the floor; a level camera: the floor is y = 1.5 in its frame
FLOOR = Floor.from_angles(0.0, 0.0, CAMERA_HEIGHT)
DEPTH = 5.0  # m
SPEED = 1.0  # m/s, the walker's, along the camera's x
PERIOD, STANCE = 1.0, 0.6  # s: the gait cycle and each foot's stance in it
STRIDE = SPEED * PERIOD  # m: a foot moves this far in each swing
SWING_SPEED = STRIDE / (PERIOD - STANCE)  # 2.5 m/s, constant through the swing
PELVIS_HEIGHT = 0.95  # m above the floor
# Root-relative offsets (x, y, z), m, y down; the ankles are set apart. Thorax 0.5 m above the
# pelvis: the thorax stands 1.45 m above a planted ankle (the person's size for the speeds).
OFFSETS = {0: (0, 0, 0), 1: (0, 0, -0.1), 2: (0, 0.45, -0.1), 4: (0, 0, 0.1), 5: (0, 0.45, 0.1),
           7: (0, -0.25, 0), 8: (0, -0.5, 0), 9: (0, -0.6, 0), 10: (0, -0.7, 0), 11: (0, -0.5, 0.18),
           12: (0, -0.25, 0.2), 13: (0, 0, 0.2), 14: (0, -0.5, -0.18), 15: (0, -0.25, -0.2), 16: (0, 0, -0.2)}
SIZE = 1.45  # m, thorax to a planted ankle (both planted: the same)


def walker(frames: int = 200) -> dict[str, np.ndarray]:
    """The true track: camera-frame joints (F, 17, 3) m, the stance flags (F, 2) (right, left),
    the root (F, 3). The right foot stands for STANCE s from t = 0, 1, 2, ..., the left one
    half a cycle later; a planted foot lands 0.3 m ahead of the pelvis, so that it leaves 0.3 m
    behind it, and swings STRIDE forward at SWING_SPEED, lifted by up to 0.1 m."""
    t = np.arange(frames) / FPS
    root = np.stack([-2.0 + SPEED * t, np.full_like(t, CAMERA_HEIGHT - PELVIS_HEIGHT), np.full_like(t, DEPTH)], 1)
    pose = np.zeros((frames, 17, 3))
    for j, off in OFFSETS.items():
        pose[:, j] = root + off
    stance = np.zeros((frames, 2), bool)
    for k, (joint, shift, side) in enumerate(((ANKLES[0], 0.0, -0.1), (ANKLES[1], 0.5, 0.1))):
        phase_time = t + shift  # the foot's own clock: it lands at whole numbers
        landed = np.floor(phase_time) - shift  # when it last landed, s
        phase = phase_time - np.floor(phase_time)
        foot_x = -2.0 + SPEED * landed + 0.3
        swinging = phase >= STANCE
        x = foot_x + np.where(swinging, SWING_SPEED * (phase - STANCE), 0.0)
        lift = np.where(swinging, 0.1 * np.sin(np.pi * (phase - STANCE) / (PERIOD - STANCE)), 0.0)
        pose[:, joint] = np.stack([x, CAMERA_HEIGHT - lift, np.full_like(t, DEPTH + side)], 1)
        stance[:, k] = ~swinging
    return {"pose": pose, "stance": stance, "root": root}


def project(points: np.ndarray) -> np.ndarray:
    return F_PX * points[..., :2] / points[..., 2:] + C_PX


def frames_from_swing(stance: np.ndarray) -> np.ndarray:
    """(F, 2): how many frames a stance frame is from the nearest swing frame (0 in a swing;
    the clip's ends count as no swing)."""
    out = np.zeros(stance.shape, int)
    for k in range(stance.shape[1]):
        swing = np.flatnonzero(~stance[:, k])
        for i in np.flatnonzero(stance[:, k]):
            out[i, k] = np.abs(swing - i).min() if len(swing) else 10 ** 6
    return out


def lifted(true: dict[str, np.ndarray], seed: int = 0, joint_sd: float = 0.01, root_sd=(0.01, 0.01, 0.1)):
    """A lifter's view of the walker: root-relative pose with noise ``joint_sd`` m, the root
    with noise ``root_sd`` m per axis, and those as the stated spreads."""
    rng = np.random.default_rng(seed)
    f = len(true["pose"])
    rel = true["pose"] - true["root"][:, None]
    pose = rel + rng.normal(size=rel.shape) * joint_sd
    pose -= pose[:, :1]
    root = true["root"] + rng.normal(size=(f, 3)) * np.asarray(root_sd)
    return pose, np.full((f, 17), joint_sd), root, np.tile(np.asarray(root_sd, float), (f, 1))


def test_the_walker_is_what_it_says():
    w = walker()
    rel_speed = np.linalg.norm(np.diff(w["pose"][:, list(ANKLES), :], axis=0), axis=-1) * FPS
    both = w["stance"][1:] & w["stance"][:-1]
    assert rel_speed[both].max() < 1e-9  # planted feet do not move
    assert FLOOR.above(w["pose"][:, list(ANKLES)])[w["stance"]] == pytest.approx(0.0, abs=1e-12)
    assert w["stance"][:, 0].mean() == pytest.approx(STANCE, abs=0.01)
    swing = ~w["stance"][1:] & ~w["stance"][:-1]
    x_speed = np.diff(w["pose"][:, list(ANKLES), 0], axis=0) * FPS
    np.testing.assert_allclose(x_speed[swing], SWING_SPEED)


def test_contacts_on_the_stance_frames_from_the_2d_speed():
    # floor.foot_speed differences the 2D over 5 frames either side (0.2 s). A stance frame d
    # frames before the first swing frame (d < 5; that frame has not moved yet) sees the foot
    # move SWING_SPEED * (5 - d) / 50 m over 0.2 s, i.e. 0.25 (5 - d) m/s, over the person's
    # SIZE: 0.172 (5 - d) body heights/s; d frames after the last swing frame (which is one
    # frame short of the landing point), 0.172 (6 - d). At the threshold 0.2 that keeps
    # d >= 5 (at most 0.172), drops d <= 3 (at least 0.345) and every swing frame (>= 0.86).
    # 1 px of 2D noise moves a speed by about sqrt(2) / 0.2 / 290 = 0.024: d >= 6 are sure
    # contacts, d <= 3 sure not; d = 4, 5 go either way. The clip's first 10 frames are left
    # out: a stance cut short by the clip's start is shorter than MIN_CONTACT_S and dropped.
    w = walker()
    rng = np.random.default_rng(1)
    k2d = project(w["pose"]) + rng.normal(size=w["pose"].shape[:2] + (2,))
    speed = foot_speed(k2d, FPS)
    pose, std, root, root_std = lifted(w)
    pose_s, root_s = ct.smooth_planted(pose, std, root, root_std, FPS, None)
    found = ct.foot_contacts(pose_s + root_s[:, None], std, FLOOR, FPS, speed=speed)
    d = frames_from_swing(w["stance"])
    d[:10] = -1
    assert found[d >= 6].all()
    assert not found[(d >= 0) & (d <= 3)].any()
    # The smoothed 2D speed (its defaults are set for detector-like noise, independent per
    # frame and several times this) spreads a sharp 2.5 m/s swing over the smoother's
    # response, about a quarter second into the stance: it finds the middle of every stance
    # (d >= 14 of a 30-frame stance), nothing within 10 frames of a swing.
    found = ct.foot_contacts(pose_s + root_s[:, None], std, FLOOR, FPS,
                             speed=ct.image_foot_speed(k2d, FPS))
    assert found[d >= 14].all()
    assert not found[(d >= 0) & (d <= 10)].any()


def test_a_foot_in_the_air_is_no_contact_however_slow():
    # The right foot planted, the left one held 0.2 m up and still: slow, but
    # 0.2 - 1 * 0.01 > CONTACT_HEIGHT_M.
    w = walker(100)
    pose = w["pose"].copy()
    pose[:, ANKLES[0]] = pose[0, ANKLES[0]] * [1, 0, 1] + [0, CAMERA_HEIGHT, 0]
    pose[:, ANKLES[1]] = pose[0, ANKLES[1]] * [1, 0, 1] + [0, CAMERA_HEIGHT - 0.2, 0]
    speed = np.zeros((100, 2))
    found = ct.foot_contacts(pose, np.full((100, 17), 0.01), FLOOR, FPS, speed=speed)
    assert found[:, 0].all() and not found[:, 1].any()
    # A spread of 0.2 m (the hypotheses disagree where the foot is) lets it be one.
    found = ct.foot_contacts(pose, np.full((100, 17), 0.2), FLOOR, FPS, speed=speed)
    assert found.all()


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of each run of True in (F,) ``flags``, end exclusive."""
    edges = np.flatnonzero(np.diff(np.r_[0, flags.astype(int), 0]))
    return list(zip(edges[::2], edges[1::2]))


def test_the_held_foot_stays_put_and_the_swinging_one_moves():
    # The root measured with 5 cm noise (isotropic), the pose exact, contacts the stance
    # frames 4 or more from a swing (as the 2D finds them: 24 of each 30), a hold of velocity
    # sd s_v = 0.02 m/s. Inside a run the root's velocity is measured every frame, so a frame's
    # step of the held ankle is off by at most about dt * s_v (0.4 mm per axis; less, as the
    # filter averages the measurements) plus the process noise the velocity measurements leave
    # in a step, sqrt(q dt^3 / 12) (0.34 mm): 0.53 mm per axis, 0.75 mm RMS along the floor
    # (two axes), mean about 0.66 mm. Bounds: mean step under 2 mm; a 24-frame run's
    # end-to-end drift under 3 * 0.53 * sqrt(2 * 23) = 11 mm (a random walk: the root's
    # position measurements only pull it back). The plain smoother's ankle follows the root's
    # noise: more than twice the held one's steps.
    w = walker()
    pose, std, root, root_std = lifted(w, seed=2, joint_sd=0.0, root_sd=(0.05, 0.05, 0.05))
    std = np.full_like(std, 0.005)
    held = frames_from_swing(w["stance"]) >= 4
    pose_s, root_s = ct.smooth_planted(pose, std, root, root_std, FPS, held, velocity_std=0.02, velocity_rel=0.0)
    _, plain_root = ct.smooth_planted(pose, std, root, root_std, FPS, None)
    ankles = (pose_s + root_s[:, None])[:, list(ANKLES)][..., [0, 2]]  # along the floor: x and z
    plain = (pose_s + plain_root[:, None])[:, list(ANKLES)][..., [0, 2]]
    both = held[1:] & held[:-1]
    step = np.linalg.norm(np.diff(ankles, axis=0), axis=-1)[both]
    plain_step = np.linalg.norm(np.diff(plain, axis=0), axis=-1)[both]
    assert step.mean() < 0.002
    assert plain_step.mean() > 2 * step.mean()
    whole = 0
    for k in range(2):
        for start, end in runs(held[:, k]):
            if end - start == 24:  # whole runs (the clip's ends cut some)
                whole += 1
                assert np.linalg.norm(ankles[end - 1, k] - ankles[start, k]) < 0.011
        # The swinging foot is left to move: from the end of one held run to the start of
        # the next the true foot goes STRIDE = 1 m forward (it stands still on either side);
        # held, it would not move at all. Within 3 cm: the root between the runs follows the
        # other foot's hold and, for a frame or two, its own measurements.
        pairs = runs(held[:, k])
        for (_, end), (start, _) in zip(pairs[:-1], pairs[1:]):
            assert ankles[start, k, 0] - ankles[end - 1, k, 0] == pytest.approx(STRIDE, abs=0.03)
            assert ankles[start, k, 1] - ankles[end - 1, k, 1] == pytest.approx(0.0, abs=0.03)
    assert whole >= 4


def test_the_pose_is_the_plain_smoothers_and_no_contacts_is_predicts_smoothing():
    w = walker(120)
    pose, std, root, root_std = lifted(w, seed=3)
    held = w["stance"]
    pose_a, root_a = ct.smooth_planted(pose, std, root, root_std, FPS, held)
    pose_b, root_b = ct.smooth_planted(pose, std, root, root_std, FPS, None)
    np.testing.assert_array_equal(pose_a, pose_b)
    np.testing.assert_array_equal(pose_b, smooth(pose, std, FPS))
    rms = np.sqrt(np.mean(root_std ** 2, axis=-1, keepdims=True))  # predict.smooth_offline's root noise
    np.testing.assert_array_equal(root_b, smooth(root[:, None], rms, FPS)[:, 0])
    assert not np.allclose(root_a, root_b)


def test_smooth_with_contacts_is_the_three_steps():
    w = walker(150)
    pose, std, root, root_std = lifted(w, seed=4)
    k2d = project(w["pose"])
    speed = ct.image_foot_speed(k2d, FPS)
    out = ct.smooth_with_contacts(pose, std, root, root_std, FPS, FLOOR, speed=speed)
    pose_s, plain = ct.smooth_planted(pose, std, root, root_std, FPS, None)
    found = ct.foot_contacts(pose_s + plain[:, None], std, FLOOR, FPS, speed=speed)
    np.testing.assert_array_equal(out.contacts, found)
    np.testing.assert_array_equal(out.pose, pose_s)
    np.testing.assert_array_equal(out.root, ct.smooth_planted(pose, std, root, root_std, FPS, found)[1])
    assert found.any()


def test_planted_root_velocity_by_hand():
    # fps 10; the right ankle's x relative to the root 0, 0.1, 0.3, 0.6, 1.0 on frames 0-4,
    # planted on frames 1-3: frame 1 opens the run (forward: (0.3 - 0.1) * 10 = 2.0), frame 2
    # inside ((0.6 - 0.1) / 2 * 10 = 2.5), frame 3 closes it (backward: (0.6 - 0.3) * 10 = 3.0).
    # The root moves the other way; sd 0.1 + 0.5 * |v|. The left ankle, still relative to the
    # root and planted on frames 2-4 as well: frames 2 and 3 average the two (1.25, 1.5) with
    # sd / sqrt(2); frame 4 has the left alone (0, sd 0.1).
    pose = np.zeros((5, 17, 3))
    pose[:, ANKLES[0], 0] = [0, 0.1, 0.3, 0.6, 1.0]
    contacts = np.zeros((5, 2), bool)
    contacts[1:4, 0] = True
    contacts[2:5, 1] = True
    v, sd = ct.planted_root_velocity(pose, contacts, 10.0, velocity_std=0.1, velocity_rel=0.5)
    assert np.isnan(v[0]).all() and np.isnan(sd[0])
    np.testing.assert_allclose(v[1:, 0], [-2.0, -1.25, -1.5, 0.0])
    np.testing.assert_allclose(v[1:, 1:], 0.0)
    np.testing.assert_allclose(sd[1:], [0.1 + 0.5 * 2.0, (0.1 + 0.5 * 1.25) / np.sqrt(2),
                                         (0.1 + 0.5 * 1.5) / np.sqrt(2), 0.1])
    # A run of one frame has no velocity.
    one = np.zeros((5, 2), bool)
    one[2, 0] = True
    v, sd = ct.planted_root_velocity(pose, one, 10.0)
    assert np.isnan(v).all() and np.isnan(sd).all()


def test_velocity_measurements_are_the_dense_solution():
    rng = np.random.default_rng(5)
    n = 60
    z = np.cumsum(rng.normal(size=n)) * 0.01 + rng.normal(size=n) * 0.03
    z[[7, 30, 31]] = np.nan  # missing positions
    u = np.full(n, np.nan)
    u[10:40] = rng.normal(size=30) * 0.1  # velocities measured on frames 10-39
    r, rv = np.full(n, 0.03 ** 2), np.full(n, 0.05 ** 2)
    q = 0.3
    out = smooth(z[:, None, None].repeat(3, 2), np.full((n, 1), 0.03), FPS, process_noise=q,
                 velocity=u[:, None, None].repeat(3, 2), velocity_std=np.where(np.isnan(u), np.nan, 0.05)[:, None])
    np.testing.assert_allclose(out[:, 0, 0], dense_smoother(z, r, q, u=u, rv=rv), atol=1e-9)
    # Online: the filter alone at the last frame equals the dense solution of all frames.
    online = smooth(z[:, None, None].repeat(3, 2), np.full((n, 1), 0.03), FPS, process_noise=q, online=True,
                    velocity=u[:, None, None].repeat(3, 2), velocity_std=np.full((n, 1), 0.05))
    assert online[-1, 0, 0] == pytest.approx(dense_smoother(z, r, q, u=u, rv=rv)[-1], abs=1e-9)


def test_velocity_measurements_are_checked():
    x, s = np.zeros((4, 2, 3)), np.full((4, 2), 0.01)
    with pytest.raises(ValueError, match="come together"):
        smooth(x, s, FPS, velocity=x)
    with pytest.raises(ValueError, match="velocity"):
        smooth(x, s, FPS, velocity=x[:, :1], velocity_std=s[:, :1])
    with pytest.raises(ValueError, match="zeros"):
        smooth(x, s, FPS, velocity=x, velocity_std=np.zeros((4, 2)))


def test_drop_short_runs():
    c = np.array([[1, 1, 0, 1, 1, 1, 0, 1]], bool).T
    np.testing.assert_array_equal(ct.drop_short_runs(c, 3)[:, 0], [0, 0, 0, 1, 1, 1, 0, 0])
    np.testing.assert_array_equal(ct.drop_short_runs(c, 1), c)


def test_image_foot_speed_by_hand():
    # A right ankle moving at 100 px/s, the left one still, the thorax 200 px above both:
    # 100 / 200 = 0.5 body heights per second and 0 (the smoother keeps a straight line). The
    # person's size is the thorax to the ankles' midpoint, which the moving ankle changes:
    # keep it short (1 s, the right ankle 100 px off at most) and take the median size.
    f = 50
    k = np.zeros((f, 17, 2))
    t = np.arange(f) / FPS
    k[:, ANKLES[0], 0] = 100.0 * t
    k[:, 8] = [0.0, -200.0]  # thorax
    size = np.median(np.linalg.norm(k[:, 8] - k[:, list(ANKLES)].mean(1), axis=-1))
    speed = ct.image_foot_speed(k, FPS)
    inner = slice(10, -10)
    per_frame = np.linalg.norm(k[:, 8] - k[:, list(ANKLES)].mean(1), axis=-1)
    np.testing.assert_allclose(speed[inner, 0], (100.0 / per_frame)[inner], rtol=1e-3)
    np.testing.assert_allclose(speed[inner, 1], 0.0, atol=1e-6)
    assert size > 0
    # Hidden joints are missing, not zero: a hidden frame leaves the speed as it was.
    visible = np.ones((f, 17), bool)
    visible[25, ANKLES[0]] = False
    np.testing.assert_allclose(ct.image_foot_speed(k, FPS, visible)[inner, 0], speed[inner, 0], rtol=1e-3)


def test_contact_speed_by_hand():
    # An ankle moving 0.29 m/s along the floor and 0.1 m/s up, the other still, the thorax
    # 1.45 m above: 0.29 / 1.45 = 0.2 body heights per second along the floor (the rise is
    # taken out), the thorax-to-ankles distance changing a little (checked per frame).
    f = 50
    p = np.zeros((f, 17, 3))
    t = np.arange(f) / FPS
    p[:, 8] = [0.0, -1.45, 0.0]
    p[:, ANKLES[0], 0] = 0.29 * t
    p[:, ANKLES[0], 1] = -0.1 * t
    s = ct.contact_speed(p, FLOOR, FPS)
    size = np.linalg.norm(p[:, 8] - p[:, list(ANKLES)].mean(1), axis=-1)
    np.testing.assert_allclose(s[5:-5, 0], 0.29 / size[5:-5], rtol=1e-9)
    np.testing.assert_allclose(s[:, 1], 0.0, atol=1e-12)


def test_bad_inputs_raise_input_errors():
    w = walker(20)
    pose, std, root, root_std = lifted(w)
    with pytest.raises(InputError, match="pose"):
        ct.foot_contacts(pose[:, :5], std, FLOOR, FPS)
    with pytest.raises(InputError, match="joint_std"):
        ct.foot_contacts(pose, std[:, :5], FLOOR, FPS)
    with pytest.raises(InputError, match="fps"):
        ct.foot_contacts(pose, std, FLOOR, 0)
    with pytest.raises(InputError, match="contacts"):
        ct.smooth_planted(pose, std, root, root_std, FPS, np.ones((20, 3), bool))
    with pytest.raises(InputError, match="velocity_std"):
        ct.smooth_planted(pose, std, root, root_std, FPS, w["stance"], velocity_std=0.0)
    with pytest.raises(InputError, match="root_std"):
        ct.smooth_planted(pose, std, root, root_std[:, :2], FPS, None)
    with pytest.raises(InputError, match="keypoints_2d"):
        ct.image_foot_speed(np.zeros((5, 17, 3)), FPS)


def test_predicts_offline_smoothing_holds_planted_feet_on_a_floor():
    # predict.smooth_offline with the video's floor is smooth_with_contacts on the track's 2D
    # speed (its visible joints), whose root differs from the plain smoother's; without a
    # floor it is the plain smoother exactly (the pose, and the root with its RMS spread).
    from snappose3d.inference.predict import smooth_offline
    from snappose3d.inference.outputs.sinks import Track

    w = walker()
    pose, std, root, root_std = lifted(w, seed=2, joint_sd=0.0, root_sd=(0.05, 0.05, 0.05))
    keypoints = project(w["pose"]) + np.random.default_rng(4).normal(size=(len(root), 17, 2))
    visible = np.ones((len(root), 17), bool)
    visible[50:60, ANKLES[0]] = False  # hidden for ten frames: its speed is missing there
    track = Track(pose, np.full_like(std, 0.005), root, root_std, keypoints, visible)
    (held_pose, held_root), = smooth_offline({0: track}, FPS, floor=FLOOR).values()
    (plain_pose, plain_root), = smooth_offline({0: track}, FPS).values()
    expected = ct.smooth_with_contacts(pose, track.std, root, root_std, FPS, FLOOR,
                                       speed=ct.image_foot_speed(keypoints, FPS, visible))
    found = expected.contacts
    assert found.sum() >= 24 and (found & w["stance"]).sum() >= 0.9 * found.sum()  # feet to hold, on the ground
    np.testing.assert_array_equal(held_pose, expected.pose)
    np.testing.assert_array_equal(held_root, expected.root)
    np.testing.assert_array_equal(plain_pose, expected.pose)
    rms = np.sqrt(np.mean(root_std ** 2, axis=-1, keepdims=True))
    np.testing.assert_array_equal(plain_root, smooth(root[:, None], rms, FPS)[:, 0])
    assert np.abs(held_root - plain_root).max() > 1e-3


def stream(track: ct.OnlinePlanted, pose, std, root, root_std, keypoints, visible, floor=None, planted=None):
    """A whole track through OnlinePlanted, frame by frame: pose, root, contacts stacked."""
    steps = [track.update(pose[t], std[t], root[t], root_std[t], keypoints[t], visible[t], floor,
                          planted=None if planted is None else planted[t]) for t in range(len(root))]
    return tuple(np.stack(x) for x in zip(*steps))


def test_online_without_a_floor_is_the_causal_filters():
    # No floor, no hold: the pose is smooth(online=True)'s and the root the causal filter's on
    # the RMS of its spreads (what --smooth online gave before feet were held), no contact.
    w = walker(120)
    pose, std, root, root_std = lifted(w, seed=3)
    keypoints, visible = project(w["pose"]), np.ones((120, 17), bool)
    p, r, c = stream(ct.OnlinePlanted(FPS), pose, std, root, root_std, keypoints, visible)
    np.testing.assert_allclose(p, smooth(pose, std, FPS, online=True), atol=1e-12)
    rms = np.sqrt(np.mean(root_std ** 2, axis=-1, keepdims=True))
    np.testing.assert_allclose(r, smooth(root[:, None], rms, FPS, online=True)[:, 0], atol=1e-12)
    assert not c.any()


def test_online_hold_of_known_contacts_keeps_the_foot_still():
    # The walker's stance frames 4 or more from a swing held, the root measured with 5 cm noise,
    # a hold of velocity sd 0.02 m/s. The plain causal filter's foot follows the root noise by
    # its steady gain every frame; held, each frame's root measurement moves the root by a gain
    # that falls about as 1/m over the m frames of the run so far (the velocity known, the
    # position is an average of the run's measurements), so over 24-frame runs its steps are
    # several times smaller: bound a third.
    w = walker()
    pose, std, root, root_std = lifted(w, seed=2, joint_sd=0.0, root_sd=(0.05, 0.05, 0.05))
    std = np.full_like(std, 0.005)
    keypoints, visible = project(w["pose"]), np.ones((len(root), 17), bool)
    held = frames_from_swing(w["stance"]) >= 4
    options = {"velocity_std": 0.02, "velocity_rel": 0.0}
    p, r, c = stream(ct.OnlinePlanted(FPS, **options), pose, std, root, root_std, keypoints, visible, planted=held)
    p0, r0, _ = stream(ct.OnlinePlanted(FPS, **options), pose, std, root, root_std, keypoints, visible)
    np.testing.assert_array_equal(c, held)
    both = held[1:] & held[:-1]
    steps = [np.linalg.norm(np.diff((q + s[:, None])[:, list(ANKLES)][..., [0, 2]], axis=0), axis=-1)[both]
             for q, s in ((p, r), (p0, r0))]
    assert steps[0].mean() < steps[1].mean() / 3


def standing_video(frames: int, seed: int) -> tuple[np.ndarray, ...]:
    """Someone standing still on FLOOR, both feet down: root-relative pose (F, 17, 3), the
    true root (F, 3), the root measured with 5 cm noise per axis, 2D with 1 px noise."""
    w = walker(1)
    still = np.repeat(w["pose"][:1], frames, 0)
    for joint, side in zip(ANKLES, (-0.1, 0.1)):  # under the hips: the body upright
        still[:, joint] = w["root"][0] + np.array([0.0, PELVIS_HEIGHT, side])
    true_root = np.repeat(w["root"][:1], frames, 0)
    rng = np.random.default_rng(seed)
    return (still - true_root[:, None], true_root, true_root + rng.normal(size=(frames, 3)) * 0.05,
            project(still) + rng.normal(size=(frames, 17, 2)))


def test_online_finds_the_feet_of_someone_standing_and_holds_them():
    # Standing still on the floor, 2D with 1 px noise, the root with 5 cm: the ankles are on
    # the floor and still, so both are planted once the run has lasted MIN_CONTACT_S (5 frames)
    # and the speed filter has settled (by frame 10), and never before frame 4. Held, the
    # ankles' steps are a third of the plain filter's or less (as in the test above).
    frames = 100
    rel, _, root, keypoints = standing_video(frames, seed=5)
    args = (rel, np.full((frames, 17), 0.005), root, np.full((frames, 3), 0.05), keypoints, np.ones((frames, 17), bool))
    p, r, c = stream(ct.OnlinePlanted(FPS), *args, floor=FLOOR)
    p0, r0, c0 = stream(ct.OnlinePlanted(FPS), *args)
    assert not c[:4].any() and c[10:].all() and not c0.any()
    steps = [np.linalg.norm(np.diff((q + s[:, None])[10:, list(ANKLES)][..., [0, 2]], axis=0), axis=-1).mean()
             for q, s in ((p, r), (p0, r0))]
    assert steps[0] < steps[1] / 3


def test_online_is_causal():
    # A frame's output depends on the frames up to it only: change everything after frame 60
    # and nothing up to it moves.
    w = walker(120)
    pose, std, root, root_std = lifted(w, seed=6)
    keypoints, visible = project(w["pose"]), np.ones((120, 17), bool)
    a = stream(ct.OnlinePlanted(FPS), pose, std, root, root_std, keypoints, visible, floor=FLOOR)
    later = root.copy()
    later[61:] += 1.0
    k2 = keypoints.copy()
    k2[61:] += 50.0
    b = stream(ct.OnlinePlanted(FPS), pose, std, later, root_std, k2, visible, floor=FLOOR)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x[:61], y[:61])
    assert not np.array_equal(a[1][61:], b[1][61:])


def test_online_missing_frames_and_bad_inputs():
    w = walker(40)
    pose, std, root, root_std = lifted(w, seed=7)
    keypoints, visible = project(w["pose"]), np.ones((40, 17), bool)
    track = ct.OnlinePlanted(FPS)
    gap = track.missing()  # before the first frame: nothing known
    assert np.isnan(gap.pose).all() and np.isnan(gap.root).all() and not gap.contacts.any()
    for t in range(20):
        track.update(pose[t], std[t], root[t], root_std[t], keypoints[t], visible[t], FLOOR)
    bridged = track.missing()  # a frame without the person: predicted, no foot held
    assert np.isfinite(bridged.root).all() and not bridged.contacts.any()
    good = (pose[20], std[20], root[20], root_std[20], keypoints[20], visible[20])
    for k, bad in ((0, pose[20, :5]), (2, np.full(3, np.inf)), (4, keypoints[20].T), (5, visible[20].astype(int))):
        args = list(good)
        args[k] = bad
        with pytest.raises(InputError):
            track.update(*args)
    with pytest.raises(InputError):
        track.update(*good, FLOOR, scale=0.0)
    with pytest.raises(InputError):
        track.update(*good, planted=np.array([1, 0]))


def test_the_online_floor_is_refitted_as_the_frames_double_then_kept(monkeypatch):
    # ONLINE_FIRST_FIT_S = 1 s: no floor before frame 50 at 50 fps; at frame 50 the floor
    # estimate_floor gives on the 50 frames so far (the ankles' speed of their 2D, the track's
    # size freed), kept until the frames have doubled (frame 100), refitted at 100, 200; with
    # the fit stopped at 5 s (250 frames, before the next doubling) refitted there last, and
    # nothing more is stored.
    from snappose3d import world

    monkeypatch.setattr(world, "ONLINE_FIT_UNTIL_S", 5.0)
    rel, _, root, keypoints = standing_video(300, seed=9)
    placed = rel + root[:, None]
    online = world.OnlineFloor(FPS)
    floors = [online.add({3: (placed[t], keypoints[t])}) for t in range(300)]
    assert all(f is None for f in floors[:49])
    for first, last in ((50, 99), (100, 199), (200, 249), (250, 300)):
        assert all(f is floors[first - 1] for f in floors[first - 1:last])
        assert floors[first - 1] is not floors[first - 2]
    assert len(online.seen[3]) == 250
    for n in (50, 100, 200, 250):
        expected = world.estimate_floor(placed[:n], True, foot_speed(keypoints[:n], FPS), np.full(n, 3))
        got = floors[n - 1]
        np.testing.assert_allclose(got.normal, expected.normal, atol=1e-12)
        assert got.height == pytest.approx(expected.height, abs=1e-12) and got.scales == pytest.approx(expected.scales)

def test_predicts_online_smoothing_holds_planted_feet():
    # predict's OnlineTracks: each track through OnlinePlanted on the floor fitted so far.
    # Before the first floor (frame 50) the root is the plain causal filter's; once feet are
    # held, its steps are a third of that filter's or less (test above).
    from snappose3d.inference.predict import OnlineTracks

    rel, _, root, keypoints = standing_video(150, seed=10)
    std, root_std = np.full(17, 0.005), np.full(3, 0.05)
    online = OnlineTracks(FPS)
    smoothed = []
    for t in range(150):
        person = {"track": 7, "pose_3d": rel[t].tolist(), "joint_std": std.tolist(), "root_camera": root[t].tolist(),
                  "root_camera_std": root_std.tolist(), "keypoints_2d": keypoints[t].tolist(), "visible": [True] * 17}
        online.add([person])
        smoothed.append(person["root_camera_smoothed"])
    smoothed = np.array(smoothed)
    plain = smooth(root[:, None], np.full((150, 1), 0.05), FPS, online=True)[:, 0]
    np.testing.assert_allclose(smoothed[:49], plain[:49], atol=0.51e-4)  # the JSON rounds to 4 decimals
    steps = [np.linalg.norm(np.diff(x[60:], axis=0), axis=-1).mean() for x in (smoothed, plain)]
    assert steps[0] < steps[1] / 3
