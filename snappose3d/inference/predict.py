"""``snappose3d predict``: an image, a folder of images or a video -> 3D poses, a JSON, pictures.

Frames are lifted independently (single-frame, no temporal window) and streamed. For each
input, ``<out>/<name>.json`` follows ``predict.schema.json`` (beside this file): per frame,
per person, the 2D keypoints (px), their visibility, the aggregated 3D pose and the H
hypotheses (metres, camera frame, root-relative), the per-joint spread, the confidence, and
where the root is in the camera frame; at its end, the floor under the people and the world
frame it gives (:mod:`snappose3d.world`: the floor at z = 0, z up; a video's floor from all
its frames and people, which assumes a static camera; an image's from its people standing on
it), and every lifted person's pose and root in it (``pose_3d_world``, ``root_world``, their
spread); where no floor is found, ``world`` is null, those fields too, and a warning says why.
Beside it: ``<name>.png`` per image or ``<name>.mp4`` for a video (pictures), ``<name>.html``
(the 3D viewer), and on request the smoothed poses of a video (in the JSON) and each person's
motion files (:mod:`snappose3d.motion`), in the world frame by default.
"""
from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import checks
from ..camera import ASSUMED_FOV_DEG
from ..checks import InputError
from ..figures import person_number
from ..files import FolderLock
from ..skeleton import JOINT_NAMES, VISIBLE_THRESHOLD
from . import DEFAULT_BATCH_FRAMES, DEFAULT_EXPORT_MIN_FRAMES, DEFAULT_HYPOTHESES, DEFAULT_STEPS, FALLBACK_FPS
from ..floor import Floor, FloorError, foot_speed
from ..world import WorldFrame, estimate_floor
from .api import (RECORD_DECIMALS, RECORD_UNITS, WORLD_SMOOTHED_UNITS, WORLD_UNITS, Sampling, SnapPose3D, json_values,
                  lift_each, world_record)
from .detection.detect import Detector, Person
from .media import Frame, Media
from .outputs.sinks import (Beside, ImageDocument, Item, Motion, Picture, Sink, Track, VideoDocument, VideoPictures, Viewer,
                    export_plan, progress_bar, tracks)

FORMAT = "snappose3d.predict/1"
SCHEMA_PATH = Path(__file__).with_name("predict.schema.json")
UNITS = {"track": "id, the same for the same person across a video's frames",
         "keypoints_2d": "px", "box": "px (x0, y0, x1, y1)", "time_s": "s", **RECORD_UNITS,
         "pose_3d_smoothed": "m, as pose_3d (scaled by root_floor's scale where the person has one), smoothed "
                             "over time",
         "root_camera_smoothed": "m, the root smoothed over time (root_floor's where the person has one)",
         "root_floor": "the person placed on the floor where there is a world frame: scale, the factor the "
                       "person (pose_3d and root alike) is scaled by about the camera to stand on it (the track's "
                       "size fitted with the floor to its contacts; it keeps their 2D); root_camera and "
                       "root_camera_std (m, camera frame), the root so scaled; sized_by_floor, whether the floor "
                       "gave the factor: in a video the track's contacts, or for a track with none its lower "
                       "ankle's median height (else 1)",
         **WORLD_UNITS, **WORLD_SMOOTHED_UNITS}
SMOOTHING = ("offline", "online")
Intrinsics = tuple[tuple[float, float], tuple[float, float]]  # ((fx, fy), (cx, cy)) px
EXPORTS = ("bvh", "trc", "csv")
EXPORT_FRAMES = ("world", "camera")  # the frame of the motion files; world where the floor was found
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
    unfitted: int = 0  # boxes of people where no pose was found, over every frame
    frames_unfitted: int = 0  # frames that had such boxes

    def count(self, frame: dict) -> None:
        """Add one frame's record."""
        self.frames += 1
        self.people += len(frame["people"])
        self.lifted += sum(p["pose_3d"] is not None for p in frame["people"])
        self.dropped += frame["people_dropped"]
        self.frames_dropping += frame["people_dropped"] > 0
        self.unfitted += len(frame["people_unfitted"])
        self.frames_unfitted += bool(frame["people_unfitted"])


