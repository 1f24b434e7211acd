"""Peak memory of `snappose3d predict` at its defaults (JSON, picture, viewer) against the
input's size: one photo from 640 x 480 to 8000 x 6000 px, and videos of more and more frames;
and of `snappose3d lift` against the rows of its keypoint array (chunks of --chunk rows);
each run in a fresh process, its peak RSS (VmHWM) measured as ``bench_predict`` measures it.

    python benchmarks/bench_memory.py [--sizes 640x480,1920x1080,4000x3000,8000x6000]
                                      [--frames 30,120,480] [--video-size 1280x720]
                                      [--rows 2048,16384] [--chunk 1024]

Inputs are the bundled photo (two people) resized to each size, and for the videos the same
photo at ``--video-size``, shifted by a pixel a frame so that no two frames are equal. Memory
that follows what is drawn, not the input, stays flat: the pictures and the viewer's frames
are drawn at a bounded size (``figures.PICTURE_MAX_SIDE``), and a video is streamed.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_predict import PHOTO, run_measured  # noqa: E402

PREDICT = "from snappose3d.cli import main; main()"


def _size(text: str) -> tuple[int, int]:
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def _video(path: Path, frames: int, size: tuple[int, int]) -> None:
    base = cv2.resize(cv2.imread(str(PHOTO)), size, interpolation=cv2.INTER_LINEAR)
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, size)
    for f in range(frames):
        out.write(np.roll(base, f % 8, axis=1))
    out.release()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="640x480,1920x1080,4000x3000,8000x6000", help="photo sizes, WxH px")
    ap.add_argument("--frames", default="30,120,480", help="video lengths, frames")
    ap.add_argument("--video-size", default="1280x720", help="the videos' frame size, WxH px")
    ap.add_argument("--rows", default="2048,16384", help="keypoint rows for `snappose3d lift`")
    ap.add_argument("--chunk", type=int, default=1024, help="`snappose3d lift --chunk`")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for w, h in (_size(s) for s in args.sizes.split(",")):
            photo = tmp / f"photo_{w}x{h}.jpg"
            cv2.imwrite(str(photo), cv2.resize(cv2.imread(str(PHOTO)), (w, h), interpolation=cv2.INTER_LINEAR))
            wall, rss = run_measured(PREDICT, ["predict", str(photo), "--out", str(tmp / "out")], tmp / "peak")
            rows.append((f"photo {w} x {h}", wall, rss))
            print(f"  {rows[-1][0]:24s} {wall:6.1f} s {rss:7.0f} MB", flush=True)
        size = _size(args.video_size)
        for n in (int(v) for v in args.frames.split(",")):
            video = tmp / f"video_{n}.mp4"
            _video(video, n, size)
            wall, rss = run_measured(PREDICT, ["predict", str(video), "--out", str(tmp / "out")], tmp / "peak")
            rows.append((f"video {size[0]} x {size[1]}, {n} frames", wall, rss))
            print(f"  {rows[-1][0]:24s} {wall:6.1f} s {rss:7.0f} MB", flush=True)
        sample = np.load(Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "demo_h36m.npz")
        size = "x".join(f"{v:g}" for v in sample["image_size"][0]).replace("x", ",")
        for n in (int(v) for v in args.rows.split(",")):
            kp = np.resize(sample["keypoints_2d"][:1], (n, 17, 2)) + np.arange(n)[:, None, None] % 7
            np.save(tmp / f"kp_{n}.npy", kp)
            wall, rss = run_measured(PREDICT, ["lift", str(tmp / f"kp_{n}.npy"), "--image-size", size, "--out",
                                               str(tmp / f"lift_{n}"), "--chunk", str(args.chunk)], tmp / "peak")
            rows.append((f"lift {n} rows (H = 20, K = 2)", wall, rss))
            print(f"  {rows[-1][0]:24s} {wall:6.1f} s {rss:7.0f} MB", flush=True)
    print(f"\n`snappose3d predict` at its defaults, and `snappose3d lift --chunk {args.chunk}`, each in a fresh "
          f"process ({time.strftime('%Y-%m-%d')}):")
    print(f"  {'input':34s} {'wall s':>7s} {'peak RSS MB':>12s}")
    for name, wall, rss in rows:
        print(f"  {name:34s} {wall:7.1f} {rss:12.0f}")
    photos = [r for r in rows if r[0].startswith("photo")]
    videos = [r for r in rows if r[0].startswith("video")]
    lifts = [r for r in rows if r[0].startswith("lift")]
    if len(lifts) > 1:
        print(f"most / fewest lift rows: x{lifts[-1][2] / lifts[0][2]:.2f} peak RSS")
    if len(photos) > 1:
        print(f"largest / smallest photo: x{photos[-1][2] / photos[0][2]:.2f} peak RSS")
    if len(videos) > 1:
        print(f"longest / shortest video: x{videos[-1][2] / videos[0][2]:.2f} peak RSS")


if __name__ == "__main__":
    main()
