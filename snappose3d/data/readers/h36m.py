"""Human3.6M from its exponential-map motion capture (``shared/data/h36m``).

What is real: the joint rotations of every frame (forward kinematics reproduces the
real S1 Directions-1 frame to 1e-5 mm), the skeleton, the per-frame root rotation and
translation *increments*, and all cameras. What is placed: the absolute position and
heading of the body in the room, which these files do not record. Each sequence is
placed once, deterministically (see :func:`place_sequence`):

1. Heading and path from the increments: the heading is the integral of the root
   rotation increments' component about the skeleton's up axis (+y), and the path the
   integral of the translation increments turned by that heading. The tilt part of the
   increments is not integrated: composed in full they drift (the body's up axis a median
   of 17 to 22 degrees off vertical over a walk), so the pelvis's tilt against the room is
   lost and the bodies stand 5 to 9 degrees off the real ones on the real frames
   (scripts/measure_mocap_tilt.py).
2. Skeleton +y becomes world +z; a further heading (yaw) is drawn from a generator
   seeded by the sequence name, and the path's bounding-box centre is put on the
   subject's capture centre (the floor point nearest to all four optical axes).
   Candidate headings are tried, then the path is shrunk towards the centre, until the
   whole body is inside all four images.
3. Feet on the floor: every frame is lifted so that its lowest joint is at z = 0.
"""
from __future__ import annotations

import gzip
import hashlib
import json
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence
import xml.etree.ElementTree as ET

import numpy as np

from ...camera import Camera, lifter_inputs, load_h36m_cameras
from ...files import AtomicFile
from ..rows import Rows

TRAIN_SUBJECTS = ("S1", "S5", "S6", "S7", "S8")
TEST_SUBJECTS = ("S9", "S11")
CAMERA_IDS = ("54138969", "55011271", "58860488", "60457274")
FPS = 50
# Canonical action keys (table order of the literature) and the file stem of each.
ACTIONS = ("directions", "discussion", "eating", "greeting", "phoning", "photo", "posing",
           "purchases", "sitting", "sittingdown", "smoking", "waiting", "walkdog", "walking",
           "walktogether")
_FILE_STEMS = {"photo": "takingphoto", "walkdog": "walkingdog", "walktogether": "walkingtogether"}
# metadata.xml action ids 2..16, in its order.
METADATA_ACTIONS = ("directions", "discussion", "eating", "greeting", "phoning", "posing",
                   "purchases", "sitting", "sittingdown", "smoking", "photo", "waiting",
                   "walking", "walkdog", "walktogether")
_ALIASES = {"takingphoto": "photo", "walkingdog": "walkdog", "walkingtogether": "walktogether",
            "phone": "phoning"}
VALUES_PER_FRAME = 99
IMAGE_MARGIN_PX = 2.0
PLACEMENT_VERSION = 1  # bump when placement changes, to invalidate caches


def canonical_action(name: str) -> str:
    """'Directions 1', 'WalkDog', 'walkingdog_2', 'TakingPhoto' -> the key in ``ACTIONS``."""
    base = name.split(".")[0].replace("_", " ").strip().split(" ")[0].lower()
    base = _ALIASES.get(base, base)
    if base not in ACTIONS:
        raise ValueError(f"not a Human3.6M action: {name!r}")
    return base


@dataclass(frozen=True)
class Sequence3D:
    """One placed mocap sequence: world joints (F, 17, 3) in metres, world z up."""

    subject: str
    action: str  # key in ACTIONS
    subaction: int  # 1 or 2, as in the file name
    name: str  # official sequence name from metadata.xml, e.g. 'Directions 1'
    world: np.ndarray

    @property
    def image_folder(self) -> str:
        """Stem of the official video / H36M-Toolbox folder, e.g. 'Directions_1'."""
        return self.name.replace(" ", "_")