def _dropped_note(people: int, frames: int) -> str:
    return (f"{people} people beyond --max-people not looked at in {frames} frame(s) (each frame's "
            "people_dropped); raise --max-people to find them")


def _unfitted_note(boxes: int, frames: int) -> str:
    return (f"{boxes} box(es) in {frames} frame(s) looked like a person but no pose was found there (each "
            "frame's people_unfitted): someone dark, small, cut by the frame or half behind someone else is "
            "missing from the output, or the box holds no one")


def _detector_notes(frame: dict) -> list[str]:
    """What one image's frame says of the people the detector did not return."""
    notes = [_dropped_note(frame["people_dropped"], 1)] if frame["people_dropped"] else []
    return notes + ([_unfitted_note(len(frame["people_unfitted"]), 1)] if frame["people_unfitted"] else [])


def lift_people(model: SnapPose3D, people: list[Person], image_size: tuple[int, int], sampling: Sampling,
                min_visibility: float = VISIBLE_THRESHOLD, images: list[np.ndarray] | None = None) -> list[dict]:
    """The JSON records of ``people`` (one frame or several of one size), lifted in one batch
    with the checked ``sampling`` options (:meth:`SnapPose3D.check_options`, whose intrinsics
    place the roots; without them, an assumed field of view); ``images`` (one RGB frame per
    person) feed a model with the image branch. Joints scoring below ``min_visibility``, or 0
    (no position), are hidden from the lifter; a person hiding more joints than the model
    takes, or whose keypoints the lifter refuses (:class:`InputError`, e.g. far outside the
    image), is recorded with ``pose_3d`` null and a note. Any other error stops the run."""
    intrinsics = sampling.intrinsics
    lift = functools.partial(model.lift, image_size=image_size, hypotheses=sampling.hypotheses, steps=sampling.steps,
                             aggregation=sampling.aggregation, seed=sampling.seed, intrinsics=intrinsics,
                             test_flip=sampling.test_flip)
    if intrinsics is not None:  # the camera's fault, not a person's: the run stops here
        checks.focal_for_image(intrinsics[0], image_size)
        checks.principal_point_in_image(intrinsics[1], image_size)
    records, liftable = [], []
    for p in people:
        visible = (p.scores >= min_visibility) & (p.scores > 0)
        rec = {"track": p.track,
               "box": json_values(p.box, 1), "keypoints_2d": json_values(p.keypoints, 1),
               "keypoint_scores": json_values(p.scores, 3),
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
        groups = [(liftable, lift(k2d, visible=vis, images=frames))]
    except InputError:
        # Someone's keypoints are refused: lift each person alone, so that the others still come out.
        groups = []
        for i, res in zip(liftable, lift_each(lift, k2d, vis, frames)):
            if isinstance(res, InputError):
                records[i]["note"] = f"not lifted: {res}"
            else:
                groups.append(([i], res))
    for indices, res in groups:
        for n, i in enumerate(indices):
            records[i].update(res.record(n))
    return records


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
            smooth: str | None = None, export: tuple[str, ...] = (), viewer: bool = True,
            export_frame: str = "world", export_min_frames: int = DEFAULT_EXPORT_MIN_FRAMES,
            test_flip: bool = True) -> Summary:
    """Detect, lift and write every frame of ``media`` into ``out``. ``batch_frames`` video
    frames are lifted together (throughput; the hypotheses then depend on the batching, so
    the same seed and batch size give the same output). A frame without a person is
    recorded with an empty ``people`` list. ``intrinsics`` ((fx, fy), (cx, cy)) px place the
    roots in the camera frame (without them: ``ASSUMED_FOV_DEG``). ``smooth`` ("offline" or
    "online", videos only) adds each track's smoothed pose and root (:mod:`snappose3d.smoothing`,
    driven by the hypotheses' spread); ``export`` (some of ``EXPORTS``) writes each person's
    motion files, in ``export_frame`` (EXPORT_FRAMES; "world" falls back to the camera frame,
    said, where no floor is found), each track trimmed to the frames it covers and, in a
    video, skipped (said) where that is fewer than ``export_min_frames``; ``viewer`` writes
    ``<name>.html``. Every file lands whole (through a temporary
    name, or ``<name>.json.partial`` for a video's JSON while it streams) and ``out`` is locked
    for the run (:class:`snappose3d.files.FolderLock`)."""
    opts = options(hypotheses=hypotheses, steps=steps, seed=seed, aggregation=aggregation, batch_frames=batch_frames,
                   pictures=pictures, progress=progress, min_visibility=min_visibility, intrinsics=intrinsics,
                   smooth=smooth, export=export, viewer=viewer, export_frame=export_frame,
                   export_min_frames=export_min_frames, test_flip=test_flip)
    check_media(opts, media)
    out = Path(out)
    with FolderLock(out):  # one run at a time into a folder: a second fails here, before writing
        return predict_locked(media, out, model, detector, opts)


