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

MODEL = Path(__file__).resolve().parents[1] / "weights" / "yolox" / "yolox_nano.onnx"
INPUT_SIZE = 416
PAD_GREY = 114  # YOLOX's letterbox fill
STRIDES = (8, 16, 32)
PERSON = 0  # COCO class index
MIN_SCORE = 0.3  # objectness x person probability (YOLOX's demo threshold)
NMS_IOU = 0.45


class PersonBoxes:
    """``boxes = PersonBoxes()(image_rgb)``: (P, 5) x0, y0, x1, y1 px and score, best first."""

    def __init__(self, threads: int = 0, min_score: float = MIN_SCORE):
        from .onnx import cpu_session

        if not MODEL.is_file():
            raise FileNotFoundError(f"the person detector's model is missing: {MODEL} (reinstall snappose3d)")
        self.session = cpu_session(MODEL, threads)
        self.min_score = min_score
        grids, strides = [], []
        for stride in STRIDES:
            n = INPUT_SIZE // stride
            y, x = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
            grids.append(np.stack([x.ravel(), y.ravel()], axis=1))
            strides.append(np.full((n * n, 1), stride))
        self._grid, self._stride = np.concatenate(grids), np.concatenate(strides)

    def __call__(self, image_rgb: np.ndarray) -> np.ndarray:
        h, w = image_rgb.shape[:2]
        scale = min(INPUT_SIZE / h, INPUT_SIZE / w)
        canvas = np.full((INPUT_SIZE, INPUT_SIZE, 3), PAD_GREY, np.uint8)
        small = cv2.resize(image_rgb, (max(1, int(w * scale)), max(1, int(h * scale))), interpolation=cv2.INTER_LINEAR)
        canvas[:small.shape[0], :small.shape[1]] = small[..., ::-1]  # YOLOX was trained on BGR
        out = self.session.run(None, {"images": canvas.transpose(2, 0, 1)[None].astype(np.float32)})[0][0]
        score = out[:, 4] * out[:, 5 + PERSON]
        keep = score >= self.min_score
        centre = (out[keep, :2] + self._grid[keep]) * self._stride[keep]
        half = np.exp(out[keep, 2:4]) * self._stride[keep] / 2
        boxes = np.concatenate([centre - half, centre + half], axis=1) / scale
        score = score[keep]
        chosen = cv2.dnn.NMSBoxes(np.concatenate([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]], axis=1).tolist(),
                                  score.tolist(), self.min_score, NMS_IOU)
        chosen = np.asarray(chosen, dtype=int).ravel()
        chosen = chosen[np.argsort(-score[chosen], kind="stable")]
        return np.concatenate([boxes[chosen], score[chosen, None]], axis=1).reshape(-1, 5)
