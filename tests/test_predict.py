"""``snappose3d predict``: BlazePose detection of several people, tracking, lifting, JSON, pictures, errors."""
import json
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest
from click.testing import CliRunner

from snappose3d.cli import main
from snappose3d.inference.detection.detect import BlazePoseDetector, KeypointFile
from snappose3d.inference.predict import SCHEMA_PATH

from conftest import SAMPLES, need
from snappose3d.skeleton import JOINT_NAMES

SAMPLE = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
# Boxes drawn by hand around the two people of SAMPLE (x0, y0, x1, y1 px), read off a grid
# over the image, not from any detector: the woman on the left, the man on the right.
WOMAN, MAN = (85, 245, 190, 515), (235, 200, 405, 665)
J = {n: i for i, n in enumerate(JOINT_NAMES)}
# Segment lengths as fractions of body height (Winter, Biomechanics and Motor Control of
# Human Movement): thigh 0.245, shank 0.246, upper arm 0.186, forearm 0.146. Plausible: the
# stature the 8 limb bones imply (their median) is 1.45..2.0 m with 30 % either way for the
# error of a lifter, and each bone is within half its share of that stature (one
# foreshortened limb, e.g. an arm pointing at the camera, is the typical single-view error).
RATIOS = {("hip", "knee"): 0.245, ("knee", "ankle"): 0.246, ("shoulder", "elbow"): 0.186, ("elbow", "wrist"): 0.146}
STATURE_M = (1.45 * 0.7, 2.0 * 1.3)
BONE_SLACK = 0.5


def _rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


@pytest.fixture(scope="module")
def detector():
    with BlazePoseDetector(max_people=4) as d:
        yield d


@pytest.fixture(scope="module")
def predicted(tmp_path_factory):
    out = tmp_path_factory.mktemp("pred")
    res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, json.loads((out / f"{SAMPLE.stem}.json").read_text())


def _inside(points: np.ndarray, box, margin: float = 10.0) -> np.ndarray:
    x0, y0, x1, y1 = box
    return ((points[:, 0] >= x0 - margin) & (points[:, 0] <= x1 + margin) &
            (points[:, 1] >= y0 - margin) & (points[:, 1] <= y1 + margin))


def test_both_people_found_with_joints_in_their_boxes(detector):
    people = detector(_rgb(SAMPLE))
    assert len(people) == 2
    for person, box in zip(people, (WOMAN, MAN)):  # sorted left to right
        seen = person.scores >= 0.5
        assert seen.sum() >= 12
        assert _inside(person.keypoints[seen], box).all()


def test_tracks_stay_on_their_person_through_a_video(detector):
    video = need(SAMPLES / "pose2sim_multiperson" / "videos" / "cam03.mp4", "Pose2Sim sample video")
    cap = cv2.VideoCapture(str(video))
    centres = {}
    for i in range(12):
        ok, bgr = cap.read()
        assert ok
        for p in detector(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), i, f"cam03:{i}"):
            centres.setdefault(p.track, []).append(((p.box[0] + p.box[2]) / 2, p.box[3] - p.box[1]))
    cap.release()
    assert sorted(centres) == [0, 1] and all(len(c) == 12 for c in centres.values())
    for track in centres.values():  # a person moves a small fraction of their height per frame
        x, height = np.array(track).T
        assert np.abs(np.diff(x)).max() < 0.1 * height.mean()


def test_detector_does_not_modify_the_frame(detector):
    img = _rgb(SAMPLE)
    before = img.copy()
    detector(img)
    assert np.array_equal(img, before)


