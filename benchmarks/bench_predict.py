"""The practitioner's path, image to 3D, on 640 x 480 frames: frames per second of
detection (MediaPipe, several people), lifting and drawing, measured in one run.

    python benchmarks/bench_predict.py [--frames 30] [--video PATH] [--threads 2]

Frames come from the bundled two-person photo (or ``--video``), letterboxed to 640 x 480.
Lifting is timed with the shipped model through torch and ONNX Runtime, at K = 20 and at
small K; the ratios are printed.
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
    people = sum(len(p) for p in found)
    if people == 0:
        raise SystemExit("no person found in these frames: nothing to lift")
    print(f"{len(frames)} frames of 640 x 480, threads {opts.threads}, {people / len(frames):.1f} people a frame")
    print(f"detection (MediaPipe, blank-and-search for several people): {t_det * 1000:7.1f} ms/frame")
    lift = {}
    for name, model in models.items():
        for k in (20, 5, 2):
            lift_people(model, next(ps for ps in found if ps), (640, 480), 20, k, 0)  # warm-up
            t0 = time.perf_counter()
            for ps in found:
                lift_people(model, ps, (640, 480), 20, k, 0)
            lift[(name, k)] = (time.perf_counter() - t0) / len(frames)
            print(f"lifting, {name:5s} H = 20, K = {k:2d}: {lift[(name, k)] * 1000:7.1f} ms/frame")
    recs = lift_people(models["torch"], next(ps for ps in found if ps), (640, 480), 20, 20, 0)
    t0 = time.perf_counter()
    for f in frames[:5]:
        render_people(f, recs)
    t_draw = (time.perf_counter() - t0) / 5
    print(f"drawing (matplotlib, optional):              {t_draw * 1000:7.1f} ms/frame")
    print("\nimage to 3D, without drawing (frames/s):")
    for (name, k), t in lift.items():
        print(f"  {name:5s} K = {k:2d}: {1 / (t_det + t):5.1f} FPS")
    base = t_det + lift[("torch", 20)]
    best = min(lift.items(), key=lambda kv: kv[1])
    print(f"\nspeed-up, {best[0][0]} K = {best[0][1]} over torch K = 20: x{base / (t_det + best[1]):.2f}; "
          f"target 10 FPS {'reached' if 1 / (t_det + best[1]) >= 10 else 'NOT reached'} "
          f"(at K = 20: {1 / base:.1f} FPS)")
    folder.cleanup()


if __name__ == "__main__":
    main()
