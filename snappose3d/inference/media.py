"""Reading images, folders of images and videos (whatever OpenCV reads), frame by frame."""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


class MediaError(ValueError):
    """An input that cannot be read: the message is meant for the user, as is."""


@dataclass(frozen=True)
class Frame:
    index: int  # 0-based, in reading order
    name: str  # image file name, or "<video stem>:<index>"
    time_s: float | None  # position in a video, None for images
    image: np.ndarray  # (H, W, 3) uint8 RGB


class Media:
    """An image, a folder of images (sorted by name) or a video, read one frame at a time.

    ``kind`` is "image", "images" or "video". Unreadable images inside a folder are not
    fatal: they are skipped and listed in ``skipped`` (name, reason).
    """

    def __init__(self, path: str | Path):
        import cv2

        self.path = Path(path)
        self.skipped: list[tuple[str, str]] = []
        self.fps: float | None = None
        self.frame_count: int | None = None
        if not self.path.exists():
            raise MediaError(f"input not found: {self.path}")
        if self.path.is_dir():
            self.kind = "images"
            self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self.files:
                raise MediaError(f"{self.path}: no images in this folder (looked for {', '.join(IMAGE_SUFFIXES)})")
            self.frame_count = len(self.files)
            stems = [p.stem for p in self.files]
            # a.jpg and a.png would both write a.json: such files keep their suffix in the output name
            self._stems = {p.name: p.stem if stems.count(p.stem) == 1 else f"{p.stem}_{p.suffix[1:]}"
                           for p in self.files}
        elif self.path.suffix.lower() in IMAGE_SUFFIXES:
            self.kind = "image"
            self.files = [self.path]
            self.frame_count = 1
            if _read_image(self.path) is None:
                raise MediaError(f"{self.path}: cannot read this image (corrupt or unsupported)")
        else:
            self.kind = "video"
            cap = cv2.VideoCapture(str(self.path))
            ok = cap.isOpened() and cap.read()[0]
            if ok:
                self.fps = float(cap.get(cv2.CAP_PROP_FPS)) or None
                count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
                self.frame_count = count if count > 0 else None
            cap.release()
            if not ok:
                raise MediaError(f"{self.path}: cannot read this file as an image or a video "
                                 f"(images: {', '.join(IMAGE_SUFFIXES)}; videos: whatever OpenCV reads)")

    def output_stem(self, frame: Frame) -> str:
        """The name of an image's outputs (``<stem>.json``, ``<stem>.png``)."""
        return self._stems.get(frame.name, Path(frame.name).stem) if self.kind == "images" else Path(frame.name).stem

    @property
    def name(self) -> str:
        return self.path.name if self.kind == "images" else self.path.stem

    def __iter__(self) -> Iterator[Frame]:
        if self.kind == "video":
            yield from self._video_frames()
            return
        for i, p in enumerate(self.files):
            img = _read_image(p)
            if img is None:
                self.skipped.append((p.name, "cannot read this image (corrupt or unsupported)"))
                continue
            yield Frame(i, p.name, None, img)

    def _video_frames(self) -> Iterator[Frame]:
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        try:
            i = 0
            while True:
                ok, bgr = cap.read()
                if not ok:
                    break
                t = i / self.fps if self.fps else None
                yield Frame(i, f"{self.path.stem}:{i}", t, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                i += 1
        finally:
            cap.release()


def _read_image(path: Path) -> np.ndarray | None:
    """The RGB image, or None where OpenCV cannot read it (the caller says why)."""
    from ..data.crops import read_image

    try:
        return read_image(path)
    except FileNotFoundError:
        return None


class VideoWriter:
    """An mp4 (MPEG-4 part 2, which OpenCV's own build can write) of RGB frames of one size."""

    def __init__(self, path: str | Path, fps: float):
        self.path, self.fps, self._writer = Path(path), fps, None

    def write(self, rgb: np.ndarray) -> None:
        import cv2

        if self._writer is None:
            h, w = rgb.shape[:2]
            self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self._writer.isOpened():
                raise MediaError(f"{self.path}: OpenCV cannot write an mp4 here")
        self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