def test_predict_image_gives_plausible_3d_and_a_valid_json(predicted):
    out, doc = predicted
    jsonschema.validate(doc, json.loads(SCHEMA_PATH.read_text()))
    assert (out / f"{SAMPLE.stem}.png").is_file()
    people = doc["frames"][0]["people"]
    assert len(people) == 2 and all(p["pose_3d"] is not None for p in people)
    for p in people:
        pose = np.array(p["pose_3d"])
        assert np.allclose(pose[0], 0)  # root-relative
        # Upright: camera y points down and the camera looks slightly down at the room.
        assert pose[J["head"], 1] < pose[J["thorax"], 1] < pose[0, 1] < pose[J["r_ankle"], 1]
        assert pose[0, 1] < pose[J["l_ankle"], 1]
        bones = {(side, a, b): np.linalg.norm(pose[J[f"{side}_{b}"]] - pose[J[f"{side}_{a}"]]) / r
                 for (a, b), r in RATIOS.items() for side in "lr"}  # the stature each bone implies
        stature = np.median(list(bones.values()))
        assert STATURE_M[0] <= stature <= STATURE_M[1], stature
        for bone, implied in bones.items():
            assert abs(implied / stature - 1) <= BONE_SLACK, (bone, implied, stature)
        assert len(p["hypotheses"]) == doc["hypotheses"] == 20
        assert p["confidence"] >= 0 and len(p["joint_std"]) == 17


def test_predict_video_one_record_per_frame_and_empty_frames(tmp_path):
    frame = cv2.imread(str(SAMPLE))
    h, w = frame.shape[:2]
    video = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (w, h))
    blank = np.full_like(frame, 90)
    for f in (frame, np.roll(frame, 8, axis=1), blank):  # two frames with people, one without
        writer.write(f)
    writer.release()
    res = CliRunner().invoke(main, ["predict", str(video), "--out", str(tmp_path / "out"), "--batch-frames", "2",
                                    "-H", "4", "-K", "4"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "out" / "clip.json").read_text())
    jsonschema.validate(doc, json.loads(SCHEMA_PATH.read_text()))
    assert [f["index"] for f in doc["frames"]] == [0, 1, 2]
    assert [len(f["people"]) for f in doc["frames"]] == [2, 2, 0]
    assert doc["frames"][1]["time_s"] == pytest.approx(0.1)
    cap = cv2.VideoCapture(str(tmp_path / "out" / "clip.mp4"))
    n_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    assert n_frames == 3
    assert not list((tmp_path / "out").glob("*.partial"))


def test_image_without_a_person_gives_an_empty_result(tmp_path):
    img = tmp_path / "empty.png"
    cv2.imwrite(str(img), np.full((240, 320, 3), 200, np.uint8))
    res = CliRunner().invoke(main, ["predict", str(img), "--out", str(tmp_path / "out"), "--no-pictures"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "out" / "empty.json").read_text())
    assert doc["frames"][0]["people"] == []


@pytest.mark.parametrize("kind", ["corrupt", "unsupported", "empty_folder", "missing"])
def test_bad_inputs_fail_in_one_line(tmp_path, kind):
    if kind == "corrupt":
        src = tmp_path / "broken.jpg"
        src.write_bytes(b"\xff\xd8 not really a jpeg")
    elif kind == "unsupported":
        src = tmp_path / "notes.txt"
        src.write_text("hello")
    elif kind == "empty_folder":
        src = tmp_path / "nothing"
        src.mkdir()
    else:
        src = tmp_path / "absent.mp4"
    res = CliRunner().invoke(main, ["predict", str(src), "--out", str(tmp_path / "out")])
    assert res.exit_code != 0
    assert res.exception is None or isinstance(res.exception, SystemExit)  # no traceback
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:") and str(src.name) in lines[0]


def test_folder_with_a_corrupt_image_keeps_the_others(tmp_path):
    folder = tmp_path / "imgs"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.full((120, 160, 3), 50, np.uint8))
    (folder / "b.jpg").write_bytes(b"garbage")
    res = CliRunner().invoke(main, ["predict", str(folder), "--out", str(tmp_path / "out"), "--no-pictures"])
    assert res.exit_code != 0 and "b.jpg" in res.output
    assert (tmp_path / "out" / "a.json").is_file()  # what could be read was written
    assert sorted(p.name for p in (tmp_path / "out").iterdir() if not p.name.startswith(".")) == \
        ["a.html", "a.json"]  # --no-pictures: no PNG


def _coco_keypoints(person_box) -> np.ndarray:
    """A standing COCO-17 figure (x, y, v) filling ``person_box``, built by hand."""
    x0, y0, x1, y1 = person_box
    u = np.array([[.5, .05], [.55, .03], [.45, .03], [.6, .05], [.4, .05], [.7, .2], [.3, .2], [.75, .35], [.25, .35],
                  [.75, .5], [.25, .5], [.6, .5], [.4, .5], [.6, .75], [.4, .75], [.6, .98], [.4, .98]])
    xy = np.stack([x0 + u[:, 0] * (x1 - x0), y0 + u[:, 1] * (y1 - y0)], axis=1)
    return np.concatenate([xy, np.full((17, 1), 2.0)], axis=1)