def check_media(opts: Options, media: Media) -> None:
    """Refuse options the input cannot take: smoothing needs a video."""
    if opts.smooth is not None and media.kind != "video":
        raise InputError("smoothing follows people over time: it needs a video")


def check_calibration(source: Path, calibrated: tuple[float, float] | None) -> None:
    """Refuse intrinsics calibrated for (w, h) px images on an input of another size (its first
    frame, from a reader of its own: the run's keeps its own record of what it reads)."""
    probe = next(iter(Media(source)), None) if calibrated is not None else None
    if probe is None:
        return
    h, w = probe.image.shape[:2]
    if (w, h) != tuple(calibrated):
        raise InputError(f"the calibration is for {calibrated[0]:g} x {calibrated[1]:g} px images, {source} is "
                         f"{w} x {h}: its intrinsics would place people wrongly (calibrate at this size, or scale "
                         "fx, fy, cx, cy)")


def options(*, hypotheses: int = DEFAULT_HYPOTHESES, steps: int = DEFAULT_STEPS, seed: int = 0,
            aggregation: str = "median", batch_frames: int = DEFAULT_BATCH_FRAMES, pictures: bool = True,
            progress: bool = True, min_visibility: float = VISIBLE_THRESHOLD, intrinsics: Intrinsics | None = None,
            smooth: str | None = None, export: tuple[str, ...] = (), viewer: bool = True,
            export_frame: str = "world", export_min_frames: int = DEFAULT_EXPORT_MIN_FRAMES,
            test_flip: bool = True) -> Options:
    """:func:`predict`'s options, checked once (lift_people takes an InputError from lift as
    the person's fault, so the options must be right before it)."""
    sampling = SnapPose3D.check_options(hypotheses, steps, seed, aggregation, intrinsics, test_flip)
    if smooth is not None and smooth not in SMOOTHING:
        raise InputError(f"smooth must be one of {', '.join(SMOOTHING)}, got {smooth!r}")
    unknown = sorted(set(export) - set(EXPORTS))
    if unknown:
        raise InputError(f"unknown export format {', '.join(unknown)}; known: {', '.join(EXPORTS)}")
    if export_frame not in EXPORT_FRAMES:
        raise InputError(f"export_frame must be one of {', '.join(EXPORT_FRAMES)}, got {export_frame!r}")
    return Options(sampling, checks.count("batch_frames", batch_frames), min_visibility, smooth, tuple(export),
                   pictures, viewer, progress, export_frame, checks.count("export_min_frames", export_min_frames))


@dataclass(frozen=True)
class Options:
    """A predict run's checked options (see :func:`predict`)."""

    sampling: Sampling
    batch_frames: int
    min_visibility: float
    smooth: str | None
    export: tuple[str, ...]
    pictures: bool
    viewer: bool
    progress: bool
    export_frame: str = "world"
    export_min_frames: int = DEFAULT_EXPORT_MIN_FRAMES

    def header(self, media: Media, model: SnapPose3D) -> dict:
        """The document's fields before its frames."""
        return options_header(self, media.source, "video" if media.kind == "video" else "image", model.identity,
                              media.fps)


