"""People boxes from YOLOX-Nano (COCO person class), every person of an image in one pass,
run by ONNX Runtime. The model and its licence: ``snappose3d/weights/yolox``.

BlazePose's own detector was trained to find the most prominent person: beside a larger
person it scores a smaller one far below threshold (the woman of the bundled Pose2Sim photo
scores 0.06 beside the man, 0.97 alone), so it cannot find several people in one pass.
YOLOX, a general object detector, finds them all; BlazePose then aligns each person.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

MODEL = Path(__file__).resolve().parents[2] / "weights" / "yolox" / "yolox_nano.onnx"
INPUT_SIZE = 416  # the frame's pass, the size the network was exported at
PAD_GREY = 114  # YOLOX's letterbox fill
STRIDES = (8, 16, 32)
PERSON = 0  # COCO class index
MIN_SCORE = 0.3  # objectness x person probability (YOLOX's demo threshold): a new person
LOW_SCORE = 0.1  # in a video, a box this confident may continue a person already found there
NMS_IOU = 0.45
# Tiles: at one pass over a 1080p frame a person 150 px tall is 30 px in the 416 px input,
# too small for the nano model; squares of TILE_SIDE px (overlapping by TILE_OVERLAP of
# their side), each run at TILE_INPUT_SIZE, bring them to 150 px. Frames no larger than
# TILE_SIDE x TILE_MIN_RATIO get none; on larger frames a tile is at least a TILE_FRACTION of
# the longer side, so that a photo of 8000 px takes 12 tiles, not 200. A tile run at 640 px
# rather than shrunk to 416 boxes 90.7 % of the labelled set's people instead of 84.9 %
# (docs/results.md, the 2D front end), at about twice the tiles' time.
TILE_SIDE = 640
TILE_INPUT_SIZE = 640
# A tile's box is kept only from this score (the frame's from MIN_SCORE, or LOW_SCORE to go on
# following someone in a video): at 640 px the tiles box more people and
# more things that are no one (on the labelled set, of the boxes the 416 px tiles lacked, 134
# on someone and 65 on no one at 0.3; 118 and 34 at 0.4).
TILE_MIN_SCORE = 0.4
TILE_OVERLAP = 0.25
TILE_MIN_RATIO = 1.25
TILE_FRACTION = 1 / 3
EDGE_FRACTION = 0.01  # a box this close to a tile's edge (of its side) touches it
TILE_PERSON_MAX = 0.5  # a tile keeps the people at most this fraction of its height tall


class PersonBoxes:
    """``boxes = PersonBoxes()(image_rgb)``: (P, 5) x0, y0, x1, y1 px and score, best first;
    ``tiled(image_rgb)`` adds the boxes found in tiles of the frame."""

    def __init__(self, threads: int = 0, min_score: float = MIN_SCORE):
        from ..onnx import cpu_session

        if not MODEL.is_file():
            raise FileNotFoundError(f"the person detector's model is missing: {MODEL} (reinstall snappose3d)")
        self.session = cpu_session(MODEL, threads)
        self.min_score = min_score
        self._cells = {size: _cells(size) for size in (INPUT_SIZE, TILE_INPUT_SIZE)}

    def __call__(self, image_rgb: np.ndarray, size: int = INPUT_SIZE) -> np.ndarray:
        """The boxes of ``image_rgb`` letterboxed into a ``size`` px square (INPUT_SIZE or
        TILE_INPUT_SIZE)."""
        h, w = image_rgb.shape[:2]
        scale = min(size / h, size / w)
        canvas = np.full((size, size, 3), PAD_GREY, np.uint8)
        small = cv2.resize(image_rgb, (max(1, int(w * scale)), max(1, int(h * scale))), interpolation=cv2.INTER_LINEAR)
        canvas[:small.shape[0], :small.shape[1]] = small[..., ::-1]  # YOLOX was trained on BGR
        out = self.session.run(None, {"images": canvas.transpose(2, 0, 1)[None].astype(np.float32)})[0][0]
        grid, stride = self._cells[size]
        score = out[:, 4] * out[:, 5 + PERSON]
        keep = score >= self.min_score
        centre = (out[keep, :2] + grid[keep]) * stride[keep]
        half = np.exp(out[keep, 2:4]) * stride[keep] / 2
        boxes = np.concatenate([centre - half, centre + half], axis=1) / scale
        return self._nms(np.concatenate([boxes, score[keep, None]], axis=1))

    def tiled(self, image_rgb: np.ndarray) -> np.ndarray:
        """:meth:`__call__` over the whole frame and over each of its tiles (:func:`tiles`),
        merged: a person cut by a tile's edge is whole in the frame's pass or a neighbour's."""
        h, w = image_rgb.shape[:2]
        found = [self(image_rgb)]
        for x0, y0, x1, y1 in tiles(w, h):
            b = self(image_rgb[y0:y1, x0:x1], TILE_INPUT_SIZE) + np.array([x0, y0, x0, y0, 0.0])
            # Tiles are for the people too small for the frame's pass: a larger box, or one at
            # a tile's inner edge, is a part of someone the frame's pass or a neighbour holds whole.
            edge = max(EDGE_FRACTION * (x1 - x0), 1.0)
            cut = (((b[:, 0] <= x0 + edge) & (x0 > 0)) | ((b[:, 1] <= y0 + edge) & (y0 > 0))
                   | ((b[:, 2] >= x1 - edge) & (x1 < w)) | ((b[:, 3] >= y1 - edge) & (y1 < h)))
            large = (b[:, 3] - b[:, 1]) > TILE_PERSON_MAX * (y1 - y0)
            found.append(b[~cut & ~large & (b[:, 4] >= TILE_MIN_SCORE)])
        return self._nms(np.concatenate(found))

    def _nms(self, boxes: np.ndarray) -> np.ndarray:
        """(N, 5) boxes and scores -> those NMS keeps, best first."""
        xywh = np.concatenate([boxes[:, :2], boxes[:, 2:4] - boxes[:, :2]], axis=1)
        # The boxes scored min_score or more already; OpenCV's threshold is strict (and float32),
        # so it would drop a box scoring min_score exactly: 0 keeps every scored box.
        chosen = np.asarray(cv2.dnn.NMSBoxes(xywh.tolist(), boxes[:, 4].tolist(), 0.0, NMS_IOU), int).ravel()
        chosen = chosen[np.argsort(-boxes[chosen, 4], kind="stable")]
        return boxes[chosen].reshape(-1, 5)


