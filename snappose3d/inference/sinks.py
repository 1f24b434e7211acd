"""What ``snappose3d predict`` writes: the JSON document of an input, and the sinks beside it.

A run keeps one document per output JSON (:class:`VideoDocument` streams a video's frames to
``<name>.json.partial``; :class:`ImageDocument` holds one image's) and hands every frame to
each :class:`Sink`: :meth:`Sink.add` while the frames come, :meth:`Sink.finish` with the
completed document (smoothed, where asked), :meth:`Sink.abandon` when the run fails, so that
nothing half-written lands. A new output is a new sink. A video's pictures are drawn in one
background thread (:class:`Beside`) beside the next frames' detection and lifting, from one
shrink of each frame (:class:`Item`); what a sink keeps for its end (the viewer's JPEGs, the
frames of an MP4 drawn once smoothed) is spooled to an anonymous file, not held in memory.
"""
from __future__ import annotations

import json
import struct
import tempfile
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from ..figures import PICTURE_MAX_SIDE, person_number, render_people, shrink
from ..files import AtomicFile, write_atomic
from ..skeleton import NUM_JOINTS
from . import FALLBACK_FPS
from .media import Frame, VideoWriter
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
    keeps_document: bool  # whether finish reads the whole document (a video's JSON is then parsed back)

    def add(self, item: Item) -> None: ...

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        """After the last frame, with the complete document: the files written."""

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


class VideoDocument:
    """A video's JSON written frame by frame (constant memory) to ``<name>.partial``, renamed
    to its name only when complete (:class:`AtomicFile`); an interrupted run leaves an earlier
    ``<name>`` as it was and the ``.partial`` holding what it lifted: a valid JSON document
    after every frame (the frames so far, without the fields that only the end knows,
    ``truncated`` and ``warnings``), each frame and the document's close written in one go
    over the previous close."""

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

    def finish(self, tail: dict, keep: bool) -> dict | None:
        """End the document with the ``tail`` fields (known only at the end), still under its
        temporary name; with ``keep``, return it parsed (what smoothing and the sinks read)."""
        self.fh.seek(self.end)
        self.fh.write(("\n]" + "".join(f", {json.dumps(k)}: {json.dumps(v)}" for k, v in tail.items())
                       + "}\n").encode())
        self.fh.truncate()
        self.fh.close()
        return json.loads(self.file.temporary.read_text()) if keep else None

    def replace(self, doc: dict) -> None:
        """The finished document's new content (smoothed), before it lands."""
        self.file.temporary.write_text(json.dumps(doc))

    def commit(self) -> Path:
        return self.file.commit()

    def abandon(self) -> None:
        """Stop, keeping the ``.partial`` (what was lifted is not lost)."""
        if not self.fh.closed:
            self.fh.close()


class ImageDocument:
    """One image's JSON: its frame held until :meth:`commit` writes the file whole."""

    def __init__(self, path: Path, header: dict):
        self.path, self.header, self.frames, self.doc = path, header, [], None

    def add(self, frame: dict) -> None:
        self.frames.append(frame)

    def finish(self, tail: dict, keep: bool = True) -> dict:
        self.doc = dict(self.header, frames=self.frames, **tail)
        return self.doc

    def replace(self, doc: dict) -> None:
        self.doc = doc

    def commit(self) -> Path:
        return write_atomic(self.path, json.dumps(self.doc))

    def abandon(self) -> None:
        pass


class VideoPictures:
    """``<name>.mp4``: each frame with its people drawn, at the picture's size. Smoothed
    offline (``smoothed_at_end``), the smoothed poses exist only at the end: the pictures are
    spooled as JPEGs until then and drawn on once, so that the video is decoded once."""

    def __init__(self, path: Path, fps: float, beside: Beside, smoothed_online: bool, smoothed_at_end: bool):
        self.writer, self.beside = VideoWriter(path, fps), beside
        self.smoothed_online, self.smoothed_at_end = smoothed_online, smoothed_at_end
        self.spool = _Spool(path.parent) if smoothed_at_end else None
        self.sizes: list[tuple[int, int]] = []  # each spooled frame's input size (the 2D is in its px)

    @property
    def keeps_document(self) -> bool:  # the smoothed poses are read back at the end
        return self.smoothed_at_end

    def add(self, item: Item) -> None:
        if self.spool is not None:
            self.sizes.append(item.image_size)
            self.beside.add(lambda: self.spool.append(_jpeg(item.picture, SPOOL_JPEG_QUALITY)))
        else:
            self.beside.add(lambda: self.writer.write(render_people(
                item.picture, item.record["people"], smoothed=self.smoothed_online, image_size=item.image_size)))

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        if self.spool is not None:
            with progress_bar(f"{Path(doc['source']).stem}: MP4, smoothed", self.spool.count, "frame",
                              progress) as bar:
                for jpeg, size, frame in zip(self.spool, self.sizes, doc["frames"]):
                    rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
                    self.writer.write(render_people(rgb, frame["people"], smoothed=True, image_size=size))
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

    keeps_document = True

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
    """``<stem>.png``: an image with its people drawn, at the picture's size."""

    keeps_document = False

    def __init__(self, path: Path):
        self.path, self.drawn = path, None

    def add(self, item: Item) -> None:
        self.drawn = _png(render_people(item.frame.image, item.record["people"]))

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        return [write_atomic(self.path, self.drawn)] if self.drawn is not None else []

    def abandon(self) -> None:
        self.drawn = None


class Motion:
    """Each lifted person's motion files (``<stem>_track<k>.<ext>``, :func:`write_motion`)."""

    keeps_document = True

    def __init__(self, out: Path, stem: str, formats: tuple[str, ...], phased: bool):
        self.out, self.stem, self.formats, self.phased = out, stem, formats, phased

    def add(self, item: Item) -> None:
        pass

    def finish(self, doc: dict, progress: bool) -> list[Path]:
        if not self.phased:
            return write_motion(doc, self.out, self.stem, self.formats)
        with progress_bar(f"{self.stem}: export", len(tracks(doc)) * len(self.formats), "file", progress) as bar:
            return write_motion(doc, self.out, self.stem, self.formats, bar.update)

    def abandon(self) -> None:
        pass


def _counted(items: Iterable, step: Callable[[int], object]) -> Iterator:
    """``items``, calling ``step(1)`` as each is taken (a progress bar for a consumer that reads lazily)."""
    for item in items:
        step(1)
        yield item


def tracks(doc: dict) -> dict:
    """{track: (F, 17, 3) pose_3d, (F, 17) joint_std, (F, 3) root, (F, 3) root std, [(frame, person)]}
    over the document's frames, NaN where the track was not lifted."""
    n = len(doc["frames"])
    out: dict = {}
    for i, frame in enumerate(doc["frames"]):
        for k, p in enumerate(frame["people"]):
            if p["pose_3d"] is None:
                continue
            t = person_number(p, k)
            if t not in out:
                out[t] = [np.full((n, NUM_JOINTS, 3), np.nan), np.full((n, NUM_JOINTS), np.nan),
                          np.full((n, 3), np.nan), np.full((n, 3), np.nan), []]
            pose, std, root, root_std, where = out[t]
            pose[i], std[i] = p["pose_3d"], p["joint_std"]
            root[i], root_std[i] = p["root_camera"], p["root_camera_std"]
            where.append((i, k))
    return out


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
    for t, (pose, _, root, _, where) in tracks(doc).items():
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