def test_keypoints_file_instead_of_the_detector(tmp_path):
    kp = _coco_keypoints(MAN)
    kp[9, 2] = 0  # COCO's "not labelled": the left wrist is hidden
    coco = {"images": [{"id": 7, "file_name": SAMPLE.name}],
            "annotations": [{"image_id": 7, "keypoints": kp.ravel().tolist()}]}
    path = tmp_path / "kp.json"
    path.write_text(json.dumps(coco))
    res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(tmp_path / "out"), "--keypoints", str(path),
                                    "--no-pictures", "-H", "3", "-K", "3"])
    assert res.exit_code == 0, res.output
    (person,) = json.loads((tmp_path / "out" / f"{SAMPLE.stem}.json").read_text())["frames"][0]["people"]
    hidden = [JOINT_NAMES[j] for j, v in enumerate(person["visible"]) if not v]
    assert hidden == ["l_wrist"]
    assert person["pose_3d"] is not None and len(person["hypotheses"]) == 3  # lifted with the wrist hidden
    assert np.allclose(person["keypoints_2d"][J["r_wrist"]], kp[10, :2], atol=0.05)  # COCO 10 = right wrist
    assert np.allclose(person["keypoints_2d"][0], kp[[11, 12], :2].mean(0), atol=0.05)  # pelvis = mid hips


def test_npz_keypoints_by_frame_index_with_padding(tmp_path):
    kp = np.full((2, 2, 17, 3), np.nan)
    kp[0, 0] = _coco_keypoints(WOMAN)
    kp[1, 0], kp[1, 1] = _coco_keypoints(WOMAN), _coco_keypoints(MAN)
    np.savez(tmp_path / "kp.npz", keypoints=kp)
    det = KeypointFile(tmp_path / "kp.npz")
    assert [len(det(None, i, f"v:{i}")) for i in range(3)] == [1, 2, 0]
    np.savez(tmp_path / "bad.npz", keypoints=np.zeros((1, 12, 2)))
    with pytest.raises(ValueError, match="layout"):
        KeypointFile(tmp_path / "bad.npz")



def test_same_seed_same_output(predicted, tmp_path):
    """Determinism: the CLI run again with the same seed writes the same JSON."""
    _, doc = predicted
    res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(tmp_path), "--no-pictures"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / f"{SAMPLE.stem}.json").read_text()) == doc


def test_same_seed_same_video_output_with_batching(tmp_path):
    frame = cv2.imread(str(SAMPLE))
    video = tmp_path / "v.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, frame.shape[1::-1])
    for shift in (0, 6, 12):
        writer.write(np.roll(frame, shift, axis=1))
    writer.release()
    docs = []
    for run in ("a", "b"):
        res = CliRunner().invoke(main, ["predict", str(video), "--out", str(tmp_path / run), "--batch-frames", "2",
                                        "--no-pictures", "-H", "4", "-K", "3", "--seed", "7"])
        assert res.exit_code == 0, res.output
        docs.append(json.loads((tmp_path / run / "v.json").read_text()))
    assert docs[0] == docs[1] and len(docs[0]["frames"]) == 3


def test_folder_outputs_do_not_collide(tmp_path):
    folder = tmp_path / "imgs"
    folder.mkdir()
    for suffix in ("png", "jpg"):
        cv2.imwrite(str(folder / f"a.{suffix}"), np.full((60, 80, 3), 80, np.uint8))
    res = CliRunner().invoke(main, ["predict", str(folder), "--out", str(tmp_path / "out"), "--no-pictures"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (tmp_path / "out").glob("*.json")) == ["a_jpg.json", "a_png.json"]


@pytest.fixture(scope="module")
def short_video(tmp_path_factory):
    """Six frames of the bundled photo, shifted 4 px a frame: the same two people moving."""
    path = tmp_path_factory.mktemp("video") / "walk.mp4"
    img = cv2.imread(str(SAMPLE))
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (img.shape[1], img.shape[0]))
    for i in range(6):
        out.write(np.roll(img, 4 * i, axis=1))
    out.release()
    return path