def _cells(size: int) -> tuple[np.ndarray, np.ndarray]:
    """(R, 2) cell x, y and (R, 1) stride px of the output rows at a ``size`` px input: the
    stride 8, 16 and 32 grids in turn, each row-major."""
    grids, strides = [], []
    for stride in STRIDES:
        n = size // stride
        y, x = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        grids.append(np.stack([x.ravel(), y.ravel()], axis=1))
        strides.append(np.full((n * n, 1), stride))
    return np.concatenate(grids), np.concatenate(strides)


def tiles(width: int, height: int) -> list[tuple[int, int, int, int]]:
    """(x0, y0, x1, y1) px: squares covering the frame (side TILE_SIDE, or TILE_FRACTION of
    the longer side if that is more), evenly spread with at least TILE_OVERLAP of overlap;
    none for a frame no larger than TILE_SIDE x TILE_MIN_RATIO."""
    if max(width, height) <= TILE_SIDE * TILE_MIN_RATIO:
        return []
    side = max(TILE_SIDE, int(np.ceil(max(width, height) * TILE_FRACTION)))
    step = side * (1 - TILE_OVERLAP)
    starts = []
    for size in (width, height):
        n = int(np.ceil((size - side) / step)) + 1 if size > side else 1
        starts.append([round(i * (size - side) / (n - 1)) if n > 1 else 0 for i in range(n)])
    return [(x, y, min(x + side, width), min(y + side, height)) for y in starts[1] for x in starts[0]]
