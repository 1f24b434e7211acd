"""What ``snappose3d predict`` writes: the JSON document of an input, and the sinks beside it.

A run keeps one document per output JSON (:class:`VideoDocument` streams a video's frames to
``<name>.json.partial``; :class:`ImageDocument` holds one image's) and hands every frame to
each :class:`Sink`: :meth:`Sink.add` while the frames come, :meth:`Sink.finish` with the
completed document (smoothed, where asked), :meth:`Sink.abandon` when the run fails, so that
nothing half-written lands. A new output is a new sink. A video's pictures are drawn in one
background thread (:class:`Beside`) beside the next frames' detection and lifting, from one
shrink of each frame (:class:`Item`); what a sink keeps for its end (the viewer's JPEGs, the
frames of an MP4 drawn once smoothed) is spooled to an anonymous file, not held in memory.
At the end, a video's frames are read back from its JSON one at a time (:class:`Frames`),
never parsed whole: what the end holds is one frame and each track's arrays (:func:`tracks`),
whatever the video's length.
"""
from __future__ import annotations

import json
import struct
import tempfile
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import BinaryIO, NamedTuple, Protocol

import cv2
import numpy as np

from ...figures import PICTURE_MAX_SIDE, person_number, render_people, shrink
from ...files import AtomicFile, write_atomic
from ...skeleton import NUM_JOINTS
from .. import FALLBACK_FPS
from ..media import Frame, VideoWriter
from .viewer import frame_jpeg, write_viewer

# The JPEG quality of an MP4's frames spooled until the smoothed poses are drawn on them.
SPOOL_JPEG_QUALITY = 95


class Item:
    """One frame as the sinks see it: the input frame, its JSON record, and its picture (the
    frame shrunk to PICTURE_MAX_SIDE, made once, when a sink first asks)."""

    def __init__(self, frame: Frame, record: dict):
        self.frame, self.record = frame, record
        self._picture: np.ndarray | None = None

    @property
    def picture(self) -> np.ndarray:
        if self._picture is None:
            self._picture = shrink(self.frame.image, PICTURE_MAX_SIDE)
        return self._picture

    @property
    def image_size(self) -> tuple[int, int]:
        return self.frame.image.shape[1], self.frame.image.shape[0]


def progress_bar(desc: str, total: int | None, unit: str, progress: bool):
    """A tqdm bar for one phase after the frame loop."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=not progress)


class Sink(Protocol):
    def add(self, item: Item) -> None: ...

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        """After the last frame, with the complete document: the files written. A video's
        ``doc["frames"]`` is a :class:`Frames`: iterate it (each pass reads the file again),
        never index it or keep its frames."""

    def abandon(self) -> None:
        """The run failed: remove what this sink started; earlier files stay as they were."""


class Beside:
    """Calls run one after another in a background thread (OpenCV releases the GIL), in the
    order they were added; the calls of at most ``ahead`` frames wait (:meth:`next_frame`),
    and what a call raised is raised in the caller's thread."""

    def __init__(self, ahead: int):
        self.ahead, self.frame = ahead, 0
        self.pending: deque[tuple[int, Future]] = deque()  # (frame, its call)
        self.pool: ThreadPoolExecutor | None = None  # started at the first call

    def add(self, fn: Callable, *args) -> None:
        if self.pool is None:
            self.pool = ThreadPoolExecutor(1, thread_name_prefix="snappose3d-pictures")
        self.pending.append((self.frame, self.pool.submit(fn, *args)))

    def next_frame(self) -> None:
        """The frame's calls are all added: wait for those of frames beyond the ``ahead`` allowed to wait."""
        self.frame += 1
        while self.pending and self.pending[0][0] < self.frame - self.ahead:
            self.pending.popleft()[1].result()

    def finish(self) -> None:
        """Wait for every call."""
        while self.pending:
            self.pending.popleft()[1].result()
        self.abandon()

    def abandon(self) -> None:
        """Drop the calls not started; wait for the one running."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None
        self.pending.clear()


class _Spool:
    """Byte strings kept in an anonymous file beside the outputs (gone with the process),
    read back in the order they came."""

    def __init__(self, folder: Path):
        self.folder, self.fh, self.count = folder, None, 0

    def append(self, data: bytes) -> None:
        if self.fh is None:
            self.fh = tempfile.TemporaryFile(dir=self.folder)
        self.fh.write(struct.pack("<Q", len(data)) + data)
        self.count += 1

    def __iter__(self) -> Iterator[bytes]:
        if self.fh is None:
            return
        self.fh.seek(0)
        for _ in range(self.count):
            (n,) = struct.unpack("<Q", self.fh.read(8))
            yield self.fh.read(n)

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()
            self.fh = None


def _jpeg(rgb: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"could not encode a {rgb.shape[1]}x{rgb.shape[0]} picture as JPEG")
    return buf.tobytes()


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"could not encode a {rgb.shape[1]}x{rgb.shape[0]} picture as PNG")
    return buf.tobytes()


_FRAMES_OPEN = b', "frames": ['  # a video document's first line ends with it


def _head(header: dict) -> bytes:
    """A document's text before its first frame: the ``header`` fields, on the first line."""
    return json.dumps(header)[:-1].encode() + _FRAMES_OPEN


