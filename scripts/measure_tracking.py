"""Does the detector keep one track per person? Tracks per person, two tracks on one person, ID switches.

    python scripts/measure_tracking.py --videos ../shared/samples/pose2sim_multiperson/videos \\
        --reference /root/snappose3d_runs/pose2sim/reference.npz \\
        --frames ../shared/data/h36m/real_frames --out docs/results/tracking --label new

Every frame of every video goes through ``BlazePoseDetector`` (YOLOX + BlazePose, people
numbered by the ``Tracker`` of the snappose3d that Python imports), frames named
``<stem>:<index>``. Two sets:

(a) ``pose2sim``: the views (``--videos``/cam*.mp4) of Pose2Sim's two-person sample; a
    view's people in a frame are the triangulated reference (``--reference``, made by
    ``scripts/pose2sim_reference.py``) projected into the view.
(b) ``synthetic``: SCENES of SYNTHETIC_FRAMES frames built from the real Human3.6M frames
    (``--frames``, with their 2D in test_h36m_body3d.npz): each person's crop walks across
    a plain background at constant velocity, crossing in front of another or blanked for a
    few frames; where each person's joints are is known.

A detection belongs to the person whose joints its own lie nearest (median distance over
the joints both have, as a fraction of the person's height) if that is below
MATCH_DISTANCE, else to nobody (a false detection). A person is a person of one video (a
view of the Pose2Sim sample counts each of its people once). Per set: people (found at
least once); tracks (all, and those on some person); tracks per person (distinct tracks
among the detections belonging to them); frames with two tracks on one person; ID switches
(a person's track, that of their nearest detection, differing from the one in the last
frame they were found); person-frames found, of those counted (MIN_JOINTS_INSIDE,
MIN_SHOWN).

Another revision's tracker is measured by running this script with PYTHONPATH at a checkout
of it (the script needs only ``BlazePoseDetector``, ``snappose3d.data.readers.pose2sim``,
``snappose3d.skeleton`` and ``snappose3d.provenance``)::

    git worktree add --detach /tmp/old_rev HEAD
    PYTHONPATH=/tmp/old_rev python scripts/measure_tracking.py ... --label old

Writes ``<out>/<label>.json`` and rewrites ``<out>/results.md`` from every ``*.json`` there.
"""
from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

import snappose3d
from snappose3d import provenance
from snappose3d.data.readers.pose2sim import load_reference, project_points
from snappose3d.inference.detection.detect import BlazePoseDetector
from snappose3d.skeleton import VISIBLE_THRESHOLD, convert

# A video: its name, its frames (RGB), its people's 2D (F, P, 17, 2) px, whether each counts (F, P).
Video = tuple[str, Iterator[np.ndarray], np.ndarray, np.ndarray]
MATCH_DISTANCE = 0.2  # of the person's height: farther, a detection is not that person
MIN_JOINTS = 4  # joints a detection and a person must share to be compared
# A Pose2Sim person counts in a view's frame when this many of their 17 joints project inside it.
MIN_JOINTS_INSIDE = 9
# A synthetic person counts in a frame when at least this fraction of their crop is not hidden.
MIN_SHOWN = 0.5
SYNTHETIC_FRAMES = 60
CANVAS = (1280, 720)  # w, h px of a synthetic video
BACKGROUND = 114  # grey, YOLOX's letterbox fill: nothing there to detect
CROP_MARGIN = 0.15  # of the person's height, around their joints: BlazePose wants some context
# The Human3.6M frames whose person walks in SCENES (standing poses).
CROPS = {"S1": "S1_Directions_1.54138969_000001", "S7": "S7_Greeting.55011271_000396", "S8": "S8_WalkDog_1.55011271_000026"}
# name: walkers, drawn in this order (later ones in front): (crop, person height px, feet
# (x, y) px in frame 0, velocity px/frame, frames blanked [first, last)).
SCENES = {
    "cross": [("S1", 340, (250, 660), 13.0, (0, 0)), ("S7", 340, (1030, 660), -13.0, (0, 0))],
    "cross_depth": [("S8", 240, (200, 500), 14.5, (0, 0)), ("S7", 420, (1050, 700), -14.0, (0, 0))],
    "blanked": [("S1", 340, (200, 660), 10.0, (20, 28)), ("S7", 300, (1100, 640), 0.0, (40, 45))],
    "cross_blanked": [("S7", 340, (1030, 660), -13.0, (0, 0)), ("S1", 340, (250, 660), 13.0, (33, 39))],
}


