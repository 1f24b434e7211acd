"""The practitioner's path, image to 3D: cold start, memory, frames per second and lifting
throughput, the current runtime beside the previous one; and `snappose3d predict` end to end
at its defaults, this working tree beside an older revision of the code; measured in one run.

    python benchmarks/bench_predict.py [--frames 60] [--video PATH] [--threads 2] [--old-rev HEAD]
                                       [--parts runtime,defaults]

Current: BlazePose run by LiteRT (every person in one detector pass) and the shipped ONNX
export run without torch. Previous: MediaPipe's own Pose, which finds one person a call
(each person found is blanked out and the image searched again: people + 1 passes), and
torch's own ONNX export of the encoder layers; its cold start also imports torch, as its
``SnapPose3D.load()`` did. Needs the ``[train,test]`` extras (torch for the previous export,
mediapipe for the previous detector).

Frames: the Pose2Sim two-person video (``--video``, default the shared sample's cam03) or the
bundled photo, letterboxed to 640 x 480; the one-person frames are the same frames with
everything left of the midpoint between the two people blanked out. Lifting: K = 2, H = 20,
aggregation median, records as ``predict`` writes them; drawing off.

End to end at the defaults (``--parts defaults``): ``predict`` with every default output (the
JSON, the annotated MP4, the viewer) on two 1080p videos built from the same sample, at its
size (1088 x 1920 portrait, 60 fps): two people, its first ``--frames`` frames; one person,
its first ``--frames`` / 2 frames forward then backward, everything left of x = ONE_PERSON_X
blanked out (the woman; the man is right of it in those frames). "old" is the code at
``--old-rev``, run from a temporary ``git worktree`` of it (removed afterwards), "new" the
working tree, each in a fresh process of this Python with the CLI's detector and model
defaults; the time of each phase (the outermost one, where one calls another: the old
viewer's second decoding of the video is the viewer's; the new code's resize of a frame, for
its picture and its viewer JPEG, is drawing's) is measured by wrapping the functions that do
it, over the ``predict`` call (model loading aside).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PHOTO = ROOT / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
VIDEO = ROOT.parent / "shared" / "samples" / "pose2sim_multiperson" / "videos" / "cam03.mp4"
SIZE = (640, 480)
H, K = 20, 2
ONE_PERSON_X = 352  # px: right of the woman's box, left of the man's, in the sample's first 30 frames
PHASES = ("decode", "detect", "lift", "json", "draw", "encode", "viewer")
TARGETS = {"cold_s": 2.5, "rss_mb": 400, "fps_1": 15, "fps_2": 10, "poses_per_s": 150}
DEFAULTS_TARGETS = {"1 person": 10, "2 people": 6}  # frames/s of predict at the defaults, 1080p

# The previous cold start: torch imported with the API, MediaPipe's blank-and-search detector.
PREVIOUS_PREDICT = """
import sys, torch
from snappose3d.inference.api import SnapPose3D
from snappose3d.inference.detection.detect import person_from
from snappose3d.inference.media import Media
from snappose3d.inference.detection.mediapipe_reference import MediaPipeLandmarks
from snappose3d.inference.predict import predict
det = MediaPipeLandmarks()
def detector(image, index, name):
    h, w = image.shape[:2]
    people = [person_from(p.image, p.visibility, "mediapipe", (w, h)) for p in det(image)]
    return sorted((p for p in people if p is not None), key=lambda p: p.box[0])
detector.dropped = 0  # it looks at everyone it finds
predict(Media(sys.argv[1]), sys.argv[2], SnapPose3D.load(), detector, progress=False)
"""


# The child writes its own peak RSS at exit (VmHWM: this process's memory since exec; the
# rusage of a forked child also counts the parent's pages it held before exec).
REPORT_PEAK = ("import atexit, os\n"
               "atexit.register(lambda: open(os.environ['BENCH_PEAK_FILE'], 'w').write("
               "next(l for l in open('/proc/self/status') if l.startswith('VmHWM'))))\n")


def run_measured(code: str, args: list[str], peak_file: Path) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of ``python -c code args`` in a fresh process."""
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", REPORT_PEAK + code, *args], capture_output=True, text=True,
                         env=dict(os.environ, BENCH_PEAK_FILE=str(peak_file)))
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"cold start failed: {res.stderr[-2000:]}")
    return wall, int(peak_file.read_text().split()[1]) / 1024  # "VmHWM:  123456 kB"


