"""Where the 2D front end loses people, on the labelled set of ``scripts/make_person_set.py``.

    python scripts/analyse_misses.py --set runs/personset --out docs/results/detection/misses.json
    # box coverage of another COCO detector in Ultralytics' ONNX layout (output (1, 84, N)), for comparison:
    python scripts/analyse_misses.py --set runs/personset --out misses.json --compare-onnx yolo11n.onnx --every 2

Runs the default detector and, per image, YOLOX over the frame and its tiles at a score of
0.02. Each eligible person (``evaluation.detection.eligible``) the detector missed is put in
a class by the best YOLOX box on them (IoU over 0.4 with the box of their joints in view):
0.3 or more (boxed, but BlazePose gave no pose, or one of someone else), 0.1 to 0.3, 0.02 to
0.1, none. It also scores the detector's ``unfitted`` boxes (boxed people with no pose, which
predict reports): how many lie on a labelled person (IoU over 0.3) and how many of the misses
they name. ``--compare-onnx`` adds the share of eligible people that detector boxes at 0.3 or
more (one pass at 640 and at 960 px) beside YOLOX's, and the boxes on no one.
"""
from __future__ import annotations

import argparse
import json
import time
from collections import Counter, defaultdict
from pathlib import Path

import cv2
import numpy as np

from snappose3d import provenance
from snappose3d.evaluation.detection import Found, eligible, match
from snappose3d.inference.detection.detect import BlazePoseDetector, levels
from snappose3d.inference.detection.yolox import MIN_SCORE, PersonBoxes
from snappose3d.inference.detection.tracking import iou

RAW_SCORE = 0.02  # YOLOX boxes this unsure still say whether the box stage saw someone
ON_PERSON_IOU = 0.4  # a box on a person: this IoU with the box of their joints in view
UNFITTED_ON_IOU = 0.3
SCORE_CLASSES = ((MIN_SCORE, f">= {MIN_SCORE}"), (0.1, f"0.1 - {MIN_SCORE}"), (RAW_SCORE, f"{RAW_SCORE} - 0.1"))


def _in_view_box(person: dict) -> tuple[float, ...]:
    k, v = np.asarray(person["keypoints"], float), np.asarray(person["in_view"], bool)
    return (*k[v].min(0), *k[v].max(0))


def _best_on(boxes: np.ndarray, target: tuple[float, ...], min_iou: float) -> float:
    return max((float(b[4]) for b in boxes if iou(tuple(b[:4]), target) > min_iou), default=0.0)


def _class(score: float) -> str:
    return next((name for lo, name in SCORE_CLASSES if score >= lo), "none")


class _Ultralytics:
    """A COCO detector in Ultralytics' ONNX layout (RGB 0..1 input; output (1, 84, N): cx, cy,
    w, h px of the input, then 80 class scores), person boxes after NMS."""

    def __init__(self, path: Path):
        from snappose3d.inference.onnx import cpu_session

        self.session = cpu_session(path, 0)

    def __call__(self, rgb: np.ndarray, side: int) -> np.ndarray:
        h, w = rgb.shape[:2]
        s = side / max(h, w)
        nh, nw = max(32, round(h * s / 32) * 32), max(32, round(w * s / 32) * 32)
        x = cv2.resize(rgb, (nw, nh)).astype(np.float32).transpose(2, 0, 1)[None] / 255
        out = self.session.run(None, {self.session.get_inputs()[0].name: x})[0][0]
        keep = out[4] >= RAW_SCORE
        cx, cy, bw, bh = out[0, keep] * w / nw, out[1, keep] * h / nh, out[2, keep] * w / nw, out[3, keep] * h / nh
        b = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2, out[4, keep]], 1)
        chosen = cv2.dnn.NMSBoxes(np.c_[b[:, :2], b[:, 2:4] - b[:, :2]].tolist(), b[:, 4].tolist(), 0.0, 0.45)
        return b[np.asarray(chosen, int).ravel()].reshape(-1, 5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", type=Path, required=True, help="the folder of make_person_set.py")
    ap.add_argument("--out", type=Path, required=True, help="the JSON written")
    ap.add_argument("--every", type=int, default=1, help="every n-th image only")
    ap.add_argument("--compare-onnx", type=Path, default=None, help="another detector's ONNX (Ultralytics layout)")
    args = ap.parse_args()
    images = json.loads((args.set / "labels.json").read_text())["images"][::args.every]
    raw = PersonBoxes(min_score=RAW_SCORE)
    other = _Ultralytics(args.compare_onnx) if args.compare_onnx else None
    misses: dict[str, Counter] = defaultdict(Counter)
    unfitted, coverage = Counter(), defaultdict(Counter)
    t0 = time.perf_counter()
    with BlazePoseDetector() as detector:
        for n, im in enumerate(images):
            rgb = cv2.cvtColor(cv2.imread(str(args.set / im["file"])), cv2.COLOR_BGR2RGB)
            people = detector(rgb, n, Path(im["file"]).name)
            found = [Found(p.keypoints, p.scores, p.box) for p in people]
            hit = dict(match(im["people"], found))
            seen = levels(rgb)
            passes = {"yolox (frame and tiles)": raw.tiled(seen)}
            if other is not None:
                passes.update({f"{args.compare_onnx.name} at {s} px": other(seen, s) for s in (640, 960)})
            targets = [_in_view_box(g) for g in im["people"] if np.any(g["in_view"])]
            unfitted["boxes"] += len(detector.unfitted)
            unfitted["on a labelled person"] += sum(
                max((iou(tuple(u[:4]), t) for t in targets), default=0.0) > UNFITTED_ON_IOU for u in detector.unfitted)
            for name, boxes in passes.items():
                coverage[name]["boxes on no one"] += sum(
                    b[4] >= MIN_SCORE and max((iou(tuple(b[:4]), t) for t in targets), default=0.0) < 0.2 for b in boxes)
            for i, g in enumerate(im["people"]):
                if not eligible(g):
                    continue
                target = _in_view_box(g)
                for name, boxes in passes.items():
                    coverage[name]["eligible"] += 1
                    coverage[name][f"boxed at {MIN_SCORE} or more"] += _best_on(boxes, target, ON_PERSON_IOU) >= MIN_SCORE
                if i in hit:
                    misses[im["subset"]]["found"] += 1
                    continue
                misses[im["subset"]][_class(_best_on(passes["yolox (frame and tiles)"], target, ON_PERSON_IOU))] += 1
                unfitted["misses"] += 1
                unfitted["misses named by one"] += any(iou(tuple(u[:4]), target) > UNFITTED_ON_IOU for u in detector.unfitted)
            print(f"{n + 1}/{len(images)}", flush=True)
    total = Counter()
    for c in misses.values():
        total.update(c)
    result = {"misses_by_best_yolox_box": {"all": dict(total), **{k: dict(v) for k, v in misses.items()}},
              "unfitted": dict(unfitted), "box_coverage": {k: dict(v) for k, v in coverage.items()},
              "seconds": time.perf_counter() - t0,
              "provenance": provenance.record(data=[args.set / "labels.json"])}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1, default=int))
    print(json.dumps({k: v for k, v in result.items() if k != "provenance"}, indent=1, default=int))


if __name__ == "__main__":
    main()
