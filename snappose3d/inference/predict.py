"""``snappose3d predict``: an image, a folder of images or a video -> 3D poses, a JSON, pictures.

Frames are lifted independently (single-frame, no temporal window) and streamed. For each
input, ``<out>/<name>.json`` follows ``predict.schema.json`` (beside this file): per frame,
per person, the 2D keypoints (px), their visibility, the aggregated 3D pose and the H
hypotheses (metres, camera frame, root-relative), the per-joint spread, the confidence, and
where the root is in the camera frame. Beside it: ``<name>.png`` per image or ``<name>.mp4``
for a video (pictures), ``<name>.html`` (the 3D viewer), and on request the smoothed poses of
a video (in the JSON) and each person's motion files (:mod:`snappose3d.motion`).
"""
from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import checks
from ..camera import ASSUMED_FOV_DEG
from ..figures import PICTURE_MAX_SIDE, person_number, render_people, shrink
from ..files import AtomicFile, FolderLock, write_atomic
from ..skeleton import JOINT_NAMES, NUM_JOINTS, VISIBLE_THRESHOLD
from . import DEFAULT_BATCH_FRAMES, DEFAULT_HYPOTHESES, DEFAULT_STEPS, FALLBACK_FPS
from .api import SnapPose3D
from .detect import Detector, Person
from .media import Frame, Media, VideoWriter

FORMAT = "snappose3d.predict/1"
SCHEMA_PATH = Path(__file__).with_name("predict.schema.json")
UNITS = {"track": "id, the same for the same person across a video's frames",
         "keypoints_2d": "px", "box": "px (x0, y0, x1, y1)", "pose_3d": "m, camera frame (x right, y down, z forward), "
         "root-relative", "hypotheses": "m, as pose_3d", "joint_std": "m", "time_s": "s",
         "confidence": "m^2, mean per-coordinate variance over the hypotheses (lower = surer)",
         "root_camera": "m, the root (pelvis) in the camera frame", "root_camera_std": "m, its spread over the hypotheses",
         "pose_3d_camera": "m, pose_3d placed at root_camera", "pose_3d_smoothed": "m, as pose_3d, smoothed over time",
         "root_camera_smoothed": "m, as root_camera, smoothed over time"}
SMOOTHING = ("offline", "online")
Intrinsics = tuple[tuple[float, float], tuple[float, float]]  # ((fx, fy), (cx, cy)) px
EXPORTS = ("bvh", "trc", "csv")
# A video's pictures (its MP4 frame and viewer JPEG) are made in a background thread beside
# the next frames' detection and lifting (OpenCV releases the GIL); at most this many wait,
# or a batch of frames (a whole batch's pictures are drawn during the next batch's detection).
PICTURES_AHEAD = 4


