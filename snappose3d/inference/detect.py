"""2D people detectors: MediaPipe Pose for several people per image, or keypoints from a file.

A detector is called with one RGB frame (H, W, 3 uint8), its 0-based index and its name
and returns one :class:`Person` per person found, in the Human3.6M 17-joint order
(``skeleton.JOINT_NAMES``) with per-joint visibility scores in [0, 1].
"""
from __future__ import annotations

import contextlib
import ctypes
import json
import os
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from ..skeleton import LAYOUTS, convert, convert_scores

# MediaPipe's legacy Pose ships only its "full" landmark model (complexity 1) in the wheel;
# the lite (0) and heavy (2) ones are downloaded on first use, which fails offline.
MEDIAPIPE_COMPLEXITY = 1
# Segmentation masks are dilated by this many pixels before a found person is blanked out
# (filled with mid grey), so that a fringe of them left in the image is not found again.
MASK_DILATION_PX = 9
BLANK_GREY = 127
# The keypoint layout of a file that names none, by its number of keypoints.
DEFAULT_FILE_LAYOUTS = {17: "coco", 33: "mediapipe"}


@dataclass(frozen=True)
class Person:
    keypoints: np.ndarray  # (17, 2) px, H36M order; NaN where the source has no position
    scores: np.ndarray  # (17,) visibility in [0, 1]; derived joints take their sources' minimum
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 px around the keypoints scoring > 0


class Detector(Protocol):
    def __call__(self, image_rgb: np.ndarray, index: int, name: str) -> list[Person]: ...


def person_from(points: np.ndarray, scores: np.ndarray, layout: str,
                image_size: tuple[int, int] | None = None) -> Person | None:
    """A :class:`Person` from (K, 2) pixel points and (K,) scores in ``layout``; None when no
    joint scores above 0. A joint without a finite position scores 0, and so, with
    ``image_size`` (w, h), does a joint outside the image: its position can only be a guess."""
    k = convert(points, layout)
    s = np.nan_to_num(convert_scores(scores, layout), nan=0.0)
    s = np.where(np.isfinite(k).all(-1), s, 0.0)
    if image_size is not None:
        with np.errstate(invalid="ignore"):
            inside = (k[:, 0] >= 0) & (k[:, 0] < image_size[0]) & (k[:, 1] >= 0) & (k[:, 1] < image_size[1])
        s = np.where(inside, s, 0.0)
    placed = k[s > 0]  # a score of 0 means no position (COCO's "not labelled", outside the image)
    if len(placed) == 0:
        return None
    lo, hi = placed.min(0), placed.max(0)
    return Person(k, np.clip(s, 0.0, 1.0), (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))


