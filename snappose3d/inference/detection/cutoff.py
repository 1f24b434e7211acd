"""Which of a person's joints lie in the image: a small logistic model over where each joint
sits, instead of the landmark model's visibility alone.

BlazePose gives every joint a position, also for the part of a person the frame cuts off: it
squeezes a cut-off leg into the last rows of the image, with a visibility as high as a leg
in view (on the labelled person set no visibility threshold hides 90 % of the cut-off joints
without hiding more than 5 % of those in view). Where a joint lies tells them apart: near the
edge where the person's own landmark square (the square the model expects their whole body
in) runs out of the image, or past the edge of their box. :func:`features` measures that per
joint, in units of the person's size; :class:`CutoffModel` weighs the features (fitted by
``scripts/fit_cutoff.py`` on a labelled set of its own, shipped as ``assets/cutoff.json``)
into the probability that the joint is in view, which the detector gives as its score.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .blazepose import Roi, sigmoid

MODEL_FILE = Path(__file__).resolve().parents[2] / "assets" / "cutoff.json"
# Logits of the landmark model's scores are clipped to this, a score of 0 or 1 being no more
# telling than 0.9997.
LOGIT_CLIP = 8.0
# Distances (in person sizes) beyond which a joint is as far from an edge as it can be.
FAR = 0.5
FEATURE_NAMES = (
    "visibility_logit",  # the landmark model's visibility of the joint (derived joints: the least)
    "presence_logit",  # its presence score, likewise
    "edge_distance",  # from the joint to the nearest image edge / person size, up to FAR
    "square_beyond_edge",  # how far the person's landmark square runs past that edge / size, up to 1
    "near_edge_beyond",  # square_beyond_edge where the joint is near that edge (decays over 0.1 size)
    "outside_box",  # from the joint to the person's box / size, up to FAR (0 inside)
    "box_edge_gap",  # from the box to the image edge nearest the joint / size, up to FAR
)
NEAR_EDGE = 0.1  # the decay length of near_edge_beyond, in person sizes


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, float), 1e-6, 1 - 1e-6)
    return np.clip(np.log(p / (1 - p)), -LOGIT_CLIP, LOGIT_CLIP)


def square_bounds(roi: Roi) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) px: the axis-aligned bounds of the turned square."""
    c, s = abs(np.cos(roi.rotation)), abs(np.sin(roi.rotation))
    half = roi.size / 2 * (c + s)
    return (roi.centre[0] - half, roi.centre[1] - half, roi.centre[0] + half, roi.centre[1] + half)


def features(keypoints: np.ndarray, visibility: np.ndarray, presence: np.ndarray, roi: Roi,
             box: tuple[float, float, float, float], image_size: tuple[int, int]) -> np.ndarray:
    """(J, len(FEATURE_NAMES)) features of J joints: ``keypoints`` (J, 2) px, ``visibility``
    and ``presence`` (J,) in [0, 1], the person's landmark ``roi`` (its side is their size),
    their ``box`` (x0, y0, x1, y1 px) and the image's (w, h). Inputs are not changed."""
    k = np.asarray(keypoints, float)
    w, h = image_size
    size = max(float(roi.size), 1.0)
    # Distances to the left, top, right and bottom edges (negative outside the image).
    to_edge = np.stack([k[:, 0], k[:, 1], w - k[:, 0], h - k[:, 1]], axis=1)
    nearest = np.argmin(np.nan_to_num(to_edge, nan=np.inf), axis=1)
    rows = np.arange(len(k))
    edge_distance = np.clip(np.nan_to_num(to_edge[rows, nearest], nan=0.0) / size, 0.0, FAR)
    sq = square_bounds(roi)
    beyond = np.array([-sq[0], -sq[1], sq[2] - w, sq[3] - h])  # the square past each edge, px
    square_beyond = np.clip(beyond[nearest] / size, 0.0, 1.0)
    b = np.asarray(box, float)
    outside = np.stack([b[0] - k[:, 0], b[1] - k[:, 1], k[:, 0] - b[2], k[:, 1] - b[3]], axis=1).max(1)
    outside_box = np.clip(np.nan_to_num(outside, nan=0.0) / size, 0.0, FAR)
    gap = np.array([b[0], b[1], w - b[2], h - b[3]])
    box_gap = np.clip(gap[nearest] / size, 0.0, FAR)
    return np.stack([_logit(visibility), _logit(presence), edge_distance, square_beyond,
                     square_beyond * np.exp(-edge_distance / NEAR_EDGE), outside_box, box_gap], axis=1)


@dataclass(frozen=True)
class CutoffModel:
    """P(joint in view) = sigmoid(bias + weights . (features - mean) / scale)."""

    weights: np.ndarray  # (F,)
    bias: float
    mean: np.ndarray  # (F,) the features' standardization, from the fit
    scale: np.ndarray  # (F,)

    def __call__(self, feats: np.ndarray) -> np.ndarray:
        """(J, F) features -> (J,) probabilities in [0, 1]."""
        z = self.bias + ((np.asarray(feats, float) - self.mean) / self.scale) @ self.weights
        return sigmoid(z)

    @classmethod
    def load(cls, path: str | Path = MODEL_FILE) -> "CutoffModel":
        doc = json.loads(Path(path).read_text())
        if tuple(doc["features"]) != FEATURE_NAMES:
            raise ValueError(f"{path}: fitted on features {doc['features']}, this version computes {FEATURE_NAMES}")
        return cls(np.array(doc["weights"], float), float(doc["bias"]), np.array(doc["mean"], float),
                   np.array(doc["scale"], float))
