"""MediaPipe's own Pose (the ``mediapipe`` package, from the test extra): the reference that
:mod:`.blazepose` is tested against, and the MediaPipe baselines of the evaluation scripts.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .detect import quiet_stderr

# Legacy Pose ships only its "full" landmark model (complexity 1) in the wheel; the lite (0)
# and heavy (2) ones are downloaded on first use, which fails offline.
MEDIAPIPE_COMPLEXITY = 1
# Segmentation masks are dilated by this many pixels before a found person is blanked out
# (filled with mid grey), so that a fringe of them left in the image is not found again.
MASK_DILATION_PX = 9
BLANK_GREY = 127
# A person found again (blanking failed) has their hips within this fraction of their height.
SAME_HIPS = 0.1


@dataclass(frozen=True)
class Landmarks:
    """One person as MediaPipe Pose gives them."""

    image: np.ndarray  # (33, 2) px
    visibility: np.ndarray  # (33,) in [0, 1]
    world: np.ndarray  # (33, 3) m, MediaPipe's hip-centred frame (pose_world_landmarks)


class MediaPipeLandmarks:
    """MediaPipe's legacy Pose (full model, static images), several people per image.

    Legacy Pose finds one person per call: each person found is blanked out with their
    dilated segmentation mask and the image is searched again (one pass per person, plus
    one). It keeps the 33 raw landmarks, their visibility and the world landmarks.
    """

    def __init__(self, max_people: int = 4, min_confidence: float = 0.5):
        with quiet_stderr(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import mediapipe as mp

            self._pose = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=MEDIAPIPE_COMPLEXITY,
                                                enable_segmentation=True, min_detection_confidence=min_confidence)
            self._pose.process(np.zeros((64, 64, 3), np.uint8))
        self.max_people = max_people

    def __call__(self, image_rgb: np.ndarray) -> list[Landmarks]:
        import cv2

        img = np.ascontiguousarray(image_rgb)
        h, w = img.shape[:2]
        kernel = np.ones((2 * MASK_DILATION_PX + 1,) * 2, np.uint8)
        people: list[Landmarks] = []
        with quiet_stderr(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(self.max_people):
                res = self._pose.process(img)
                if res.pose_landmarks is None:
                    break
                lm = np.array([[p.x * w, p.y * h, p.visibility] for p in res.pose_landmarks.landmark])
                wl = np.array([[p.x, p.y, p.z] for p in res.pose_world_landmarks.landmark])
                person = Landmarks(lm[:, :2], lm[:, 2], wl)
                # Blanking failed to remove them (same hips found again): stop.
                size = max(np.ptp(lm[:, 1]), 1.0)
                if any(np.linalg.norm(person.image[23:25].mean(0) - q.image[23:25].mean(0)) < SAME_HIPS * size
                       for q in people):
                    break
                people.append(person)
                if res.segmentation_mask is None:
                    break
                mask = cv2.dilate((res.segmentation_mask > 0.5).astype(np.uint8), kernel) > 0
                img = img.copy()
                img[mask] = BLANK_GREY
        return people

    def close(self) -> None:
        with quiet_stderr():
            self._pose.close()
