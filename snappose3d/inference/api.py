"""The Python API: ``SnapPose3D.load().lift(keypoints_2d, image_size=(w, h))``."""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from .. import aggregation as agg
from .. import checks
from ..checks import InputError
from ..camera import assumed_intrinsics, lifter_inputs, root_position, rotate_rows
from ..models.flip_test import sample_with_flip
from ..models.config import Config
from . import DEFAULT_HYPOTHESES, DEFAULT_MODEL, DEFAULT_STEPS, SHIPPED_MODELS
from ..skeleton import JOINT_NAMES, LAYOUTS, NUM_JOINTS, VISIBLE_THRESHOLD, convert, convert_scores
from ..world import WORLD_FRAME_TEXT, WorldFrame, WorldPoses, estimate_floor, world_poses

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"


def shipped_weights(name: str = DEFAULT_MODEL, twin: bool = False) -> Path:
    """The checkpoint of the shipped model ``name`` (one of :data:`SHIPPED_MODELS`), or of its
    deterministic twin. Its ONNX export is the same path with the suffix ``.onnx``."""
    if name not in SHIPPED_MODELS:
        raise InputError(f"no shipped model {name!r}; the shipped models are {', '.join(SHIPPED_MODELS)}")
    return WEIGHTS_DIR / f"snappose3d_{name}{'_twin' if twin else ''}.safetensors"


DEFAULT_WEIGHTS = shipped_weights()
# The same model exported by `snappose3d export` (tests check that the two agree): ONNX
# Runtime runs it faster on a CPU, so it is what SnapPose3D.load() uses by default.
DEFAULT_ONNX = DEFAULT_WEIGHTS.with_suffix(".onnx")
DEFAULT_TWIN_WEIGHTS = shipped_weights(twin=True)
# Rows lifted at a time by lift_chunks: at H = 20 a chunk's hypotheses are 4096 x 20 x 17 x 3
# float64, about 33 MB.
CHUNK_ROWS = 4096


# The units of a lifted person's record (:meth:`LiftResult.record`), as the JSON outputs state them.
RECORD_UNITS = {"pose_3d": "m, camera frame (x right, y down, z forward), root-relative",
                "hypotheses": "m, as pose_3d", "joint_std": "m",
                "confidence": "m^2, mean per-coordinate variance over the hypotheses (lower = surer)",
                "root_camera": "m, the root (pelvis) in the camera frame",
                "root_camera_std": "m, its spread over the hypotheses", "pose_3d_camera": "m, pose_3d placed at root_camera"}
# The world-frame fields of a person record (where the floor was found: :mod:`snappose3d.world`).
WORLD_UNITS = {"pose_3d_world": f"{WORLD_FRAME_TEXT}; pose_3d (times root_floor's scale where the person has one) "
                                 "placed at root_world (not root-relative)",
               "pose_3d_world_std": "m, per joint and world axis: joint_std and root_camera_std (taken as "
                                    "independent) with the floor's uncertainty",
               "root_world": "m, the root in the world frame: root_floor's root_camera where the person has one "
                             "(placed with the floor's help), else root_camera",
               "root_world_std": "m, per world axis: that root's root_camera_std with the floor's uncertainty"}
RECORD_DECIMALS = 4  # 0.1 mm: far finer than the lifter's error


def json_values(a, decimals: int):
    """Nested lists for JSON, rounded, NaN (and infinities) as null."""
    a = np.round(np.asarray(a, dtype=float), decimals)
    if np.isfinite(a).all():
        return a.tolist()  # one C pass: the hypotheses are most of a frame's record
    return np.where(np.isfinite(a), a, None).tolist()


# With smoothing, the smoothed pose and root in the world frame too (no spread of their own).
WORLD_SMOOTHED_UNITS = {"pose_3d_world_smoothed": "m, pose_3d_smoothed placed at root_camera_smoothed, world frame",
                        "root_world_smoothed": "m, root_camera_smoothed in the world frame"}


