"""world: the world frame of a known floor, its uncertainty, and predict's world-frame outputs
(issue #25, item 3), with values worked out by hand for synthetic cameras."""
import json

import jsonschema
import numpy as np
import pytest

from snappose3d import floor as fl
from snappose3d.data.readers.bvh import forward_kinematics, read_bvh
from snappose3d.inference.api import LiftResult
from snappose3d.inference.media import Frame
from snappose3d.inference.predict import SCHEMA_PATH, _Outputs, options, options_header, world_frame
from snappose3d.inference.outputs.sinks import Beside, tracks
from snappose3d.skeleton import JOINT_NAMES
from snappose3d.world import WorldFrame, estimate_floor, rotation_from_normal, world_poses

from test_floor import STANDING, camera_axes, to_camera

J = {n: i for i, n in enumerate(JOINT_NAMES)}
F, C = np.array([1000.0, 1000.0]), np.array([640.0, 360.0])


def _rz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def test_a_level_camera_world_frame_is_the_hand_built_one():
    # A camera 1.5 m up pitched 20 degrees down, not rolled: its x is horizontal, so the world
    # frame is the test's own world (x = the camera's x, y forward, z up, origin below it).
    axes = camera_axes(20, 0)
    frame = WorldFrame.from_floor(fl.Floor.from_angles(20, 0, 1.5))
    people = np.stack([STANDING + [0.5, 4.0, 0.0], STANDING @ _rz(90).T + [-1.0, 6.0, 0.0]])
    world = frame.points(to_camera(people, axes, 1.5))
    np.testing.assert_allclose(world, people, atol=1e-12)
    np.testing.assert_allclose(frame.points(np.zeros(3)), [0, 0, 1.5], atol=1e-12)  # the camera
    np.testing.assert_allclose(frame.rotation, axes.T, atol=1e-12)  # rows: world axes in camera coordinates


@pytest.mark.parametrize("pitch, roll", [(20.0, 10.0), (35.0, -25.0)])
def test_a_rolled_camera_heads_along_its_x_projected_on_the_floor(pitch, roll):
    # The camera's x axis in the test's world: cos(r) (1, 0, 0) - sin(r) (0, -sin p, -cos p)
    # (camera_axes), whose part along the floor is (cos r, sin r sin p): the world frame's x
    # heads at psi = atan2(sin r sin p, cos r) from the test's x. So a test-world point P is at
    # Rz(-psi) P in the world frame.
    p, r = np.radians(pitch), np.radians(roll)
    psi = np.degrees(np.arctan2(np.sin(r) * np.sin(p), np.cos(r)))
    frame = WorldFrame.from_floor(fl.Floor.from_angles(pitch, roll, 2.0))
    people = STANDING + [0.3, 5.0, 0.0]
    world = frame.points(to_camera(people, camera_axes(pitch, roll), 2.0))
    np.testing.assert_allclose(world, people @ _rz(-psi).T, atol=1e-12)
    assert world[J["head"], 2] == pytest.approx(1.7) and world[J["r_ankle"], 2] == pytest.approx(0, abs=1e-12)
    np.testing.assert_allclose(frame.rotation @ frame.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame.rotation) == pytest.approx(1.0)