def test_a_person_whose_scores_are_all_zero_is_kept_with_a_note(tmp_path):
    # Two people in an npz: the man as the test above, and a copy of him 200 px left whose 17
    # scores are 0 (a detector's "not seen"). The second is recorded, not lifted, and says why;
    # an all-NaN third is padding and is not recorded.
    man = _coco_keypoints(MAN)
    unseen = man.copy()
    unseen[:, 0] -= 200
    unseen[:, 2] = 0
    kp = np.stack([man, unseen, np.full_like(man, np.nan)])[None]
    np.savez(tmp_path / "kp.npz", keypoints=kp, names=np.array([SAMPLE.name]))
    res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(tmp_path / "o"), "--keypoints",
                                    str(tmp_path / "kp.npz"), "--no-pictures", "--no-viewer", "-H", "2"])
    assert res.exit_code == 0, res.output
    people = json.loads((tmp_path / "o" / f"{SAMPLE.stem}.json").read_text())["frames"][0]["people"]
    assert len(people) == 2
    lifted, kept = sorted(people, key=lambda p: -p["box"][0])
    assert lifted["pose_3d"] is not None and lifted["note"] is None
    assert kept["pose_3d"] is None and "17 of 17 joints hidden" in kept["note"]
    assert kept["visible"] == [False] * 17
    np.testing.assert_allclose(kept["box"][0], lifted["box"][0] - 200, atol=0.2)


@pytest.mark.parametrize("batch_frames, written", [(1, [0, 1, 2]), (2, [0, 1]), (4, [])])
def test_an_interrupted_video_leaves_a_partial_json_that_parses(tmp_path, short_video, batch_frames, written):
    # A detector stopped by Ctrl-C at the video's frame 3: predict stops, and the .partial it
    # leaves is a JSON document of the batches lifted before it (frames 0-2 one at a time,
    # 0-1 in pairs, none in fours: frame 3 is in the first batch), without the end's truncated
    # and warnings.
    from snappose3d.inference.api import SnapPose3D
    from snappose3d.inference.media import Media
    from snappose3d.inference.predict import predict

    class Interrupted:
        dropped = 0

        def __call__(self, image, index, name):
            if index == 3:
                raise KeyboardInterrupt
            return []

    with pytest.raises(KeyboardInterrupt):
        predict(Media(short_video), tmp_path / "o", SnapPose3D.load(), Interrupted(), progress=False,
                batch_frames=batch_frames)
    doc = json.loads((tmp_path / "o" / "walk.json.partial").read_text())
    assert [f["index"] for f in doc["frames"]] == written
    assert doc["format"] == "snappose3d.predict/1" and "warnings" not in doc
    assert not (tmp_path / "o" / "walk.json").exists()


@pytest.mark.parametrize("frames, warning", [
    (4, "2 input frame(s) have no entry in the keypoint file (first: walk:4)"),
    (9, "3 of the keypoint file's 9 frames match no input frame (first: 6)"),
])
def test_a_keypoint_file_of_another_length_than_its_video_is_said(tmp_path, short_video, frames, warning):
    # The 6-frame video with an npz of the man's keypoints for `frames` frames.
    kp = np.repeat(_coco_keypoints(MAN)[None], frames, axis=0)
    path = tmp_path / "kp.npz"
    np.savez(path, keypoints=kp)
    res = CliRunner().invoke(main, ["predict", str(short_video), "--out", str(tmp_path / "o"), "--keypoints",
                                    str(path), "--no-pictures", "--no-viewer", "-H", "2"])
    assert res.exit_code == 0, res.output
    assert f"warning: {warning}" in res.output
    doc = json.loads((tmp_path / "o" / "walk.json").read_text())
    assert any(warning in w for w in doc["warnings"]) and not doc["truncated"]  # the video itself is whole
    assert [len(f["people"]) for f in doc["frames"]] == [1] * min(frames, 6) + [0] * max(0, 6 - frames)


