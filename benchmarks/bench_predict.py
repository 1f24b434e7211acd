"""The practitioner's path, image to 3D, on 640 x 480 frames: frames per second of
detection (MediaPipe, several people), lifting and drawing, measured in one run.

    python benchmarks/bench_predict.py [--frames 30] [--video PATH] [--threads 2]

Frames come from the bundled two-person photo (or ``--video``), letterboxed to 640 x 480.
Lifting is timed with the shipped model through torch and ONNX Runtime, at K = 20 and at
small K; the ratios are printed. Also timed: detection limited to one person a frame
(``--max-people 1``: one MediaPipe pass instead of people + 1), and the image branch of the
``paper_image`` config (random weights: the crop, HRNet-W32 at 256 x 192, DCE and sampling,
per person found).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def frames_640x480(n: int, video: Path | None) -> list[np.ndarray]:
    import cv2

    if video is not None:
        cap, out = cv2.VideoCapture(str(video)), []
        while len(out) < n:
            ok, bgr = cap.read()
            if not ok:
                break
            out.append(bgr)
    else:
        out = [cv2.imread(str(ROOT / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"))] * n
    boxed = []
    for bgr in out:
        h, w = bgr.shape[:2]
        s = min(640 / w, 480 / h)
        small = cv2.resize(bgr, (int(w * s), int(h * s)), interpolation=cv2.INTER_AREA)
        canvas = np.zeros((480, 640, 3), np.uint8)
        y0, x0 = (480 - small.shape[0]) // 2, (640 - small.shape[1]) // 2
        canvas[y0:y0 + small.shape[0], x0:x0 + small.shape[1]] = small
        boxed.append(cv2.cvtColor(canvas, cv2.COLOR_BGR2RGB))
    return boxed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--video", type=Path, default=None)
    ap.add_argument("--threads", type=int, default=2)
    opts = ap.parse_args()

    import torch

    torch.set_num_threads(opts.threads)
    from snappose3d.inference.api import DEFAULT_WEIGHTS, SnapPose3D
    from snappose3d.inference.detect import MediaPipeDetector
    from snappose3d.inference.figures import render_people
    from snappose3d.inference.onnx import export_onnx
    from snappose3d.inference.predict import lift_people
    from snappose3d.models.checkpoint import load_lifter

    frames = frames_640x480(opts.frames, opts.video)
    folder = tempfile.TemporaryDirectory()
    onnx = export_onnx(load_lifter(DEFAULT_WEIGHTS), Path(folder.name) / "m.onnx")
    models = {"torch": SnapPose3D.load(DEFAULT_WEIGHTS), "onnx": SnapPose3D.load(onnx, threads=opts.threads)}
    with MediaPipeDetector() as det:
        det(frames[0])  # warm-up
        t0 = time.perf_counter()
        found = [det(f) for f in frames]
        t_det = (time.perf_counter() - t0) / len(frames)
    with MediaPipeDetector(max_people=1) as det1:
        det1(frames[0])
        t0 = time.perf_counter()
        found1 = [det1(f) for f in frames]
        t_det1 = (time.perf_counter() - t0) / len(frames)
    people = sum(len(p) for p in found)
    if people == 0:
        raise SystemExit("no person found in these frames: nothing to lift")
    print(f"{len(frames)} frames of 640 x 480, threads {opts.threads}, {people / len(frames):.1f} people a frame")
    print(f"detection (MediaPipe, blank-and-search for several people): {t_det * 1000:7.1f} ms/frame")
    print(f"detection, --max-people 1 (one pass):                      {t_det1 * 1000:7.1f} ms/frame")
    lift = {}
    for name, model in models.items():
        for k in (20, 5, 2):
            lift_people(model, next(ps for ps in found if ps), (640, 480), 20, k, 0)  # warm-up
            t0 = time.perf_counter()
            for ps in found:
                lift_people(model, ps, (640, 480), 20, k, 0)
            lift[(name, k)] = (time.perf_counter() - t0) / len(frames)
            print(f"lifting, {name:5s} H = 20, K = {k:2d}: {lift[(name, k)] * 1000:7.1f} ms/frame")
    one = {}
    for k in (20, 2):
        t0 = time.perf_counter()
        for ps in found1:
            lift_people(models["onnx"], ps, (640, 480), 20, k, 0)
        one[k] = (time.perf_counter() - t0) / len(frames)
        print(f"lifting one person, onnx H = 20, K = {k:2d}: {one[k] * 1000:7.1f} ms/frame")
    image = image_branch_seconds(frames[:3], found[:3])  # d = 128 is slow: 3 frames are enough
    recs = lift_people(models["torch"], next(ps for ps in found if ps), (640, 480), 20, 20, 0)
    t0 = time.perf_counter()
    for f in frames[:5]:
        render_people(f, recs)
    t_draw = (time.perf_counter() - t0) / 5
    print(f"drawing (matplotlib, optional):              {t_draw * 1000:7.1f} ms/frame")
    print("\nimage to 3D, without drawing (frames/s):")
    for (name, k), t in lift.items():
        print(f"  {name:5s} K = {k:2d}: {1 / (t_det + t):5.1f} FPS")
    for k, t in one.items():
        print(f"  one person (--max-people 1), onnx K = {k:2d}: {1 / (t_det1 + t):5.1f} FPS")
    for k, t in image.items():
        print(f"  paper_image (image branch), K = {k:2d}: {1 / (t_det + t):5.1f} FPS  (lifting {t * 1000:.0f} ms/frame)")
    base = t_det + lift[("torch", 20)]
    best = min(lift.items(), key=lambda kv: kv[1])
    print(f"\nspeed-up, {best[0][0]} K = {best[0][1]} over torch K = 20: x{base / (t_det + best[1]):.2f}; "
          f"target 10 FPS {'reached' if 1 / (t_det + best[1]) >= 10 else 'NOT reached'} "
          f"(at K = 20: {1 / base:.1f} FPS); one person a frame at K = 2: {1 / (t_det1 + one[2]):.1f} FPS, "
          f"{'reached' if 1 / (t_det1 + one[2]) >= 10 else 'NOT reached'}")
    folder.cleanup()


def image_branch_seconds(frames: list[np.ndarray], found: list) -> dict[int, float]:
    """Seconds a frame of the paper_image lifter (random weights) on each person found:
    crop, normalise, HRNet-W32 + DCE once per person, then H = 20 hypotheses."""
    import torch

    from snappose3d.camera import normalize_screen
    from snappose3d.data.crops import branch_inputs
    from snappose3d.models.config import load_config
    from snappose3d.models.lifter import Lifter

    torch.manual_seed(0)
    lifter = Lifter(load_config("paper_image")).eval()
    size = lifter.config.model.image_size
    out = {}
    for k in (20, 2):
        t0 = time.perf_counter()
        for frame, people in zip(frames, found):  # frames are RGB already
            for person in people:
                crop, joints = branch_inputs(frame, person.keypoints, size)
                x = normalize_screen(person.keypoints, 640, 480)
                lifter.sample(torch.tensor(x[None], dtype=torch.float32), 20, k, torch.Generator().manual_seed(0),
                              images=torch.from_numpy(crop)[None], crop_joints=torch.from_numpy(joints)[None])
        out[k] = (time.perf_counter() - t0) / len(frames)
    return out


if __name__ == "__main__":
    main()