def options_header(opts: Options, source: str | Path, kind: str, identity: dict[str, str],
                   fps: float | None = None) -> dict:
    """A document's fields before its frames, for ``source`` of ``kind`` ("video" or "image"),
    made by the model of ``identity`` (:attr:`SnapPose3D.identity`)."""
    s, intrinsics = opts.sampling, opts.sampling.intrinsics
    return {"format": FORMAT, "source": str(source), "kind": kind, "fps": fps, "joint_names": list(JOINT_NAMES),
            "units": UNITS, "hypotheses": s.hypotheses, "steps": s.steps, "seed": s.seed, "test_flip": s.test_flip,
            "aggregation": s.aggregation,
            "visibility_threshold": opts.min_visibility, **identity, "smoothing": opts.smooth,
            "intrinsics": None if intrinsics is None else dict(zip(("fx", "fy", "cx", "cy"),
                                                                map(float, [*intrinsics[0], *intrinsics[1]]))),
            # Without intrinsics the roots (and models whose input needs them) assume this field of
            # view (degrees, along the longer side).
            "assumed_fov_deg": ASSUMED_FOV_DEG if intrinsics is None else None,
            "export": export_request(opts, kind == "video")}


def export_request(opts: Options, video: bool) -> dict | None:
    """The motion files ``opts`` ask for, as the document's ``export`` field: their formats,
    frame and minimum length (a video's; an image's people are one frame each), or None."""
    if not opts.export:
        return None
    return {"formats": list(opts.export), "frame": opts.export_frame, "min_frames": opts.export_min_frames if video else 1}


def predict_locked(media: Media, out: Path, model: SnapPose3D, detector: Detector, opts: Options) -> Summary:
    """:func:`predict` with checked ``opts``, ``out``'s lock held by the caller (a batch's
    workers write into their parent's folder). The stages: detection and lifting of each batch
    of frames, causal smoothing (online), the outputs of each frame; after the last frame,
    offline smoothing and each output's end."""
    from tqdm import tqdm

    summary = Summary()
    header = opts.header(media, model)
    video = media.kind == "video"
    fps = media.fps or FALLBACK_FPS
    beside = Beside(max(PICTURES_AHEAD, opts.batch_frames))  # a video's pictures, made in the background
    online = OnlineTracks(fps) if opts.smooth == "online" else None
    outputs = _Outputs(out, media.name, header, opts, fps, beside) if video else None
    bar = tqdm(total=media.frame_count, desc=media.name, unit="frame", disable=not opts.progress or not video)
    try:
        for batch in _batches(media, opts.batch_frames if video else 1):
            for f, people, said in _detect_and_lift(batch, model, detector, opts):
                frame = {"index": f.index, "name": f.name, "time_s": f.time_s,
                         "image_size": [f.image.shape[1], f.image.shape[0]], "people": people, **said}
                summary.count(frame)
                if online is not None:
                    online.add(people)
                if video:
                    outputs.add(f, frame)
                else:  # each image is an input of its own, written whole before the next
                    image = _Outputs(out, media.output_stem(f), header, opts, fps)
                    notes = [f"{f.name}: {why}" for name, why in media.truncated if name == f.name]
                    notes += _detector_notes(frame)
                    image.add(f, frame)
                    summary.written += image.finish({"truncated": f.truncated, "warnings": notes}, False)
                    summary.warnings += notes + image.notes
                bar.update(1)
        beside.finish()
    except BaseException:  # KeyboardInterrupt too: an earlier <name>.json and <name>.mp4 stay as they were
        beside.abandon()
        if outputs is not None:
            outputs.abandon()
        raise
    finally:
        bar.close()
    notes = getattr(detector, "notes", None)  # optional: a detector of the user's own may lack it
    source_notes = notes() if notes is not None else []  # e.g. a keypoint file of other frames
    if outputs is None:
        summary.warnings += source_notes
    else:  # the end of a video: the JSON lands once, complete (smoothed first), then what reads it
        notes = [f"{name}: {why}" for name, why in media.truncated] + source_notes
        if summary.dropped:
            notes.append(_dropped_note(summary.dropped, summary.frames_dropping))
        if summary.unfitted:
            notes.append(_unfitted_note(summary.unfitted, summary.frames_unfitted))
        summary.warnings += notes
        summary.written += outputs.finish({"truncated": bool(media.truncated), "warnings": notes}, opts.progress)
        summary.warnings += outputs.notes
    summary.skipped = list(media.skipped)
    return summary