class MediaPipeDetector:
    """MediaPipe Pose (BlazePose, full model), several people per image.

    MediaPipe's legacy Pose returns one person per call. To find the others, each person
    found is blanked out of the image with their (dilated) segmentation mask and the image
    is searched again, until no one is found or ``max_people`` are. Frames are independent
    (static image mode): no tracking, as the single-frame lifter intends. People who
    overlap a lot may be found as one.
    """

    def __init__(self, max_people: int = 4, min_confidence: float = 0.5):
        if max_people < 1:
            raise ValueError(f"max_people must be >= 1, got {max_people}")
        with _quiet(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # protobuf deprecation notices on import
            import mediapipe as mp

            self._pose = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=MEDIAPIPE_COMPLEXITY,
                                                enable_segmentation=True, min_detection_confidence=min_confidence)
            # The graph loads its models in its own threads; one call on a blank image waits
            # for that, so that their notices land here, silenced.
            self._pose.process(np.zeros((64, 64, 3), np.uint8))
        self.max_people = max_people

    def __call__(self, image_rgb: np.ndarray, index: int = 0, name: str = "") -> list[Person]:
        # TFLite prints notices on stderr (from its own threads) as it sets up each graph;
        # errors still raise.
        with _quiet(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return self._detect(image_rgb)

    def _detect(self, image_rgb: np.ndarray) -> list[Person]:
        import cv2

        img = np.ascontiguousarray(image_rgb)
        h, w = img.shape[:2]
        kernel = np.ones((2 * MASK_DILATION_PX + 1,) * 2, np.uint8)
        people: list[Person] = []
        for _ in range(self.max_people):
            res = self._pose.process(img)
            if res.pose_landmarks is None:
                break
            lm = np.array([[p.x * w, p.y * h, p.visibility] for p in res.pose_landmarks.landmark])
            person = person_from(lm[:, :2], lm[:, 2], "mediapipe", (w, h))
            if person is None or any(_same_person(person, q) for q in people):
                break  # the blanking did not remove them: stop rather than report them twice
            people.append(person)
            if res.segmentation_mask is not None:
                mask = cv2.dilate((res.segmentation_mask > 0.5).astype(np.uint8), kernel) > 0
            else:
                x0, y0, x1, y1 = (int(round(v)) for v in person.box)
                mask = np.zeros((h, w), bool)
                mask[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)] = True
            img = img.copy()  # never write into the caller's frame
            img[mask] = BLANK_GREY
        return sorted(people, key=lambda p: p.box[0])  # left to right, for a stable order

    def close(self) -> None:
        with _quiet():
            self._pose.close()

    def __enter__(self) -> "MediaPipeDetector":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence file descriptor 2 (MediaPipe's C++ logging bypasses Python) for a moment."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio may hold buffered notices: flush them into devnull
        os.dup2(saved, 2)
        os.close(devnull)
        os.close(saved)


def _same_person(a: Person, b: Person) -> bool:
    """Two detections of one person: their pelvises lie within a tenth of a's box height."""
    size = max(a.box[3] - a.box[1], 1.0)
    return bool(np.linalg.norm(a.keypoints[0] - b.keypoints[0]) < 0.1 * size)


class KeypointFile:
    """Keypoints a user brings instead of a detector.

    * COCO-style JSON: a dataset (``images`` with ``id`` and ``file_name``, ``annotations``
      with ``image_id`` and ``keypoints`` [x1, y1, v1, ...]) or a results list
      (``image_id``, ``keypoints``). With file names, annotations are matched to input
      frames by name (image file name, extension ignored); without, ``image_id`` is the
      0-based frame index. ``v`` is a score: COCO's 0 (not labelled) hides the joint, its
      1 and 2 (labelled) show it; results' scores below the threshold hide it.
    * npz: ``keypoints`` (F, P, K, 2 or 3) or (F, K, 2 or 3) px, the third value a score;
      optional ``scores`` (F, P, K), ``names`` (F,) to match frames by name, and
      ``layout``. People whose keypoints are all NaN are padding.

    ``layout`` (default: the file's, else ``DEFAULT_FILE_LAYOUTS``: ``coco`` for 17 joints
    and ``mediapipe`` for 33) names the keypoint order (``skeleton.LAYOUTS``). People are
    kept left to right, as the detector gives them.
    """

    def __init__(self, path: str | Path, layout: str | None = None):
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"keypoints file not found: {path}")
        self.by_name: dict[str, list[Person]] = {}
        self.by_index: dict[int, list[Person]] = {}
        if path.suffix.lower() == ".json":
            self._read_json(path, layout)
        elif path.suffix.lower() == ".npz":
            self._read_npz(path, layout)
        else:
            raise ValueError(f"{path}: keypoints must be a COCO-style .json or an .npz file")

    def __call__(self, image_rgb: np.ndarray | None, index: int, name: str) -> list[Person]:
        people = self.by_name.get(Path(name).stem, []) if self.by_name else self.by_index.get(index, [])
        return sorted(people, key=lambda p: p.box[0])

    @staticmethod
    def _layout(k: int, layout: str | None, path: Path) -> str:
        if layout is None:
            layout = DEFAULT_FILE_LAYOUTS.get(k)
        if layout not in LAYOUTS:
            raise ValueError(f"{path}: cannot tell the layout of {k} keypoints; pass one of {', '.join(LAYOUTS)}")
        if LAYOUTS[layout].num_joints != k:
            raise ValueError(f"{path}: layout {layout!r} has {LAYOUTS[layout].num_joints} joints, the file has {k}")
        return layout

    def _read_json(self, path: Path, layout: str | None) -> None:
        try:
            doc = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from exc
        anns = doc.get("annotations") if isinstance(doc, dict) else doc
        if not isinstance(anns, list):
            raise ValueError(f"{path}: expected a COCO dataset with 'annotations' or a list of results")
        try:
            names = {im["id"]: Path(im["file_name"]).stem for im in doc.get("images", [])} if isinstance(doc, dict) else {}
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{path}: every entry of 'images' needs 'id' and 'file_name' ({exc!r} missing)") from exc
        for n, ann in enumerate(anns):
            try:
                kp = np.asarray(ann["keypoints"], dtype=np.float64).reshape(-1, 3)
                image_id = ann["image_id"]
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"{path}: annotation {n} needs 'image_id' and 'keypoints' [x, y, v, ...] ({exc})") from exc
            lay = self._layout(len(kp), layout, path)
            person = person_from(kp[:, :2], np.where(kp[:, 2] >= 1, 1.0, kp[:, 2]), lay)
            if person is None:
                continue
            if names:
                if image_id not in names:
                    raise ValueError(f"{path}: annotation {n} refers to image_id {image_id}, which 'images' lacks")
                self.by_name.setdefault(names[image_id], []).append(person)
            else:
                self.by_index.setdefault(int(image_id), []).append(person)

    def _read_npz(self, path: Path, layout: str | None) -> None:
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            kp = np.asarray(data["keypoints"], dtype=np.float64)
        except (KeyError, ValueError, OSError) as exc:
            raise ValueError(f"{path}: needs an array 'keypoints' (F, [P,] K, 2 or 3) ({exc})") from exc
        if kp.ndim == 3:
            kp = kp[:, None]
        if kp.ndim != 4 or kp.shape[-1] not in (2, 3):
            raise ValueError(f"{path}: 'keypoints' must be (F, [P,] K, 2 or 3), got {data['keypoints'].shape}")
        if "scores" in data:
            scores = np.asarray(data["scores"], dtype=np.float64).reshape(kp.shape[:3])
        elif kp.shape[-1] == 3:
            scores = kp[..., 2]
        else:
            scores = np.ones(kp.shape[:3])
        lay = self._layout(kp.shape[2], layout or (str(data["layout"]) if "layout" in data else None), path)
        names = [Path(str(n)).stem for n in data["names"]] if "names" in data else None
        if names is not None and len(names) != len(kp):
            raise ValueError(f"{path}: 'names' has {len(names)} entries for {len(kp)} frames")
        for f in range(len(kp)):
            people = [p for p in (person_from(kp[f, i, :, :2], scores[f, i], lay) for i in range(kp.shape[1])) if p]
            if names is not None:
                self.by_name[names[f]] = people
            else:
                self.by_index[f] = people

    def close(self) -> None:
        pass