def cold_start(out: Path) -> dict[str, tuple[float, float]]:
    current = ("from snappose3d.cli import main; main()", ["predict", str(PHOTO), "--out", str(out / "current")])
    previous = (PREVIOUS_PREDICT, [str(PHOTO), str(out / "previous")])
    run_measured(*current, out / "peak")  # the first run of a fresh checkout fills the disk cache
    return {"previous": run_measured(*previous, out / "peak"), "current": run_measured(*current, out / "peak")}


def letterbox(rgb: np.ndarray) -> np.ndarray:
    import cv2

    h, w = rgb.shape[:2]
    s = min(SIZE[0] / w, SIZE[1] / h)
    small = cv2.resize(rgb, (int(w * s), int(h * s)), interpolation=cv2.INTER_AREA)
    canvas = np.zeros((SIZE[1], SIZE[0], 3), np.uint8)
    y0, x0 = (SIZE[1] - small.shape[0]) // 2, (SIZE[0] - small.shape[1]) // 2
    canvas[y0:y0 + small.shape[0], x0:x0 + small.shape[1]] = small
    return canvas


def read_frames(n: int, video: Path | None) -> list[np.ndarray]:
    import cv2

    frames = []
    if video is not None and video.is_file():
        cap = cv2.VideoCapture(str(video))
        while len(frames) < n:
            ok, bgr = cap.read()
            if not ok:
                break
            frames.append(letterbox(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)))
        cap.release()
    if not frames:
        frames = [letterbox(cv2.cvtColor(cv2.imread(str(PHOTO)), cv2.COLOR_BGR2RGB))] * n
    return frames


def one_person(frames: list[np.ndarray], split_x: float) -> list[np.ndarray]:
    out = []
    for f in frames:
        g = f.copy()
        g[:, :int(split_x)] = 0
        out.append(g)
    return out


def stage_times(detector, model, frames: list[np.ndarray]) -> dict[str, float]:
    """Seconds a frame in detection, lifting (with the records) and JSON encoding."""
    from snappose3d.inference.api import SnapPose3D
    from snappose3d.inference.predict import lift_people

    sampling = SnapPose3D.check_options(H, K, 0, "median")
    lift_people(model, detector(frames[0], 0, "b:0"), SIZE, sampling)  # warm-up
    t = {"detect": 0.0, "lift": 0.0, "json": 0.0}
    people = 0
    for i, f in enumerate(frames):
        t0 = time.perf_counter()
        found = detector(f, i, f"b:{i}")
        t1 = time.perf_counter()
        records = lift_people(model, found, SIZE, sampling)
        t2 = time.perf_counter()
        json.dumps({"index": i, "people": records})
        t3 = time.perf_counter()
        t["detect"] += t1 - t0
        t["lift"] += t2 - t1
        t["json"] += t3 - t2
        people += len(found)
    out = {k: v / len(frames) for k, v in t.items()}
    out["people"] = people / len(frames)
    return out


def detector_profile(detector, frames: list[np.ndarray]) -> dict[str, float]:
    """Where the current detector's time goes, ms a frame: YOLOX (its whole-frame and tiled
    passes), BlazePose's alignment (only for people new to the track) and its landmark model
    (crop and refinement included)."""
    boxes = type(detector._boxes)
    parts = {"yolox": [(boxes, "__call__"), (boxes, "tiled")], "align": [(detector._pose, "align")],
             "landmarks": [(detector._pose, "landmarks_and_roi")]}
    totals = {name: 0.0 for name in parts}
    calls = {name: 0 for name in parts}
    active = {name: False for name in parts}  # a tiled pass calls the whole-frame one: counted once
    originals = {(name, attr): getattr(obj, attr) for name, places in parts.items() for obj, attr in places}

    def timed(name, original):
        def run(*args, **kwargs):
            if active[name]:
                return original(*args, **kwargs)
            active[name], t0 = True, time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                totals[name] += time.perf_counter() - t0
                calls[name] += 1
                active[name] = False
        return run
    for name, places in parts.items():
        for obj, attr in places:
            setattr(obj, attr, timed(name, originals[(name, attr)]))
    try:
        for i, f in enumerate(frames):
            detector(f, i, f"p:{i}")
    finally:
        for name, places in parts.items():
            for obj, attr in places:
                setattr(obj, attr, originals[(name, attr)])
    out = {f"{name}_ms": totals[name] * 1e3 / len(frames) for name in parts}
    out.update({f"{name}_calls": calls[name] / len(frames) for name in parts})
    return out