def _detect_and_lift(batch: list[Frame], model: SnapPose3D, detector: Detector,
                     opts: Options) -> list[tuple[Frame, list[dict], dict]]:
    """Each frame of ``batch`` (one image, or frames of one video, which share their size)
    with its people's records, lifted in one batch, and what the detector says of the people
    it did not return: ``people_dropped``, beyond its limit, and ``people_unfitted``, boxes
    [x0, y0, x1, y1 px, score] where it found no pose. Counted, never silent."""
    found, said = [], []
    for f in batch:
        found.append(detector(f.image, f.index, f.name))
        unfitted = getattr(detector, "unfitted", [])  # optional: a detector of the user's own may lack it
        said.append({"people_dropped": detector.dropped,
                     "people_unfitted": [[round(float(v), 1) for v in b[:4]] + [round(float(b[4]), 3)]
                                         for b in unfitted]})
    size = (batch[0].image.shape[1], batch[0].image.shape[0])
    records = lift_people(model, [p for ps in found for p in ps], size, opts.sampling, opts.min_visibility,
                          [f.image for f, ps in zip(batch, found) for _ in ps])
    out = []
    for f, ps, frame_said in zip(batch, found, said):
        out.append((f, records[:len(ps)], frame_said))
        records = records[len(ps):]
    return out


class _Outputs:
    """One input's document (``<stem>.json``) and its sinks, as ``opts`` asks: the MP4 or PNG,
    the viewer, the motion files; ``beside`` draws a video's pictures (None: an image's,
    drawn at once). Smoothed offline, the document is smoothed before it lands."""

    def __init__(self, out: Path, stem: str, header: dict, opts: Options, fps: float, beside: Beside | None = None):
        video = beside is not None
        self.stem, self.fps, self.video, self.beside = stem, fps, video, beside
        self.smooth = opts.smooth if video else None
        self.export = export_request(opts, video)  # the motion files asked for (None: none)
        self.notes: list[str] = []  # what the end found to say (no floor, tracks too short): in the JSON too
        self.document = (VideoDocument if video else ImageDocument)(out / f"{stem}.json", header)
        self.sinks: list[Sink] = []
        if opts.viewer:
            self.sinks.append(Viewer(out / f"{stem}.html", beside))
        if opts.export:
            self.sinks.append(Motion(out, stem, opts.export, phased=video))
        if opts.pictures and video:  # the MP4 lands last: drawn at the end when smoothed offline
            self.sinks.append(VideoPictures(out / f"{stem}.mp4", fps, beside, smoothed_online=self.smooth == "online",
                                            smoothed_at_end=self.smooth == "offline"))
        elif opts.pictures:
            self.sinks.insert(0, Picture(out / f"{stem}.png"))

    def add(self, frame: Frame, record: dict) -> None:
        self.document.add(record)
        item = Item(frame, record)
        for sink in self.sinks:
            sink.add(item)
        if self.beside is not None:
            self.beside.next_frame()

    def finish(self, tail: dict, progress: bool) -> list[Path]:
        """The document completed with ``tail``, smoothed (offline), placed in the world frame
        (:func:`world_frame`; its fields and what it found to say, :attr:`notes`, join the
        tail), its motion files planned (:func:`.sinks.export_plan`), landed; then each sink's
        end, each a phase with its own progress bar: the files written, the document first.
        A video's document comes back with its frames read from its file (:class:`.sinks.Frames`),
        so that what this holds is one frame and each track's arrays, not the video's JSON."""
        try:
            with progress_bar(f"{self.stem}: JSON", 1, "step", progress and self.video) as bar:
                doc = self.document.finish(tail)
                bar.update(1)
            found = tracks(doc)
            frames = doc["frames"]
            world, why = world_frame(found, self.video, self.fps)
            found = found if world is None else scaled_tracks(found, world.floor)
            if self.smooth == "offline":  # a video's planted feet held still on its floor
                floor = world.floor if world is not None and self.video else None
                with progress_bar(f"{self.stem}: smoothing", len(found), "track", progress) as bar:
                    frames = with_smoothed(frames, smooth_offline(found, self.fps, bar.update, floor))
            self.notes = [why] if why else []
            tail = dict(tail, world=None if world is None else world.record(
                "video: all frames' people (a static camera assumed)" if self.video else "image: its people"))
            if self.export is not None:
                frame = self.export["frame"] if world is not None else "camera"
                plan = export_plan(found, self.export["min_frames"], frame)
                self.notes += [f"track {e['track']} not exported: it covers {e['frames']} frame(s), fewer than "
                               f"{plan['min_frames']} (--export-min-frames)" for e in plan["skipped"]]
                if frame != self.export["frame"]:
                    self.notes.append("motion files in the camera frame: there is no world frame")
                tail["exported"] = plan
            tail["warnings"] = list(tail["warnings"]) + self.notes
            steps = "smoothed, world frame" if self.smooth == "offline" else "world frame"
            with progress_bar(f"{self.stem}: JSON, {steps}", 1, "step", progress and self.video) as bar:
                doc = self.document.replace(with_world(frames, world), tail)
                bar.update(1)
            written = [self.document.commit()]
            for sink in self.sinks:
                written += sink.finish(doc, progress)
        except BaseException:
            self.abandon()
            raise
        self.document.close()  # the sinks have read it
        return written

    def abandon(self) -> None:
        self.document.close()
        for sink in self.sinks:
            sink.abandon()


