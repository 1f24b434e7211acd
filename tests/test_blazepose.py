"""BlazePose run by LiteRT (``inference.detection.blazepose``) against MediaPipe's own legacy Pose on the same images."""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from snappose3d.inference.detection import blazepose
from snappose3d.inference.detection.blazepose import BlazePose, Roi

sys.path.insert(0, str(Path(__file__).parent))
from conftest import SHARED, need  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
# The man of SAMPLE, boxed by hand (x0, y0, x1, y1 px), as in test_predict.
MAN = (235, 200, 405, 665)
REAL_FRAMES = [SHARED / "h36m" / "real_frames", SHARED / "3dhp" / "real_frames"]
VIDEOS = SHARED.parent / "samples" / "pose2sim_multiperson" / "videos"
# Frames of the Pose2Sim videos where one detector pass finds both people (in most of the
# others it scores the smaller one below threshold, as MediaPipe's does).
TWO_PEOPLE_FRAMES = [("cam01.mp4", 50), ("cam02.mp4", 10), ("cam04.mp4", 0), ("cam04.mp4", 60)]
MAX_PX = 2.0  # landmarks that MediaPipe sees (visibility > VISIBLE) agree within this
VISIBLE = 0.5
MAX_VISIBILITY_DIFF = 0.05
# Loaded before legacy Pose is built, this module restores the heatmap kernel its graph asks
# for (see blazepose.HEATMAP_KERNEL); without it, legacy Pose runs the option's default.
REFINE_OPTIONS = "mediapipe.calculators.util.refine_landmarks_from_heatmap_calculator_pb2"
GRAPH_KERNEL = 7


def _rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def _video_frame(name: str, index: int) -> np.ndarray:
    path = need(VIDEOS / name, "Pose2Sim sample video")
    cap = cv2.VideoCapture(str(path))
    for _ in range(index + 1):  # read through rather than seek: seeking mp4 may land off the frame
        ok, frame = cap.read()
        assert ok, f"{path} has no frame {index}"
    cap.release()
    return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)


def _real_frames() -> list[Path]:
    return sorted(p for d in REAL_FRAMES if d.is_dir() for p in d.glob("*.jpg"))


@pytest.fixture(scope="module")
def model() -> BlazePose:
    return BlazePose(max_people=4, threads=2)


@pytest.fixture(scope="module")
def reference():
    """MediaPipe's legacy Pose, static images, full model, and the heatmap kernel it runs."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # protobuf deprecation notices
        try:
            import mediapipe as mp
        except ImportError as exc:
            pytest.skip(f"mediapipe is not importable ({exc}); it is the reference (pip install -e .[test])")
        kernel = GRAPH_KERNEL if REFINE_OPTIONS in sys.modules else blazepose.HEATMAP_KERNEL
        pose = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1)
    yield pose, kernel
    pose.close()


@pytest.fixture
def mediapipe(reference, monkeypatch):
    """A function: image -> MediaPipe's (33, 3) x px, y px, visibility, or None."""
    pose, kernel = reference
    monkeypatch.setattr(blazepose, "HEATMAP_KERNEL", kernel)

    def run(image: np.ndarray) -> np.ndarray | None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = pose.process(image)
        if res.pose_landmarks is None:
            return None
        h, w = image.shape[:2]
        return np.array([[p.x * w, p.y * h, p.visibility] for p in res.pose_landmarks.landmark])

    return run