def _frame_line(frame: dict, index: int) -> bytes:
    """The document's text of frame ``index``: a line of its own (after the previous frame's comma)."""
    return ((",\n" if index else "\n") + json.dumps(frame)).encode()


def _frame_of(line: bytes) -> dict:
    """The frame a document's line holds (:func:`_frame_line`'s inverse)."""
    return json.loads(line.rstrip(b",\n"))


def _end(tail: dict) -> bytes:
    """A document's text after its last frame: the frames' close and the ``tail`` fields."""
    return ("\n]" + "".join(f", {json.dumps(k)}: {json.dumps(v)}" for k, v in tail.items()) + "}\n").encode()


def fields(fh: BinaryIO) -> tuple[dict, bool]:
    """A landed document's fields other than its frames, and whether any of its people was
    lifted (has a ``pose_3d``), from ``fh`` open for reading at its start. A video's document
    (:class:`VideoDocument`: a frame a line) is read a line at a time, never parsed whole;
    an image's is one line. Malformed text raises ValueError."""
    first = fh.readline().rstrip(b"\n")
    if not first.endswith(_FRAMES_OPEN):
        doc = json.loads(first + fh.read())
        frames = doc.pop("frames")
        return doc, any(p.get("pose_3d") is not None for f in frames for p in f["people"])
    head, lifted = json.loads(first[:-len(_FRAMES_OPEN)] + b"}"), False
    for line in fh:
        if line.startswith(b"]"):  # the frames' close, then the end's fields (_end)
            return dict(head, **json.loads(b"{" + line[1:].strip().lstrip(b", "))), lifted
        if not lifted and line.strip():
            lifted = any(p.get("pose_3d") is not None for p in _frame_of(line)["people"])
    raise ValueError("the document ends before its frames' close")


class Frames:
    """The ``count`` frames of a finished video document, parsed back from its file one line
    at a time (:func:`_frame_line`) on each pass, in order: a pass holds one frame, not the
    video (a long video's parsed JSON is many times its text). One pass at a time (a new
    pass starts the file over); the file is read through ``fh``, an open handle, which
    follows the file when it lands under its name."""

    def __init__(self, fh: BinaryIO, count: int):
        self.fh, self.count = fh, count

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[dict]:
        self.fh.seek(0)
        self.fh.readline()  # the header's fields
        for _ in range(self.count):
            yield _frame_of(self.fh.readline())