def world_record(person: dict, frame: WorldFrame | None) -> dict:
    """A JSON person record's world-frame fields (WORLD_UNITS, and WORLD_SMOOTHED_UNITS where
    it has smoothed ones) from its camera-frame ones, in ``frame``, to RECORD_DECIMALS: null
    where the person was not lifted or there is no world frame (``frame`` None)."""
    if frame is None or person["pose_3d"] is None:
        return dict.fromkeys(WORLD_UNITS)
    placed = person.get("root_floor") or person  # placed with the floor's help, where predict did
    scale = placed.get("scale", 1.0)  # the person scaled about the camera to stand there
    pose, joint_std = (np.array(person[k], dtype=float)[None] * scale for k in ("pose_3d", "joint_std"))
    root, root_std = (np.array(placed[k], dtype=float)[None] for k in ("root_camera", "root_camera_std"))
    w = world_poses(frame, pose, root, joint_std, root_std)
    out = {"pose_3d_world": w.pose[0], "pose_3d_world_std": w.pose_std[0], "root_world": w.root[0],
           "root_world_std": w.root_std[0]}
    if "pose_3d_smoothed" in person:
        root_s = np.array(person["root_camera_smoothed"], dtype=float)
        out.update(pose_3d_world_smoothed=frame.points(np.array(person["pose_3d_smoothed"], dtype=float) + root_s),
                   root_world_smoothed=frame.points(root_s))
    return {k: json_values(v, RECORD_DECIMALS) for k, v in out.items()}


@dataclass(frozen=True)
class LiftResult:
    """Lifted poses; 3D in metres, camera frame (x right, y down, z forward), root-relative,
    and where the root is in that frame (``root_camera``, :func:`camera.root_position`, with
    the intrinsics given or, without them, ``camera.ASSUMED_FOV_DEG``)."""

    pose_3d: np.ndarray  # (N, 17, 3)
    hypotheses: np.ndarray  # (N, H, 17, 3)
    joint_std: np.ndarray  # (N, 17) metres
    confidence: np.ndarray  # (N,) mean per-coordinate variance, m^2 (lower = surer)
    visible: np.ndarray  # (N, 17) bool: the joints the lifter saw
    root_camera: np.ndarray  # (N, 3) metres: the root (pelvis) in the camera frame
    root_camera_std: np.ndarray  # (N, 3) metres: its spread over the hypotheses
    joint_names: tuple[str, ...] = JOINT_NAMES

    @property
    def pose_3d_camera(self) -> np.ndarray:
        """(N, 17, 3) metres: the pose placed in the camera frame."""
        return self.pose_3d + self.root_camera[:, None]

    @classmethod
    def nan(cls, n: int, hypotheses: int) -> "LiftResult":
        """``n`` rows of no result: NaN values, no joint seen (0 rows: an empty batch's result)."""
        j = NUM_JOINTS
        return cls(pose_3d=np.full((n, j, 3), np.nan), hypotheses=np.full((n, hypotheses, j, 3), np.nan),
                   joint_std=np.full((n, j), np.nan), confidence=np.full(n, np.nan), visible=np.zeros((n, j), bool),
                   root_camera=np.full((n, 3), np.nan), root_camera_std=np.full((n, 3), np.nan))

    def world(self, frame: WorldFrame | None = None, video: bool = False) -> WorldPoses:
        """These rows in a world frame (:mod:`snappose3d.world`: the floor at z = 0, z up, x
        the camera's x on the floor, m): ``frame``'s, or, without one, the frame of the floor
        under these rows' people (:func:`world.estimate_floor`: the people of one image, or,
        with ``video``, a static camera's frames). Raises :class:`floor.FloorError` (an
        InputError) where no floor is found (too few feet)."""
        if frame is None:
            frame = WorldFrame.from_floor(estimate_floor(self.pose_3d_camera, video))
        return world_poses(frame, self.pose_3d, self.root_camera, self.joint_std, self.root_camera_std)

    def record(self, n: int) -> dict:
        """Row ``n`` as a JSON person record: the fields of RECORD_UNITS, in those units, to
        RECORD_DECIMALS decimals, NaN as null."""
        values = {"pose_3d": self.pose_3d, "hypotheses": self.hypotheses, "joint_std": self.joint_std,
                  "root_camera": self.root_camera, "root_camera_std": self.root_camera_std,
                  "pose_3d_camera": self.pose_3d_camera}
        return {**{k: json_values(v[n], RECORD_DECIMALS) for k, v in values.items()},
                "confidence": float(self.confidence[n])}


