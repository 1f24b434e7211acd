"""Fit the joint in-view model of ``snappose3d/inference/detection/cutoff.py`` on a labelled person set
(``scripts/make_person_set.py``) of its own, not one it is then measured on.

    python scripts/make_person_set.py --data ../shared/data --samples ../shared/samples \
        --reference runs/pose2sim/reference.npz --seed 20261218 --pose2sim-offset 4 --out runs/personset_fit
    python scripts/fit_cutoff.py --set runs/personset_fit --out snappose3d/assets/cutoff.json

The detector runs over the set as it ships (YOLOX, BlazePose), recording each joint's
features; each person found is matched to a labelled one (``evaluation.detection.match``)
and each of their joints labelled in view (1) or cut off by the image (0); joints covered by
someone else are left out. An L2-regularized logistic regression on the standardized
features is fitted on the joints placed inside the image (the detector hides the others), those
of the images whose people the frame cuts (``edge``, ``upper``) weighing ``--cropped-weight``
times more, and its bias is moved so that those images' in-view joints are hidden no more
often than by the landmark model's visibility alone: what moves is the cut-off joints hidden there,
and the in-view ones hidden elsewhere. Writes the model (JSON, with the fit's
figures and provenance) and prints the share of cut-off and in-view joints hidden before and after.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import minimize

from snappose3d import provenance
from snappose3d.evaluation.detection import Found, match
from snappose3d.inference.detection.blazepose import Roi, sigmoid
from snappose3d.inference.detection.cutoff import FEATURE_NAMES, features
from snappose3d.inference.detection.detect import BlazePoseDetector, inside_image, landmark_joints
from snappose3d.skeleton import VISIBLE_THRESHOLD

L2 = 1e-3  # on the standardized features' weights
CROPPED = ("edge", "upper")  # the subsets of people cut by the frame


class Recording(BlazePoseDetector):
    """The detector as it ships, its joints scored by the landmark model's visibility, keeping
    the inputs of :func:`features` of every candidate of the last frame it scored."""

    def __init__(self):
        super().__init__(in_view=lambda f: sigmoid(f[:, 0]))
        self.scored: list[dict] = []

    def __call__(self, image_rgb, index=0, name=""):
        self.scored = []
        return super().__call__(image_rgb, index, name)

    def _person(self, landmarks, roi, box, image_size):
        k, visibility, presence = landmark_joints(landmarks)
        self.scored.append({"keypoints": k, "visibility": visibility, "presence": presence,
                            "roi": np.array([*roi.centre, roi.size, roi.rotation]), "box": np.array(box),
                            "image_size": np.array(image_size)})
        return super()._person(landmarks, roi, box, image_size)


def collect(doc: dict, root: Path) -> dict[str, np.ndarray]:
    """The features' inputs for each matched person (stacked: keypoints (P, 17, 2), ...), their
    joints' labels ``in_view`` and ``cut`` (P, 17), their ``image`` index and ``subset`` (P,);
    each image is a new sequence (no following)."""
    detector = Recording()
    rows: list[dict] = []
    for n, im in enumerate(doc["images"]):
        rgb = cv2.cvtColor(cv2.imread(str(root / im["file"])), cv2.COLOR_BGR2RGB)
        people = detector(rgb, n, Path(im["file"]).name)
        for i, j in match(im["people"], [Found(p.keypoints, p.scores, p.box) for p in people]):
            r = next(r for r in detector.scored if np.array_equal(r["keypoints"], people[j].keypoints, equal_nan=True))
            g = im["people"][i]
            rows.append({**r, "in_view": np.asarray(g["in_view"], bool), "cut": np.asarray(g["cut"], bool),
                         "image": n, "subset": im["subset"]})
    return {key: np.stack([r[key] for r in rows]) for key in rows[0]}


def joints(people: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(N, F) features, (N,) labels (1 in view, 0 cut off), (N,) whether the joint was placed
    inside the image (the detector hides the others whatever they score) and (N,) subset names
    of the labelled joints (in view or cut off; those covered by someone else are left out)."""
    xs, ys, inside, subsets = [], [], [], []
    for p in range(len(people["image"])):
        cx, cy, size, rotation = people["roi"][p]
        k, (w, h) = people["keypoints"][p], people["image_size"][p]
        f = features(k, people["visibility"][p], people["presence"][p], Roi((cx, cy), size, rotation),
                     tuple(people["box"][p]), (w, h))
        keep = people["in_view"][p] | people["cut"][p]
        xs.append(f[keep])
        ys.append(people["in_view"][p][keep].astype(float))
        inside.append(inside_image(k, (w, h))[keep])
        subsets += [str(people["subset"][p])] * int(keep.sum())
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(inside), np.array(subsets)