@pytest.mark.parametrize("mode", ["offline", "online"])
def test_video_with_intrinsics_smoothing_exports_and_viewer(tmp_path, short_video, mode):
    out = tmp_path / "o"
    res = CliRunner().invoke(main, ["predict", str(short_video), "--out", str(out), "--no-pictures", "-H", "4",
                                    "--intrinsics", "900,900,272,480", "--smooth", mode, "--export", "bvh,trc,csv",
                                    "--export-frame", "camera", "--export-min-frames", "6"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "walk.json").read_text())
    jsonschema.validate(doc, json.loads(SCHEMA_PATH.read_text()))
    assert doc["intrinsics"] == {"fx": 900.0, "fy": 900.0, "cx": 272.0, "cy": 480.0} and doc["assumed_fov_deg"] is None
    assert doc["smoothing"] == mode and doc["truncated"] is False
    tracks = set()
    for frame in doc["frames"]:
        for p in frame["people"]:
            tracks.add(p["track"])
            placed = np.array(p["pose_3d"]) + np.array(p["root_camera"])
            np.testing.assert_allclose(p["pose_3d_camera"], placed, atol=2e-4)
            assert 1.0 < p["root_camera"][2] < 20.0  # in front of the camera, metres
            assert len(p["pose_3d_smoothed"]) == 17 and len(p["root_camera_smoothed"]) == 3
    assert tracks == {0, 1}  # the same two people throughout
    for t in tracks:  # the smoother did something, and it made the roots move more smoothly
        people = [next(p for p in f["people"] if p["track"] == t) for f in doc["frames"]]
        raw, smooth = (np.array([p[k] for p in people]) for k in ("root_camera", "root_camera_smoothed"))
        accel = [np.linalg.norm(np.diff(v, 2, axis=0), axis=-1).mean() for v in (raw, smooth)]
        assert np.abs(raw - smooth).max() > 1e-4 and accel[1] < accel[0]
    for t in tracks:
        for ext in ("bvh", "trc", "csv"):
            assert (out / f"walk_track{t}.{ext}").stat().st_size > 0
        rows = np.genfromtxt(out / f"walk_track{t}.csv", delimiter=",", skip_header=1)
        assert rows.shape == (6, 2 + 17 * 3)
        # The CSV holds the smoothed pose placed at the smoothed root, camera frame, to 1 mm.
        people = [next(p for p in f["people"] if p["track"] == t) for f in doc["frames"]]
        expect = np.array([np.array(p["pose_3d_smoothed"]) + p["root_camera_smoothed"] for p in people])
        np.testing.assert_allclose(rows[:, 2:].reshape(6, 17, 3), expect, atol=1e-3)
    assert (out / "walk.html").read_text().count("data:image/jpeg") == 6
    # The world frame of the video's floor: each person's world pose is the pose scaled about
    # the camera by the factor the floor gave (the root moved along its ray by that factor),
    # turned by the frame's rotation and moved by its position, smoothed too.
    camera = doc["world"]["camera"]
    rot, at = np.array(camera["rotation"]), np.array(camera["position"])
    for frame in doc["frames"]:
        for p in frame["people"]:
            root, scale = np.array(p["root_floor"]["root_camera"]), p["root_floor"]["scale"]
            np.testing.assert_allclose(root, scale * np.array(p["root_camera"]), atol=2e-4)
            placed = scale * np.array(p["pose_3d"]) + root
            np.testing.assert_allclose(p["pose_3d_world"], placed @ rot.T + at, atol=3e-4)
            np.testing.assert_allclose(p["root_world"], root @ rot.T + at, atol=3e-4)
            np.testing.assert_allclose(p["root_world_smoothed"], np.array(p["root_camera_smoothed"]) @ rot.T + at,
                                       atol=3e-4)