@dataclass
class Summary:
    written: list[Path] = field(default_factory=list)
    frames: int = 0
    people: int = 0
    lifted: int = 0
    skipped: list[tuple[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # e.g. a truncated input: also in the JSON
    dropped: int = 0  # people beyond the detector's limit, over every frame
    frames_dropping: int = 0  # frames that had such people


def _round(a, decimals: int):
    """Nested lists for JSON, NaN (and infinities) as null."""
    a = np.round(np.asarray(a, dtype=float), decimals)
    if np.isfinite(a).all():
        return a.tolist()  # one C pass: the hypotheses are most of a frame's record
    return np.where(np.isfinite(a), a, None).tolist()


def lift_people(model: SnapPose3D, people: list[Person], image_size: tuple[int, int], hypotheses: int, steps: int,
                seed: int, aggregation: str = "median", min_visibility: float = VISIBLE_THRESHOLD,
                images: list[np.ndarray] | None = None, intrinsics: Intrinsics | None = None) -> list[dict]:
    """The JSON records of ``people`` (one frame or several of one size), lifted in one batch;
    ``images`` (one RGB frame per person) feed a model with the image branch; ``intrinsics``
    ((fx, fy), (cx, cy)) px place the roots (without them, an assumed field of view).
    Joints scoring below ``min_visibility``, or 0 (no position), are hidden from the lifter;
    a person hiding more joints than the model takes, or whose keypoints the lifter refuses
    (e.g. far outside the image), is recorded with ``pose_3d`` null and a note."""
    if intrinsics is not None:  # the camera's fault, not a person's: the run stops here
        checks.focal_for_image(intrinsics[0], image_size)
    records, liftable = [], []
    for p in people:
        visible = (p.scores >= min_visibility) & (p.scores > 0)
        rec = {"track": p.track,
               "box": _round(p.box, 1), "keypoints_2d": _round(p.keypoints, 1), "keypoint_scores": _round(p.scores, 3),
               "visible": visible.tolist(), "pose_3d": None, "hypotheses": None, "joint_std": None,
               "confidence": None, "root_camera": None, "root_camera_std": None, "pose_3d_camera": None, "note": None}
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
                                        images=frames, intrinsics=intrinsics))]
    except ValueError:
        # Someone's keypoints are refused: lift each person alone, so that the others still come out.
        groups = []
        for n, i in enumerate(liftable):
            try:
                groups.append(([i], model.lift(k2d[n:n + 1], image_size, hypotheses, steps, aggregation, seed,
                                               visible=vis[n:n + 1], images=None if frames is None else frames[n:n + 1],
                                               intrinsics=intrinsics)))
            except ValueError as exc:
                records[i]["note"] = f"not lifted: {exc}"
    for indices, res in groups:
        for n, i in enumerate(indices):
            records[i].update(pose_3d=_round(res.pose_3d[n], 4), hypotheses=_round(res.hypotheses[n], 4),
                              joint_std=_round(res.joint_std[n], 4), confidence=float(res.confidence[n]),
                              root_camera=_round(res.root_camera[n], 4), root_camera_std=_round(res.root_camera_std[n], 4),
                              pose_3d_camera=_round(res.pose_3d_camera[n], 4))
    return records


class _JsonStream:
    """One JSON document written frame by frame (constant memory) to ``<name>.partial``,
    renamed to its name only when complete (:class:`AtomicFile`); an interrupted run
    leaves an earlier ``<name>`` as it was and the ``.partial`` holding what it lifted: a
    valid JSON document after every frame (the frames so far, without the fields that only
    the end knows, ``truncated`` and ``warnings``), each frame and the document's close
    written in one go over the previous close."""

    CLOSE = b"\n]}\n"

    def __init__(self, path: Path, header: dict):
        self.path, self.n = path, 0
        self.file = AtomicFile(path, path.with_name(path.name + ".partial"))
        self.fh = self.file.temporary.open("wb")
        self.fh.write((json.dumps(header)[:-1] + ', "frames": [').encode())
        self.end = self.fh.tell()  # where the document's close begins
        self.fh.write(self.CLOSE)
        self.fh.flush()

    def add(self, frame: dict) -> None:
        text = ((",\n" if self.n else "\n") + json.dumps(frame)).encode()
        self.fh.seek(self.end)
        self.fh.write(text + self.CLOSE)
        self.fh.flush()
        self.end += len(text)
        self.n += 1

    def finish(self, tail: dict, keep: bool = False) -> dict | None:
        """End the document with the ``tail`` fields (known only at the end), still under its
        temporary name; with ``keep``, return it parsed (what smoothing, the viewer and the
        motion files read)."""
        self.fh.seek(self.end)
        self.fh.write(("\n]" + "".join(f", {json.dumps(k)}: {json.dumps(v)}" for k, v in tail.items())
                       + "}\n").encode())
        self.fh.truncate()
        self.fh.close()
        return json.loads(self.file.temporary.read_text()) if keep else None

    def replace(self, text: str) -> None:
        """The finished document's new text, before it lands."""
        self.file.temporary.write_text(text)

    def commit(self) -> None:
        self.file.commit()

    def abandon(self) -> None:
        """Stop, keeping the ``.partial`` (what was lifted is not lost)."""
        if not self.fh.closed:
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