def _match(model: BlazePose, image: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Our landmarks of MediaPipe's person (the detection that lands closest to theirs), its
    index among our detections and the number of detections."""
    people = model.detect(image)
    assert people, "MediaPipe found a person, the detector none"
    found = [model.landmarks(image, roi)[0] for roi, _ in people]
    errors = [np.median(np.linalg.norm(lm[:, :2] - ref[:, :2], axis=1)) for lm in found]
    best = int(np.argmin(errors))
    return found[best], best, len(people)


def _assert_agrees(ours: np.ndarray, ref: np.ndarray, label: str) -> None:
    seen = ref[:, 2] > VISIBLE
    err = np.linalg.norm(ours[:, :2] - ref[:, :2], axis=1)
    assert seen.any(), f"{label}: MediaPipe sees no landmark"
    assert err[seen].max() <= MAX_PX, f"{label}: landmarks {np.flatnonzero(seen & (err > MAX_PX))} off by {err.max():.2f} px"
    assert np.abs(ours[:, 3] - ref[:, 2]).max() <= MAX_VISIBILITY_DIFF, f"{label}: visibility differs"


def test_bundled_photo_matches_mediapipe(model, mediapipe):
    image = _rgb(SAMPLE)
    ref = mediapipe(image)
    assert ref is not None
    ours, index, _ = _match(model, image, ref)
    assert index == 0  # MediaPipe keeps the best detection: so does our list, first
    _assert_agrees(ours, ref, SAMPLE.name)


def test_blazepose_detector_misses_the_smaller_person_which_yolox_finds(model):
    # Why people are found by YOLOX: BlazePose's detector scores the woman far below its
    # threshold beside the man (0.06), while YOLOX's one pass finds both, and BlazePose then
    # aligns each of them in the region around their box.
    from snappose3d.inference.detection.yolox import PersonBoxes

    image = _rgb(SAMPLE)
    assert len(model(image)) == 1
    boxes = PersonBoxes()(image)
    assert len(boxes) == 2
    rois = [model.align(image, box) for box in boxes]
    assert all(roi is not None for roi in rois)
    for box, roi in zip(boxes, rois):  # each alignment is centred on its own person's hips
        assert box[0] <= roi.centre[0] <= box[2] and box[1] <= roi.centre[1] <= box[3]


def test_a_box_over_two_people_aligns_on_both(model):
    # A box around both people of the photo holds both detections, the more prominent man's
    # first: align takes him, alignments gives the woman next.
    from snappose3d.inference.detection.yolox import PersonBoxes

    image = _rgb(SAMPLE)
    man, woman = sorted(PersonBoxes()(image), key=lambda b: -(b[3] - b[1]))  # the man is the taller
    both = np.concatenate([np.minimum(man[:2], woman[:2]), np.maximum(man[2:4], woman[2:4])])
    rois = model.alignments(image, both)
    assert len(rois) == 2 and model.align(image, both) == rois[0]
    for roi, (x0, y0, x1, y1, _) in zip(rois, (man, woman)):
        assert x0 <= roi.centre[0] <= x1 and y0 <= roi.centre[1] <= y1


@pytest.mark.parametrize("name, index", TWO_PEOPLE_FRAMES)
def test_video_frames_two_people_in_one_pass(model, mediapipe, name, index):
    image = _video_frame(name, index)
    ref = mediapipe(image)
    assert ref is not None
    ours, _, count = _match(model, image, ref)
    assert count == 2 and len(model(image)) == 2
    _assert_agrees(ours, ref, f"{name} frame {index}")


def test_real_frames_match_mediapipe(model, mediapipe):
    for folder in REAL_FRAMES:
        need(folder, "real frames")
    frames = _real_frames()
    for path in frames:
        image = _rgb(path)
        ref = mediapipe(image)
        if ref is None:  # MediaPipe's best detection failed the pose flag: ours must too
            people = model.detect(image)
            assert not people or model.landmarks(image, people[0][0])[1] <= model.min_confidence, path.name
            continue
        ours, index, _ = _match(model, image, ref)
        assert index == 0, path.name
        _assert_agrees(ours, ref, path.name)


def test_finds_the_man_of_the_bundled_photo(model):
    # Without MediaPipe: the man, upright, his landmarks in the box drawn around him.
    image = _rgb(SAMPLE)
    ((roi, score),) = model.detect(image)
    x0, y0, x1, y1 = MAN
    assert score > 0.9 and x0 < roi.centre[0] < x1 and y0 < roi.centre[1] < y1 and abs(roi.rotation) < 0.3
    lm, flag = model.landmarks(image, roi)
    assert lm.shape == (33, 5) and flag > 0.9
    seen = lm[lm[:, 3] > VISIBLE]
    assert len(seen) > 20
    assert (seen[:, 0] > x0 - 10).all() and (seen[:, 0] < x1 + 10).all()
    assert (seen[:, 1] > y0 - 10).all() and (seen[:, 1] < y1 + 10).all()
    ((points, same_roi),) = model(image)
    assert points.shape == (33, 3) and same_roi == roi and np.allclose(points, lm[:, [0, 1, 3]])


def test_caller_image_is_left_unchanged(model):
    image = _rgb(SAMPLE)[::2, ::2]  # a strided view, not contiguous
    before = image.copy()
    image.flags.writeable = False  # any write would raise
    model(image)
    model.landmarks(image, Roi((100.0, 200.0), 150.0, 0.5))
    assert np.array_equal(image, before)


def test_bad_input_raises(model):
    gray = np.zeros((960, 544), np.uint8)
    with pytest.raises(ValueError, match=r"\(960, 544\)"):
        model.detect(gray)
    with pytest.raises(ValueError, match=r"\(8, 8, 4\)"):
        model(np.zeros((8, 8, 4), np.uint8))
    with pytest.raises(ValueError, match="float32"):
        model.landmarks(np.zeros((8, 8, 3), np.float32), Roi((4.0, 4.0), 8.0, 0.0))
    with pytest.raises(ValueError, match="size"):
        model.landmarks(np.zeros((8, 8, 3), np.uint8), Roi((4.0, 4.0), 0.0, 0.0))
    with pytest.raises(ValueError, match="max_people"):
        BlazePose(max_people=0)


def test_heatmap_refinement_by_hand():
    from snappose3d.inference.detection.blazepose import _refine

    heatmap = np.full((64, 64, 3), -20.0, np.float32)  # sigmoid ~ 0 everywhere
    heatmap[9:12, 19:22, 0] = 20.0  # a confident 3 x 3 block centred on row 10, col 20
    heatmap[0:2, 0:2, 1] = 20.0  # a block in the corner: the kernel is cut at the edge
    heatmap[30, 30, 2] = 0.0  # one cell of confidence sigmoid(0) = 0.5, the threshold
    xy = np.array([[20.6 / 64, 9.2 / 64], [1.0 / 64, 1.0 / 64], [31.5 / 64, 30.2 / 64]])
    out = _refine(xy, heatmap)
    # The symmetric block's weighted mean is its centre cell; the corner block's is its own
    # centre (0.5, 0.5) in cells; the third peak (confidence 0.5 at cell 30, 30, the rest ~0)
    # pulls its landmark onto that cell.
    np.testing.assert_allclose(out[0], [20 / 64, 10 / 64], atol=1e-6)
    np.testing.assert_allclose(out[1], [0.5 / 64, 0.5 / 64], atol=1e-6)
    np.testing.assert_allclose(out[2], [30 / 64, 30 / 64], atol=1e-6)
    weak = heatmap.copy()
    weak[30, 30, 2] = -0.1  # below 0.5 confidence: the landmark stays where the model put it
    assert np.array_equal(_refine(xy, weak)[2], xy[2])