def lift_throughput(model, keypoints: np.ndarray, visible: np.ndarray, batch: int = 256) -> float:
    k2d, vis = np.resize(keypoints, (batch, 17, 2)), np.resize(visible, (batch, 17))
    model.lift(k2d[:4], SIZE, hypotheses=H, steps=K, visible=vis[:4])
    t0 = time.perf_counter()
    model.lift(k2d, SIZE, hypotheses=H, steps=K, visible=vis)
    return batch / (time.perf_counter() - t0)


# One `predict` at the defaults, timed by phase: run by this Python in a fresh process, with the
# checkout to measure as its working directory (first on sys.path). Prints one JSON line.
DEFAULTS_PREDICT = """
import json, sys, time
from collections import defaultdict
import snappose3d
from snappose3d import figures
from snappose3d.inference import media, predict
try:  # the outputs and detection in subpackages of their own, where the code measured has them
    from snappose3d.inference.outputs import sinks, viewer
    from snappose3d.inference.detection.detect import BlazePoseDetector
except ImportError:
    from snappose3d.inference import viewer
    from snappose3d.inference.detect import BlazePoseDetector
    try:  # the outputs' own module, where the code measured has one
        from snappose3d.inference import sinks
    except ImportError:
        sinks = None
from snappose3d.inference.api import SnapPose3D
seconds, active = defaultdict(float), [False]
def timed(phase, fn):  # only the outermost phase counts
    def run(*args, **kwargs):
        if active[0]:
            return fn(*args, **kwargs)
        active[0], t0 = True, time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[phase] += time.perf_counter() - t0
            active[0] = False
    return run
def timed_frames(fn):
    def run(self):
        frames = fn(self)
        while True:
            try:
                frame = timed("decode", next)(frames)
            except StopIteration:
                return
            yield frame
    return run
media.Media.__iter__ = timed_frames(media.Media.__iter__)
predict.lift_people = timed("lift", predict.lift_people)
for module in (figures, predict, sinks):
    for name in ("render_people", "shrink"):  # the new code shrinks a frame once, for its picture and the viewer
        if module is not None and hasattr(module, name):
            setattr(module, name, timed("draw", getattr(module, name)))
for name in ("write", "close"):
    setattr(media.VideoWriter, name, timed("encode", getattr(media.VideoWriter, name)))
for module in (viewer, sinks):
    for name in ("write_viewer", "frame_jpeg"):
        if module is not None and hasattr(module, name):
            setattr(module, name, timed("viewer", getattr(module, name)))
document = sinks.VideoDocument if sinks is not None else predict._JsonStream
for name in ("add", "finish", "replace", "commit"):
    setattr(document, name, timed("json", getattr(document, name)))
model, found = SnapPose3D.load(), BlazePoseDetector()
class Timed:  # the detector with its calls timed, its attributes (e.g. dropped) as they are
    call = staticmethod(timed("detect", found.__call__))
    def __call__(self, *args):
        return self.call(*args)
    def __getattr__(self, name):
        return getattr(found, name)
source = media.Media(sys.argv[1])
t0 = time.perf_counter()
summary = predict.predict(source, sys.argv[2], model, Timed(), progress=False)
wall = time.perf_counter() - t0
print(json.dumps({"code": snappose3d.__file__, "frames": summary.frames, "people": summary.people, "wall": wall,
                  "seconds": seconds}))
"""


