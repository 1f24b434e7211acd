"""floor: synthetic cameras with a known floor, and values worked out by hand (issue #25)."""
import numpy as np
import pytest

from conftest import H36M, SAMPLES, need
from snappose3d import floor as fl
from snappose3d.camera import estimate_translation, rotate_rows, view_rotation
from snappose3d.checks import InputError

F = np.array([1000.0, 1000.0])
C = np.array([500.0, 500.0])


def camera_axes(pitch_deg: float, roll_deg: float) -> np.ndarray:
    """(3, 3) rows: the camera's x, y, z axes in a world with z up, built by hand: a level
    camera looking along world +y (x = world x, y = world down), pitched down about its x
    axis, then turned anticlockwise (seen from behind) about its optical axis."""
    p, r = np.radians(pitch_deg), np.radians(roll_deg)
    x, y, z = np.array([1.0, 0, 0]), np.array([0, -np.sin(p), -np.cos(p)]), np.array([0, np.cos(p), -np.sin(p)])
    # anticlockwise seen from behind: the image's x axis turns towards its -y (up)
    return np.stack([np.cos(r) * x - np.sin(r) * y, np.sin(r) * x + np.cos(r) * y, z])


def to_camera(world: np.ndarray, axes: np.ndarray, height: float) -> np.ndarray:
    """World points (..., 3) (floor z = 0) -> the frame of a camera ``height`` m above the origin."""
    return (world - np.array([0.0, 0.0, height])) @ axes.T


# A standing person, world metres, z up, ankles on the floor (H36M joint order).
STANDING = np.array([[0, 0, 0.95], [-0.12, 0, 0.95], [-0.12, 0, 0.5], [-0.12, 0, 0.0], [0.12, 0, 0.95],
                     [0.12, 0, 0.5], [0.12, 0, 0.0], [0, 0, 1.2], [0, 0, 1.45], [0, 0.05, 1.55], [0, 0, 1.7],
                     [0.18, 0, 1.42], [0.2, 0, 1.15], [0.22, 0, 0.9], [-0.18, 0, 1.42], [-0.2, 0, 1.15],
                     [-0.22, 0, 0.9]])