def read_expmap(path: str | Path) -> np.ndarray:
    """Parse one gzipped exponential-map text file into an (F, 99) float64 array."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mocap file not found: {path}")
    try:
        with gzip.open(path, "rt") as fh:
            text = fh.read()
    except (OSError, EOFError) as exc:
        raise ValueError(f"{path}: cannot read as gzipped text ({exc})") from exc
    lines = text.strip().split("\n")
    try:
        values = np.array(",".join(lines).split(","), dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"{path}: non-numeric value ({exc})") from exc
    if values.size != len(lines) * VALUES_PER_FRAME:
        bad = next(i for i, line in enumerate(lines) if line.count(",") != VALUES_PER_FRAME - 1)
        raise ValueError(f"{path}: line {bad + 1} does not hold {VALUES_PER_FRAME} values")
    return values.reshape(len(lines), VALUES_PER_FRAME)


def expmap_to_rotmat(r: np.ndarray) -> np.ndarray:
    """Rodrigues: (..., 3) axis-angle -> (..., 3, 3), in the convention of the mocap files."""
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    axis = r / np.maximum(theta, 1e-12)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(r.shape[:-1] + (3, 3))
    s = np.sin(theta)[..., None]
    c = np.cos(theta)[..., None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


@dataclass(frozen=True)
class ExpmapSkeleton:
    parents: tuple[int, ...]
    offsets_mm: np.ndarray  # (32, 3)
    h36m17: tuple[int, ...]

    @classmethod
    def load(cls, path: str | Path) -> "ExpmapSkeleton":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"skeleton file not found: {path}")
        try:
            d = json.loads(path.read_text())
            return cls(tuple(d["parent"]), np.asarray(d["offset_mm"], dtype=np.float64),
                       tuple(d["h36m17_from_32"]))
        except (KeyError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: malformed skeleton file ({exc})") from exc

    def forward(self, frames: np.ndarray, root_rot: np.ndarray | None = None) -> np.ndarray:
        """(F, 99) values -> (F, 32, 3) joint positions in mm, root at the origin.

        The root's own rotation is ``root_rot`` (F, 3, 3) (identity if None): the file's
        root values are increments, integrated by :func:`integrate_root`.
        """
        n = len(self.parents)
        rots = expmap_to_rotmat(frames[:, 3:3 + 3 * n].reshape(-1, n, 3))
        world_rot = [None] * n
        pos = np.zeros((len(frames), n, 3))
        for i, p in enumerate(self.parents):
            if p < 0:
                world_rot[i] = np.broadcast_to(np.eye(3), rots[:, 0].shape) if root_rot is None else root_rot
            else:
                pos[:, i] = np.einsum("j,fjk->fk", self.offsets_mm[i], world_rot[p]) + pos[:, p]
                world_rot[i] = rots[:, i] @ world_rot[p]
        return pos


def integrate_root(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root heading (F, 3, 3) and path (F, 3) in mm from the per-frame increments (step 1)."""
    yaw = np.cumsum(frames[:, 4])
    zero = np.zeros_like(yaw)
    heading = expmap_to_rotmat(np.stack([zero, yaw, zero], 1))
    previous = np.concatenate([np.eye(3)[None], heading[:-1]])
    path = np.cumsum(np.einsum("fj,fjk->fk", frames[:, :3], previous), 0)
    return heading, path


