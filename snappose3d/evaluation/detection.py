"""Scoring a 2D front end on labelled images: people found, people invented, joints hidden.

An image has ``people`` (labelled), a ``subset`` name and ``ignore`` boxes (people the labels
lack: a person found with their box's centre there is neither matched nor false).
A labelled person has ``keypoints`` (17, 2) px, ``in_view`` (17,) (inside the image and not
covered), ``cut`` (17,) (outside the image) and ``height_px``; a found person has keypoints
(17, 2) px (NaN: none) and scores (17,), a joint hidden when it scores below the visibility
threshold. People are matched one to one per image (optimal assignment) by the median
distance of their in-view joints over the labelled person's height.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..skeleton import NUM_JOINTS, VISIBLE_THRESHOLD

MATCH_FRACTION = 0.2  # a found person is a labelled one when their in-view joints lie this close (x height)
MIN_HEIGHT_PX = 80.0  # the people recall counts: at least this tall ...
MIN_IN_VIEW = 0.5  # ... with at least this fraction of their joints in view
HEIGHT_BINS = (60.0, 80.0, 150.0, 300.0, np.inf)


@dataclass(frozen=True)
class Found:
    keypoints: np.ndarray  # (17, 2) px
    scores: np.ndarray  # (17,)
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 px


def match(labelled: list[dict], found: list[Found]) -> list[tuple[int, int]]:
    """(labelled index, found index) pairs: the assignment of least total distance among the
    pairs closer than MATCH_FRACTION of the labelled person's height."""
    from scipy.optimize import linear_sum_assignment

    if not labelled or not found:
        return []
    cost = np.full((len(labelled), len(found)), np.inf)
    for i, g in enumerate(labelled):
        k, view = np.asarray(g["keypoints"], float), np.asarray(g["in_view"], bool)
        if not view.any():
            continue
        for j, f in enumerate(found):
            d = np.linalg.norm(f.keypoints[view] - k[view], axis=1)
            cost[i, j] = np.median(np.where(np.isfinite(d), d, np.inf)) / max(g["height_px"], 1.0)
    ok = cost < MATCH_FRACTION
    rows, cols = linear_sum_assignment(np.where(ok, cost, 1e6))
    return [(int(r), int(c)) for r, c in zip(rows, cols) if ok[r, c]]


def _inside(box: tuple[float, ...], regions) -> bool:
    """Whether the box's centre lies in one of the (x0, y0, x1, y1) regions."""
    x, y = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    return any(r[0] <= x <= r[2] and r[1] <= y <= r[3] for r in regions)


def eligible(person: dict) -> bool:
    """Whether recall counts this person: tall enough and at least half in view."""
    return person["height_px"] >= MIN_HEIGHT_PX and np.mean(person["in_view"]) >= MIN_IN_VIEW


def score(images: list[dict], found: list[list[Found]], threshold: float = VISIBLE_THRESHOLD) -> dict:
    """Per-image labels (``people``, and ``subset``) and what was found -> the figures, overall
    and per subset: recall over the eligible people, false people per 100 images, the share
    of cut-off joints hidden and of in-view joints hidden (over matched people), and each
    joint's median 2D error (px and % of height) where it was shown."""
    groups: dict[str, list[int]] = {"all": list(range(len(images)))}
    for n, im in enumerate(images):
        groups.setdefault(im.get("subset", "all"), []).append(n)
    pairs = [match(im["people"], f) for im, f in zip(images, found)]
    out = {}
    for name, members in groups.items():
        elig = hit = false = 0
        bins = np.zeros((2, len(HEIGHT_BINS) - 1), int)  # (people, found) per height bin
        cut_hidden, cut_total, view_hidden, view_total = 0, 0, 0, 0
        err_px: list[list[float]] = [[] for _ in range(NUM_JOINTS)]
        err_rel: list[list[float]] = [[] for _ in range(NUM_JOINTS)]
        for n in members:
            people, matched = images[n]["people"], dict(pairs[n])
            taken = set(matched.values())
            false += sum(not _inside(f.box, images[n].get("ignore", ())) for j, f in enumerate(found[n]) if j not in taken)
            for i, g in enumerate(people):
                b = np.searchsorted(HEIGHT_BINS, g["height_px"], side="right") - 1
                if 0 <= b < bins.shape[1] and np.mean(g["in_view"]) >= MIN_IN_VIEW:
                    bins[0, b] += 1
                    bins[1, b] += i in matched
                if eligible(g):
                    elig += 1
                    hit += i in matched
                if i not in matched:
                    continue
                f = found[n][matched[i]]
                shown = (f.scores >= threshold) & (f.scores > 0) & np.isfinite(f.keypoints).all(1)
                cut, view = np.asarray(g["cut"], bool), np.asarray(g["in_view"], bool)
                cut_hidden += int((cut & ~shown).sum())
                cut_total += int(cut.sum())
                view_hidden += int((view & ~shown).sum())
                view_total += int(view.sum())
                d = np.linalg.norm(f.keypoints - np.asarray(g["keypoints"], float), axis=1)
                for j in np.flatnonzero(view & shown):
                    err_px[j].append(float(d[j]))
                    err_rel[j].append(float(d[j] / g["height_px"]))
        out[name] = {
            "images": len(members), "eligible_people": elig, "found_eligible": hit,
            "recall": hit / elig if elig else None,
            "false_people": false, "false_per_100_images": 100.0 * false / len(members) if members else None,
            "recall_by_height": {f"{lo:.0f}-{hi:.0f}": (int(p), int(h)) for lo, hi, p, h
                                 in zip(HEIGHT_BINS[:-1], HEIGHT_BINS[1:], bins[0], bins[1])},
            "cut_joints": cut_total, "cut_hidden": cut_hidden / cut_total if cut_total else None,
            "in_view_joints": view_total, "in_view_hidden": view_hidden / view_total if view_total else None,
            "median_error_px": [float(np.median(e)) if e else None for e in err_px],
            "median_error_pct_height": [100 * float(np.median(e)) if e else None for e in err_rel],
        }
    return out