def world_frame(found: dict[int, Track], video: bool, fps: float) -> tuple[WorldFrame | None, str | None]:
    """The world frame of a document's lifted people (``found``: :func:`.sinks.tracks`, the
    camera frame), from the floor under them (:func:`world.estimate_floor`: a video's over all
    its frames and people, a static camera assumed, the feet's image speed from their 2D at
    ``fps``; an image's people), or None and why (a warning for the document; None where no
    one was lifted: there is nothing to place)."""
    if not found:
        return None, None
    pose = np.concatenate([t.pose + t.root[:, None] for t in found.values()])
    speed = np.concatenate([_track_foot_speed(t, fps) for t in found.values()]) if video else None
    who = np.repeat(list(found), [len(t.pose) for t in found.values()])  # each track's size freed
    try:
        return WorldFrame.from_floor(estimate_floor(pose, video, speed, who)), None
    except FloorError as exc:
        return None, (f"no world frame: the floor could not be found ({exc}); pose_3d_world and root_world are "
                      "null and the outputs are in the camera frame")


def _track_foot_speed(track: Track, fps: float) -> np.ndarray:
    """(F, 2) image speed of the track's ankles (:func:`floor.foot_speed`) over the frames it
    covers, whose first and last are its ends (a window reaching past them uses the frames
    it has), NaN outside them."""
    speed = np.full((len(track.keypoints), 2), np.nan)
    lifted = np.flatnonzero(np.isfinite(track.pose).any(axis=(1, 2)))
    span = slice(lifted[0], lifted[-1] + 1)
    with np.errstate(divide="ignore", invalid="ignore"):  # a 2D pose of no height: no speed (NaN), no contact
        speed[span] = foot_speed(track.keypoints[span], fps)
    return speed


def scaled_tracks(found: dict[int, Track], floor: Floor) -> dict[int, Track]:
    """The tracks on the ``floor`` their contacts helped fit, each person's size freed
    (:func:`floor.fit_floor`'s groups, labelled by track number): a person lifted too large
    by some factor stands too far by it, so the whole person, pose, root and their spreads,
    is scaled about the camera by their fitted factor (:attr:`floor.Floor.scales`; 1 for a
    track with no contact). One factor a track, as a person's size does not change over a
    video: their planted feet land on the floor, their 2D is unchanged."""
    scales = floor.scales or {}
    return {t: tr._replace(pose=tr.pose * s, std=tr.std * s, root=tr.root * s, root_std=tr.root_std * s)
            for t, tr in found.items() for s in (scales.get(t, 1.0),)}