def capture_centre(cams: Sequence[Camera]) -> np.ndarray:
    """The floor point (z = 0) nearest, in least squares, to all cameras' optical axes."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for c in cams:
        d = c.R[:, 2]
        proj = np.eye(3) - np.outer(d, d)
        a += proj
        b += proj @ c.T
    # Normal equations of sum |P_i (p - T_i)|^2 with p = (x, y, 0): the z column drops out.
    xy = np.linalg.solve(a[:2, :2], b[:2])
    return np.array([xy[0], xy[1], 0.0])


def _min_margin(world: np.ndarray, cams: Sequence[Camera]) -> float:
    """Smallest distance in px between any joint and its image border, over all cameras."""
    worst = np.inf
    for c in cams:
        xc = c.world_to_camera(world)
        if (xc[..., 2] <= 0.1).any():
            return -np.inf
        uv = c.project(xc)
        worst = min(worst, uv[..., 0].min(), uv[..., 1].min(),
                    (c.width - uv[..., 0]).min(), (c.height - uv[..., 1]).min())
    return float(worst)


def place_sequence(body_mm: np.ndarray, root_mm: np.ndarray, cams: Sequence[Camera],
                   seed_name: str) -> np.ndarray:
    """Place one sequence in the room (module docstring): (F, J, 3) skeleton-frame mm -> world m."""
    # Column-convention rotation from skeleton frame (+y up) to world (+z up).
    to_world = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    body = body_mm @ to_world.T / 1000.0  # (F, J, 3) world-oriented, metres, relative to origin
    root = root_mm @ to_world.T / 1000.0
    centre = capture_centre(cams)
    rng = np.random.default_rng(zlib.crc32(seed_name.encode()))
    yaw0 = rng.uniform(0, 2 * np.pi)
    sub = slice(None, None, max(1, len(body) // 400))  # search on a subsample, check all after
    best, best_margin = None, -np.inf
    for shrink in (1.0, 0.8, 0.6, 0.4, 0.2, 0.0):
        for k in range(12):
            yaw = yaw0 + k * np.pi / 6
            rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
            b = body @ rz.T
            r = root @ rz.T
            mid = (r[:, :2].min(0) + r[:, :2].max(0)) / 2
            # Root path moved to centre + shrink * (path - mid): a per-frame horizontal shift.
            shift = centre[:2] + (r[:, :2] - mid) * shrink - r[:, :2]
            placed = b + np.concatenate([shift, np.zeros((len(b), 1))], 1)[:, None, :]
            placed[..., 2] -= placed[..., 2].min(-1, keepdims=True)
            margin = _min_margin(placed[sub], cams)
            if margin > best_margin:
                best, best_margin = placed, margin
            if margin > IMAGE_MARGIN_PX * 10 and _min_margin(placed, cams) > IMAGE_MARGIN_PX:
                return placed
    return best


def read_metadata_names(path: str | Path) -> dict[tuple[str, str, int], str]:
    """metadata.xml -> {(subject, action key, subaction): official sequence name}."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Human3.6M metadata not found: {path}")
    try:
        rows = [[td.text for td in tr] for tr in ET.parse(path).getroot().find("mapping")]
    except (ET.ParseError, TypeError) as exc:
        raise ValueError(f"{path}: malformed metadata ({exc})") from exc
    header = rows[0]
    names = {}
    for row in rows[1:]:
        if not row[0] or not row[0].isdigit() or int(row[0]) < 2:
            continue
        action = METADATA_ACTIONS[int(row[0]) - 2]
        for subj, name in zip(header[2:], row[2:]):
            names[(subj, action, int(row[1]))] = name
    return names