def pose2sim_videos(videos: Path, reference: Path) -> Iterator[Video]:
    """The views of the Pose2Sim sample, their people the reference projected into them."""
    ref = load_reference(reference)
    for stem, cam in ref["cameras"].items():
        points = convert(project_points(cam, ref["world_3d"]), "mediapipe")  # (F, P, 17, 2)
        inside = ((points >= 0) & (points < [cam.width, cam.height])).all(-1)
        yield stem, read_video(videos / f"{stem}.mp4", len(points)), points, inside.sum(-1) >= MIN_JOINTS_INSIDE


def read_video(path: Path, frames: int) -> Iterator[np.ndarray]:
    """The first ``frames`` frames of a video, RGB."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise FileNotFoundError(f"cannot read the video {path}")
    for _ in range(frames):
        ok, bgr = cap.read()
        if not ok:
            raise ValueError(f"{path} has fewer than the reference's {frames} frames")
        yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    cap.release()


def synthetic_videos(frames_dir: Path) -> Iterator[Video]:
    """SCENES, each person's 2D known."""
    with np.load(frames_dir / "test_h36m_body3d.npz") as z:
        parts = {Path(str(n)).stem: p[:, :2] for n, p in zip(z["imgname"], z["part"])}
    crops = {}
    for key, stem in CROPS.items():
        image = cv2.cvtColor(cv2.imread(str(frames_dir / f"{stem}.jpg")), cv2.COLOR_BGR2RGB)
        lo, hi = parts[stem].min(0), parts[stem].max(0)
        margin = CROP_MARGIN * (hi[1] - lo[1])
        x0, y0 = np.floor(np.maximum(lo - margin, 0)).astype(int)
        x1, y1 = np.ceil(np.minimum(hi + margin, image.shape[1::-1])).astype(int)
        crops[key] = (image[y0:y1, x0:x1], parts[stem] - [x0, y0])  # the crop and its joints in it
    for name, walkers in SCENES.items():
        frames = []
        points = np.zeros((SYNTHETIC_FRAMES, len(walkers), 17, 2))
        counted = np.zeros((SYNTHETIC_FRAMES, len(walkers)), bool)
        for f in range(SYNTHETIC_FRAMES):
            canvas = np.full((CANVAS[1], CANVAS[0], 3), BACKGROUND, np.uint8)
            shown = np.zeros((len(walkers),) + canvas.shape[:2], bool)
            drawn = np.zeros(len(walkers))
            for p, (key, height, (fx, fy), velocity, (first, last)) in enumerate(walkers):
                crop, joints = crops[key]
                scale = height / np.ptp(joints[:, 1])
                crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
                # The joints' mean x at the feet's x, their lowest point on the feet's y.
                corner = np.round([fx + velocity * f - joints[:, 0].mean() * scale, fy - joints[:, 1].max() * scale])
                points[f, p] = joints * scale + corner
                if first <= f < last:
                    continue
                rows, cols = _paste(canvas, crop, *corner.astype(int))
                shown[:, rows, cols] = False  # hidden by this one, drawn in front
                shown[p, rows, cols] = True
                drawn[p] = (rows.stop - rows.start) * (cols.stop - cols.start)
            counted[f] = (drawn > 0) & (shown.sum((1, 2)) >= MIN_SHOWN * drawn)
            frames.append(canvas)
        yield name, iter(frames), points, counted