def fit(x: np.ndarray, y: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Weighted logistic regression: (weights, bias, mean, scale) of the standardized features."""
    mean, scale = x.mean(0), x.std(0) + 1e-9
    z = (x - mean) / scale
    weight = weight / weight.sum()

    def loss(theta):
        w, b = theta[:-1], theta[-1]
        t = z @ w + b
        # log(1 + exp(-t)) for y = 1, log(1 + exp(t)) for y = 0, stably
        nll = weight @ np.logaddexp(0, np.where(y > 0, -t, t)) + L2 * (w @ w)
        g = weight * (sigmoid(t) - y)
        return nll, np.append(z.T @ g + 2 * L2 * w, g.sum())

    theta = minimize(loss, np.zeros(z.shape[1] + 1), jac=True, method="L-BFGS-B").x
    return theta[:-1], float(theta[-1]), mean, scale


def hidden(shown: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(share of cut-off joints hidden, share of in-view joints hidden)."""
    return float((~shown[y == 0]).mean()) if (y == 0).any() else float("nan"), float((~shown[y == 1]).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", type=Path, required=True, help="a folder of make_person_set.py, not a test set")
    ap.add_argument("--out", type=Path, required=True, help="the model's JSON")
    ap.add_argument("--cropped-weight", type=float, default=10.0,
                    help="the weight of the joints of the cropped subsets (edge, upper) in the fit, the others' 1")
    ap.add_argument("--cache", type=Path, default=None, help="an npz to keep the recorded features in")
    args = ap.parse_args()
    if args.cache is not None and args.cache.exists():
        people = dict(np.load(args.cache))
    else:
        people = collect(json.loads((args.set / "labels.json").read_text()), args.set)
        if args.cache is not None:
            np.savez(args.cache, **people)
    x, y, inside, subsets = joints(people)
    cropped = np.isin(subsets, CROPPED)
    # Fitted on the joints placed inside the image (the detector hides the others anyway), the
    # cropped images' joints weighing more: they hold most cut-off joints, few in-view ones.
    fitted = inside
    w, b, mean, scale = fit(x[fitted], y[fitted], np.where(cropped, args.cropped_weight, 1.0)[fitted])
    t = ((x - mean) / scale) @ w
    # The bias at which the cropped images' in-view joints are hidden no more than by the
    # landmark model's visibility alone (joints outside the image hidden in both).
    logit_threshold = np.log(VISIBLE_THRESHOLD / (1 - VISIBLE_THRESHOLD))
    by_visibility = inside & (x[:, 0] >= logit_threshold)
    view = cropped & (y == 1)
    allowed = (view & ~by_visibility).sum() - (view & ~inside).sum()  # in-view joints inside the image it may hide
    bias = float(logit_threshold - np.quantile(t[view & inside], allowed / (view & inside).sum()))
    by_model = inside & (t + bias >= logit_threshold)
    report = {"joints": int(len(y)), "cut_off_joints": int((y == 0).sum()),
              "cut_off_placed_inside": int(((y == 0) & inside).sum())}
    for name, shown in (("hidden_by_visibility", by_visibility), ("hidden", by_model)):
        report[name] = {"all": hidden(shown, y)} | {s: hidden(shown[subsets == s], y[subsets == s])
                                                     for s in sorted(set(subsets.tolist()))}
    doc = {"format": "snappose3d.cutoff/1", "features": list(FEATURE_NAMES), "weights": w.tolist(), "bias": bias,
           "mean": mean.tolist(), "scale": scale.tolist(), "fit": report,
           "provenance": provenance.record(data=[args.set / "labels.json"])}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print("weights:", dict(zip(FEATURE_NAMES, np.round(w, 3).tolist())))
    print("(cut-off joints hidden, in-view joints hidden) by the visibility threshold -> by the model:")
    for s, before in report["hidden_by_visibility"].items():
        print(f"  {s}: {np.round(before, 3).tolist()} -> {np.round(report['hidden'][s], 3).tolist()}")


if __name__ == "__main__":
    main()