def test_a_camera_rolled_a_quarter_turn_heads_along_its_optical_axis():
    # Rolled by 90 degrees, the camera's x is vertical: x is then at right angles to the optical
    # axis's projection on the floor, still a right-handed frame with z up.
    frame = WorldFrame.from_floor(fl.Floor.from_angles(0, 90, 1.0))
    np.testing.assert_allclose(frame.floor.normal, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rotation_from_normal([1.0, 0, 0]), [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(frame.points([0, 0, 3.0]), [0, 3, 1], atol=1e-12)


def test_uncertainty_of_a_point_from_the_floor_by_hand():
    # A level camera 1.5 m up (normal (0, -1, 0)), a point 1 m below it and 5 m ahead:
    # X = (0, 1, 5). A height s.d. of 2 cm moves its world z by 2 cm and nothing else.
    n = np.array([0.0, -1.0, 0.0])
    cov = np.zeros((4, 4))
    cov[3, 3] = 0.02 ** 2
    x = np.array([0.0, 1.0, 5.0])
    frame = WorldFrame(fl.Floor(n, 1.5, cov), rotation_from_normal(n), np.array([0, 0, 1.5]))
    np.testing.assert_allclose(frame.std(x, np.zeros(3)), [0, 0, 0.02], atol=1e-9)
    # The normal tipping towards the optical axis by d (s.d. 1 degree): z = n . X + h moves by
    # X . (0, 0, d) = 5 d; the world's y axis n x x moves by d (0, 0, 1) x (1, 0, 0) = d (0, 1, 0),
    # so y moves by X_y d = d; x stays.
    s = np.radians(1.0)
    cov = np.zeros((4, 4))
    cov[2, 2] = s ** 2
    frame = WorldFrame(fl.Floor(n, 1.5, cov), rotation_from_normal(n), np.array([0, 0, 1.5]))
    np.testing.assert_allclose(frame.std(x, np.zeros(3)), [0, s, 5 * s], rtol=1e-6, atol=1e-12)
    # The point's own spread (camera x, y, z: 1, 2, 3 cm) lands on world (x, -z, -y) of it.
    np.testing.assert_allclose(frame.std(x, [0.01, 0.02, 0.03]), np.sqrt([0.01 ** 2, s ** 2 + 0.03 ** 2,
                                                                          (5 * s) ** 2 + 0.02 ** 2]), rtol=1e-6)


def test_world_poses_of_people_standing_on_the_floor_of_one_image():
    # Two people standing still, seen by a camera 1.6 m up pitched 15 degrees down: the floor of
    # the image from their feet, and their world poses with the feet on it, the head up.
    axes = camera_axes(15, 0)
    people = np.stack([STANDING + [0.5, 4.0, 0.0], STANDING @ _rz(40).T + [-1.0, 6.0, 0.0]])
    cam = to_camera(people, axes, 1.6)
    root = cam[:, J["pelvis"]]
    result = LiftResult(pose_3d=cam - root[:, None], hypotheses=np.repeat((cam - root[:, None])[:, None], 2, 1),
                        joint_std=np.zeros((2, 17)), confidence=np.zeros(2), visible=np.ones((2, 17), bool),
                        root_camera=root, root_camera_std=np.full((2, 3), 0.05))
    w = result.world()
    np.testing.assert_allclose(w.pose[:, [J["r_ankle"], J["l_ankle"]], 2], 0, atol=1e-6)
    np.testing.assert_allclose(w.pose[:, J["head"], 2], 1.7, atol=1e-6)
    np.testing.assert_allclose(w.pose, people, atol=1e-6)  # not rolled: the world frame is the test's
    np.testing.assert_allclose(w.root, people[:, J["pelvis"]], atol=1e-6)
    assert w.pose_std.shape == (2, 17, 3) and (w.root_std >= 0.05 * 0.99).any(axis=1).all()
    # The same with the floor given (exactly known): the root's spread is its own, turned.
    exact = WorldFrame.from_floor(fl.Floor.from_angles(15, 0, 1.6))
    w2 = result.world(exact)
    np.testing.assert_allclose(w2.root_std, 0.05, atol=1e-12)
    np.testing.assert_allclose(w2.pose, people, atol=1e-9)
    np.testing.assert_allclose(world_poses(exact, result.pose_3d, result.root_camera, result.joint_std,
                                           result.root_camera_std).pose, w2.pose)


def test_a_video_track_with_no_contact_is_sized_onto_the_floor():
    # A camera 1.6 m up, pitched 15 degrees: track 0 stands still at 4 m (its feet contacts),
    # track 1 is lifted 10 % too near and its feet always too fast for a contact (speed 2
    # heights/s). The fit sizes track 0 by its contacts; track 1, absent from the fit, gets
    # the factor that puts its lower ankle on the floor (1 / 0.9, less the prior's pull: its
    # log by CONTACT_STD_M / 1.6 m * 1.2533 / sqrt(30) = 0.43 % against 4 %, about 1.2 %),
    # which places its ankles on the floor as track 0's are.
    axes = camera_axes(15, 0)
    still = [to_camera(STANDING + [0.5, 4.0, 0.0], axes, 1.6) for _ in range(30)]
    runner = [to_camera(STANDING + [-1.0 + 0.1 * k, 6.0, 0.0], axes, 1.6) * 0.9 for k in range(30)]
    pose = np.stack(still + runner)
    speed = np.concatenate([np.zeros((30, 2)), np.full((30, 2), 2.0)])
    floor = estimate_floor(pose, True, speed, np.repeat([0, 1], 30))
    assert floor.scales[0] == pytest.approx(1.0, abs=0.01)
    assert np.exp(0.98 * np.log(1 / 0.9)) < floor.scales[1] / floor.scales[0] < 1 / 0.9 + 1e-3
    ankles = pose[30:][:, [J["r_ankle"], J["l_ankle"]]] * floor.scales[1]
    np.testing.assert_allclose(floor.above(ankles), 0, atol=0.01)
    without = estimate_floor(pose, True, speed)  # no tracks: no sizes
    assert without.scales is None


def test_no_floor_without_feet_says_why():
    with pytest.raises(fl.FloorError, match="no lifted person"):
        estimate_floor(np.full((2, 17, 3), np.nan), video=False)
    one = to_camera(STANDING + [0.0, 4.0, 0.0], camera_axes(15, 0), 1.6)[None]
    one[0, J["thorax"]] = np.nan  # no up axis
    with pytest.raises(fl.FloorError):
        estimate_floor(one, video=False)
    assert world_frame({}, video=True, fps=25.0) == (None, None)  # no one lifted: nothing to place, nothing said


# ---- predict's end: a video's floor, the world frame in the JSON and the motion files

FPS, N = 30.0, 20
IDENTITY = {"model": "general_coverage_mpjpe", "input_norm": "crop"}  # a predict document's model fields
PITCH, HEIGHT = 20.0, 1.5


def _record(world: np.ndarray, track: int) -> dict:
    """One standing person's JSON record, exactly lifted: the 2D their camera-frame pose projects to."""
    cam = to_camera(world, camera_axes(PITCH, 0), HEIGHT)
    root = cam[J["pelvis"]]
    k2d = cam[:, :2] / cam[:, 2:] * F + C
    return {"track": track, "box": [*k2d.min(0), *k2d.max(0)], "keypoints_2d": k2d.round(1).tolist(),
            "keypoint_scores": [0.9] * 17, "visible": [True] * 17, "pose_3d": (cam - root).round(4).tolist(),
            "hypotheses": [(cam - root).round(4).tolist()] * 2, "joint_std": [0.01] * 17, "confidence": 1e-4,
            "root_camera": root.round(4).tolist(), "root_camera_std": [0.02, 0.02, 0.1],
            "pose_3d_camera": cam.round(4).tolist(), "note": None}


def test_a_track_seen_in_frames_5_to_9_of_20_gives_a_5_frame_bvh_on_the_floor(tmp_path):
    # Track 0 stands still in frames 5-9, track 1 in frames 0-2 (3 frames: too short, skipped
    # and said). The floor of the video from their feet is the camera's: pitch 20, height 1.5 m.
    where = {0: (STANDING + [0.5, 4.0, 0.0], range(5, 10)), 1: (STANDING @ _rz(60).T + [-1.0, 6.0, 0.0], range(0, 3))}
    opts = options(hypotheses=2, export=("bvh", "trc", "csv"), pictures=False, viewer=False, progress=False,
                   export_min_frames=4)
    header = options_header(opts, "clip.mp4", "video", IDENTITY, FPS)
    outputs = _Outputs(tmp_path, "clip", header, opts, FPS, Beside(4))
    image = np.zeros((8, 8, 3), np.uint8)
    for i in range(N):
        people = [_record(pose, t) for t, (pose, frames) in where.items() if i in frames]
        outputs.add(Frame(i, f"clip:{i}", i / FPS, image),
                    {"index": i, "name": f"clip:{i}", "time_s": i / FPS, "image_size": [1280, 720], "people": people,
                     "people_dropped": 0, "people_unfitted": []})
    outputs.beside.finish()
    written = outputs.finish({"truncated": False, "warnings": []}, progress=False)
    assert [p.name for p in written] == ["clip.json", "clip_track0.bvh", "clip_track0.trc", "clip_track0.csv"]
    note = "track 1 not exported: it covers 3 frame(s), fewer than 4 (--export-min-frames)"
    assert outputs.notes == [note]
    doc = json.loads((tmp_path / "clip.json").read_text())
    jsonschema.validate(doc, json.loads(SCHEMA_PATH.read_text()))
    assert doc["warnings"] == [note]
    assert doc["exported"] == {"frame": "world", "min_frames": 4, "tracks": [{"track": 0, "first_frame": 5, "frames": 5}],
                               "skipped": [{"track": 1, "first_frame": 0, "frames": 3}]}
    camera = doc["world"]["camera"]
    assert camera["pitch_deg"] == pytest.approx(PITCH, abs=0.05) and camera["roll_deg"] == pytest.approx(0, abs=0.05)
    assert camera["height"] == pytest.approx(HEIGHT, abs=0.005)
    for t, (pose, frames) in where.items():  # the world poses are the hand-built ones, to the JSON's rounding
        for i in frames:
            p = next(p for p in doc["frames"][i]["people"] if p["track"] == t)
            np.testing.assert_allclose(p["pose_3d_world"], pose, atol=5e-3)
            np.testing.assert_allclose(p["root_world"], pose[J["pelvis"]], atol=5e-3)
    # The BVH: five frames at 1/30 s, its unit said, Blender's y up the world's z: the ankles on
    # the floor, the head 1.7 m up; the TRC and CSV trimmed alike, counting from frame 5.
    text = (tmp_path / "clip_track0.bvh").read_text()
    assert "Frames: 5\nFrame Time: 0.03333333333\n" in text and "# snappose3d: units m (metres)" in text
    motion = read_bvh(tmp_path / "clip_track0.bvh")
    pos, _ = forward_kinematics(motion)
    pos = pos[:, [list(motion.names).index(n) for n in JOINT_NAMES]]
    world = np.stack([pos[..., 0], -pos[..., 2], pos[..., 1]], -1)  # y up (x, z, -y) back to the world frame
    assert motion.num_frames == 5 and motion.frame_time == pytest.approx(1 / FPS)
    np.testing.assert_allclose(world, np.broadcast_to(where[0][0], (5, 17, 3)), atol=5e-3)
    rows = np.genfromtxt(tmp_path / "clip_track0.csv", delimiter=",", skip_header=1)
    assert rows[:, 0].tolist() == [5, 6, 7, 8, 9] and rows[0, 1] == pytest.approx(5 / FPS, abs=1e-6)
    trc = (tmp_path / "clip_track0.trc").read_text().splitlines()
    assert trc[2].split("\t") == ["30", "30", "5", "17", "m", "30", "6", "5"]
    assert trc[5].split("\t")[:2] == ["1", "0.166667"]
    # The tracks as the JSON holds them, in the world frame (trimming aside, what the files hold).
    found = tracks(doc, world=True)
    np.testing.assert_allclose(found[0].root[5:10], np.broadcast_to(where[0][0][J["pelvis"]], (5, 3)), atol=5e-3)
    assert np.isnan(found[0].root[:5]).all() and np.isnan(found[0].root[10:]).all()


def test_a_rerun_needs_the_motion_files_the_json_planned_and_no_others(tmp_path):
    # batch.complete: a video whose tracks were all too short to export is complete without
    # motion files; one that planned track 0's needs them; other export options redo it.
    from pathlib import Path

    from snappose3d.inference.batch import complete

    opts = options(export=("bvh", "csv"), pictures=False, viewer=False)
    source = Path("clip.mp4")
    person = {"track": 0, "pose_3d": [[0.0] * 3] * 17}

    def landed(exported: dict, **changes) -> set[str]:
        doc = dict(options_header(opts, source, "video", IDENTITY, FPS), frames=[{"index": 0, "people": [person]}],
                   truncated=False, warnings=[], world=None, exported=exported, **changes)
        (tmp_path / "clip.json").write_text(json.dumps(doc))
        return {p.name for p in tmp_path.iterdir()}
    none = {"frame": "camera", "min_frames": 10, "tracks": [], "skipped": [{"track": 0, "first_frame": 0, "frames": 3}]}
    assert complete(source, tmp_path, opts, IDENTITY, landed(none))
    one = dict(none, tracks=[{"track": 0, "first_frame": 0, "frames": 12}], skipped=[])
    assert not complete(source, tmp_path, opts, IDENTITY, landed(one))
    (tmp_path / "clip_track0.bvh").write_text("x")
    (tmp_path / "clip_track0.csv").write_text("x")
    assert complete(source, tmp_path, opts, IDENTITY, landed(one))
    other = dict(options_header(opts, source, "video", IDENTITY, FPS)["export"], frame="camera")
    assert not complete(source, tmp_path, opts, IDENTITY, landed(one, export=other))