def people_on_floor(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 17, 3) world poses: STANDING turned to a random heading at a random place 3 to 8 m
    in front of the camera."""
    out = []
    for _ in range(n):
        a = rng.uniform(0, 2 * np.pi)
        rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        out.append(STANDING @ rz.T + [rng.uniform(-2, 2), rng.uniform(3, 8), 0])
    return np.stack(out)


def test_angles_of_a_hand_built_camera():
    # Pitch 30, roll 0: up in the camera is world z in its axes: (0, -cos 30, -sin 30).
    n = camera_axes(30, 0) @ [0, 0, 1]
    np.testing.assert_allclose(n, [0, -np.sqrt(3) / 2, -0.5], atol=1e-12)
    floor = fl.Floor.from_angles(30, 0, 2.0)
    np.testing.assert_allclose(floor.normal, n, atol=1e-12)
    # Rolled by 10: the horizon (floor points far away) descends to the right by 10 degrees.
    axes = camera_axes(20, 10)
    floor = fl.Floor.from_angles(20, 10, 2.0)
    np.testing.assert_allclose(floor.normal, axes @ [0, 0, 1], atol=1e-12)
    far = to_camera(np.array([[-1e5, 1e6, 0], [1e5, 1e6, 0]]), axes, 2.0)
    uv = far[:, :2] / far[:, 2:] * F + C
    assert np.degrees(np.arctan2(uv[1, 1] - uv[0, 1], uv[1, 0] - uv[0, 0])) == pytest.approx(10, abs=1e-3)
    assert floor.pitch_deg == pytest.approx(20) and floor.roll_deg == pytest.approx(10)
    # A camera 2 m up pitched 30 down: its optical axis meets the floor 2 / sin 30 = 4 m away.
    point, _ = fl.depth_from_floor(fl.Floor.from_angles(30, 0, 2.0), C[None], F, C)
    np.testing.assert_allclose(point[0], [0, 0, 4.0], atol=1e-12)


@pytest.mark.parametrize("pitch, roll, height", [(15.0, -5.0, 1.6), (35.0, 12.0, 3.0), (2.0, 0.0, 1.2)])
def test_fit_recovers_a_known_floor_despite_feet_in_the_air(pitch, roll, height):
    rng = np.random.default_rng(1)
    world = np.column_stack([rng.uniform(-3, 3, 300), rng.uniform(2, 9, 300), rng.normal(0, 0.01, 300)])
    world[:60, 2] += rng.uniform(0.2, 0.5, 60)  # a fifth of the feet in the air
    floor = fl.fit_floor(to_camera(world, camera_axes(pitch, roll), height))
    # 240 inliers with 1 cm noise spread over +-3 m by 7 m: the normal is good to about
    # 0.01 / (2 * sqrt(240)) rad ~ 0.02 degrees, the height to 0.01 / sqrt(240) ~ 0.7 mm.
    assert floor.pitch_deg == pytest.approx(pitch, abs=0.15)
    assert floor.roll_deg == pytest.approx(roll, abs=0.15)
    assert floor.height == pytest.approx(height, abs=0.005)
    assert floor.contacts == pytest.approx(240, abs=8)
    assert floor.residual_std == pytest.approx(0.01, rel=0.2)


def test_stated_uncertainty_matches_the_scatter_of_repeated_fits():
    axes, height = camera_axes(20, 3), 2.0
    normal = axes @ [0, 0, 1]
    angles, heights, pitch_roll, stated = [], [], [], []
    rng = np.random.default_rng(2)
    for _ in range(200):
        world = np.column_stack([rng.uniform(-2, 2, 40), rng.uniform(3, 7, 40), rng.normal(0, 0.03, 40)])
        floor = fl.fit_floor(to_camera(world, axes, height), robust=False)
        tangents = np.linalg.svd(np.eye(3) - np.outer(normal, normal))[0][:, :2]
        angles.append(floor.normal @ tangents)
        heights.append(floor.height)
        pitch_roll.append((floor.pitch_deg, floor.roll_deg))
        stated.append((floor.normal_std_deg, floor.height_std, *floor.angles_std_deg))
    stated = np.mean(stated, 0)
    # per tangent direction the RMS angle; normal_std_deg is their RMS
    assert np.degrees(np.sqrt((np.square(angles).sum(1) / 2).mean())) == pytest.approx(stated[0], rel=0.2)
    assert np.std(heights) == pytest.approx(stated[1], rel=0.2)
    np.testing.assert_allclose(np.std(pitch_roll, axis=0), stated[2:], rtol=0.2)


def test_ray_meets_the_floor_worked_by_hand():
    # A level camera 1.5 m up: up is (0, -1, 0). Pixel (600, 800) has ray (0.1, 0.3, 1), which
    # falls 0.3 per metre forward: it meets the floor 1.5 m down at 5 m, (0.5, 1.5, 5).
    floor = fl.Floor.from_angles(0, 0, 1.5)
    point, std = fl.depth_from_floor(floor, np.array([[600.0, 800.0]]), F, C, pixel_std=3.0, contact_std=0.03)
    np.testing.assert_allclose(point[0], [0.5, 1.5, 5.0], atol=1e-12)
    # 3 px lower: y = 0.303, depth 1.5 / 0.303 = 4.9505 (0.0495 nearer; linearised 5^2 / 1.5
    # * 3 / 1000 = 0.05). A foot 3 cm off the floor: 5 * 0.03 / 1.5 = 0.1. Together
    # sqrt(0.05^2 + 0.1^2) = 0.1118; the floor itself is exact.
    assert std[0] == pytest.approx(np.hypot(0.05, 0.1), rel=1e-9)
    # At the horizon and above, the ray never meets the floor.
    point, _ = fl.depth_from_floor(floor, np.array([[600.0, 500.0], [600.0, 400.0]]), F, C)
    assert np.isnan(point).all()


def test_combination_weights_worked_by_hand():
    # 10 m +- 1 and 12 m +- 2: weights 1 and 1/4, (10 + 12 / 4) / 1.25 = 10.4, s.d. 1 / sqrt(1.25).
    z, s = fl.combine_depths(np.array([10.0, 10.0, np.nan]), np.array([1.0, 1.0, 1.0]),
                             np.array([12.0, np.nan, np.nan]), np.array([2.0, 2.0, 2.0]))
    np.testing.assert_allclose(z[:2], [10.4, 10.0])
    np.testing.assert_allclose(s[:2], [1 / np.sqrt(1.25), 1.0])
    assert np.isnan(z[2]) and np.isnan(s[2])


@pytest.mark.parametrize("points, prior, words", [
    (np.array([[0, 1.5, 4.0], [1, 1.5, 5.0]]), None, "at least 3"),
    (np.array([[0, 1.5, 4.0], [1, 1.5, np.nan], [0, 1.5, 6.0], [2, 1.5, 5.0]]), None, "NaN"),
    (np.array([[0, 1.5, 4.0], [1, 1.5, 5.0], [2, 1.5, 6.0], [3, 1.5, 7.0]]), None, "one line"),
    (np.zeros((0, 3)), np.array([0, -1.0, 0]), "at least 1"),
    (np.array([[0, 1.5, 4.0]]), np.array([0, 0, 0.0]), "up_prior"),
])
def test_refuses_what_cannot_fix_a_floor(points, prior, words):
    with pytest.raises(fl.FloorError, match=words) as info:
        fl.fit_floor(points, up_prior=prior)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)


def test_refuses_a_bad_floor_or_bad_pixels():
    with pytest.raises(fl.FloorError, match="unit"):
        fl.Floor(np.array([0, -2.0, 0]), 1.5, np.zeros((4, 4)))
    with pytest.raises(fl.FloorError, match="height"):
        fl.Floor(np.array([0, -1.0, 0]), np.nan, np.zeros((4, 4)))
    with pytest.raises(fl.FloorError, match="above the floor"):
        fl.depth_from_floor(fl.Floor.from_angles(10, 0, -1.0), C[None], F, C)
    with pytest.raises(fl.FloorError, match=r"\(N, 2\)"):
        fl.depth_from_floor(fl.Floor.from_angles(10, 0, 1.5), C, F, C)
    with pytest.raises(fl.FloorError, match="no finite pose"):
        fl.floor_from_video(np.full((5, 17, 3), np.nan))
    with pytest.raises(fl.FloorError, match=r"\(N, 17, 3\)"):
        fl.floor_from_video(np.zeros((5, 3)))
    with pytest.raises(fl.FloorError, match="keypoints_2d"):
        fl.place_on_floor(fl.Floor.from_angles(10, 0, 1.5), np.zeros((2, 17, 3)), np.ones((2, 3)), np.ones((2, 3)),
                          np.zeros((2, 16, 2)), F, C)
    # A foot not seen (NaN pixel) is no error: it has no floor depth.
    point, std = fl.depth_from_floor(fl.Floor.from_angles(10, 0, 1.5), np.array([[np.nan, 600.0]]), F, C)
    assert np.isnan(point).all() and np.isnan(std).all()


def test_one_line_of_feet_with_a_prior_is_a_floor():
    # The same collinear feet with the true up as the prior: a level floor 1.5 m below.
    points = np.array([[0, 1.5, 4.0], [1, 1.5, 5.0], [2, 1.5, 6.0], [3, 1.5, 7.0]])
    floor = fl.fit_floor(points, up_prior=np.array([0, -1.0, 0]))
    np.testing.assert_allclose(floor.normal, [0, -1, 0], atol=1e-9)
    assert floor.height == pytest.approx(1.5)


def test_single_image_one_upright_person_gives_the_floor():
    axes, height = camera_axes(25, -8), 1.8
    person = to_camera(people_on_floor(1, np.random.default_rng(3)), axes, height)
    floor = fl.floor_from_image(person)
    np.testing.assert_allclose(floor.normal, axes @ [0, 0, 1], atol=1e-9)
    assert floor.height == pytest.approx(height, abs=1e-9)
    # Leaning by 5 degrees (the whole body turned about its ankles' axis' perpendicular): the
    # two feet still fix the tilt about the line through them; the prior pulls the other.
    lean = people_on_floor(1, np.random.default_rng(3))[0]
    a = np.radians(5)
    ankle = lean[3]
    lean = (lean - ankle) @ np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]).T + ankle
    floor = fl.floor_from_image(to_camera(lean[None], axes, height))
    assert np.degrees(np.arccos(floor.normal @ (axes @ [0, 0, 1]))) < 5.0
    assert floor.normal_std_deg < fl.BODY_UP_STD_DEG


def test_foot_speed_worked_by_hand_and_swinging_feet_are_no_contacts():
    # A 2D person 250 px from the ankles' midpoint to the thorax; the ankles move apart, 5 px a
    # frame each, so that the midpoint (and the 2D height) stays put. Over 5 frames either side
    # (0.1 s at 50 fps) each moves 50 px in 0.2 s = 250 px/s: one height a second.
    k = np.zeros((30, 17, 2))
    k[:, fl.UP_TO] = [500, 250]
    k[:, fl.ANKLES[0]] = np.column_stack([480 + 5 * np.arange(30), np.full(30, 500)])
    k[:, fl.ANKLES[1]] = np.column_stack([520 - 5 * np.arange(30), np.full(30, 500)])
    speed = fl.foot_speed(k, 50.0)
    np.testing.assert_allclose(speed[10], [1.0, 1.0])
    # At the first frame only the frames after it: 25 px in 0.1 s, again one height a second.
    np.testing.assert_allclose(speed[0], [1.0, 1.0])
    pose = np.zeros((2, 17, 3))
    pose[:, fl.ANKLES[0]] = [0, 1.5, 5.0]
    pose[:, fl.ANKLES[1]] = [0, 1.2, 5.0]  # higher (y is down)
    pts, rows, joints = fl.contacts(pose, np.array([0, -1.0, 0]), np.array([[0.1, 0.1], [2.0, 0.1]]))
    assert rows.tolist() == [0] and joints.tolist() == [fl.ANKLES[0]]


def test_video_floor_and_placement_of_people_on_it():
    rng = np.random.default_rng(4)
    axes, height = camera_axes(18, 4), 2.2
    people = to_camera(people_on_floor(60, rng), axes, height)
    floor = fl.floor_from_video(people)
    np.testing.assert_allclose(floor.normal, axes @ [0, 0, 1], atol=1e-6)
    assert floor.height == pytest.approx(height, abs=1e-6)
    # The bone-length solve 10 % too far, with no spread over hypotheses: its s.d. is then
    # SIZE_REL_STD of its depth; the floor puts each exactly (the poses are exact).
    pose = people - people[:, :1]
    uv = people[..., :2] / people[..., 2:] * F + C
    root = people[:, 0] * 1.1
    placed = fl.place_on_floor(floor, pose, root, np.zeros((60, 3)), uv, F, C)
    np.testing.assert_allclose(placed.depth_floor, people[:, 0, 2], rtol=1e-9)
    np.testing.assert_allclose(placed.std_bone, fl.SIZE_REL_STD * root[:, 2])
    # Weighed given the floor's height (its row and column of the covariance taken out); the
    # height's share of the depth, z * height_std / height, joins the combined s.d. after.
    given = floor.covariance.copy()
    given[3], given[:, 3] = 0.0, 0.0
    feet = uv[np.arange(60), placed.foot]
    _, std_given = fl.depth_from_floor(fl.Floor(floor.normal, floor.height, given), feet, F, C)
    _, std_all = fl.depth_from_floor(floor, feet, F, C)
    np.testing.assert_allclose(placed.std_floor, std_all, rtol=1e-12)
    w_bone, w_floor = 1 / placed.std_bone ** 2, 1 / std_given ** 2
    expect = (w_bone * root[:, 2] + w_floor * people[:, 0, 2]) / (w_bone + w_floor)
    np.testing.assert_allclose(placed.root[:, 2], expect, rtol=1e-9)
    scale = expect * floor.height_std / floor.height
    np.testing.assert_allclose(placed.depth_std, np.sqrt(1 / (w_bone + w_floor) + scale ** 2), rtol=1e-9)
    # Moved along its ray: it projects where it did.
    np.testing.assert_allclose(placed.root[:, :2] / placed.root[:, 2:], people[:, 0, :2] / people[:, 0, 2:])
    # A person standing on a table 1 m high is not on the floor: no floor depth. (Within the
    # bone-length depth's 4 % a foot a few decimetres up cannot be told from one on the floor.)
    jump = people[:1] + 1.0 * floor.normal
    placed = fl.place_on_floor(floor, jump - jump[:, :1], jump[:, 0], np.zeros((1, 3)),
                               jump[..., :2] / jump[..., 2:] * F + C, F, C)
    assert np.isnan(placed.depth_floor[0]) and placed.root[0, 2] == pytest.approx(jump[0, 0, 2])


def lifted_with(people: np.ndarray, uv: np.ndarray, focal: np.ndarray) -> np.ndarray:
    """What an exact "crop" lifter given ``focal`` returns for camera-frame ``people`` seen at
    ``uv``: the root-relative poses, right in its view of each person, turned back into the
    camera through the rays of ``focal``."""
    n = len(uv)
    q_true = view_rotation(uv, None, "crop", None, np.tile(F, (n, 1)), np.tile(C, (n, 1)))
    q_given = view_rotation(uv, None, "crop", None, np.tile(focal, (n, 1)), np.tile(C, (n, 1)))
    return rotate_rows(rotate_rows(people - people[:, :1], np.swapaxes(q_true, 1, 2)), q_given)


def test_two_people_standing_in_place_still_give_the_floor():
    # Two people who do not move, 1.5 m apart: their contacts (the lower ankles) are a few
    # tight clusters, a sliver plane through two of which fits most points to millimetres.
    # The robust search scores planes with a fixed threshold and keeps near the bodies' up
    # axis, and the points' noise is never taken below CONTACT_STD_M: the floor comes back
    # within a degree or two, as its stated s.d. says.
    rng = np.random.default_rng(0)
    axes, height = camera_axes(20, 5), 1.8
    world = []
    for spot in ([-0.8, 3.5, 0], [0.6, 5.0, 0]):
        a = rng.uniform(0, 2 * np.pi)
        rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        world += [STANDING @ rz.T + spot] * 100
    people = to_camera(np.stack(world), axes, height)
    uv = people[..., :2] / people[..., 2:] * F + C + rng.normal(0, 3, people.shape[:-1] + (2,))
    rel = people - people[:, :1]
    placed = rel + estimate_translation(rel, uv, F, C)[:, None]
    floor = fl.floor_from_video(placed)
    angle = np.degrees(np.arccos(floor.normal @ (axes @ [0, 0, 1])))
    assert angle < 2.0 and angle < 3 * floor.normal_std_deg
    assert floor.height == pytest.approx(height, rel=0.05)
    assert floor.contacts == 200  # none left out



def test_people_of_misjudged_size_tilt_a_plain_fit_but_not_a_grouped_one():
    # Three people, each stepping about a spot of their own, placed 12 % too far, 9 % too
    # near and 4 % too far (each person's points scaled about the camera). Their feet then
    # lie on three parallel planes n . X + h k = 0: taken together they tilt the floor (or a
    # person is left out), while with each person's size free the normal comes back (to the
    # pull of the sizes' 4 % prior against factors 2 to 3 s.d. out: a tenth of a degree),
    # the sizes as the geometric mean of the factors over each one's own, and the height as
    # h times that mean (the scale the prior on the sizes fixes).
    rng = np.random.default_rng(3)
    axes, height = camera_axes(18, -4), 2.0
    factors = np.array([1.12, 0.91, 1.04])
    rows, who = [], []
    for k, (spot, factor) in enumerate(zip(([-1.2, 4.0, 0], [0.3, 6.0, 0], [1.5, 8.0, 0]), factors)):
        for _ in range(30):
            a = rng.uniform(0, 2 * np.pi)
            rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
            here = np.add(spot, [*rng.uniform(-0.8, 0.8, 2), 0])
            rows.append(to_camera(STANDING @ rz.T + here, axes, height) * factor)
            who.append(k)
    placed, who = np.stack(rows), np.array(who)
    truth = axes @ [0, 0, 1]
    plain = fl.floor_from_video(placed)
    grouped = fl.floor_from_video(placed, people=who * 10 + 7)  # any labels
    assert np.degrees(np.arccos(plain.normal @ truth)) > 1.0 and plain.contacts < len(placed)  # a person left out
    assert np.degrees(np.arccos(np.clip(grouped.normal @ truth, -1, 1))) < 0.3
    mean = np.exp(np.log(factors).mean())
    np.testing.assert_allclose([grouped.scales[k] for k in (7, 17, 27)], mean / factors, rtol=0.01)
    assert grouped.height == pytest.approx(height * mean, rel=0.01)
    # The stated height s.d. holds the sizes' freedom: at least SIZE_REL_STD / sqrt(3) of the
    # height (the mean of three sizes), more with the tilt it trades against; without groups
    # it is the points' alone, which holds none of it.
    low = fl.SIZE_REL_STD / np.sqrt(3) * grouped.height
    assert low <= grouped.height_std <= 2 * low
    assert plain.height_std < low
    with pytest.raises(fl.FloorError, match="one label per row"):
        fl.floor_from_video(placed, people=who[:-1])

def test_a_person_with_no_contact_is_sized_by_the_median_of_their_lower_ankle():
    # A camera 2 m up, pitched 15 degrees; a person lifted 10 % too near (their points scaled
    # by 0.9 about the camera), in 40 upright frames at places 4 to 7 m out: in 25 their lower
    # ankle is on the floor, in 15 both feet are 0.3 m up (a run's flight). The median frame
    # stands: the factor that puts it on the floor is 1 / 0.9, shrunk by the prior only by
    # its standard error (the 25 equal frames' MAD is 0: CONTACT_STD_M / 2 m over sqrt(40),
    # about 0.3 % against 4 %, so by under 1 % of the log factor).
    rng = np.random.default_rng(5)
    axes, height = camera_axes(15, 0), 2.0
    floor = fl.Floor.from_angles(15, 0, height)
    rows = []
    for k in range(40):
        body = STANDING + [rng.uniform(-1, 1), rng.uniform(4, 7), 0.3 if k % 8 in (1, 3, 5) else 0.0]
        rows.append(to_camera(body, axes, height) * 0.9)
    factor = fl.size_from_ankles(floor, np.stack(rows))
    assert 1 / 0.9 > factor > np.exp(0.99 * np.log(1 / 0.9))
    # Half the frames on the floor, half 0.3 m up: log factors log(1 / 0.9) and
    # log(2 / (0.9 * 1.7)); their median is the mean of the two, their MAD half the gap, so the
    # median's standard error is 1.2533 * 1.4826 * MAD / sqrt(40), about 2.4 %, and the log
    # factor is shrunk by 0.04^2 / (0.04^2 + error^2), to about 0.74 of the median's.
    half = [to_camera(STANDING + [0, 5, 0.3 * (k % 2)], axes, height) * 0.9 for k in range(40)]
    on, up = np.log(1 / 0.9), np.log(2 / (0.9 * 1.7))
    error = 1.2533 * 1.4826 * (up - on) / 2 / np.sqrt(40)
    expected = (on + up) / 2 * 0.04 ** 2 / (0.04 ** 2 + error ** 2)
    assert np.log(fl.size_from_ankles(floor, np.stack(half))) == pytest.approx(expected, rel=1e-3)
    assert 0.7 < expected / ((on + up) / 2) < 0.78
    # Nobody upright (lying along the floor) or nobody seen: their lifted size.
    lying = to_camera(STANDING[:, [2, 1, 0]] + [0, 5, 0.1], axes, height)
    assert fl.size_from_ankles(floor, np.stack([lying] * 5)) == 1.0
    assert fl.size_from_ankles(floor, np.full((3, 17, 3), np.nan)) == 1.0
    with pytest.raises(fl.FloorError, match="pose_camera"):
        fl.size_from_ankles(floor, np.zeros((3, 16, 3)))


def test_focal_length_from_the_floor_of_a_pitched_camera():
    # People lifted exactly, by a "crop" lifter given a 30 % too short focal length: their
    # poses are right in its view of each person, turned back into the camera through the
    # wrong rays. The floor's pitch and the bodies' must agree at the true focal length.
    rng = np.random.default_rng(5)
    axes, height = camera_axes(20, 3), 2.0
    people = to_camera(people_on_floor(80, rng), axes, height)
    people_uv = people[..., :2] / people[..., 2:] * F + C
    wrong = F * 0.7
    est = fl.focal_from_floor(lifted_with(people, people_uv, wrong), people_uv, wrong, C)
    np.testing.assert_allclose(est.focal, F, rtol=0.01)
    assert est.floor.pitch_deg == pytest.approx(20, abs=0.3)
    # A level camera 1 m up sees the floor under the people at an angle too: found as well.
    level = to_camera(people_on_floor(80, rng), camera_axes(0, 0), 1.0)
    uv = level[..., :2] / level[..., 2:] * F + C
    est = fl.focal_from_floor(lifted_with(level, uv, wrong), uv, wrong, C)
    np.testing.assert_allclose(est.focal, F, rtol=0.01)
    # Lifted with a focal length a third of the true one, searched within a factor 2: refused.
    with pytest.raises(fl.FloorError, match="outside"):
        fl.focal_from_floor(lifted_with(people, people_uv, F / 3), people_uv, F / 3, C)


def test_single_image_ignores_a_raised_foot():
    # One person with the left ankle lifted 30 cm: only the right one is on the floor, and the
    # normal is the body's up axis (the prior) alone.
    axes, height = camera_axes(25, -8), 1.8
    world = people_on_floor(1, np.random.default_rng(3))
    world[0, fl.ANKLES[1], 2] += 0.3
    floor = fl.floor_from_image(to_camera(world, axes, height))
    assert floor.contacts == 1
    np.testing.assert_allclose(floor.normal, axes @ [0, 0, 1], atol=1e-9)
    assert floor.height == pytest.approx(height, abs=1e-9)


# ----------------------------------------------------------------------------- real cameras
def floor_of(cam) -> fl.Floor:
    """World z = 0 of a calibrated camera (X_cam = R^T (X_world - T), world z up) as a Floor."""
    return fl.Floor(cam.R.T @ [0, 0, 1.0], float(cam.T[2]), np.zeros((4, 4)))


def standing_crowd(cam, centre: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 17, 3) camera-frame STANDING people at random headings on world z = 0 within 1.5 m
    of ``centre``."""
    world = []
    for _ in range(n):
        a = rng.uniform(0, 2 * np.pi)
        rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        world.append(STANDING @ rz.T + centre + [*rng.uniform(-1.5, 1.5, 2), 0])
    return cam.world_to_camera(np.stack(world))