def with_world(frames: Iterable[dict], world: WorldFrame | None) -> Iterator[dict]:
    """A document's ``frames``, each person given the world-frame fields of ``world``
    (:func:`.api.world_record`: null without a world frame), placed from ``root_floor``: the
    person scaled by their track's factor where the floor was fitted by track
    (:func:`scaled_tracks`); one frame at a time."""
    scales = None if world is None else world.floor.scales
    for frame in frames:
        for k, p in enumerate(frame["people"]):
            p["root_floor"] = None
            if scales is not None and p["pose_3d"] is not None:
                t = person_number(p, k)
                s = scales.get(t, 1.0)
                p["root_floor"] = {"root_camera": json_values(np.multiply(p["root_camera"], s), RECORD_DECIMALS),
                                   "root_camera_std": json_values(np.multiply(p["root_camera_std"], s),
                                                                  RECORD_DECIMALS),
                                   "scale": round(s, 6), "sized_by_floor": t in scales}
            p.update(world_record(p, world))
        yield frame


def smooth_offline(found: dict[int, Track], fps: float, step: Callable[[int], object] | None = None,
                   floor: Floor | None = None) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Each track's pose (F, 17, 3) and root (F, 3) smoothed over the whole video (``found``:
    :func:`tracks`, the camera frame), by track number; ``step(1)`` is called after each
    track. With the ``floor`` of a static camera, a foot planted on it is held still
    (:func:`.contacts.smooth_with_contacts`, its contacts found from the floor and the
    ankles' image speed): the root moves so that the planted ankle does not."""
    from ..contacts import image_foot_speed, smooth_planted, smooth_with_contacts

    out = {}
    for t, track in found.items():
        if floor is None:  # the plain smoother: no feet held
            out[t] = smooth_planted(track.pose, track.std, track.root, track.root_std, fps, None)
        else:
            held = smooth_with_contacts(track.pose, track.std, track.root, track.root_std, fps, floor,
                                        speed=image_foot_speed(track.keypoints, fps, track.visible))
            out[t] = held.pose, held.root
        if step is not None:
            step(1)
    return out


def with_smoothed(frames: Iterable[dict], smoothed: dict[int, tuple[np.ndarray, np.ndarray]]) -> Iterator[dict]:
    """A video's ``frames`` (all, in order), each lifted person given ``pose_3d_smoothed`` and
    ``root_camera_smoothed`` from its track's ``smoothed`` pose and root (:func:`smooth_offline`),
    one frame at a time."""
    for i, frame in enumerate(frames):
        for k, p in enumerate(frame["people"]):
            if p["pose_3d"] is not None:
                pose_s, root_s = smoothed[person_number(p, k)]
                p.update(pose_3d_smoothed=json_values(pose_s[i], RECORD_DECIMALS),
                         root_camera_smoothed=json_values(root_s[i], RECORD_DECIMALS))
        yield frame


class OnlineTracks:
    """Causal smoothing while a video streams: one :class:`.contacts.OnlinePlanted` per track,
    advanced every frame (a frame without the person is a missing measurement), a foot
    planted on the floor fitted from the frames so far (:class:`.world.OnlineFloor`, a static
    camera assumed) held still."""

    def __init__(self, fps: float):
        from ..world import OnlineFloor

        self.fps, self.tracks, self.floor = fps, {}, OnlineFloor(fps)

    def add(self, people: list[dict]) -> None:
        from ..contacts import OnlinePlanted

        seen = {person_number(p, k): p for k, p in enumerate(people) if p["pose_3d"] is not None}
        floor = self.floor.add({t: (np.add(p["pose_3d"], p["root_camera"]), np.asarray(p["keypoints_2d"], float))
                                for t, p in seen.items()})
        scales = (floor.scales if floor is not None else None) or {}
        for t in set(seen) - set(self.tracks):
            self.tracks[t] = OnlinePlanted(self.fps)
        for t, track in self.tracks.items():
            p = seen.get(t)
            if p is None:
                track.missing()
                continue
            step = track.update(p["pose_3d"], p["joint_std"], p["root_camera"], p["root_camera_std"],
                                p["keypoints_2d"], np.asarray(p["visible"], bool), floor, scales.get(t, 1.0))
            p.update(pose_3d_smoothed=json_values(step.pose, RECORD_DECIMALS),
                     root_camera_smoothed=json_values(step.root, RECORD_DECIMALS))
