"""The practitioner's path, image to 3D: cold start, memory, frames per second and lifting
throughput, the current runtime beside the previous one, measured in one run.

    python benchmarks/bench_predict.py [--frames 60] [--video PATH] [--threads 2]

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
TARGETS = {"cold_s": 2.5, "rss_mb": 400, "fps_1": 15, "fps_2": 10, "poses_per_s": 150}

# The previous cold start: torch imported with the API, MediaPipe's blank-and-search detector.
PREVIOUS_PREDICT = """
import sys, torch
from snappose3d.inference.api import SnapPose3D
from snappose3d.inference.detect import person_from
from snappose3d.inference.media import Media
from snappose3d.inference.mediapipe_reference import MediaPipeLandmarks
from snappose3d.inference.predict import predict
det = MediaPipeLandmarks()
def detector(image, index, name):
    h, w = image.shape[:2]
    people = [person_from(p.image, p.visibility, "mediapipe", (w, h)) for p in det(image)]
    return sorted((p for p in people if p is not None), key=lambda p: p.box[0])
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
    from snappose3d.inference.predict import lift_people

    lift_people(model, detector(frames[0], 0, "b:0"), SIZE, H, K, 0)  # warm-up
    t = {"detect": 0.0, "lift": 0.0, "json": 0.0}
    people = 0
    for i, f in enumerate(frames):
        t0 = time.perf_counter()
        found = detector(f, i, f"b:{i}")
        t1 = time.perf_counter()
        records = lift_people(model, found, SIZE, H, K, 0)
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
    """Where the current detector's time goes, ms a frame: YOLOX, BlazePose's alignment
    (only for people new to the track) and its landmark model (crop and refinement included)."""
    parts = {"yolox": (detector, "_boxes"), "align": (detector._pose, "align"),
             "landmarks": (detector._pose, "landmarks_and_roi")}
    totals = {name: 0.0 for name in parts}
    calls = {name: 0 for name in parts}
    originals = {name: getattr(obj, attr) for name, (obj, attr) in parts.items()}

    def timed(name):
        def run(*args, **kwargs):
            t0 = time.perf_counter()
            out = originals[name](*args, **kwargs)
            totals[name] += time.perf_counter() - t0
            calls[name] += 1
            return out
        return run
    for name, (obj, attr) in parts.items():
        setattr(obj, attr, timed(name))
    try:
        for i, f in enumerate(frames):
            detector(f, i, f"p:{i}")
    finally:
        for name, (obj, attr) in parts.items():
            setattr(obj, attr, originals[name])
    out = {f"{name}_ms": totals[name] * 1e3 / len(frames) for name in parts}
    out.update({f"{name}_calls": calls[name] / len(frames) for name in parts})
    return out


def lift_throughput(model, keypoints: np.ndarray, visible: np.ndarray, batch: int = 256) -> float:
    k2d, vis = np.resize(keypoints, (batch, 17, 2)), np.resize(visible, (batch, 17))
    model.lift(k2d[:4], SIZE, H, K, visible=vis[:4])
    t0 = time.perf_counter()
    model.lift(k2d, SIZE, H, K, visible=vis)
    return batch / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--video", type=Path, default=VIDEO)
    ap.add_argument("--threads", type=int, default=2)
    opts = ap.parse_args()

    folder = tempfile.TemporaryDirectory()
    tmp = Path(folder.name)
    cold = cold_start(tmp)
    print(f"cold `snappose3d predict` of the bundled photo ({PHOTO.name}), fresh process:")
    for name, (wall, rss) in cold.items():
        print(f"  {name:8s}: {wall:5.2f} s wall, {rss:6.0f} MB peak RSS")
    print(f"  ratio previous / current: x{cold['previous'][0] / cold['current'][0]:.2f} wall, "
          f"x{cold['previous'][1] / cold['current'][1]:.2f} RSS")

    import torch

    torch.set_num_threads(opts.threads)
    from snappose3d.inference.api import DEFAULT_WEIGHTS, SnapPose3D
    from snappose3d.inference.detect import BlazePoseDetector, person_from
    from snappose3d.inference.mediapipe_reference import MediaPipeLandmarks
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
    folder.cleanup()


if __name__ == "__main__":
    main()