def fit_through(cam, people: np.ndarray, rng: np.random.Generator, pixel_std: float = 2.0):
    """The video floor of people seen by ``cam`` (pinhole) with ``pixel_std`` px of 2D noise
    and placed by the bone-length solve: (floor, the 2D, the placed people)."""
    uv = people[..., :2] / people[..., 2:] * cam.f + cam.c + rng.normal(0, pixel_std, people.shape[:-1] + (2,))
    rel = people - people[:, :1]
    placed = rel + estimate_translation(rel, uv, cam.f, cam.c)[:, None]
    return fl.floor_from_video(placed), uv, placed


def test_h36m_camera_convention_puts_real_ankles_on_the_floor(real_frames):
    # The real frames' camera-frame mocap taken to the world by X_world = R X_cam + T: the
    # ankles of the three standing subjects lie 3 to 11 cm above z = 0 (the ankle joint above
    # the sole), their heads 1.5 to 1.75 m up; the other reading (R transposed) sinks two
    # heads below the floor. So world z = 0 is the floor and its normal in a camera is R^T e_z.
    from snappose3d.camera import load_h36m_cameras

    cams = load_h36m_cameras(need(H36M / "cameras.pkl", "Human3.6M cameras"))
    standing = [i for i, name in enumerate(real_frames["imgname"]) if "SittingDown" not in str(name)]
    assert len(standing) == 3
    heads_wrong = []
    for i in standing:
        name = str(real_frames["imgname"][i])
        cam = cams[(name.split("/")[0], name.split(".")[1].split("/")[0])]
        x = real_frames["S"][i, :, :3].astype(np.float64)
        world = x @ cam.R.T + cam.T
        assert 0.02 < world[list(fl.ANKLES), 2].min() < 0.12
        assert 1.45 < world[10, 2] < 1.8  # head
        heads_wrong.append((x @ cam.R + cam.T)[10, 2])
        # The single-image floor of that one real person (its two ankles and its up axis)
        # against the truth, the plane of the lower ankle: within twice its stated s.d.
        truth = floor_of(cam)
        floor = fl.floor_from_image(x[None])
        angle = np.degrees(np.arccos(floor.normal @ truth.normal))
        height = cam.T[2] - world[list(fl.ANKLES), 2].min()
        assert angle < 2 * floor.normal_std_deg and angle < 6.0
        assert abs(floor.height - height) < 2 * floor.height_std
    assert sum(h < 0 for h in heads_wrong) == 2