def predict(media: Media, out: str | Path, model: SnapPose3D, detector: Detector, *,
            hypotheses: int = DEFAULT_HYPOTHESES, steps: int = DEFAULT_STEPS, seed: int = 0, aggregation: str = "median",
            batch_frames: int = DEFAULT_BATCH_FRAMES, pictures: bool = True, progress: bool = True,
            min_visibility: float = VISIBLE_THRESHOLD, intrinsics: Intrinsics | None = None,
            smooth: str | None = None, export: tuple[str, ...] = (), viewer: bool = True) -> Summary:
    """Detect, lift and write every frame of ``media`` into ``out``. ``batch_frames`` video
    frames are lifted together (throughput; the hypotheses then depend on the batching, so
    the same seed and batch size give the same output). A frame without a person is
    recorded with an empty ``people`` list. ``intrinsics`` ((fx, fy), (cx, cy)) px place the
    roots in the camera frame (without them: ``ASSUMED_FOV_DEG``). ``smooth`` ("offline" or
    "online", videos only) adds each track's smoothed pose and root (:mod:`snappose3d.smoothing`,
    driven by the hypotheses' spread); ``export`` (some of ``EXPORTS``) writes each person's
    motion files; ``viewer`` writes ``<name>.html``. Every file lands whole (through a temporary
    name, or ``<name>.json.partial`` for a video's JSON while it streams) and ``out`` is locked
    for the run (:class:`snappose3d.files.FolderLock`)."""
    # Options are checked here, once: lift_people takes a ValueError from lift as the person's fault.
    hypotheses, steps, seed, f, c = SnapPose3D.check_options(hypotheses, steps, seed, aggregation, intrinsics)
    batch_frames = checks.count("batch_frames", batch_frames)
    if intrinsics is not None:
        intrinsics = (tuple(f.tolist()), tuple(c.tolist()))
    if smooth is not None and smooth not in SMOOTHING:
        raise ValueError(f"smooth must be one of {', '.join(SMOOTHING)}, got {smooth!r}")
    if smooth is not None and media.kind != "video":
        raise ValueError("smoothing follows people over time: it needs a video")
    unknown = sorted(set(export) - set(EXPORTS))
    if unknown:
        raise ValueError(f"unknown export format {', '.join(unknown)}; known: {', '.join(EXPORTS)}")
    out = Path(out)
    with FolderLock(out):  # one run at a time into a folder: a second fails here, before writing
        return _predict(media, out, model, detector, hypotheses, steps, seed, aggregation, batch_frames, pictures,
                        progress, min_visibility, intrinsics, smooth, tuple(export), viewer)