class VideoDocument:
    """A video's JSON written frame by frame (constant memory) to ``<name>.partial``, renamed
    to its name only when complete (:class:`AtomicFile`); an interrupted run leaves an earlier
    ``<name>`` as it was and the ``.partial`` holding what it lifted: a valid JSON document
    after every frame (the frames so far, without the fields that only the end knows,
    ``truncated`` and ``warnings``), each frame and the document's close written in one go
    over the previous close. Finished, its frames are read back from the file (:class:`Frames`)."""

    CLOSE = _end({})

    def __init__(self, path: Path, header: dict):
        self.path, self.header, self.tail, self.n = path, header, {}, 0
        self.file = AtomicFile(path, path.with_name(path.name + ".partial"))
        self.fh = self.file.temporary.open("w+b")  # read back once finished
        self.fh.write(_head(header))
        self.end = self.fh.tell()  # where the document's close begins
        self.fh.write(self.CLOSE)
        self.fh.flush()

    def add(self, frame: dict) -> None:
        text = _frame_line(frame, self.n)
        self.fh.seek(self.end)
        self.fh.write(text + self.CLOSE)
        self.fh.flush()
        self.end += len(text)
        self.n += 1

    def finish(self, tail: dict) -> dict:
        """End the document with the ``tail`` fields (known only at the end), still under its
        temporary name; return it, its frames read back lazily (:class:`Frames`)."""
        self.fh.seek(self.end)
        self.fh.write(_end(tail))
        self.fh.truncate()
        self.fh.flush()
        self.tail = tail
        return self._read_back()

    def replace(self, frames: Iterable[dict], tail: dict | None = None) -> dict:
        """The finished document with new ``frames`` (smoothed, placed in the world frame: in
        order, each written as it comes, so that ``frames`` may read this document's own) and,
        given, a new ``tail``, before it lands: a new file, which replaces the ``.partial``
        only once complete (a failure leaves the ``.partial`` as :meth:`finish` wrote it);
        returned as :meth:`finish` returns it."""
        fh, n = None, 0
        tail = self.tail if tail is None else tail
        try:
            with AtomicFile(self.file.temporary) as tmp:
                fh = tmp.open("w+b")
                fh.write(_head(self.header))
                for n, frame in enumerate(frames, 1):
                    fh.write(_frame_line(frame, n - 1))
                fh.write(_end(tail))
                fh.flush()
        except BaseException:
            if fh is not None:
                fh.close()
            raise
        self.fh.close()
        self.fh, self.n, self.tail = fh, n, tail
        return self._read_back()

    def _read_back(self) -> dict:
        return dict(self.header, frames=Frames(self.fh, self.n), **self.tail)

    def commit(self) -> Path:
        return self.file.commit()

    def close(self) -> None:
        """Stop writing and reading; the file stays (a ``.partial``, unless committed: what was
        lifted is not lost)."""
        if not self.fh.closed:
            self.fh.close()


class ImageDocument:
    """One image's JSON: its frame held until :meth:`commit` writes the file whole."""

    def __init__(self, path: Path, header: dict):
        self.path, self.header, self.frames, self.doc, self.tail = path, header, [], None, {}

    def add(self, frame: dict) -> None:
        self.frames.append(frame)

    def finish(self, tail: dict) -> dict:
        self.tail = tail
        self.doc = dict(self.header, frames=self.frames, **tail)
        return self.doc

    def replace(self, frames: Iterable[dict], tail: dict | None = None) -> dict:
        """The document with new ``frames`` and, given, a new ``tail`` (as :meth:`VideoDocument.replace`)."""
        self.frames = list(frames)
        return self.finish(self.tail if tail is None else tail)

    def commit(self) -> Path:
        return write_atomic(self.path, json.dumps(self.doc))

    def close(self) -> None:
        pass


def world_rotation(doc: dict) -> np.ndarray | None:
    """(3, 3) the rotation from the camera frame to the document's world frame, or None."""
    world = doc.get("world")
    return None if world is None else np.array(world["camera"]["rotation"], dtype=float)


class VideoPictures:
    """``<name>.mp4``: each frame with its people drawn, at the picture's size. Smoothed
    offline (``smoothed_at_end``), the smoothed poses and the world frame exist only at the
    end: the pictures are spooled as JPEGs until then and drawn on once (the 3D upright on the
    floor), so that the video is decoded once. Otherwise each frame is drawn as it comes, beside
    the next frames' detection, its 3D in the camera's orientation (the floor is not known yet)."""

    def __init__(self, path: Path, fps: float, beside: Beside, smoothed_online: bool, smoothed_at_end: bool):
        self.writer, self.beside = VideoWriter(path, fps), beside
        self.smoothed_online, self.smoothed_at_end = smoothed_online, smoothed_at_end
        self.spool = _Spool(path.parent) if smoothed_at_end else None

    def add(self, item: Item) -> None:
        if self.spool is not None:
            self.beside.add(lambda: self.spool.append(_jpeg(item.picture, SPOOL_JPEG_QUALITY)))
        else:
            self.beside.add(lambda: self.writer.write(render_people(
                item.picture, item.record["people"], smoothed=self.smoothed_online, image_size=item.image_size)))

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        if self.spool is not None:
            with progress_bar(f"{Path(doc['source']).stem}: MP4, smoothed", self.spool.count, "frame",
                              progress) as bar:
                for jpeg, frame in zip(self.spool, doc["frames"]):  # the 2D is in the input's px: image_size
                    rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
                    self.writer.write(render_people(rgb, frame["people"], smoothed=True, image_size=frame["image_size"],
                                                    world_rotation=world_rotation(doc)))
                    bar.update(1)
            self.spool.close()
        return [self.writer.path] if self.writer.close() else []

    def abandon(self) -> None:
        self.writer.discard()
        if self.spool is not None:
            self.spool.close()