@pytest.mark.parametrize("subject", ["S9", "S11"])
def test_h36m_cameras_floor_and_depth_from_people_on_it(subject):
    # Standing people on world z = 0 in the capture area, seen through each real camera with
    # 2 px of noise and placed by the bone-length solve: the floor's normal comes back within
    # 0.5 degrees and the camera's height within 2 %; each root depth from its foot's ray and
    # that floor is within 3 % of the truth.
    from snappose3d.camera import load_h36m_cameras
    from snappose3d.data.readers.h36m import CAMERA_IDS, capture_centre

    cams = load_h36m_cameras(need(H36M / "cameras.pkl", "Human3.6M cameras"))
    views = [cams[(subject, c)] for c in CAMERA_IDS]
    centre = capture_centre(views)
    rng = np.random.default_rng(6)
    for cam in views:
        truth = floor_of(cam)
        assert 5 < truth.pitch_deg < 25 and abs(truth.roll_deg) < 5 and 1.4 < truth.height < 1.8
        people = standing_crowd(cam, centre, 60, rng)
        floor, uv, placed = fit_through(cam, people, rng)
        assert np.degrees(np.arccos(floor.normal @ truth.normal)) < 0.5
        assert floor.height == pytest.approx(truth.height, rel=0.02)
        # On the true floor the foot's ray gives the true ankle exactly (pinhole, no noise).
        exact = people[..., :2] / people[..., 2:] * cam.f + cam.c
        point, _ = fl.depth_from_floor(truth, exact[:, fl.ANKLES[0]], cam.f, cam.c)
        np.testing.assert_allclose(point, people[:, fl.ANKLES[0]], atol=1e-9)
        placed_on = fl.place_on_floor(floor, placed - placed[:, :1], placed[:, 0], np.zeros((60, 3)), uv, cam.f, cam.c)
        assert np.abs(placed_on.depth_floor / people[:, 0, 2] - 1).max() < 0.03