def _predict(media: Media, out: Path, model: SnapPose3D, detector: Detector, hypotheses: int, steps: int, seed: int,
             aggregation: str, batch_frames: int, pictures: bool, progress: bool, min_visibility: float,
             intrinsics: Intrinsics | None, smooth: str | None, export: tuple[str, ...], viewer: bool) -> Summary:
    from tqdm import tqdm

    from .viewer import frame_jpeg, write_viewer

    summary = Summary()
    header = {"format": FORMAT, "source": str(media.path), "kind": "video" if media.kind == "video" else "image",
              "fps": media.fps, "joint_names": list(JOINT_NAMES), "units": UNITS, "hypotheses": hypotheses,
              "steps": steps, "seed": seed, "aggregation": aggregation, "visibility_threshold": min_visibility,
              "input_norm": model.input_norm, "smoothing": smooth,
              "intrinsics": None if intrinsics is None else dict(zip(("fx", "fy", "cx", "cy"),
                                                                  map(float, [*intrinsics[0], *intrinsics[1]]))),
              # Without intrinsics the roots (and models whose input needs them) assume this field of
              # view (degrees, along the longer side).
              "assumed_fov_deg": ASSUMED_FOV_DEG if intrinsics is None else None}
    video = media.kind == "video"
    stream = writer = None
    online = OnlineTracks(media.fps or FALLBACK_FPS) if smooth == "online" else None
    jpegs: list[bytes] = []  # the viewer's frames (tens of kB each), encoded while the loop has them
    if video:
        stream = _JsonStream(out / f"{media.name}.json", header)
        writer = VideoWriter(out / f"{media.name}.mp4", media.fps or FALLBACK_FPS) if pictures else None
    bar = tqdm(total=media.frame_count, desc=media.name, unit="frame", disable=not progress or not video)
    beside = _InOrder(max(PICTURES_AHEAD, batch_frames))  # the video's pictures, made in the background
    try:
        for batch in _batches(media, batch_frames if video else 1):
            found, dropped = [], []
            for f in batch:
                found.append(detector(f.image, f.index, f.name))
                dropped.append(detector.dropped)  # people beyond --max-people: counted, never silent
            # A batch is one image, or frames of one video, which share their size.
            size = (batch[0].image.shape[1], batch[0].image.shape[0])
            records = lift_people(model, [p for ps in found for p in ps], size, hypotheses, steps, seed,
                                  aggregation, min_visibility, [f.image for f, ps in zip(batch, found) for _ in ps],
                                  intrinsics)
            for f, ps, n_dropped in zip(batch, found, dropped):
                people, records = records[:len(ps)], records[len(ps):]
                frame = {"index": f.index, "name": f.name, "time_s": f.time_s,
                         "image_size": [f.image.shape[1], f.image.shape[0]], "people": people,
                         "people_dropped": n_dropped}
                summary.dropped += n_dropped
                summary.frames_dropping += n_dropped > 0
                if online is not None:
                    online.add(people)
                summary.frames += 1
                summary.people += len(people)
                summary.lifted += sum(p["pose_3d"] is not None for p in people)
                if video:
                    stream.add(frame)
                    drawn = writer is not None and smooth != "offline"  # offline: drawn once smoothed, at the end
                    if viewer or drawn:
                        done = beside.add(_video_pictures, f.image, people, viewer, writer if drawn else None,
                                            online is not None)
                        jpegs += [j for j in done if j is not None]
                else:
                    stem = media.output_stem(f)
                    notes = [f"{f.name}: {why}" for name, why in media.truncated if name == f.name]
                    if n_dropped:
                        notes.append(_dropped_note(n_dropped, 1))
                    doc = dict(header, frames=[frame], truncated=f.truncated, warnings=notes)
                    summary.warnings += notes
                    summary.written.append(write_atomic(out / f"{stem}.json", json.dumps(doc)))
                    if pictures:
                        summary.written.append(write_atomic(out / f"{stem}.png", _png(render_people(f.image, people))))
                    if viewer:
                        summary.written.append(write_viewer(doc, [frame_jpeg(f.image)], out / f"{stem}.html"))
                    summary.written += write_motion(doc, out, stem, export)
                bar.update(1)
        jpegs += [j for j in beside.finish() if j is not None]
    except BaseException:  # KeyboardInterrupt too: an earlier <name>.json and <name>.mp4 stay as they were
        beside.abandon()
        if stream is not None:
            stream.abandon()
        if writer is not None:
            writer.discard()
        raise
    finally:
        bar.close()
    notes = getattr(detector, "notes", None)  # optional: a detector of the user's own may lack it
    source_notes = notes() if notes is not None else []  # e.g. a keypoint file of other frames
    try:  # the end of a video: the JSON lands once, complete (smoothed first), then what reads it
        if stream is not None:
            _finish_video(media, out, stream, writer, jpegs, smooth, viewer, export, progress, summary, source_notes)
        else:
            summary.warnings += source_notes
    except BaseException:
        if stream is not None:
            stream.abandon()
        if writer is not None:
            writer.discard()
        raise
    summary.skipped = list(media.skipped)
    return summary