def defaults_videos(video: Path, frames: int, folder: Path) -> dict[str, Path]:
    """The two-person and one-person 1080p inputs (see the module's docstring), as mp4 files."""
    import cv2

    cap = cv2.VideoCapture(str(video))
    fps, bgr = cap.get(cv2.CAP_PROP_FPS), []
    while len(bgr) < frames:
        ok, image = cap.read()
        if not ok:
            break
        bgr.append(image)
    cap.release()
    if len(bgr) < frames:
        raise SystemExit(f"{video} has {len(bgr)} frames, fewer than --frames {frames}")
    half = [f.copy() for f in bgr[:frames // 2]]
    for f in half:
        f[:, :ONE_PERSON_X] = 0
    paths = {}
    for label, sequence in (("1 person", half + half[::-1]), ("2 people", bgr)):
        paths[label] = folder / f"{label.replace(' ', '_')}.mp4"
        h, w = sequence[0].shape[:2]
        writer = cv2.VideoWriter(str(paths[label]), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        for f in sequence:
            writer.write(f)
        writer.release()
    return paths


def run_defaults(tree: Path, video: Path, out: Path) -> dict:
    res = subprocess.run([sys.executable, "-c", DEFAULTS_PREDICT, str(video), str(out)], cwd=tree, capture_output=True,
                         text=True, env=dict(os.environ, PYTHONPATH=str(tree)))
    if res.returncode != 0:
        raise SystemExit(f"predict in {tree} failed: {res.stderr[-3000:]}")
    got = json.loads(res.stdout.strip().splitlines()[-1])
    if not Path(got["code"]).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"the run in {tree} imported {got['code']}")
    return got


def defaults_old_new(old_rev: str, video: Path, frames: int, folder: Path) -> None:
    """``predict`` at its defaults, the code at ``old_rev`` beside the working tree's."""
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", old_rev], capture_output=True, text=True,
                         check=True).stdout.strip()
    old_tree = folder / f"old-{rev}"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet", str(old_tree), rev], check=True)
    try:
        inputs = defaults_videos(video, frames, folder)
        runs = {}
        for label, path in inputs.items():  # old and new in turn, so that both see the machine alike
            for name, tree in (("old", old_tree), ("new", ROOT)):
                runs[(label, name)] = run_defaults(tree, path, folder / f"out-{name}-{path.stem}")
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old_tree)], check=True)
    import cv2

    cap = cv2.VideoCapture(str(inputs["2 people"]))
    size = f"{int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))} x {int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))}"
    cap.release()
    print(f"\n`snappose3d predict` at the defaults (JSON, MP4, viewer), {frames} frames of {size}, the CLI's "
          f"detector and model defaults; old = {old_rev} ({rev}), new = the working tree:")
    columns = [*PHASES, "other", "total"]
    for unit in ("ms a frame", "frames/s"):
        print(f"  {unit:20s} {'people':>6s} " + " ".join(f"{c:>7s}" for c in columns))
        for label in inputs:
            row = {}
            for name in ("old", "new"):
                got = runs[(label, name)]
                t = {p: got["seconds"].get(p, 0.0) for p in PHASES}
                t["other"] = got["wall"] - sum(t.values())
                t["total"] = got["wall"]
                row[name] = {k: v / got["frames"] for k, v in t.items()}
                cells = [v * 1e3 if unit == "ms a frame" else (1 / v if v > 0 else float("inf"))
                         for v in row[name].values()]
                print(f"  {label + ', ' + name:20s} {got['people'] / got['frames']:6.2f} "
                      + " ".join(f"{c:7.1f}" for c in cells))
            if unit == "frames/s":
                ratios = [row["old"][k] / row["new"][k] if row["new"][k] > 0 else float("inf") for k in columns]
                print(f"  {label + ', new/old':20s} {'':6s} " + " ".join(f"{'x' + format(r, '.2f'):>7s}" for r in ratios))
    print("targets, new:")
    for label, target in DEFAULTS_TARGETS.items():
        fps = runs[(label, "new")]["frames"] / runs[(label, "new")]["wall"]
        print(f"  {label:12s} {fps:8.1f} frames/s (target >= {target}): {'reached' if fps >= target else 'NOT reached'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--video", type=Path, default=VIDEO)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--old-rev", default="HEAD", help="the revision whose code is 'old' in the defaults' part")
    ap.add_argument("--parts", default="runtime,defaults",
                    help="runtime (the previous runtime beside the current), defaults (predict end to end, old beside new)")
    opts = ap.parse_args()
    parts = set(opts.parts.split(","))

    folder = tempfile.TemporaryDirectory()
    tmp = Path(folder.name)
    if "runtime" in parts:
        runtimes(opts, tmp)
    if "defaults" in parts:
        defaults_old_new(opts.old_rev, opts.video, opts.frames, tmp)
    folder.cleanup()