@dataclass(frozen=True)
class Sampling:
    """The sampling and aggregation options :meth:`SnapPose3D.lift` takes, checked
    (:meth:`SnapPose3D.check_options`)."""

    hypotheses: int
    steps: int
    seed: int
    aggregation: str
    f: np.ndarray | None = None  # (2,) px focal lengths; None without intrinsics
    c: np.ndarray | None = None  # (2,) px principal point
    test_flip: bool = True  # half the hypotheses from the mirrored 2D (models.flip_test)

    @property
    def intrinsics(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """((fx, fy), (cx, cy)) px as plain floats, or None."""
        return None if self.f is None else (tuple(self.f.tolist()), tuple(self.c.tolist()))


def lift_each(lift: Callable[..., LiftResult], keypoints_2d: np.ndarray, visible: np.ndarray | None = None,
              images: list | None = None) -> list[LiftResult | InputError]:
    """Each row through ``lift(keypoints, visible=..., images=...)`` alone (with its own image,
    where ``images`` has one a row): its result, or the refusal it raised, so that one row's
    refusal does not take the others with it."""
    out: list[LiftResult | InputError] = []
    for i in range(len(keypoints_2d)):
        try:
            out.append(lift(keypoints_2d[i:i + 1], visible=None if visible is None else visible[i:i + 1],
                            images=None if images is None else images[i:i + 1]))
        except InputError as exc:
            out.append(exc)
    return out


class LifterRuntime(Protocol):
    """What the API needs of a lifter: the torch ``models.lifter.Lifter`` and the ONNX
    Runtime ``inference.onnx.OnnxLifter`` both have it."""

    config: Config

    def eval(self) -> "LifterRuntime": ...

    def sample_numpy(self, pose_2d: np.ndarray, hypotheses: int, steps: int, seed: int = 0, batch_size: int = 64,
                     progress: str | None = None, visible: np.ndarray | None = None) -> np.ndarray: ...


TORCH_MISSING = ("{path}: a torch checkpoint needs torch, which the base install leaves out; "
                 "install the training extra (pip install torch==2.14.1 torchvision==0.29.1 'snappose3d[train]'), "
                 "or load an ONNX export (snappose3d export --onnx FILE)")


class SnapPose3D:
    """A loaded lifter with input checking, batching, aggregation and confidence."""

    def __init__(self, lifter: LifterRuntime):
        self.lifter = lifter.eval()

    @classmethod
    def load(cls, path: str | Path | None = None, threads: int = 0, device: str = "cpu") -> "SnapPose3D":
        """A checkpoint written by ``snappose3d train`` (run by torch on ``device``: cpu, auto,
        cuda or cuda:N; bf16 autocast on a GPU that has it), an ONNX export (``.onnx``, run by
        ONNX Runtime on the CPU with ``threads`` threads, 0 = its default), or a shipped model
        by its name (:data:`SHIPPED_MODELS`; none: ``general``), run through ONNX Runtime
        (through torch where ``device`` names a GPU). The default device is the CPU, so that
        results stay the CPU's unless asked; ``auto`` takes a GPU for a torch checkpoint, the
        CPU for ONNX."""
        on_cpu = str(device).strip().lower() in ("cpu", "auto")
        if path is None or (isinstance(path, str) and not Path(path).suffix and not Path(path).exists()):
            weights = shipped_weights(path or DEFAULT_MODEL)  # a name: an unknown one is an error that lists them
            onnx_path = weights.with_suffix(".onnx")
            path = onnx_path if onnx_path.is_file() and on_cpu else weights
        if Path(path).suffix.lower() == ".onnx":
            from .onnx import OnnxLifter

            if not on_cpu:
                raise InputError(f"device {device!r}: an ONNX export runs on the CPU (ONNX Runtime); "
                                 "load the safetensors checkpoint to run on a GPU")
            return cls(OnnxLifter(path, threads))
        try:
            from ..models.checkpoint import load_lifter
        except ImportError as exc:
            if exc.name not in ("torch", "safetensors", "diffusers", "timm", "torchvision"):
                raise
            raise ImportError(TORCH_MISSING.format(path=path), name=exc.name) from exc
        from ..models.device import resolve_device

        return cls(load_lifter(path).to(resolve_device(device)))

    @property
    def is_diffusion(self) -> bool:
        return self.lifter.config.model.objective == "diffusion"

    @property
    def max_hidden_joints(self) -> int:
        """How many of the 17 joints may be hidden in one frame (0: the model needs them all)."""
        cfg = self.lifter.config
        return cfg.train.hide_max_joints if cfg.model.visibility else 0

    def lift(self, keypoints_2d: np.ndarray, image_size: tuple[float, float], *, hypotheses: int = DEFAULT_HYPOTHESES,
             steps: int = DEFAULT_STEPS, aggregation: str = "median", seed: int = 0, layout: str = "h36m",
             intrinsics: tuple[tuple[float, float], tuple[float, float]] | None = None,
             batch_size: int = 256, visible: np.ndarray | None = None,
             images: np.ndarray | list[np.ndarray] | None = None, test_flip: bool = True) -> LiftResult:
        """Lift (N, K, 2) pixel keypoints in ``layout`` (default the H36M 17-joint order).

        ``image_size`` is (width, height) in pixels. ``aggregation`` is average, median,
        random or (with intrinsics) reprojection. ``intrinsics``: ((fx, fy), (cx, cy)) px, a
        mapping with fx, fy, cx and cy, or a 3 x 3 intrinsic matrix, for images of
        ``image_size`` (a field of view over 170 or under 0.5 degrees is refused). ``visible`` is
        an (N, K) mask, booleans or scores (a joint scoring below VISIBLE_THRESHOLD is
        hidden); a hidden joint's coordinates are ignored and may be NaN, and a derived
        joint is hidden when one of its sources is. ``images``: for a model with the image
        branch, the RGB uint8 image each row of keypoints was found in, (H, W, 3) for all rows
        or one per row (a list or an (N, H, W, 3) array); pose-only models ignore it.
        ``test_flip``: half the hypotheses come from the mirror image of the 2D (and crops),
        mirrored back (:mod:`snappose3d.models.flip_test`; a one-hypothesis model averages the
        two). The same seed gives the same hypotheses on the same machine.
        """
        opts = self.check_options(hypotheses, steps, seed, aggregation, intrinsics, test_flip)
        hypotheses, steps, seed, f, c = opts.hypotheses, opts.steps, opts.seed, opts.f, opts.c
        batch_size = checks.count("batch_size", batch_size)
        if not isinstance(layout, str) or layout not in LAYOUTS:
            raise InputError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
        vis = self._check_visible(visible, keypoints_2d, layout)
        k2d = self._check_keypoints(keypoints_2d, layout)
        w, h = checks.image_sizes(image_size, 1)[0]
        if f is not None:
            checks.focal_for_image(f, (w, h))
            checks.principal_point_in_image(c, (w, h))
        checks.keypoints(k2d, np.broadcast_to([w, h], (len(k2d), 2)), vis)
        hidden_count = (~vis).sum(1)
        if hidden_count.max(initial=0) > self.max_hidden_joints:
            i = int(np.argmax(hidden_count))
            names = ", ".join(JOINT_NAMES[j] for j in np.flatnonzero(~vis[i]))
            if self.max_hidden_joints == 0:
                raise InputError(f"frame {i} hides {names}, but this model was trained without a visibility mask "
                                 "and needs all 17 joints")
            raise InputError(f"frame {i} has too few visible joints to lift: {names} hidden "
                             f"({hidden_count[i]}; this model takes at most {self.max_hidden_joints})")
        if len(k2d) == 0:  # an empty batch (a frame with no one in it) lifts to empty arrays
            return LiftResult.nan(0, hypotheses)
        # Hidden coordinates are never read; "rays" without intrinsics assume a field of view.
        x, rot = lifter_inputs(k2d, (w, h), self.input_norm, vis, f, c)  # rot: the lifter's frame -> the camera's
        if self.uses_image:
            self._check_images(images, len(k2d), w, h)

        def sample(xs: np.ndarray, count: int, s: int, v: np.ndarray, mirrored: bool) -> np.ndarray:
            crops = self._crops(images, k2d, vis, mirrored) if self.uses_image else {}
            return self.lifter.sample_numpy(xs, count, steps, s, batch_size, visible=None if v.all() else v, **crops)

        hyps = sample_with_flip(sample, x, hypotheses, seed, vis) if opts.test_flip else \
            sample(x, hypotheses, seed, vis, False)
        hyps = rotate_rows(hyps, rot)
        pose = agg.aggregate(hyps, aggregation, seed=seed, uv=k2d, f=f, c=c, visible=vis)
        fr, cr = (f, c) if f is not None else assumed_intrinsics(np.array([w, h]))
        root, root_std = root_position(pose, hyps, k2d, fr, cr, vis)
        return LiftResult(pose_3d=pose, hypotheses=hyps, joint_std=agg.joint_spread(hyps),
                          confidence=agg.confidence(hyps), visible=vis, root_camera=root, root_camera_std=root_std)

    def lift_chunks(self, keypoints_2d: np.ndarray, image_size: tuple[float, float], *, chunk_size: int = CHUNK_ROWS,
                    visible: np.ndarray | None = None, seed: int = 0, skip_refused: bool = False,
                    progress: Callable[[int, int], object] | None = None,
                    **options) -> Iterator[tuple[slice, LiftResult, dict[int, str]]]:
        """:meth:`lift` over many rows in chunks of ``chunk_size``, with memory bounded by a
        chunk whatever N: yields (rows, result, refused) in order. ``keypoints_2d`` (and
        ``visible``) may be memory-mapped arrays (``np.load(path, mmap_mode="r")``): only a
        chunk is read at a time. Chunk k samples with seed ``seed + k``. With ``skip_refused``,
        a chunk holding rows the lifter refuses is lifted row by row: those rows come back NaN
        and ``refused`` maps each (its index in ``keypoints_2d``) to the reason; without, the
        refusal is raised. ``progress(rows done, rows)`` is called after each chunk.
        ``options`` are :meth:`lift`'s (hypotheses, steps, aggregation, layout, intrinsics,
        batch_size)."""
        chunk_size = checks.count("chunk_size", chunk_size)
        n = len(keypoints_2d)
        if visible is not None and len(visible) != n:
            raise InputError(f"visible has {len(visible)} rows for {n} rows of keypoints")
        for k, start in enumerate(range(0, n, chunk_size)):
            rows = slice(start, min(start + chunk_size, n))
            k2d = np.asarray(keypoints_2d[rows])
            vis = None if visible is None else np.asarray(visible[rows])
            refused: dict[int, str] = {}
            try:
                result = self.lift(k2d, image_size, seed=seed + k, visible=vis, **options)
            except InputError:
                if not skip_refused:
                    raise
                result, refused = self._lift_rows(k2d, image_size, seed + k, vis, start, options)
            if progress is not None:
                progress(rows.stop, n)
            yield rows, result, refused

    def _lift_rows(self, k2d: np.ndarray, image_size, seed: int, vis: np.ndarray | None, start: int,
                   options: dict) -> tuple[LiftResult, dict[int, str]]:
        """A chunk lifted row by row: refused rows NaN, with their reasons by absolute index."""
        parts = lift_each(functools.partial(self.lift, image_size=image_size, seed=seed, **options), k2d, vis)
        done = [i for i, r in enumerate(parts) if isinstance(r, LiftResult)]
        out = LiftResult.nan(len(k2d), parts[done[0]].hypotheses.shape[1] if done else
                             options.get("hypotheses", DEFAULT_HYPOTHESES))
        arrays = [f.name for f in dataclasses.fields(LiftResult) if f.name != "joint_names"] if done else []
        for name in arrays:
            getattr(out, name)[done] = np.concatenate([getattr(parts[i], name) for i in done])
        return out, {start + i: str(r) for i, r in enumerate(parts) if isinstance(r, InputError)}

    @property
    def input_norm(self) -> str:
        """How this model's 2D input is normalised (``camera.INPUT_NORMS``)."""
        return self.lifter.config.model.input_norm

    @property
    def identity(self) -> dict[str, str]:
        """What an output records of the model that made it: its config's name (``large``'s is
        not ``general``'s) and its input normalisation."""
        return {"model": self.lifter.config.name, "input_norm": self.input_norm}

    @staticmethod
    def check_options(hypotheses: int, steps: int, seed: int, aggregation: str,
                      intrinsics: tuple[tuple[float, float], tuple[float, float]] | None = None,
                      test_flip: bool = True) -> Sampling:
        """The sampling and aggregation options :meth:`lift` takes, checked; InputError names
        the option at fault."""
        hypotheses, steps = checks.count("hypotheses", hypotheses), checks.count("steps", steps)
        if not isinstance(test_flip, (bool, np.bool_)):
            raise InputError(f"test_flip must be True or False, got {test_flip!r}")
        seed = checks.count("seed", seed, 0)
        if not isinstance(aggregation, str) or aggregation not in agg.AGGREGATIONS or \
                aggregation in ("best_pose", "best_joint"):
            raise InputError(f"aggregation must be one of average, median, random, reprojection; got {aggregation!r}")
        if aggregation == "reprojection" and intrinsics is None:
            raise InputError("aggregation='reprojection' needs intrinsics=((fx, fy), (cx, cy))")
        if intrinsics is None:
            return Sampling(hypotheses, steps, seed, aggregation, test_flip=bool(test_flip))
        f, c = checks.camera(intrinsics)
        return Sampling(hypotheses, steps, seed, aggregation, f, c, bool(test_flip))

    @property
    def uses_image(self) -> bool:
        cfg = getattr(self.lifter, "config", None)
        return cfg is not None and cfg.model.uses_image

    def _check_images(self, images, rows: int, width: float, height: float) -> None:
        """InputError unless ``images`` is one RGB uint8 image of (width, height), or one a row."""
        if images is None:
            raise InputError(f"this model (context {self.lifter.config.model.context!r}) also needs the image: "
                             "lift(..., images=RGB array)")
        one = isinstance(images, np.ndarray) and images.ndim == 3
        if not one and not (isinstance(images, (list, tuple)) or (isinstance(images, np.ndarray) and images.ndim == 4)):
            raise InputError("images must be one RGB uint8 (H, W, 3) image, or a list or (N, H, W, 3) array of them")
        if not one and len(images) != rows:
            raise InputError(f"images: one (H, W, 3) image or one per row of keypoints ({rows}), got {len(images)}")
        for i in range(1 if one else rows):
            img = np.asarray(images if one else images[i])
            if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
                raise InputError(f"images must be RGB uint8 (H, W, 3), got {img.dtype} {img.shape}")
            if (img.shape[1], img.shape[0]) != (width, height):
                raise InputError(f"image {i} is {img.shape[1]} x {img.shape[0]} px but image_size is "
                                 f"{width:g} x {height:g}: the 2D and the crop would disagree")

    def _crops(self, images, k2d: np.ndarray, vis: np.ndarray, mirrored: bool) -> dict[str, np.ndarray]:
        """The image branch's inputs (``images`` checked by :meth:`_check_images`): each row's
        crop around its 2D pose and its joints in the crop, mirrored with ``mirrored``."""
        from ..data.crops import branch_inputs

        one = isinstance(images, np.ndarray) and images.ndim == 3
        size = self.lifter.config.model.image_size
        pairs = [branch_inputs(np.asarray(images if one else images[i]), k2d[i], size, vis[i], mirror=mirrored)
                 for i in range(len(k2d))]
        return {"images": np.stack([p[0] for p in pairs]), "crop_joints": np.stack([p[1] for p in pairs])}

    @staticmethod
    def _as_keypoints(keypoints_2d: np.ndarray, layout: str) -> np.ndarray:
        if layout not in LAYOUTS:
            raise InputError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
        try:
            k = np.asarray(keypoints_2d, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"keypoints_2d is not a numeric array: {exc}") from exc
        n_src = LAYOUTS[layout].num_joints
        if k.ndim != 3 or k.shape[1:] != (n_src, 2):
            raise InputError(f"keypoints_2d must have shape (N, {n_src}, 2) for layout {layout!r}, got {k.shape}")
        return k

    def _check_visible(self, visible, keypoints_2d, layout: str) -> np.ndarray:
        """(N, 17) bool in the H36M order: all True when ``visible`` is None."""
        k = self._as_keypoints(keypoints_2d, layout)
        if visible is None:
            return np.ones((len(k), len(JOINT_NAMES)), bool)
        try:
            v = np.asarray(visible, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"visible is not a numeric or boolean array: {exc}") from exc
        if v.shape != k.shape[:2]:
            raise InputError(f"visible must have shape {k.shape[:2]} (frames, joints of layout {layout!r}), got {v.shape}")
        if not np.isfinite(v).all():
            raise InputError("visible holds NaN or infinite values")
        return convert_scores(v, layout) >= VISIBLE_THRESHOLD

    @classmethod
    def _check_keypoints(cls, keypoints_2d: np.ndarray, layout: str) -> np.ndarray:
        k = cls._as_keypoints(keypoints_2d, layout)
        spec = LAYOUTS[layout]
        if spec.missing:
            raise InputError(f"layout {layout!r} lacks joints the lifter needs: {', '.join(spec.missing)}")
        return convert(k, layout)