class Viewer:
    """``<name>.html``, the 3D viewer (:mod:`.viewer`), with each frame's JPEG; a video's are
    made in the background and spooled."""

    def __init__(self, path: Path, beside: Beside | None):
        self.path, self.beside = path, beside
        self.spool = _Spool(path.parent)

    def add(self, item: Item) -> None:
        if self.beside is None:
            self.spool.append(frame_jpeg(item.frame.image))
        else:
            self.beside.add(lambda: self.spool.append(frame_jpeg(item.picture)))

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        try:
            if self.beside is None:  # one image: no phase to show
                return [write_viewer(doc, self.spool, self.path)]
            with progress_bar(f"{Path(doc['source']).stem}: viewer", self.spool.count, "frame", progress) as bar:
                return [write_viewer(doc, _counted(self.spool, bar.update), self.path)]
        finally:
            self.spool.close()

    def abandon(self) -> None:
        self.spool.close()


class Picture:
    """``<stem>.png``: an image with its people drawn, at the picture's size, the 3D upright on
    the floor where the document has a world frame (drawn at the end, from the document)."""

    def __init__(self, path: Path):
        self.path, self.image = path, None

    def add(self, item: Item) -> None:
        self.image = item.frame.image

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        if self.image is None:
            return []
        drawn = render_people(self.image, doc["frames"][0]["people"], world_rotation=world_rotation(doc))
        self.image = None
        return [write_atomic(self.path, _png(drawn))]

    def abandon(self) -> None:
        self.image = None


class Motion:
    """Each lifted person's motion files (``<stem>_track<k>.<ext>``, :func:`write_motion`): the
    tracks, spans and frame the document's ``exported`` record names (:func:`export_plan`)."""

    def __init__(self, out: Path, stem: str, formats: tuple[str, ...], phased: bool):
        self.out, self.stem, self.formats, self.phased = out, stem, formats, phased

    def add(self, item: Item) -> None:
        pass

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        exported = doc["exported"]
        found = tracks(doc, smoothed=True, world=exported["frame"] == "world")
        spans = {e["track"]: (e["first_frame"], e["first_frame"] + e["frames"]) for e in exported["tracks"]}
        with progress_bar(f"{self.stem}: export", len(spans) * len(self.formats), "file",
                          progress and self.phased) as bar:
            return write_motion({t: found[t] for t in spans}, doc["fps"] or FALLBACK_FPS, self.out, self.stem,
                                self.formats, bar.update, frame=exported["frame"], spans=spans)

    def abandon(self) -> None:
        pass


def _counted(items: Iterable, step: Callable[[int], object]) -> Iterator:
    """``items``, calling ``step(1)`` as each is taken (a progress bar for a consumer that reads lazily)."""
    for item in items:
        step(1)
        yield item


class Track(NamedTuple):
    """One person's lifted values over a document's frames, NaN where they were not lifted:
    in the camera frame, or with ``world`` (:func:`tracks`) the world frame's."""

    pose: np.ndarray  # (F, 17, 3) m, root-relative: pose_3d (world: pose_3d_world - root_world)
    std: np.ndarray  # (F, 17) m: joint_std
    root: np.ndarray  # (F, 3) m: root_camera (world: root_world)
    root_std: np.ndarray  # (F, 3) m: root_camera_std (world: root_world_std)
    keypoints: np.ndarray  # (F, 17, 2) px: keypoints_2d
    visible: np.ndarray  # (F, 17) bool: visible (the joints the lifter was given)