class H36MMocap:
    """All placed sequences of the mocap folder, with a cache of the placed joints.

    ``root`` is ``shared/data/h36m`` (holding mocap_expmap/, expmap_skeleton.json,
    cameras.pkl, metadata.xml). The first load parses, runs the kinematics and places
    every sequence (a few minutes); the result is cached as a compressed npz under
    ``cache_dir`` (default ``$SNAPPOSE3D_CACHE`` or ``~/.cache/snappose3d``), keyed by
    the source files' names, sizes and times and by ``PLACEMENT_VERSION``.
    """

    def __init__(self, root: str | Path, subjects: Iterable[str] | None = None,
                 cache_dir: str | Path | None = None, progress: bool = False):
        self.root = Path(root)
        mocap = self.root / "mocap_expmap"
        if not mocap.is_dir():
            raise FileNotFoundError(f"Human3.6M mocap folder not found: {mocap}")
        self.cameras = load_h36m_cameras(self.root / "cameras.pkl")
        self.names = read_metadata_names(self.root / "metadata.xml")
        wanted = set(subjects) if subjects is not None else None
        files = sorted(p for p in mocap.glob("S*/*.txt.gz") if wanted is None or p.parent.name in wanted)
        if not files:
            raise FileNotFoundError(f"no <subject>/<action>_<n>.txt.gz files under {mocap}")
        cache_dir = Path(cache_dir or os.environ.get("SNAPPOSE3D_CACHE", Path.home() / ".cache" / "snappose3d"))
        key = hashlib.sha1(repr([(str(f.relative_to(mocap)), f.stat().st_size, int(f.stat().st_mtime))
                                 for f in files] + [PLACEMENT_VERSION]).encode()).hexdigest()[:16]
        cache = cache_dir / f"h36m_placed_{key}.npz"
        if cache.is_file():
            self.sequences = self._read_cache(cache)
        else:
            self.sequences = self._build(files, progress)
            self._write_cache(cache)

    def camera(self, subject: str, camera_id: str) -> Camera:
        return self.cameras[(subject, camera_id)]

    def _build(self, files: list[Path], progress: bool) -> list[Sequence3D]:
        skel = ExpmapSkeleton.load(self.root / "expmap_skeleton.json")
        seqs = []
        it = files
        if progress:
            from tqdm import tqdm
            it = tqdm(files, desc="placing H36M sequences", unit="file")
        for f in it:
            subject = f.parent.name
            stem, _, sub = f.name[: -len(".txt.gz")].rpartition("_")
            action = canonical_action(stem)
            frames = read_expmap(f)
            rot, root = integrate_root(frames)
            body = skel.forward(frames, rot)[:, list(skel.h36m17)] + root[:, None, :]
            cams = [self.cameras[(subject, c)] for c in CAMERA_IDS]
            world = place_sequence(body, root, cams, f"{subject}/{f.name}")
            name = self.names.get((subject, action, int(sub)), f"{stem} {sub}")
            seqs.append(Sequence3D(subject, action, int(sub), name, world.astype(np.float32)))
        return seqs

    def _write_cache(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = [[s.subject, s.action, s.subaction, s.name, len(s.world)] for s in self.sequences]
        # a temporary of this process's own: a killed run leaves no half-written cache, and
        # two runs placing the same data at once do not write into each other's file
        with AtomicFile(path) as tmp:
            np.savez_compressed(tmp, meta=json.dumps(meta), world=np.concatenate([s.world for s in self.sequences]))

    @staticmethod
    def _read_cache(path: Path) -> list[Sequence3D]:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            world = z["world"]
        out, start = [], 0
        for subject, action, sub, name, n in meta:
            out.append(Sequence3D(subject, action, sub, name, world[start:start + n]))
            start += n
        return out

    def views(self, subjects: Iterable[str], stride: int = 1, offset: int = 0,
              cameras: Sequence[str] = CAMERA_IDS) -> Rows:
        """Every ``stride``-th frame of ``subjects`` seen by ``cameras``: :class:`Rows` with
        the 2D through the real camera (distortion included), its intrinsics and distortion,
        ``group`` the action, and in ``extra`` ``root_camera`` (N, 3) m, ``subject``,
        ``camera``, ``seq`` (the sequence's official name).
        """
        subjects = set(subjects)
        parts = [self.camera_rows(s, cid, np.arange(offset, len(s.world), stride))
                 for s in self.sequences if s.subject in subjects for cid in cameras]
        if not parts:
            raise ValueError(f"no sequences for subjects {sorted(subjects)}")
        return Rows.concatenate(parts)

    def camera_rows(self, seq: Sequence3D, camera_id: str, frames: np.ndarray) -> Rows:
        """The given 0-based ``frames`` of ``seq`` seen by one camera, as :meth:`views`."""
        frames = np.asarray(frames)
        cam = self.cameras[(seq.subject, camera_id)]
        xc = cam.world_to_camera(seq.world[frames].astype(np.float64))
        n = len(frames)
        return Rows.from_camera(cam, cam.project(xc).astype(np.float32), (xc - xc[:, :1]).astype(np.float32),
                                np.full(n, seq.action), frames,
                                extra={"root_camera": xc[:, 0].astype(np.float32), "subject": np.full(n, seq.subject),
                                       "camera": np.full(n, camera_id), "seq": np.full(n, seq.name)})


def rows_inputs(rows: Rows, mode: str = "screen") -> tuple[np.ndarray, np.ndarray]:
    """``camera.lifter_inputs`` of rows (with their intrinsics and visibility where they
    have them): the float32 ``pose_2d`` (N, 17, 2) and the rotation (N, 3, 3) that takes
    the lifter's frame back into the camera's (``rotate_rows(pose, Q)``)."""
    pose_2d, q = lifter_inputs(rows.keypoints_2d, rows.image_size, mode, rows.visible, f=rows.f, c=rows.c)
    return pose_2d.astype(np.float32), q


def training_poses(mocap: H36MMocap, subjects: Iterable[str], exclude=lambda seq: False) -> np.ndarray:
    """Root-relative world poses (F, 17, 3) metres, z up, of every frame of ``subjects``
    (sequences for which ``exclude`` holds are left out): a motion pool for training."""
    parts = [s.world - s.world[:, :1] for s in mocap.sequences if s.subject in set(subjects) and not exclude(s)]
    return np.concatenate(parts).astype(np.float32)