def runtimes(opts: argparse.Namespace, tmp: Path) -> None:
    cold = cold_start(tmp)
    print(f"cold `snappose3d predict` of the bundled photo ({PHOTO.name}), fresh process:")
    for name, (wall, rss) in cold.items():
        print(f"  {name:8s}: {wall:5.2f} s wall, {rss:6.0f} MB peak RSS")
    print(f"  ratio previous / current: x{cold['previous'][0] / cold['current'][0]:.2f} wall, "
          f"x{cold['previous'][1] / cold['current'][1]:.2f} RSS")

    import torch

    torch.set_num_threads(opts.threads)
    from snappose3d.inference.api import DEFAULT_WEIGHTS, SnapPose3D
    from snappose3d.inference.detection.detect import BlazePoseDetector, person_from
    from snappose3d.inference.detection.mediapipe_reference import MediaPipeLandmarks
    from snappose3d.models.checkpoint import load_lifter
    from snappose3d.models.export import export_onnx

    old_onnx = export_onnx(load_lifter(DEFAULT_WEIGHTS), tmp / "previous.onnx", rewrite_attention=False)
    models = {"previous": SnapPose3D.load(old_onnx, threads=opts.threads),
              "current": SnapPose3D.load(threads=opts.threads)}
    mp = MediaPipeLandmarks()

    def previous_detector(image, index, name):
        h, w = image.shape[:2]
        people = [person_from(p.image, p.visibility, "mediapipe", (w, h)) for p in mp(image)]
        return sorted((p for p in people if p is not None), key=lambda p: p.box[0])
    detectors = {"previous": previous_detector, "current": BlazePoseDetector(threads=opts.threads)}

    two = read_frames(opts.frames, opts.video)
    first = sorted(detectors["current"](two[0], 0, "probe"), key=lambda p: p.box[0])
    if len(first) < 2:
        raise SystemExit("the first frame does not show two people: pass another --video")
    single = one_person(two, (first[0].box[2] + first[1].box[0]) / 2)
    print(f"\n{len(two)} frames of {SIZE[0]} x {SIZE[1]}, threads {opts.threads}, H = {H}, K = {K}, drawing off "
          f"(ms a frame):")
    print(f"  {'':20s} {'people':>6s} {'detect':>7s} {'lift':>7s} {'json':>6s} {'FPS':>6s}")
    fps = {}
    for label, frames in (("1 person", single), ("2 people", two)):
        for name in ("previous", "current"):
            t = stage_times(detectors[name], models[name], frames)
            total = t["detect"] + t["lift"] + t["json"]
            fps[(label, name)] = 1 / total
            print(f"  {label + ', ' + name:20s} {t['people']:6.2f} {t['detect'] * 1e3:7.1f} {t['lift'] * 1e3:7.1f} "
                  f"{t['json'] * 1e3:6.1f} {1 / total:6.1f}")
        print(f"  {label}: x{fps[(label, 'current')] / fps[(label, 'previous')]:.2f} FPS")

    prof = detector_profile(detectors["current"], two)
    print(f"  current detector, 2 people, ms a frame: YOLOX {prof['yolox_ms']:.1f}; BlazePose alignment "
          f"{prof['align_ms']:.1f} ({prof['align_calls']:.2f} calls a frame: people new to their track); "
          f"landmarks {prof['landmarks_ms']:.1f} ({prof['landmarks_calls']:.2f} people a frame, "
          f"{prof['landmarks_ms'] / max(prof['landmarks_calls'], 1e-9):.1f} each)")

    person = first[1]
    vis = person.scores >= 0.5
    rate = {name: lift_throughput(m, person.keypoints, vis) for name, m in models.items()}
    print(f"\nlifter alone, batches of 256 poses, H = {H}, K = {K}: previous {rate['previous']:.0f} poses/s, "
          f"current {rate['current']:.0f} poses/s (x{rate['current'] / rate['previous']:.2f})")

    got = {"cold_s": cold["current"][0], "rss_mb": cold["current"][1], "fps_1": fps[("1 person", "current")],
           "fps_2": fps[("2 people", "current")], "poses_per_s": rate["current"]}
    print("\ntargets:")
    for key, target in TARGETS.items():
        ok = got[key] <= target if key in ("cold_s", "rss_mb") else got[key] >= target
        print(f"  {key:12s} {got[key]:8.1f} (target {'<=' if key in ('cold_s', 'rss_mb') else '>='} {target}): "
              f"{'reached' if ok else 'NOT reached'}")
    mp.close()


if __name__ == "__main__":
    main()
