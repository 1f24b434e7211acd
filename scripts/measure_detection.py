"""People found, people invented and joints hidden by the 2D front end, on the labelled set of
``scripts/make_person_set.py`` (``snappose3d.evaluation.detection`` scores it).

    python scripts/measure_detection.py --set runs/personset --out docs/results/detection --label default

Each run writes ``<out>/<label>.json`` (the figures per subset, with provenance and the
detector's settings) and rebuilds ``<out>/results.md`` from every JSON in ``<out>``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2

from snappose3d import provenance
from snappose3d.evaluation.detection import MIN_HEIGHT_PX, MIN_IN_VIEW, Found, score
from snappose3d.inference.detection.detect import BlazePoseDetector
from snappose3d.skeleton import JOINT_NAMES

SUBSETS = ("all", "pose2sim", "mosaic", "edge", "upper", "backlit", "lowcontrast")


def run(images: list[dict], root: Path, detector) -> tuple[list[list[Found]], float]:
    found, t0 = [], time.perf_counter()
    for n, im in enumerate(images):
        rgb = cv2.cvtColor(cv2.imread(str(root / im["file"])), cv2.COLOR_BGR2RGB)
        people = detector(rgb, n, Path(im["file"]).name)
        found.append([Found(p.keypoints, p.scores, p.box) for p in people])
    return found, time.perf_counter() - t0


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def markdown(out: Path) -> str:
    runs = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    runs = [r for r in runs if "scores" in r]  # this script's runs, not other JSON kept beside them
    lines = ["# The 2D front end on the labelled person set", "",
             f"Recall: people at least {MIN_HEIGHT_PX:.0f} px tall with at least {100 * MIN_IN_VIEW:.0f} % of their "
             "joints in view, found (matched one to one by their joints). False: people found who match no "
             "labelled person (bystanders the labels lack excluded). Cut hidden: joints outside the image that "
             "the front end hides (of the people found); in-view hidden: joints in view it hides.", ""]
    for r in runs:
        lines += [f"## {r['label']}", "", *([r["note"], ""] if r.get("note") else []), f"`{r['provenance']['command']}`", "",
                  f"settings: `{json.dumps(r['settings'])}`; {r['seconds_per_image']:.2f} s an image", "",
                  "| subset | images | eligible people | recall % | false per 100 images | cut joints hidden % "
                  "| in-view joints hidden % |", "|---|---:|---:|---:|---:|---:|---:|"]
        for s in SUBSETS:
            f = r["scores"].get(s)
            if f is None:
                continue
            lines.append(f"| {s} | {f['images']} | {f['eligible_people']} | {_pct(f['recall'])} | "
                         f"{f['false_per_100_images']:.1f} | {_pct(f['cut_hidden'])} | {_pct(f['in_view_hidden'])} |")
        a = r["scores"]["all"]
        lines += ["", "Recall by height (people with at least half in view: found / all): " + ", ".join(
            f"{k} px {h}/{p}" for k, (p, h) in a["recall_by_height"].items()), "",
            "Median 2D error of the joints shown, px (% of height): " + ", ".join(
            f"{j} {e:.1f} ({q:.1f})" for j, e, q in zip(JOINT_NAMES, a["median_error_px"], a["median_error_pct_height"])
            if e is not None), ""]
        if r.get("hidden_by_threshold"):
            lines += ["Joints hidden at other visibility thresholds (cut-off % / in-view %): " + ", ".join(
                f"{t}: {_pct(h['cut_hidden'])} / {_pct(h['in_view_hidden'])}"
                for t, h in r["hidden_by_threshold"].items()), ""]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", type=Path, required=True, help="the folder of make_person_set.py")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--label", required=True, help="this run's name in the results")
    ap.add_argument("--max-people", type=int, default=None, help="default: the detector's")
    ap.add_argument("--subsets", default=",".join(SUBSETS[1:]), help="comma-separated")
    ap.add_argument("--thresholds", default="",
                    help="also score the hidden joints at these visibility thresholds, e.g. 0.3,0.7")
    ap.add_argument("--proposals", action="store_true",
                    help="with BlazePose's detector as a second source of people (off by default)")
    args = ap.parse_args()
    doc = json.loads((args.set / "labels.json").read_text())
    wanted = set(args.subsets.split(","))
    images = [im for im in doc["images"] if im["subset"] in wanted]
    settings = {} if args.max_people is None else {"max_people": args.max_people}
    if args.proposals:
        settings["proposals"] = True
    with BlazePoseDetector(**settings) as detector:
        found, seconds = run(images, args.set, detector)
    scores = score(images, found)
    # The hidden-joint trade-off: what each visibility threshold would hide (the default's is VISIBLE_THRESHOLD).
    sweep = {}
    for t in (float(v) for v in args.thresholds.split(",") if v):
        a = score(images, found, threshold=t)["all"]
        sweep[f"{t:g}"] = {"cut_hidden": a["cut_hidden"], "in_view_hidden": a["in_view_hidden"]}
    args.out.mkdir(parents=True, exist_ok=True)
    result = {"label": args.label, "settings": settings, "seconds_per_image": seconds / len(images),
              "scores": scores, "hidden_by_threshold": sweep,
              "provenance": provenance.record(data=[args.set / "labels.json"])}
    (args.out / f"{args.label}.json").write_text(json.dumps(result, indent=1))
    (args.out / "results.md").write_text(markdown(args.out))
    a = scores["all"]
    print(f"{args.label}: recall {_pct(a['recall'])} %, false {a['false_per_100_images']:.1f} per 100 images, "
          f"cut hidden {_pct(a['cut_hidden'])} %, in-view hidden {_pct(a['in_view_hidden'])} %, "
          f"{seconds / len(images):.2f} s an image")


if __name__ == "__main__":
    main()
