"""BlazePose (MediaPipe Pose: pose detector + full landmark model) run directly with LiteRT.

The detector aligns a person (a rotated square around them, from their hip centre and a
scale point), then the landmark model gives their 33 landmarks. Each step reproduces MediaPipe's legacy static-image pipeline
(``mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1)``, the graphs
``pose_detection_cpu``, ``pose_detection_to_roi`` and ``pose_landmark_by_roi_cpu`` of
mediapipe 0.10.14) with its own constants, so that for the same person the landmarks agree
with MediaPipe's (within 0.1 px on the test images). Two details needed more than the
graphs' text: see ``HEATMAP_KERNEL`` and ``_crop``. MediaPipe keeps only the best detection;
here all are kept (up to ``max_people``), and :meth:`BlazePose.align` searches a region
around a person that another detector (:mod:`.yolox`) found, since this detector misses
people beside a more prominent one.
The models are MediaPipe's own (``snappose3d/weights/blazepose``, Apache 2.0; see its README).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ...checks import InputError

WEIGHTS_DIR = Path(__file__).resolve().parents[2] / "weights" / "blazepose"
DETECTOR_MODEL = WEIGHTS_DIR / "pose_detection.tflite"
LANDMARK_MODEL = WEIGHTS_DIR / "pose_landmark_full.tflite"

# Detector (pose_detection_cpu): the whole image letterboxed to a square, black borders.
DETECTOR_SIZE = 224
DETECTOR_RANGE = (-1.0, 1.0)
# SSD anchors: one grid per stride; layers sharing a stride share a grid, each layer adding
# two anchors per cell (aspect ratio 1 and the interpolated scale). With fixed anchor size
# only the centres matter.
ANCHOR_STRIDES = (8, 16, 32, 32, 32)
ANCHORS_PER_LAYER = 2
ANCHOR_OFFSET = 0.5
DETECTOR_KEYPOINTS = 4  # hip centre, full-body scale point, shoulder centre, upper-body scale point
SCORE_CLIP = 100.0  # logits are clipped to +-this before the sigmoid
NMS_MIN_IOU = 0.3  # weighted NMS merges boxes overlapping the best one by more than this
# ROI (pose_detection_to_roi): centred on the hip centre, turned so the hip -> scale point
# vector points up, its side twice that vector's length, enlarged by ROI_SCALE.
HIP_CENTRE, BODY_SCALE_POINT, SHOULDER_CENTRE = 0, 1, 2
ROI_TARGET_ANGLE = np.pi / 2
ROI_SCALE = 1.25
# Landmark model (pose_landmark_by_roi_cpu): the ROI cropped to a square, edges replicated.
LANDMARK_SIZE = 256
LANDMARK_RANGE = (0.0, 1.0)
NUM_LANDMARKS = 39  # 33 body landmarks, then 6 auxiliary ones (ROI points for tracking)
NUM_BODY_LANDMARKS = 33
LANDMARK_VALUES = 5  # x, y, z, visibility logit, presence logit
# The graph asks for a kernel of 7, but the legacy Python solution runs 9, the option's
# default: its graph passes through Python protobuf, which drops options whose extension
# module (refine_landmarks_from_heatmap_calculator_pb2) mediapipe never imports.
HEATMAP_KERNEL = 9
HEATMAP_MIN_CONFIDENCE = 0.5  # the heatmap moves a landmark only where it peaks at least this
SUBPIXEL = 32  # MediaPipe's OpenCV warps sample at 1/32 px (INTER_TAB_SIZE)
# align(): the detector searches a square this many times a person box's longer side, so
# that the whole person and some surroundings are in view, as in a full frame.
REGION_MARGIN = 1.5


@dataclass(frozen=True)
class Roi:
    """A square region of the image, turned so that the person stands upright in it.

    A point (u, v) of the crop, relative to its centre, lies at ``centre + R(rotation) (u, v)``
    in the image, ``R`` the rotation matrix in image coordinates (y down, so a positive angle
    turns clockwise on screen).
    """

    centre: tuple[float, float]  # x, y px
    size: float  # side px
    rotation: float  # rad


class BlazePose:
    """MediaPipe's BlazePose (full model): :meth:`detect` the people of an image (or of a
    region of it, :meth:`align`), then the :meth:`landmarks` of each.

    The detector was trained to find the most prominent person: with a large person in
    view it often scores a smaller one below threshold (the woman of the bundled Pose2Sim
    photo scores 0.06 beside the man, 0.97 alone), so one pass over a whole image finds
    everybody only when people are of similar size; ``detect.BlazePoseDetector`` finds
    people with YOLOX and uses this detector only to align each of them.

    ``min_confidence`` is both MediaPipe thresholds: a detection's minimum score and the
    landmark model's pose flag a person needs (``min_detection_confidence`` and
    ``min_tracking_confidence``, both 0.5 by default there). ``threads`` = 0 uses every
    core. Not thread-safe: the interpreters hold their tensors.
    """

    def __init__(self, max_people: int = 4, min_confidence: float = 0.5, threads: int = 0):
        from ai_edge_litert.interpreter import Interpreter

        if max_people < 1:
            raise InputError(f"max_people must be >= 1, got {max_people}")
        self.max_people = max_people
        self.min_confidence = min_confidence
        for model in (DETECTOR_MODEL, LANDMARK_MODEL):
            if not model.is_file():
                raise FileNotFoundError(f"a BlazePose model is missing: {model} (reinstall snappose3d)")
        threads = threads or os.cpu_count() or 1  # LiteRT's own default is one thread
        self._detector = Interpreter(model_path=str(DETECTOR_MODEL), num_threads=threads)
        self._landmarker = Interpreter(model_path=str(LANDMARK_MODEL), num_threads=threads)
        for it in (self._detector, self._landmarker):
            it.allocate_tensors()
        self._anchors = _anchor_centres()
        # Outputs by name: Identity boxes, Identity_1 scores; Identity landmarks, Identity_1 pose
        # flag, Identity_3 heatmap (Identity_2 segmentation and Identity_4 world landmarks unused).
        self._det_out = _outputs(self._detector)
        self._lm_out = _outputs(self._landmarker)

    def detect(self, image_rgb: np.ndarray, region: Roi | None = None) -> list[tuple[Roi, float]]:
        """Every person the detector finds (at most ``max_people``), best score first: the
        ROI the landmark model needs, and the detection score. ``region``: search this
        square of the image only (default: the whole image, as MediaPipe)."""
        return [(roi, score) for roi, score, _ in self.detections(image_rgb, region)]

    def detections(self, image_rgb: np.ndarray, region: Roi | None) -> list[tuple[Roi, float, np.ndarray]]:
        """:meth:`detect`, each with its (4, 2) keypoints px (DETECTOR_KEYPOINTS' order)."""
        image = _checked(image_rgb)
        h, w = image.shape[:2]
        # Letterboxing is a crop of the square around the whole image, black outside it;
        # projecting back through that square removes the letterbox as MediaPipe does.
        frame = region if region is not None else Roi((w / 2, h / 2), float(max(w, h)), 0.0)
        raw = self._run(self._detector, _crop(image, frame, DETECTOR_SIZE, DETECTOR_RANGE, cv2.BORDER_CONSTANT))
        boxes = raw[self._det_out["Identity"]][0].astype(np.float64)
        logits = raw[self._det_out["Identity_1"]][0, :, 0].astype(np.float64)
        if len(boxes) != len(self._anchors):
            raise RuntimeError(f"{DETECTOR_MODEL.name}: {len(boxes)} boxes for {len(self._anchors)} anchors")
        scores = sigmoid(np.clip(logits, -SCORE_CLIP, SCORE_CLIP))
        # Offsets in detector pixels from each anchor's centre (x, y first: "reverse order").
        centre = boxes[:, :2] / DETECTOR_SIZE + self._anchors
        half = boxes[:, 2:4] / DETECTOR_SIZE / 2
        rects = np.concatenate([centre - half, centre + half], axis=1)  # x0, y0, x1, y1
        kps = boxes[:, 4:4 + 2 * DETECTOR_KEYPOINTS].reshape(-1, DETECTOR_KEYPOINTS, 2) / DETECTOR_SIZE
        kps += self._anchors[:, None]
        keep = (scores >= self.min_confidence) & (half >= 0).all(1)  # NaN or negative sizes dropped
        people = []
        for _, points, score in _weighted_nms(rects[keep], kps[keep], scores[keep])[:self.max_people]:
            px = _project(points, frame)
            people.append((_roi_from(px[HIP_CENTRE], px[BODY_SCALE_POINT]), score, px))
        return people

    def landmarks(self, image_rgb: np.ndarray, roi: Roi) -> tuple[np.ndarray, float]:
        """(33, 5) landmarks of the person in ``roi``: x px, y px, z (px, the scale of x; depth
        from the hips, smaller is nearer), visibility, presence; and the pose flag score."""
        out, flag, _ = self.landmarks_and_roi(image_rgb, roi)
        return out, flag

    def landmarks_and_roi(self, image_rgb: np.ndarray, roi: Roi) -> tuple[np.ndarray, float, Roi]:
        """:meth:`landmarks` and the ROI of the same person in the next video frame, from the
        two auxiliary landmarks (hip centre, scale point) as MediaPipe's video mode tracks."""
        image = _checked(image_rgb)
        if not roi.size > 0:
            raise ValueError(f"roi size must be > 0, got {roi.size}")
        raw = self._run(self._landmarker, _crop(image, roi, LANDMARK_SIZE, LANDMARK_RANGE, cv2.BORDER_REPLICATE))
        lm = raw[self._lm_out["Identity"]].reshape(NUM_LANDMARKS, LANDMARK_VALUES).astype(np.float64)
        flag = float(raw[self._lm_out["Identity_1"]].ravel()[0])
        xy = _refine(lm[:, :2] / LANDMARK_SIZE, raw[self._lm_out["Identity_3"]][0])
        out = np.empty((NUM_BODY_LANDMARKS, LANDMARK_VALUES))
        out[:, :2] = _project(xy[:NUM_BODY_LANDMARKS], roi)
        out[:, 2] = lm[:NUM_BODY_LANDMARKS, 2] / LANDMARK_SIZE * roi.size
        out[:, 3:] = sigmoid(lm[:NUM_BODY_LANDMARKS, 3:])
        hip, scale = _project(xy[[NUM_BODY_LANDMARKS + HIP_CENTRE, NUM_BODY_LANDMARKS + BODY_SCALE_POINT]], roi)
        return out, flag, _roi_from(hip, scale)

    def align(self, image_rgb: np.ndarray, box: np.ndarray) -> Roi | None:
        """The landmark ROI of the person in ``box`` (x0, y0, x1, y1 px, from another person
        detector): the best detection in the square of side REGION_MARGIN x the box's longer
        side around it whose shoulder centre lies in the box; None if there is none.
        :meth:`alignments` gives all of them, best first.

        The shoulders, not the hips: for a person cut by the image's edge the detector puts
        the hip centre where it would be, outside the image and the box, and the ROI then
        holds the whole body as the landmark model expects; a square on the box alone would
        squeeze the body into the part in view (hips on the chest, legs invented below)."""
        return next(iter(self.alignments(image_rgb, box)), None)

    def alignments(self, image_rgb: np.ndarray, box: np.ndarray) -> list[Roi]:
        """:meth:`align`'s candidates: the ROI of every detection of the region whose shoulder
        centre lies in ``box``, best first (a box over two people holds both)."""
        x0, y0, x1, y1 = (float(v) for v in box[:4])
        region = Roi(((x0 + x1) / 2, (y0 + y1) / 2), REGION_MARGIN * max(x1 - x0, y1 - y0, 1.0), 0.0)
        rois = []
        for roi, _, points in self.detections(image_rgb, region):
            x, y = points[SHOULDER_CENTRE]
            if x0 <= x <= x1 and y0 <= y <= y1:
                rois.append(roi)
        return rois

    def __call__(self, image_rgb: np.ndarray) -> list[tuple[np.ndarray, Roi]]:
        """Every person whose pose flag passes ``min_confidence``: ((33, 3) x px, y px,
        visibility; their ROI), best detection first."""
        people = []
        for roi, _ in self.detect(image_rgb):
            lm, flag = self.landmarks(image_rgb, roi)
            if flag > self.min_confidence:  # MediaPipe's ThresholdingCalculator: strictly above
                people.append((lm[:, [0, 1, 3]], roi))
        return people

    @staticmethod
    def _run(interpreter, tensor: np.ndarray) -> dict[int, np.ndarray]:
        interpreter.set_tensor(interpreter.get_input_details()[0]["index"], tensor)
        interpreter.invoke()
        return {d["index"]: interpreter.get_tensor(d["index"]) for d in interpreter.get_output_details()}


def _outputs(interpreter) -> dict[str, int]:
    return {d["name"]: d["index"] for d in interpreter.get_output_details()}


def _checked(image_rgb: np.ndarray) -> np.ndarray:
    if (not isinstance(image_rgb, np.ndarray) or image_rgb.ndim != 3 or image_rgb.shape[2] != 3
            or image_rgb.dtype != np.uint8 or min(image_rgb.shape[:2]) < 1):
        shape, dtype = getattr(image_rgb, "shape", None), getattr(image_rgb, "dtype", type(image_rgb).__name__)
        raise InputError(f"image_rgb must be an (H, W, 3) uint8 RGB array, got shape {shape} and dtype {dtype}")
    return np.ascontiguousarray(image_rgb)  # OpenCV needs contiguous rows; a view is never written


def _anchor_centres() -> np.ndarray:
    """(N, 2) x, y anchor centres in [0, 1], in the model's order (SsdAnchorsCalculator)."""
    centres = []
    strides = list(ANCHOR_STRIDES)
    while strides:
        stride, layers = strides[0], strides.count(strides[0])
        del strides[:layers]
        cells = int(np.ceil(DETECTOR_SIZE / stride))
        grid = (np.arange(cells) + ANCHOR_OFFSET) / cells
        y, x = np.meshgrid(grid, grid, indexing="ij")
        xy = np.stack([x.ravel(), y.ravel()], axis=1)
        centres.append(np.repeat(xy, layers * ANCHORS_PER_LAYER, axis=0))
    return np.concatenate(centres)


def _weighted_nms(rects: np.ndarray, kps: np.ndarray, scores: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """MediaPipe's weighted NMS, all clusters: each best remaining box takes the score-weighted
    mean of the boxes and keypoints overlapping it by IoU > NMS_MIN_IOU (itself included), and
    keeps its own score. Returns (rect, keypoints, score), best first."""
    order = np.argsort(-scores, kind="stable")
    area = np.prod(rects[:, 2:] - rects[:, :2], axis=1)
    out = []
    while len(order):
        best = order[0]
        lo = np.maximum(rects[order, :2], rects[best, :2])
        hi = np.minimum(rects[order, 2:], rects[best, 2:])
        inter = np.prod(np.clip(hi - lo, 0, None), axis=1)
        union = area[order] + area[best] - inter
        iou = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
        merged = order[iou > NMS_MIN_IOU]
        if len(merged) == 0:  # a degenerate best box overlaps nothing, not even itself: stop
            break
        w = scores[merged]
        out.append((w @ rects[merged] / w.sum(), np.tensordot(w, kps[merged], 1) / w.sum(), float(scores[best])))
        order = order[iou <= NMS_MIN_IOU]
    return out


def _crop(image: np.ndarray, roi: Roi, size: int, value_range: tuple[float, float], border: int) -> np.ndarray:
    """The ROI as a (1, size, size, 3) float32 tensor, as ImageToTensorCalculator makes it.

    MediaPipe maps the ROI's corners onto the tensor's with ``cv::warpPerspective`` of its
    bundled OpenCV, which snaps each source position to 1/32 px (``INTER_TAB_SIZE``) before
    its fixed-point bilinear. Newer OpenCV (5.1 here) warps at the exact positions: a few
    grey levels apart at edges, enough to move landmarks by up to 7 px. So the snapped
    positions are computed here and sampled through ``cv2.remap``'s fixed-point maps, the
    bilinear MediaPipe's warp runs.
    """
    corners = cv2.boxPoints((roi.centre, (roi.size, roi.size), np.degrees(roi.rotation)))
    # boxPoints gives bottom-left, top-left, top-right, bottom-right of the upright crop.
    target = np.float32([[0, size], [0, 0], [size, 0], [size, size]])
    back = np.linalg.inv(cv2.getPerspectiveTransform(corners, target))  # tensor px -> image px
    u, v = np.arange(size)[None, :], np.arange(size)[:, None]
    x, y, w = (row[0] * u + row[1] * v + row[2] for row in back)
    limit = np.iinfo(np.int16).max * SUBPIXEL
    x, y = (np.clip(np.rint(c * (SUBPIXEL / w)), -limit, limit).astype(np.int32) for c in (x, y))
    cells = np.stack([x // SUBPIXEL, y // SUBPIXEL], axis=-1).astype(np.int16)
    fractions = (y % SUBPIXEL * SUBPIXEL + x % SUBPIXEL).astype(np.uint16)
    crop = cv2.remap(image, cells, fractions, cv2.INTER_LINEAR, borderMode=border, borderValue=0)
    lo, hi = value_range
    return (crop.astype(np.float32) * np.float32((hi - lo) / 255) + np.float32(lo))[None]


def _project(xy: np.ndarray, roi: Roi) -> np.ndarray:
    """(N, 2) points in [0, 1] of the ROI's crop -> image pixels (LandmarkProjectionCalculator)."""
    c, s = np.cos(roi.rotation), np.sin(roi.rotation)
    u = (np.asarray(xy) - 0.5) * roi.size
    return np.stack([c * u[:, 0] - s * u[:, 1], s * u[:, 0] + c * u[:, 1]], axis=1) + roi.centre


def _refine(xy: np.ndarray, heatmap: np.ndarray) -> np.ndarray:
    """RefineLandmarksFromHeatmapCalculator: where the heatmap is confident near a landmark,
    its position becomes the sigmoid-weighted mean cell of a kernel around it.

    As MediaPipe: the kernel is cut at the heatmap's edges, the cell index is truncated, the
    mean is of cell indices (top-left corners, not centres) over the heatmap size. All
    landmarks at once: a cell outside the heatmap weighs nothing."""
    rows, cols = heatmap.shape[:2]
    half = (HEATMAP_KERNEL - 1) // 2
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(xy).all(1)
        col = np.where(ok, xy[:, 0] * cols, -1.0).astype(int)  # C++ float -> int truncates towards zero
        row = np.where(ok, xy[:, 1] * rows, -1.0).astype(int)
    ok &= (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
    offsets = np.arange(-half, half + 1)
    r = row[:, None, None] + offsets[None, :, None]  # (N, k, 1)
    c = col[:, None, None] + offsets[None, None, :]  # (N, 1, k)
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    logits = heatmap[r.clip(0, rows - 1), c.clip(0, cols - 1), np.arange(len(xy))[:, None, None]]
    conf = np.where(inside, sigmoid(logits.astype(np.float64)), 0.0)  # (N, k, k)
    total = conf.sum((1, 2))
    refine = ok & (conf.max((1, 2)) >= HEATMAP_MIN_CONFIDENCE) & (total > 0)
    out = xy.copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_col = (conf * c).sum((1, 2)) / total / cols
        mean_row = (conf * r).sum((1, 2)) / total / rows
    out[refine] = np.stack([mean_col, mean_row], axis=1)[refine]
    return out


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1 + np.tanh(0.5 * x))  # = 1 / (1 + exp(-x)), without overflow warnings


def _roi_from(hip: np.ndarray, scale: np.ndarray) -> Roi:
    """The landmark ROI from a hip centre and a scale point (px): AlignmentPointsRects then
    RectTransformation (pose_detection_to_roi, pose_landmarks_to_roi)."""
    up = scale - hip
    rotation = _normalize_angle(ROI_TARGET_ANGLE - np.arctan2(-up[1], up[0]))
    return Roi((float(hip[0]), float(hip[1])), 2 * float(np.hypot(*up)) * ROI_SCALE, rotation)


def _normalize_angle(angle: float) -> float:
    """Into [-pi, pi), as MediaPipe's NormalizeRadians."""
    return float(angle - 2 * np.pi * np.floor((angle + np.pi) / (2 * np.pi)))
