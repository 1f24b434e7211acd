"""``snappose3d predict``: an image, a folder of images or a video -> 3D poses, a JSON, pictures.

Frames are lifted independently (single-frame, no temporal window, no tracking) and
streamed: memory stays constant whatever the video's length. For each input,
``<out>/<name>.json`` follows ``predict.schema.json`` (beside this file): per frame, per
person, the 2D keypoints (px), their visibility, the aggregated 3D pose and the H
hypotheses (metres, camera frame, root-relative), the per-joint spread and the
confidence. Pictures: ``<name>.png`` per image, ``<name>.mp4`` for a video.
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..camera import ASSUMED_FOV_DEG
from ..files import AtomicFile, FolderLock, write_atomic
from ..skeleton import JOINT_NAMES, VISIBLE_THRESHOLD
from . import DEFAULT_HYPOTHESES, DEFAULT_STEPS
from .api import SnapPose3D
from .detect import Detector, Person
from .media import Frame, Media, VideoWriter

FORMAT = "snappose3d.predict/1"
FALLBACK_FPS = 25.0  # for the mp4 of a video whose container does not say
SCHEMA_PATH = Path(__file__).with_name("predict.schema.json")
UNITS = {"track": "id, the same for the same person across a video's frames (null: keypoints from a file)",
         "keypoints_2d": "px", "box": "px (x0, y0, x1, y1)", "pose_3d": "m, camera frame (x right, y down, z forward), "
         "root-relative", "hypotheses": "m, as pose_3d", "joint_std": "m", "time_s": "s",
         "confidence": "m^2, mean per-coordinate variance over the hypotheses (lower = surer)"}


@dataclass
class Summary:
    written: list[Path] = field(default_factory=list)
    frames: int = 0
    people: int = 0
    lifted: int = 0
    skipped: list[tuple[str, str]] = field(default_factory=list)


def _round(a, decimals: int):
    """Nested lists for JSON, NaN (and infinities) as null."""
    a = np.round(np.asarray(a, dtype=float), decimals)
    if np.isfinite(a).all():
        return a.tolist()  # one C pass: the hypotheses are most of a frame's record
    return np.where(np.isfinite(a), a, None).tolist()


def lift_people(model: SnapPose3D, people: list[Person], image_size: tuple[int, int], hypotheses: int, steps: int,
                seed: int, aggregation: str = "median", min_visibility: float = VISIBLE_THRESHOLD,
                images: list[np.ndarray] | None = None) -> list[dict]:
    """The JSON records of ``people`` (one frame or several of one size), lifted in one batch;
    ``images`` (one RGB frame per person) feed a model with the image branch.
    Joints scoring below ``min_visibility``, or 0 (no position), are hidden from the lifter;
    a person hiding more joints than the model takes, or whose keypoints the lifter refuses
    (e.g. far outside the image), is recorded with ``pose_3d`` null and a note."""
    records, liftable = [], []
    for p in people:
        visible = (p.scores >= min_visibility) & (p.scores > 0)
        rec = {"track": p.track,
               "box": _round(p.box, 1), "keypoints_2d": _round(p.keypoints, 1), "keypoint_scores": _round(p.scores, 3),
               "visible": visible.tolist(), "pose_3d": None, "hypotheses": None, "joint_std": None,
               "confidence": None, "note": None}
        hidden = int((~visible).sum())
        if hidden > model.max_hidden_joints:
            rec["note"] = (f"not lifted: {hidden} of 17 joints hidden (visibility < {min_visibility}); "
                           f"this model takes at most {model.max_hidden_joints}")
        else:
            liftable.append(len(records))
        records.append(rec)
    if not liftable:
        return records
    k2d = np.stack([people[i].keypoints for i in liftable])
    vis = np.stack([records[i]["visible"] for i in liftable])
    frames = None if images is None else [images[i] for i in liftable]
    try:
        groups = [(liftable, model.lift(k2d, image_size, hypotheses, steps, aggregation, seed, visible=vis,
                                        images=frames))]
    except ValueError:
        # Someone's keypoints are refused: lift each person alone, so that the others still come out.
        groups = []
        for n, i in enumerate(liftable):
            try:
                groups.append(([i], model.lift(k2d[n:n + 1], image_size, hypotheses, steps, aggregation, seed,
                                               visible=vis[n:n + 1], images=None if frames is None else frames[n:n + 1])))
            except ValueError as exc:
                records[i]["note"] = f"not lifted: {exc}"
    for indices, res in groups:
        for n, i in enumerate(indices):
            records[i].update(pose_3d=_round(res.pose_3d[n], 4), hypotheses=_round(res.hypotheses[n], 4),
                              joint_std=_round(res.joint_std[n], 4), confidence=float(res.confidence[n]))
    return records


class _JsonStream:
    """One JSON document written frame by frame (constant memory) to ``<name>.partial``,
    renamed to its name only when complete (:class:`AtomicFile`); an interrupted run
    leaves an earlier ``<name>`` as it was and the ``.partial`` holding what it lifted."""

    def __init__(self, path: Path, header: dict):
        self.path, self.n = path, 0
        self.file = AtomicFile(path, path.with_name(path.name + ".partial"))
        self.fh = self.file.temporary.open("w")
        self.fh.write(json.dumps(header)[:-1] + ', "frames": [\n')

    def add(self, frame: dict) -> None:
        self.fh.write((",\n" if self.n else "") + json.dumps(frame))
        self.n += 1

    def close(self) -> None:
        self.fh.write("\n]}\n")
        self.fh.close()
        self.file.commit()

    def abandon(self) -> None:
        """Stop, keeping the ``.partial`` (what was lifted is not lost)."""
        self.fh.close()


def _batches(frames: Iterable[Frame], size: int) -> Iterator[list[Frame]]:
    batch: list[Frame] = []
    for f in frames:
        batch.append(f)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


def predict(media: Media, out: str | Path, model: SnapPose3D, detector: Detector, hypotheses: int = DEFAULT_HYPOTHESES,
            steps: int = DEFAULT_STEPS, seed: int = 0, aggregation: str = "median", batch_frames: int = 1,
            pictures: bool = True, progress: bool = True, min_visibility: float = VISIBLE_THRESHOLD) -> Summary:
    """Detect, lift and write every frame of ``media`` into ``out``. ``batch_frames`` video
    frames are lifted together (throughput; the hypotheses then depend on the batching, so
    the same seed and batch size give the same output). A frame without a person is
    recorded with an empty ``people`` list. Every file lands whole (through a temporary
    name, or ``<name>.json.partial`` for a video's JSON) and ``out`` is locked for the run
    (:class:`snappose3d.files.FolderLock`)."""
    if batch_frames < 1:
        raise ValueError(f"batch_frames must be >= 1, got {batch_frames}")
    out = Path(out)
    with FolderLock(out):  # one run at a time into a folder: a second fails here, before writing
        return _predict(media, out, model, detector, hypotheses, steps, seed, aggregation, batch_frames, pictures,
                        progress, min_visibility)


def _predict(media: Media, out: Path, model: SnapPose3D, detector: Detector, hypotheses: int, steps: int, seed: int,
             aggregation: str, batch_frames: int, pictures: bool, progress: bool, min_visibility: float) -> Summary:
    from tqdm import tqdm

    from .figures import render_people

    summary = Summary()
    header = {"format": FORMAT, "source": str(media.path), "kind": "video" if media.kind == "video" else "image",
              "fps": media.fps, "joint_names": list(JOINT_NAMES), "units": UNITS, "hypotheses": hypotheses,
              "steps": steps, "seed": seed, "aggregation": aggregation, "visibility_threshold": min_visibility,
              "input_norm": model.input_norm,
              # No intrinsics are given: models that use them assume this field of view (degrees, longer side).
              "assumed_fov_deg": ASSUMED_FOV_DEG if model.input_norm in ("rays", "crop") else None}
    video = media.kind == "video"
    stream = writer = None
    if video:
        stream = _JsonStream(out / f"{media.name}.json", header)
        writer = VideoWriter(out / f"{media.name}.mp4", media.fps or FALLBACK_FPS) if pictures else None
    bar = tqdm(total=media.frame_count, desc=media.name, unit="frame", disable=not progress or not video)
    try:
        for batch in _batches(media, batch_frames if video else 1):
            found = [detector(f.image, f.index, f.name) for f in batch]
            # A batch is one image, or frames of one video, which share their size.
            size = (batch[0].image.shape[1], batch[0].image.shape[0])
            records = lift_people(model, [p for ps in found for p in ps], size, hypotheses, steps, seed,
                                  aggregation, min_visibility, [f.image for f, ps in zip(batch, found) for _ in ps])
            for f, ps in zip(batch, found):
                people, records = records[:len(ps)], records[len(ps):]
                frame = {"index": f.index, "name": f.name, "time_s": f.time_s,
                         "image_size": [f.image.shape[1], f.image.shape[0]], "people": people}
                summary.frames += 1
                summary.people += len(people)
                summary.lifted += sum(p["pose_3d"] is not None for p in people)
                if video:
                    stream.add(frame)
                    if writer is not None:
                        writer.write(render_people(f.image, people))
                else:
                    stem = media.output_stem(f)
                    doc = dict(header, frames=[frame])
                    summary.written.append(write_atomic(out / f"{stem}.json", json.dumps(doc)))
                    if pictures:
                        import matplotlib.pyplot as plt

                        with AtomicFile(out / f"{stem}.png") as tmp:
                            plt.imsave(tmp, render_people(f.image, people), format="png")
                        summary.written.append(out / f"{stem}.png")
                bar.update(1)
    except BaseException:  # KeyboardInterrupt too: an earlier <name>.json and <name>.mp4 stay as they were
        if stream is not None:
            stream.abandon()
        if writer is not None:
            writer.discard()
        raise
    finally:
        bar.close()
    if stream is not None:
        stream.close()
        summary.written.insert(0, stream.path)
    if writer is not None and writer.close():
        summary.written.append(writer.path)
    summary.skipped = list(media.skipped)
    return summary