def _paste(canvas: np.ndarray, crop: np.ndarray, x0: int, y0: int) -> tuple[slice, slice]:
    """Draw ``crop`` with its corner at (x0, y0), clipped to the canvas; the rows and columns drawn."""
    h, w = canvas.shape[:2]
    rows, cols = slice(max(y0, 0), min(y0 + crop.shape[0], h)), slice(max(x0, 0), min(x0 + crop.shape[1], w))
    canvas[rows, cols] = crop[rows.start - y0:rows.stop - y0, cols.start - x0:cols.stop - x0]
    return rows, cols


def track(videos: Iterable[Video], detector: BlazePoseDetector) -> list[dict]:
    """Per video: per frame, [(track, person or -1, distance or None)] for every detection."""
    records = []
    for stem, frames, points, counted in videos:
        t0 = time.time()
        per_frame = []
        for f, rgb in enumerate(frames):
            found = []
            for person in detector(rgb, f, f"{stem}:{f}"):
                person_index, distance = nearest(person, points[f])
                found.append((int(person.track), person_index, round(distance, 4) if np.isfinite(distance) else None))
            per_frame.append(found)
        print(f"  {stem}: {len(per_frame)} frames, {time.time() - t0:.0f} s", flush=True)
        records.append({"video": stem, "frames": per_frame, "counted": counted.tolist()})
    return records


def nearest(person, people_2d: np.ndarray) -> tuple[int, float]:
    """The person (index into (P, 17, 2)) whose joints lie nearest the detection's, and the
    median distance as a fraction of their height; -1 when none is within MATCH_DISTANCE."""
    seen = (person.scores >= VISIBLE_THRESHOLD) & np.isfinite(person.keypoints).all(-1)
    best, best_distance = -1, float("inf")
    for p, joints in enumerate(people_2d):
        both = seen & np.isfinite(joints).all(-1)
        if both.sum() < MIN_JOINTS:
            continue
        height = np.ptp(joints[np.isfinite(joints).all(-1), 1])
        distance = float(np.median(np.linalg.norm(person.keypoints[both] - joints[both], axis=-1)) / max(height, 1.0))
        if distance < best_distance:
            best, best_distance = p, distance
    return (best, best_distance) if best_distance < MATCH_DISTANCE else (-1, best_distance)


def score(records: list[dict]) -> dict:
    """The measures of one set of videos (module docstring)."""
    people = tracks = on_people = doubled = switches = found = counted = 0
    per_person = []
    for rec in records:
        owners: dict[int, set[int]] = {}  # person -> tracks
        last: dict[int, int] = {}  # person -> the track found in the last frame they were found
        all_tracks = set()
        for f, dets in enumerate(rec["frames"]):
            all_tracks |= {t for t, _, _ in dets}
            mine: dict[int, list[tuple[float, int]]] = {}
            for t, p, d in dets:
                if p >= 0:
                    mine.setdefault(p, []).append((d, t))
                    owners.setdefault(p, set()).add(t)
            for p, hits in mine.items():
                doubled += len(hits) > 1
                t = min(hits)[1]
                switches += p in last and last[p] != t
                last[p] = t
            found += sum(rec["counted"][f][p] for p in mine)
            counted += sum(rec["counted"][f])
        people += len(owners)
        per_person += [len(t) for t in owners.values()]
        tracks += len(all_tracks)
        on_people += len(set().union(*owners.values())) if owners else 0
    return {"people": people, "tracks": tracks, "tracks_on_people": on_people,
            "tracks_per_person": round(float(np.mean(per_person)), 3) if per_person else None,
            "most_tracks_on_a_person": max(per_person, default=0), "frames_two_tracks_on_one_person": doubled,
            "id_switches": switches, "person_frames_found": found, "person_frames": counted}


