"""The training stream of ``train.data = "mixed"``: motions x bodies x cameras x detector noise.

Every sample is drawn afresh: a frame from one of the motion pools (Human3.6M training
subjects, Bandai clips), rare poses more often and some frames changed into poses the pools
lack (:mod:`.coverage`), a body (:mod:`.bodies`) the frame is retargeted onto, a camera
(a virtual one, :mod:`.views`, or one of the real Human3.6M cameras with the body placed
on their floor) and 2D noise (:mod:`.noise`). Joints outside the image are hidden; a
sample hiding more than ``max_hidden`` joints is drawn again.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ...camera import Camera
from ..bodies import BodyModel, retarget
from ..readers.bvh import axis_rotation
from .coverage import CoverageModel, rarity_weights
from .noise import DetectorNoise
from .views import NEAR_M, CameraModel, sample_views

PLACE_RADIUS_M = 1.0  # real-camera samples stand in a square of this half-side around the capture centre
REDRAWS = 8


@dataclass(frozen=True)
class SynthesisConfig:
    """Mixing weights of the motion pools (normalised), the share of real cameras, and the
    body, camera, noise and pose coverage models (the ``[synthesis]`` table of a config file
    and its ``[synthesis.bodies]``, ``[synthesis.cameras]``, ``[synthesis.noise]`` and
    ``[synthesis.coverage]``)."""

    pools: dict[str, float] = field(default_factory=lambda: {"h36m": 0.7, "bandai": 0.3})
    real_camera_fraction: float = 0.2
    bodies: BodyModel = BodyModel()
    cameras: CameraModel = CameraModel()
    noise: DetectorNoise = DetectorNoise()
    coverage: CoverageModel = CoverageModel()

    def __post_init__(self) -> None:
        if any(w < 0 for w in self.pools.values()) or sum(self.pools.values()) <= 0:
            raise ValueError(f"synthesis.pools must be non-negative weights with a positive sum, got {self.pools}")
        if not 0.0 <= self.real_camera_fraction <= 1.0:
            raise ValueError(f"synthesis.real_camera_fraction must be in [0, 1], got {self.real_camera_fraction}")

    @classmethod
    def from_dict(cls, d: dict) -> "SynthesisConfig":
        d = dict(d)
        sub = {"bodies": BodyModel, "cameras": CameraModel, "noise": DetectorNoise, "coverage": CoverageModel}
        for key, kind in sub.items():
            if key in d and isinstance(d[key], dict):
                d[key] = kind(**{k: tuple(map(tuple, v)) if isinstance(v, list) and v and isinstance(v[0], list)
                                 else tuple(v) if isinstance(v, list) else v for k, v in d[key].items()})
        return cls(**d)


@dataclass(frozen=True)
class Samples:
    keypoints_2d: np.ndarray  # (n, 17, 2) px, as a detector would give them
    visible: np.ndarray  # (n, 17) bool
    pose_3d: np.ndarray  # (n, 17, 3) camera frame, metres, root-relative (the target)
    image_size: np.ndarray  # (n, 2) px
    f: np.ndarray  # (n, 2) px
    c: np.ndarray  # (n, 2) px


class PoseStream:
    """Draws :class:`Samples` from ``pools`` of root-relative world poses (z up, metres):
    {name: (F, 17, 3)}; ``real_cameras`` are the real cameras to mix in (Human3.6M's), each
    with the floor point (3,) world metres its capture volume is centred on."""

    def __init__(self, pools: dict[str, np.ndarray], config: SynthesisConfig,
                 real_cameras: Sequence[tuple[Camera, np.ndarray]] = (), max_hidden: int = 0):
        missing = [k for k, w in config.pools.items() if w > 0 and k not in pools]
        if missing:
            raise ValueError(f"no poses for the pools {missing}")
        self.names = [k for k, w in config.pools.items() if w > 0]
        weights = np.array([config.pools[k] for k in self.names], dtype=np.float64)
        self.weights = weights / weights.sum()
        self.pools = {k: np.asarray(pools[k], dtype=np.float32) for k in self.names}
        rare = config.coverage.rare
        # Cumulative drawing weights of each pool's frames, or None: every frame alike.
        self.cumulative = {k: np.cumsum(rarity_weights(v, rare)) if rare > 0 else None for k, v in self.pools.items()}
        self.config = config
        self.real_cameras = list(real_cameras)
        self.max_hidden = max_hidden

    def sample(self, rng: np.random.Generator, n: int) -> Samples:
        """``n`` samples, redrawing any that hide more than ``max_hidden`` joints."""
        out = self._draw(rng, n)
        for _ in range(REDRAWS):
            bad = np.flatnonzero((~out.visible).sum(1) > self.max_hidden)
            if len(bad) == 0:
                return out
            again = self._draw(rng, len(bad))
            out = Samples(*(_replace(a, bad, b) for a, b in zip(_fields(out), _fields(again))))
        bad = (~out.visible).sum(1) > self.max_hidden
        good = np.flatnonzero(~bad)  # rare: fill the rest with copies of good samples
        if len(good) == 0:
            raise ValueError(f"no sample with at most {self.max_hidden} hidden joints in {REDRAWS + 1} draws: "
                             "the camera model puts the bodies outside the images")
        fill = good[rng.integers(len(good), size=int(bad.sum()))]
        return Samples(*(_replace(a, np.flatnonzero(bad), a[fill]) for a in _fields(out)))

    def frames(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 17, 3) pool frames, each pool by its weight, each frame by its rarity weight."""
        pool = rng.choice(len(self.names), size=n, p=self.weights)
        world = np.empty((n, 17, 3))
        for i, name in enumerate(self.names):
            rows = np.flatnonzero(pool == i)
            frames, cum = self.pools[name], self.cumulative[name]
            pick = (rng.integers(len(frames), size=len(rows)) if cum is None
                    else np.minimum(np.searchsorted(cum, rng.random(len(rows)) * cum[-1]), len(frames) - 1))
            world[rows] = frames[pick]
        return world

    def poses(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 17, 3) root-relative world poses before bodies and cameras: :meth:`frames`, a
        share of them changed by the coverage model."""
        world = self.frames(rng, n)
        coverage = self.config.coverage
        if coverage.changes_poses:
            world = coverage.apply(rng, world, self.frames(rng, n) if coverage.recombine > 0 else world)
        return world

    def _draw(self, rng: np.random.Generator, n: int) -> Samples:
        world = retarget(self.poses(rng, n), self.config.bodies.sample(rng, n))
        real = rng.random(n) < (self.config.real_camera_fraction if self.real_cameras else 0.0)
        views = sample_views(rng, world, self.config.cameras)
        k2d, vis, p3d = views.keypoints_2d, views.visible, views.pose_3d
        wh, f, c = views.image_size, views.f, views.c
        if real.any():
            r = self._real_views(rng, world[real])
            for a, b in ((k2d, r[0]), (vis, r[1]), (p3d, r[2]), (wh, r[3]), (f, r[4]), (c, r[5])):
                a[real] = b
        k2d, vis = self.config.noise.apply(rng, k2d, vis)
        return Samples(keypoints_2d=k2d, visible=vis, pose_3d=p3d, image_size=wh, f=f, c=c)

    def _real_views(self, rng: np.random.Generator, world: np.ndarray):
        """The poses on the floor in front of a random real camera's capture centre."""
        n = len(world)
        cam_idx = rng.integers(len(self.real_cameras), size=n)
        rz = axis_rotation(2, np.degrees(rng.uniform(0, 2 * np.pi, n)))
        placed = np.einsum("nij,nkj->nki", rz, world)
        placed[..., 2] -= placed[..., 2].min(-1, keepdims=True)  # lowest joint on the floor
        k2d, vis, p3d = np.empty((n, 17, 2)), np.empty((n, 17), bool), np.empty((n, 17, 3))
        wh, f, c = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
        for i, (cam, centre) in enumerate(self.real_cameras):
            rows = np.flatnonzero(cam_idx == i)
            if len(rows) == 0:
                continue
            offset = rng.uniform(-PLACE_RADIUS_M, PLACE_RADIUS_M, (len(rows), 2))
            pos = placed[rows] + np.concatenate([centre[:2] + offset, np.zeros((len(rows), 1))], -1)[:, None]
            xc = cam.world_to_camera(pos)
            front = xc[..., 2] > NEAR_M
            uv = cam.project(np.where(front[..., None], xc, 1.0))
            inside = (uv >= 0).all(-1) & (uv[..., 0] < cam.width) & (uv[..., 1] < cam.height)
            k2d[rows], vis[rows], p3d[rows] = uv, front & inside, xc - xc[:, :1]
            wh[rows], f[rows], c[rows] = (cam.width, cam.height), cam.f, cam.c
        return k2d, vis, p3d, wh, f, c


def _fields(s: Samples) -> tuple[np.ndarray, ...]:
    return s.keypoints_2d, s.visible, s.pose_3d, s.image_size, s.f, s.c


def _replace(a: np.ndarray, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    a = a.copy()
    a[rows] = values
    return a