def test_video_motion_files_in_the_world_frame_and_short_tracks_skipped(tmp_path, short_video):
    out = tmp_path / "o"
    args = ["predict", str(short_video), "--out", str(out), "--no-pictures", "--no-viewer", "-H", "4",
            "--export", "bvh,csv"]
    res = CliRunner().invoke(main, args)  # the default: at least 10 frames
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "walk.json").read_text())
    jsonschema.validate(doc, json.loads(SCHEMA_PATH.read_text()))
    assert doc["exported"]["tracks"] == [] and not list(out.glob("walk_track*"))
    for t in (0, 1):
        note = f"track {t} not exported: it covers 6 frame(s), fewer than 10 (--export-min-frames)"
        assert note in doc["warnings"] and f"warning: {note}" in res.stderr
    assert doc["exported"]["skipped"] == [{"track": t, "first_frame": 0, "frames": 6} for t in (0, 1)]
    res = CliRunner().invoke(main, [*args, "--export-min-frames", "5"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "walk.json").read_text())
    assert doc["export"] == {"formats": ["bvh", "csv"], "frame": "world", "min_frames": 5}
    assert doc["exported"]["frame"] == "world" and doc["world"]["source"].startswith("video")
    for t in (0, 1):
        people = [next(p for p in f["people"] if p["track"] == t) for f in doc["frames"]]
        rows = np.genfromtxt(out / f"walk_track{t}.csv", delimiter=",", skip_header=1)
        np.testing.assert_allclose(rows[:, 2:].reshape(6, 17, 3), [p["pose_3d_world"] for p in people], atol=1e-3)
        text = (out / f"walk_track{t}.bvh").read_text()
        assert "# snappose3d: units m (metres); y up, (x, z, -y) of the world frame" in text
        assert "Frames: 6\nFrame Time: 0.04\n" in text


def test_roots_scale_with_the_focal_length(tmp_path):
    # Depth comes from the pose's size against its 2D size: with twice the focal length the
    # same 2D is seen from about twice as far (the crop model's input also moves a little).
    depth = {}
    for f in (800, 1600):
        out = tmp_path / str(f)
        res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(out), "--no-pictures", "--no-viewer",
                                        "--intrinsics", f"{f},{f},272,480"])
        assert res.exit_code == 0, res.output
        people = json.loads((out / f"{SAMPLE.stem}.json").read_text())["frames"][0]["people"]
        depth[f] = np.array([p["root_camera"][2] for p in people])
    np.testing.assert_allclose(depth[1600] / depth[800], 2.0, rtol=0.15)


def test_intrinsics_from_a_calibration_file(tmp_path):
    calib = tmp_path / "calib.toml"
    calib.write_text('[cam_03]\nname = "cam03"\nmatrix = [[910.0, 0.0, 270.0], [0.0, 905.0, 481.0], [0.0, 0.0, 1.0]]\n')
    res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(tmp_path / "o"), "--no-pictures",
                                    "--no-viewer", "--intrinsics", str(calib)])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "o" / f"{SAMPLE.stem}.json").read_text())
    assert doc["intrinsics"] == {"fx": 910.0, "fy": 905.0, "cx": 270.0, "cy": 481.0}


def test_a_calibration_of_several_cameras_needs_one_named(tmp_path):
    calib = tmp_path / "calib.toml"
    calib.write_text('[cam_01]\nmatrix = [[1000.0, 0.0, 270.0], [0.0, 1000.0, 480.0], [0.0, 0.0, 1.0]]\n'
                     '[cam_02]\nmatrix = [[910.0, 0.0, 271.0], [0.0, 905.0, 481.0], [0.0, 0.0, 1.0]]\n')
    args = ["predict", str(SAMPLE), "--out", str(tmp_path / "o"), "--no-pictures", "--no-viewer", "--intrinsics"]
    res = CliRunner().invoke(main, [*args, str(calib)])
    assert res.exit_code != 0 and "holds 2 cameras (cam_01, cam_02)" in res.output, res.output
    assert not (tmp_path / "o" / f"{SAMPLE.stem}.json").exists()
    res = CliRunner().invoke(main, [*args, f"{calib}#cam_03"])
    assert res.exit_code != 0 and "no camera 'cam_03'" in res.output, res.output
    res = CliRunner().invoke(main, [*args, f"{calib}#cam_02"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "o" / f"{SAMPLE.stem}.json").read_text())
    assert doc["intrinsics"] == {"fx": 910.0, "fy": 905.0, "cx": 271.0, "cy": 481.0}
    # A calibration made for another image size (Pose2Sim writes it as `size`) is refused.
    calib.write_text('[cam_01]\nsize = [1088.0, 1920.0]\n'
                     'matrix = [[910.0, 0.0, 271.0], [0.0, 905.0, 481.0], [0.0, 0.0, 1.0]]\n')
    res = CliRunner().invoke(main, [*args[:3], str(tmp_path / "o2"), *args[4:], str(calib)])
    assert res.exit_code != 0 and "calibration is for 1088 x 1920 px images" in res.output, res.output
    assert "is 544 x 960" in res.output and not (tmp_path / "o2").exists()
    calib.write_text('[cam_01]\nsize = [544, 960]\n'
                     'matrix = [[910.0, 0.0, 271.0], [0.0, 905.0, 481.0], [0.0, 0.0, 1.0]]\n')
    assert CliRunner().invoke(main, [*args[:3], str(tmp_path / "o2"), *args[4:], str(calib)]).exit_code == 0


