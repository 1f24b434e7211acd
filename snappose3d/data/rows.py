"""A set of 2D/3D rows: what every dataset loader returns and what training and evaluation take.

One row is one person in one view. The names are the package's names for these quantities
(docs/design.md): ``keypoints_2d`` pixels, ``pose_3d`` metres, ``image_size`` pixels, and the
camera's ``f``, ``c``, ``k``, ``p`` as :class:`snappose3d.camera.Camera` names them.
Selecting (striding, subsets, masks) and concatenating are written here once.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import checks
from ..camera import Camera
from ..skeleton import NUM_JOINTS



@dataclass(frozen=True, eq=False)  # arrays: no elementwise __eq__ or hash
class Rows:
    """N rows of 17 joints in the Human3.6M order.

    keypoints_2d (N, 17, 2) px as the camera saw them (with its distortion, if any);
    pose_3d (N, 17, 3) m, camera frame, root-relative (NaN: a joint the dataset lacks);
    image_size (N, 2) px (width, height); group (N,) str, the action or sequence a score is
    grouped by; frame (N,) int, the row's frame in its sequence. Optional: f, c (N, 2) px
    focal lengths and principal point, k (N, 3) radial and p (N, 2) tangential distortion,
    visible (N, 17) bool, the joints the lifter may read. ``extra`` holds any other per-row
    array a dataset has (subject, camera, action, seq, root_camera, baseline_3d, score, ...).
    """

    keypoints_2d: np.ndarray
    pose_3d: np.ndarray
    image_size: np.ndarray
    group: np.ndarray
    frame: np.ndarray
    f: np.ndarray | None = None
    c: np.ndarray | None = None
    k: np.ndarray | None = None
    p: np.ndarray | None = None
    visible: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def from_camera(cls, camera: Camera, keypoints_2d: np.ndarray, pose_3d: np.ndarray, group: np.ndarray,
                    frame: np.ndarray, extra: dict[str, np.ndarray] | None = None) -> Rows:
        """Rows seen by one camera: its image size, intrinsics and distortion on every row."""
        n = len(keypoints_2d)

        def per_row(v) -> np.ndarray:
            return np.tile(np.asarray(v, np.float32).ravel(), (n, 1))

        return cls(keypoints_2d, pose_3d, per_row([camera.width, camera.height]), group, frame, f=per_row(camera.f),
                   c=per_row(camera.c), k=per_row(camera.k), p=per_row(camera.p), extra=extra or {})

    def __len__(self) -> int:
        return len(self.keypoints_2d)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every per-row array by name, the optional ones only where present."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        return {**{k: v for k, v in out.items() if v is not None}, **self.extra}

    def __getitem__(self, index) -> Rows:
        """The rows at ``index`` (a slice such as ``[::stride]``, integer positions or a bool
        mask), every array alike; one integer gives one row, its row axis kept."""
        if isinstance(index, (int, np.integer)):
            index = [index]
        take = {f.name: (None if getattr(self, f.name) is None else getattr(self, f.name)[index])
                for f in dataclasses.fields(self) if f.name != "extra"}
        return Rows(**take, extra={k: v[index] for k, v in self.extra.items()})

    def replace(self, **changes) -> Rows:
        """A copy with some fields changed (the arrays themselves are shared, never modified)."""
        return dataclasses.replace(self, **changes)

    @staticmethod
    def concatenate(parts: Sequence[Rows]) -> Rows:
        """The rows of ``parts`` one after the other; every part must carry the same fields."""
        if not parts:
            raise ValueError("no rows to concatenate")
        names = [sorted(p.arrays()) for p in parts]
        if any(n != names[0] for n in names):
            raise ValueError(f"rows with different fields cannot be joined: {names[0]} vs "
                             f"{next(n for n in names if n != names[0])}")
        joined = {k: np.concatenate([p.arrays()[k] for p in parts]) for k in names[0]}
        core = {f.name for f in dataclasses.fields(Rows)}
        return Rows(**{k: v for k, v in joined.items() if k in core},
                    extra={k: v for k, v in joined.items() if k not in core})

    def check(self, where: str) -> Rows:
        """The checks the lifter makes of its input, for a dataset alike (shapes, lengths,
        image sizes, intrinsics, keypoints inside their image); ``where`` (the file or
        dataset) leads the message. Returns the rows, for chaining."""
        try:
            n = len(checks.array("keypoints_2d", self.keypoints_2d, (None, NUM_JOINTS, 2)))
            checks.array("pose_3d", self.pose_3d, (n, NUM_JOINTS, 3))
            size = checks.image_sizes(self.image_size, n, "image_size")
            visible = (np.ones((n, NUM_JOINTS), bool) if self.visible is None
                       else checks.array("visible", self.visible, (n, NUM_JOINTS), bool))
            for name, value in self.arrays().items():
                if np.ndim(value) == 0 or len(value) != n:
                    raise ValueError(f"{name} has {len(value) if np.ndim(value) else 'no'} rows, keypoints_2d {n}")
            for name in ("group", "frame"):
                if np.ndim(getattr(self, name)) != 1:
                    raise ValueError(f"{name} must have shape (N,), got {np.shape(getattr(self, name))}")
            for name, width in (("f", 2), ("c", 2), ("k", 3), ("p", 2)):
                if getattr(self, name) is not None:
                    checks.array(name, getattr(self, name), (n, width))
            if (self.f is None) != (self.c is None):
                raise ValueError("give both f and c (the intrinsics) or neither")
            if self.f is not None:
                checks.intrinsics(self.f, self.c, n)
            checks.keypoints(self.keypoints_2d, size, visible)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from exc
        return self