class _InOrder:
    """Calls run one after another in a background thread; :meth:`add` returns the results of
    those done beyond the ``ahead`` still allowed to wait, in the order they were added (and
    raises what one of them raised)."""

    def __init__(self, ahead: int):
        self.ahead, self.pending = ahead, deque()
        self.pool: ThreadPoolExecutor | None = None  # started at the first call

    def add(self, fn: Callable, *args) -> list:
        if self.pool is None:
            self.pool = ThreadPoolExecutor(1, thread_name_prefix="snappose3d-pictures")
        self.pending.append(self.pool.submit(fn, *args))
        return [self._next() for _ in range(len(self.pending) - self.ahead)]

    def finish(self) -> list:
        """The results of every call still waiting."""
        done = [self._next() for _ in range(len(self.pending))]
        self.abandon()
        return done

    def abandon(self) -> None:
        """Drop the calls not started; wait for the one running."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None
        self.pending.clear()

    def _next(self):
        future: Future = self.pending.popleft()
        return future.result()


def _video_pictures(image: np.ndarray, people: list[dict], viewer: bool, writer: VideoWriter | None,
                    smoothed: bool) -> bytes | None:
    """A video frame's viewer JPEG (with ``viewer``) and, with ``writer``, its MP4 frame,
    from one shrink of the frame (the big frame's resize costs most)."""
    from .viewer import frame_jpeg

    small = shrink(image, PICTURE_MAX_SIDE)
    if writer is not None:
        writer.write(render_people(small, people, smoothed=smoothed, image_size=(image.shape[1], image.shape[0])))
    return frame_jpeg(small) if viewer else None


def _dropped_note(people: int, frames: int) -> str:
    return (f"{people} people beyond --max-people not looked at in {frames} frame(s) (each frame's "
            "people_dropped); raise --max-people to find them")


def _png(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"could not encode a {rgb.shape[1]}x{rgb.shape[0]} picture as PNG")
    return buf.tobytes()


def _finish_video(media: Media, out: Path, stream: _JsonStream, writer: VideoWriter | None, jpegs: list[bytes],
                  smooth: str | None, viewer: bool, export: tuple[str, ...], progress: bool, summary: Summary,
                  source_notes: list[str]) -> None:
    """After a video's frame loop, each phase with its own progress bar: the JSON completed and
    read back (when something reads it), smoothed (offline), landed; the viewer; the motion
    files; the MP4 (drawn now when smoothed offline) put in place."""
    from tqdm import tqdm

    from .viewer import write_viewer

    def phase(name: str, total: int | None, unit: str = "step") -> tqdm:
        return tqdm(total=total, desc=f"{media.name}: {name}", unit=unit, disable=not progress)

    fps = media.fps or FALLBACK_FPS
    notes = [f"{name}: {why}" for name, why in media.truncated] + source_notes
    if summary.dropped:
        notes.append(_dropped_note(summary.dropped, summary.frames_dropping))
    summary.warnings += notes
    with phase("JSON", 1) as bar:
        doc = stream.finish({"truncated": bool(media.truncated), "warnings": notes},
                            keep=smooth == "offline" or viewer or bool(export))
        bar.update(1)
    if smooth == "offline":
        with phase("smoothing", len(_tracks(doc)), "track") as bar:
            smooth_offline(doc, fps, bar.update)
        with phase("JSON, smoothed", 1) as bar:
            stream.replace(json.dumps(doc))
            bar.update(1)
    stream.commit()
    summary.written.insert(0, stream.path)
    if viewer:
        with phase("viewer", len(jpegs), "frame") as bar:
            summary.written.append(write_viewer(doc, _counted(jpegs, bar.update), out / f"{media.name}.html"))
    if export:
        with phase("export", len(_tracks(doc)) * len(export), "file") as bar:
            summary.written += write_motion(doc, out, media.name, export, bar.update)
    if writer is None:
        return
    if smooth == "offline":
        # The smoothed poses exist only now, and keeping every frame for them would take the
        # memory of the whole decoded video: the MP4 is drawn from a second decoding instead.
        with phase("MP4, smoothed", len(doc["frames"]), "frame") as bar:
            for f, frame in zip(Media(media.path), doc["frames"]):
                writer.write(render_people(f.image, frame["people"], smoothed=True))
                bar.update(1)
    with phase("MP4", 1) as bar:
        if writer.close():
            summary.written.append(writer.path)
        bar.update(1)


def _counted(items: Iterable, step: Callable[[int], object]) -> Iterator:
    """``items``, calling ``step(1)`` as each is taken (a progress bar for a consumer that reads lazily)."""
    for item in items:
        step(1)
        yield item


def _tracks(doc: dict) -> dict:
    """{track: (F, 17, 3) pose_3d, (F, 17) joint_std, (F, 3) root, (F, 3) root std, [(frame, person)]}
    over the document's frames, NaN where the track was not lifted."""
    n = len(doc["frames"])
    tracks: dict = {}
    for i, frame in enumerate(doc["frames"]):
        for k, p in enumerate(frame["people"]):
            if p["pose_3d"] is None:
                continue
            t = person_number(p, k)
            if t not in tracks:
                tracks[t] = [np.full((n, NUM_JOINTS, 3), np.nan), np.full((n, NUM_JOINTS), np.nan),
                             np.full((n, 3), np.nan), np.full((n, 3), np.nan), []]
            pose, std, root, root_std, where = tracks[t]
            pose[i], std[i] = p["pose_3d"], p["joint_std"]
            root[i], root_std[i] = p["root_camera"], p["root_camera_std"]
            where.append((i, k))
    return tracks


def _rms(std: np.ndarray) -> np.ndarray:
    """(F, 3) per-axis spread -> (F, 1): one noise level for the root's three coordinates."""
    return np.sqrt(np.mean(np.asarray(std) ** 2, axis=-1, keepdims=True))


def smooth_offline(doc: dict, fps: float, step: Callable[[int], object] | None = None) -> None:
    """Add ``pose_3d_smoothed`` and ``root_camera_smoothed`` to every lifted person of a video
    document, each track smoothed over the whole video (in place: the document is ours);
    ``step(1)`` is called after each track."""
    from ..smoothing import smooth

    for pose, std, root, root_std, where in _tracks(doc).values():
        pose_s = smooth(pose, std, fps)
        root_s = smooth(root[:, None], _rms(root_std), fps)[:, 0]
        for i, k in where:
            doc["frames"][i]["people"][k].update(pose_3d_smoothed=_round(pose_s[i], 4),
                                                 root_camera_smoothed=_round(root_s[i], 4))
        if step is not None:
            step(1)


class OnlineTracks:
    """Causal smoothing while a video streams: one filter per track, advanced every frame
    (a frame without the person is a missing measurement)."""

    def __init__(self, fps: float):
        self.fps, self.filters = fps, {}

    def add(self, people: list[dict]) -> None:
        from ..smoothing import OnlineSmoother

        seen = {person_number(p, k): p for k, p in enumerate(people) if p["pose_3d"] is not None}
        for t in set(seen) - set(self.filters):
            self.filters[t] = (OnlineSmoother(self.fps), OnlineSmoother(self.fps))
        for t, (pose_f, root_f) in self.filters.items():
            p = seen.get(t)
            if p is None:
                pose_f.update(np.full((NUM_JOINTS, 3), np.nan), np.full(NUM_JOINTS, np.nan))
                root_f.update(np.full((1, 3), np.nan), np.full(1, np.nan))
                continue
            pose_s = pose_f.update(np.asarray(p["pose_3d"], float), np.asarray(p["joint_std"], float))
            root_s = root_f.update(np.asarray(p["root_camera"], float)[None], _rms(p["root_camera_std"]))
            p.update(pose_3d_smoothed=_round(pose_s, 4), root_camera_smoothed=_round(root_s[0], 4))


def write_motion(doc: dict, out: Path, stem: str, formats: tuple[str, ...],
                 step: Callable[[int], object] | None = None) -> list[Path]:
    """Each lifted person's motion files (``<stem>_track<k>.<ext>``, k the track): the smoothed
    pose and root where the document has them, else the lifted ones, placed in the camera frame;
    ``step(1)`` is called after each file."""
    from .. import motion

    if not formats:
        return []
    written = []
    fps = doc["fps"] or FALLBACK_FPS
    for t, (pose, _, root, _, where) in _tracks(doc).items():
        if "pose_3d_smoothed" in doc["frames"][where[0][0]]["people"][where[0][1]]:
            for i, k in where:
                p = doc["frames"][i]["people"][k]
                pose[i], root[i] = p["pose_3d_smoothed"], p["root_camera_smoothed"]
        for ext in formats:
            path = out / f"{stem}_track{t}.{ext}"
            getattr(motion, f"write_{ext}")(path, pose, fps, root=root)  # each lands whole
            written.append(path)
            if step is not None:
                step(1)
    return written