@pytest.mark.parametrize("args, message", [
    (["--smooth"], "needs a video"), (["--export", "fbx"], "unknown export format fbx"),
    (["--intrinsics", "900,900,272"], "four numbers"), (["--intrinsics", "0,900,272,480"], "must be positive"),
    # The sample is 544 x 960: 1e-9 px sees 180 degrees, 1e12 px 5e-8 degrees.
    (["--intrinsics", "1e-9,1e-9,272,480"], "180 degree field of view"),
    (["--intrinsics", "1e12,1e12,272,480"], "field of view"),
    (["--intrinsics", "TRANSPOSED"], "is transposed (MATLAB's convention"),
])
def test_bad_predict_options(tmp_path, args, message):
    if "TRANSPOSED" in args:  # a matrix file in MATLAB's layout: cx, cy in the bottom row
        calib = tmp_path / "k.json"
        calib.write_text(json.dumps({"matrix": [[900, 0, 0], [0, 900, 0], [272, 480, 1]]}))
        args = [str(calib) if a == "TRANSPOSED" else a for a in args]
    res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(tmp_path / "o"), *args])
    assert res.exit_code != 0 and message in res.output, res.output


def test_truncated_image_is_flagged_and_warned(tmp_path):
    data = SAMPLE.read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[:len(data) * 7 // 10])
    res = CliRunner().invoke(main, ["predict", str(cut), "--out", str(tmp_path / "o"), "--no-pictures",
                                    "--no-viewer"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "o" / "cut.json").read_text())
    assert doc["truncated"] is True and "ends before" in doc["warnings"][0]
    assert "warning: cut.jpg" in res.stderr


@pytest.mark.parametrize("error, caught", [("input", True), ("internal", False)])
def test_only_a_refused_input_is_a_persons_note_any_other_error_stops_the_run(error, caught):
    # A lifter that refuses the second person's keypoints (InputError, the caller's to fix) or
    # fails on them (a plain ValueError: a fault of the code): the first is that person's note,
    # the other two people lifted; the second stops the run, named as it was raised.
    from snappose3d.checks import InputError
    from snappose3d.inference.api import SnapPose3D
    from snappose3d.inference.detection.detect import Person
    from snappose3d.inference.predict import lift_people

    real = SnapPose3D.load()

    class Refusing:
        max_hidden_joints = real.max_hidden_joints

        def lift(self, k2d, **kwargs):
            if (k2d[:, 0, 0] == 200).any():
                raise (InputError if error == "input" else ValueError)(f"{error} fault at x = 200")
            return real.lift(k2d, **kwargs)

    def person(x):
        k = np.column_stack([x + np.arange(17) % 3 * 10.0, np.linspace(100, 400, 17)])  # joint 0 at (x, 100)
        return Person(k, np.ones(17), (x, 100.0, x + 20.0, 400.0))

    people = [person(100.0), person(200.0), person(300.0)]
    sampling = SnapPose3D.check_options(4, 2, 0, "median")
    if not caught:
        with pytest.raises(ValueError, match="internal fault at x = 200"):
            lift_people(Refusing(), people, (640, 480), sampling)
        return
    records = lift_people(Refusing(), people, (640, 480), sampling)
    assert [r["pose_3d"] is None for r in records] == [False, True, False]
    assert records[1]["note"] == "not lifted: input fault at x = 200"


def test_the_json_header_says_whether_the_test_flip_was_on():
    from snappose3d.inference.predict import options, options_header

    for flip in (True, False):
        header = options_header(options(test_flip=flip), "x.jpg", "image", {"model": "general", "input_norm": "crop"})
        assert header["test_flip"] is flip
    with pytest.raises(ValueError, match="test_flip"):
        options(test_flip=1)