def test_pose2sim_cameras_angles_and_floor():
    # Qualisys' lab: world z up, the floor z = 0. The cameras' pitch is the optical axis' angle
    # below the horizontal, worked from its world z alone; the roll is the horizon's slope in
    # the image (far floor points projected), and the height is T_z. Standing people on the
    # floor seen through each camera give those back.
    from snappose3d.data.readers.pose2sim import load_qca_calibration

    cams = load_qca_calibration(need(SAMPLES / "pose2sim_multiperson" / "calibration" / "Calib.qca.txt",
                                     "Pose2Sim calibration"))
    rng = np.random.default_rng(7)
    rolls = []
    for cam in cams.values():
        truth = floor_of(cam)
        assert truth.pitch_deg == pytest.approx(np.degrees(np.arcsin(-cam.R[2, 2])), abs=1e-9)
        forward = cam.R[:, 2] * [1, 1, 0] / np.linalg.norm(cam.R[:2, 2])
        side = np.cross(forward, [0, 0, 1.0])
        far = cam.world_to_camera(cam.T * [1, 1, 0] + 1e7 * forward + np.outer([-1, 1], 1e6 * side))
        uv = far[:, :2] / far[:, 2:]  # the rays' image (square pixels)
        # The horizon runs from the left point to the right one; its slope is the roll.
        slope = np.degrees(np.arctan2(uv[1, 1] - uv[0, 1], uv[1, 0] - uv[0, 0]))
        assert truth.roll_deg == pytest.approx(slope, abs=1e-3)
        rolls.append(truth.roll_deg)
        centre = cam.T * [1, 1, 0] + 4.0 * forward
        floor, _, _ = fit_through(cam, standing_crowd(cam, centre, 60, rng), rng)
        assert floor.pitch_deg == pytest.approx(truth.pitch_deg, abs=0.5)
        assert floor.roll_deg == pytest.approx(truth.roll_deg, abs=0.5)
        assert floor.height == pytest.approx(truth.height, rel=0.02)
    assert max(abs(r) for r in rolls) > 20  # one camera is rolled well over: the roll is tested


def test_windowed_step_uses_the_frames_it_has_at_the_ends():
    # x = t^2 at 10 fps, SPEED_WINDOW_S = 0.1 s: one frame either side, one-sided at the ends.
    x = np.array([0.0, 1.0, 4.0, 9.0, 16.0])[:, None]
    move, dt = fl.windowed_step(x, 10.0)
    np.testing.assert_allclose(move[:, 0], [1.0, 4.0, 8.0, 12.0, 7.0])
    np.testing.assert_allclose(dt, [0.1, 0.2, 0.2, 0.2, 0.1])
    one, one_dt = fl.windowed_step(x[:1], 10.0)
    assert one[0, 0] == 0.0 and one_dt[0] == pytest.approx(0.1)