# The fields a Track is read from: (pose, root, root spread), lifted and smoothed, in each frame.
_TRACK_FIELDS = {False: (("pose_3d", "root_camera", "root_camera_std"), ("pose_3d_smoothed", "root_camera_smoothed")),
                 True: (("pose_3d_world", "root_world", "root_world_std"),
                        ("pose_3d_world_smoothed", "root_world_smoothed"))}


def tracks(doc: dict, smoothed: bool = False, world: bool = False) -> dict[int, Track]:
    """Each lifted person's :class:`Track` over the document's frames, by track number, read in
    one pass (a video's frames one at a time: :class:`Frames`); with ``smoothed``, the
    smoothed pose and root where a person has them; with ``world``, the world frame's fields
    (``pose_3d_world``, ``root_world``: a document with a world frame)."""
    frames = doc["frames"]
    n = len(frames)
    (pose_key, root_key, std_key), (pose_s, root_s) = _TRACK_FIELDS[world]
    out: dict[int, Track] = {}
    for i, frame in enumerate(frames):
        for k, p in enumerate(frame["people"]):
            if p["pose_3d"] is None:
                continue
            t = person_number(p, k)
            if t not in out:
                out[t] = Track(np.full((n, NUM_JOINTS, 3), np.nan), np.full((n, NUM_JOINTS), np.nan),
                               np.full((n, 3), np.nan), np.full((n, 3), np.nan), np.full((n, NUM_JOINTS, 2), np.nan),
                               np.zeros((n, NUM_JOINTS), bool))
            keys = (pose_s, root_s) if smoothed and pose_s in p else (pose_key, root_key)
            pose, root = np.array(p[keys[0]], dtype=float), np.array(p[keys[1]], dtype=float)
            out[t].pose[i], out[t].root[i] = (pose - root if world else pose), root
            out[t].std[i], out[t].root_std[i] = p["joint_std"], p[std_key]
            out[t].keypoints[i] = np.array(p["keypoints_2d"], dtype=float)
            out[t].visible[i] = p["visible"]
    return out


def export_plan(found: dict[int, Track], min_frames: int, frame: str) -> dict:
    """Which tracks of ``found`` (:func:`tracks`) to export, as the document's ``exported``
    record: each trimmed to the frames it covers (its first to its last lifted frame), those
    covering fewer than ``min_frames`` skipped; ``frame`` the frame they are written in
    ("world" or "camera"). ``tracks`` and ``skipped`` list ``{"track", "first_frame" (the
    frame's place in the document), "frames"}``."""
    kept, skipped = [], []
    for t, track in found.items():
        lifted = np.flatnonzero(np.isfinite(track.pose).any(axis=(1, 2)))
        span = {"track": t, "first_frame": int(lifted[0]), "frames": int(lifted[-1] - lifted[0] + 1)}
        (kept if span["frames"] >= min_frames else skipped).append(span)
    return {"frame": frame, "min_frames": min_frames, "tracks": kept, "skipped": skipped}


def write_motion(found: dict[int, Track], fps: float, out: Path, stem: str, formats: tuple[str, ...],
                 step: Callable[[int], object] | None = None, frame: str = "camera",
                 spans: dict[int, tuple[int, int]] | None = None) -> list[Path]:
    """Each track's motion files (``<stem>_track<k>.<ext>``, k the track) at ``fps``, its pose
    and root (:func:`tracks`) placed in ``frame`` ("camera", or "world" for tracks read with
    ``world``); ``spans`` (track -> (first, stop) frames) trims each track to those frames
    (None: all); ``step(1)`` is called after each file."""
    from ... import motion

    written = []
    for t, track in found.items():
        first, stop = spans[t] if spans is not None else (0, len(track.pose))
        for ext in formats:
            path = out / f"{stem}_track{t}.{ext}"
            extra = {} if ext == "bvh" else {"first_frame": first}  # a BVH has no time of its own
            getattr(motion, f"write_{ext}")(path, track.pose[first:stop], fps, root=track.root[first:stop],
                                            frame=frame, **extra)  # each lands whole
            written.append(path)
            if step is not None:
                step(1)
    return written