def write_table(out: Path) -> None:
    """``<out>/results.md``: every ``<out>/*.json``, per set and per video."""
    rows, videos, sources = [], [], []
    for path in sorted(out.glob("*.json")):
        doc = json.loads(path.read_text())
        src = doc["provenance"]["source"] or {}
        # Another checkout's package was imported through PYTHONPATH (module docstring).
        own = Path(doc["package"]).parent == Path(__file__).resolve().parents[1]
        command = ("" if own else f"PYTHONPATH={Path(doc['package']).parent} ") + doc["provenance"]["command"]
        sources.append(f"- `{doc['label']}`: snappose3d from `{doc['package']}`, commit {src.get('commit', '?')[:10]}"
                       f" with {src.get('modified_files', '?')} modified files, {doc['provenance']['date']}, "
                       f"{doc['seconds']:.0f} s:\n\n      {command}\n")
        for name, s in doc["sets"].items():
            rows.append(_row(name, doc["label"], s))
            videos += [_row(f"{name} {v['video']}", doc["label"], score([v])) for v in s["videos"]]
    header = ["| set | tracker | people | tracks | tracks on people | tracks per person | most on one person | "
              "frames with two tracks on one person | ID switches | person-frames found |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    text = ["# Tracking: one track per person?", "",
            "Made by `scripts/measure_tracking.py` (its docstring defines every column), one run per tracker:", "",
            *sources, *header, *sorted(rows), "",
            "Tracks on no person follow detections of nobody the set knows: a bystander (the Pose2Sim "
            "reference has the two people seen in every view) or a false detection.", "", "Per video:", "",
            *header, *sorted(videos), ""]
    (out / "results.md").write_text("\n".join(text))


def _row(name: str, label: str, s: dict) -> str:
    return (f"| {name} | {label} | {s['people']} | {s['tracks']} | {s['tracks_on_people']} | {s['tracks_per_person']} | "
            f"{s['most_tracks_on_a_person']} | {s['frames_two_tracks_on_one_person']} | {s['id_switches']} | "
            f"{s['person_frames_found']} / {s['person_frames']} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--videos", type=Path, default=Path("../shared/samples/pose2sim_multiperson/videos"),
                    help="folder of the Pose2Sim sample's cam*.mp4")
    ap.add_argument("--reference", type=Path, default=Path("/root/snappose3d_runs/pose2sim/reference.npz"),
                    help="its triangulated reference (scripts/pose2sim_reference.py)")
    ap.add_argument("--frames", type=Path, default=Path("../shared/data/h36m/real_frames"),
                    help="real Human3.6M frames with test_h36m_body3d.npz, for the synthetic videos")
    ap.add_argument("--sets", nargs="+", choices=("pose2sim", "synthetic"), default=["pose2sim", "synthetic"])
    ap.add_argument("--out", type=Path, default=Path("docs/results/tracking"))
    ap.add_argument("--label", default="new", help="names this run's tracker in the table and its <label>.json")
    args = ap.parse_args()

    t0 = time.time()
    sets = {}
    with BlazePoseDetector() as detector:
        for name in args.sets:
            print(name, flush=True)
            videos = pose2sim_videos(args.videos, args.reference) if name == "pose2sim" else synthetic_videos(args.frames)
            records = track(videos, detector)
            sets[name] = {**score(records), "videos": records}
    args.out.mkdir(parents=True, exist_ok=True)
    data = ([args.videos, args.reference] if "pose2sim" in args.sets else []) + \
        ([args.frames] if "synthetic" in args.sets else [])
    doc = {"label": args.label, "package": str(Path(snappose3d.__file__).parent), "seconds": time.time() - t0,
           "provenance": provenance.record(data=data), "sets": sets}
    (args.out / f"{args.label}.json").write_text(json.dumps(doc, indent=1))
    write_table(args.out)
    for name, s in sets.items():
        print(name, {k: v for k, v in s.items() if k != "videos"})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
