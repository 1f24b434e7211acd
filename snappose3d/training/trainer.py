"""``snappose3d train``: the paper's recipe on the placed Human3.6M mocap or an image dataset.

``train.data = "mocap"`` trains on every camera's view of the placed mocap;
``train.data = "images"`` on an image dataset in the H36M-Toolbox layout (its train and
validation splits), where an image model's crops are read in ``train.workers``
data-loader processes and a pose-only model reads the annotations alone.

Single process by default, on ``device`` (:func:`snappose3d.models.device.resolve_device`:
a GPU when there is one; bf16 autocast for the forward pass on a GPU that has it). Under
``torchrun`` (WORLD_SIZE > 1) each process takes a disjoint share of every batch through
torch DDP: NCCL with each process on the GPU of its local rank, gloo on the CPU. Rank 0
holds the run folder's lock and writes it (:mod:`.run_folder`: the run's id, config, log,
checkpoints and state for ``--resume``). A run is named steps over a frozen
:class:`RunSpec`: build (model, optimiser, counters), the data, each epoch's batches (one
generator over the three sources), the end of an epoch (validate, save, log). Every epoch draws its frames, flips and noise
from generators seeded by (seed, epoch, rank), so a resumed run repeats what an
uninterrupted one would have done. The generators stay on the CPU whatever the device (what
they draw is moved to it), so a seed draws the same on any device.
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from .. import checks
from ..camera import rotate_rows
from ..data.readers.h36m import CAMERA_IDS, TRAIN_SUBJECTS, H36MMocap, capture_centre, rows_inputs, training_poses
from ..data.rows import Rows
from ..data.synthesis.stream import PoseStream
from ..files import FolderLock
from ..metrics import mpjpe
from ..models.checkpoint import check_tensors
from ..models.config import Config, ModelConfig
from ..models.device import autocast, rank_device, resolve_device, to_device
from ..models.lifter import Lifter
from ..skeleton import FLIP_PERM, flip_joints, hide_random_joints
from .run_folder import RunFolder

VAL_SUBJECT = "S8"  # its subaction-2 sequences are held out for validation
DDP_TIMEOUT = datetime.timedelta(hours=1)


def training_rows(config: Config, data: str | Path, *, keypoints: str | Path | None = None,
                  cameras: str | Path | None = None, cache_dir=None) -> tuple[Rows, list]:
    """The checked :class:`Rows` a run trains and validates on, and for an image model the
    two :class:`~snappose3d.data.readers.images.ImageFrames` (train split with flipping, validation
    split without) whose crops it reads.

    ``train.data`` "mocap" or "mixed" reads the training subjects of the Human3.6M mocap
    folder ``data``, through all 4 cameras (for "mixed" these rows only validate); with
    ``keypoints`` the same subjects come from VideoPose3D's files instead: ``data`` is
    ``data_3d_h36m.npz``, ``keypoints`` a ``data_2d_h36m_<name>.npz`` (a detector's 2D, e.g.
    CPN's, or the ground truth's) and ``cameras`` the ``cameras.pkl`` (default: beside
    ``data``). "images" reads an image dataset's train then validation split, the latter
    marked ``extra["validation"]``; with ``train.val_split`` equal to ``train.train_split``
    (H36M-Toolbox's own files, whose other split holds the test subjects) the validation
    rows are the train split's S8 subaction-2 records instead. Either way an image row's
    ``frame`` is its position in its split's ImageFrames.
    """
    tc = config.train
    if keypoints is not None:
        if tc.data != "mocap":
            raise ValueError(f"VideoPose3D files (--keypoints) give 2D/3D rows: train.data must be 'mocap', "
                             f"not {tc.data!r}")
        from ..data.readers.videopose3d import load_videopose3d
        return load_videopose3d(data, keypoints, cameras, subjects=TRAIN_SUBJECTS), []
    if tc.data == "images":
        from ..data.readers.images import ImageFrames

        m = config.model
        frames = [ImageFrames(data, tc.train_split, tc.layout, crop_size=m.image_size, images=m.uses_image,
                              flip=tc.flip, seed=tc.seed),
                  ImageFrames(data, tc.val_split, tc.layout, crop_size=m.image_size, images=m.uses_image)]
        train = frames[0].to_rows()
        if tc.val_split == tc.train_split:
            held = (train.extra["subject"] == VAL_SUBJECT) & (train.extra["subaction"] == 2)
            if not held.any():
                raise ValueError(f"train.val_split = train.train_split = {tc.train_split!r} validates on that split's "
                                 f"{VAL_SUBJECT} subaction-2 records, and it has none (records need 'subject' and "
                                 "'subaction')")
            rows = train.replace(extra={**train.extra, "validation": held})
        else:
            parts = [train, frames[1].to_rows()]
            rows = Rows.concatenate([p.replace(extra={**p.extra, "validation": np.full(len(p), held)})
                                     for p, held in zip(parts, (False, True))])
        return rows, frames if m.uses_image else []
    rows = H36MMocap(data, subjects=TRAIN_SUBJECTS, cache_dir=cache_dir, progress=True).views(TRAIN_SUBJECTS)
    return rows.check(f"h36m {data}"), []  # the checks lift makes, for training alike


def lifter_arrays(rows: Rows, input_norm: str) -> tuple[np.ndarray, np.ndarray]:
    """What the lifter trains on: ``pose_2d`` (N, 17, 2) float32 normalised by ``input_norm``
    and ``pose_3d`` (N, 17, 3) float32 metres in the lifter's frame (the camera's, or for
    ``crop`` the virtual camera's)."""
    pose_2d, q = rows_inputs(rows, input_norm)
    return pose_2d, rotate_rows(rows.pose_3d, np.swapaxes(q, 1, 2)).astype(np.float32)


def is_validation(subject, name):
    """S8's subaction-2 sequences (names not ending ' 1') are held out for validation: a bool
    for one sequence, an array for arrays of subjects and sequence names."""
    return (np.asarray(subject) == VAL_SUBJECT) & ~np.char.endswith(np.asarray(name).astype(str), " 1")


def mixed_stream(config: Config, data: str | Path, bandai: str | Path | None, cache_dir=None) -> PoseStream:
    """The ``mixed`` training stream: the Human3.6M training subjects' poses (validation
    sequences left out) and the Bandai training clips, through the synthesis of config."""
    mocap = H36MMocap(data, subjects=TRAIN_SUBJECTS, cache_dir=cache_dir, progress=True)
    pools = {"h36m": training_poses(mocap, TRAIN_SUBJECTS, exclude=lambda seq: is_validation(seq.subject, seq.name))}
    if config.synthesis.pools.get("bandai", 0) > 0:
        from ..data.readers.bandai import load_bandai, split_clips, to_h36m

        root = Path(bandai) if bandai is not None else Path(data).parent / "bandai_motion_1"
        train_clips, _ = split_clips(load_bandai(root))  # the held-out contents are never read into training
        pools["bandai"] = to_h36m(train_clips, reference=pools["h36m"][::10]).astype(np.float32)
    cams = []
    for subject in TRAIN_SUBJECTS:
        group = [mocap.camera(subject, c) for c in CAMERA_IDS]
        cams += [(cam, capture_centre(group)) for cam in group]
    return PoseStream(pools, config.synthesis, cams, max_hidden=config.train.hide_max_joints)


def stream_batch(stream: PoseStream, config: Config, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """One batch of the mixed stream: normalised 2D (n, 17, 2), 3D targets (n, 17, 3, in the
    lifter's frame) and
    visibility (n, 17): the stream's (outside the image, flagged detector errors) with joint
    dropout on top, never hiding more than ``train.hide_max_joints`` joints."""
    tc = config.train
    s = stream.sample(rng, n)
    dropped = s.visible & hide_joints(rng, n, config.model.num_joints, tc.hide_fraction, tc.hide_max_joints)
    visible = np.where(((~dropped).sum(1) > tc.hide_max_joints)[:, None], s.visible, dropped)
    rows = Rows(s.keypoints_2d, s.pose_3d, s.image_size, np.full(n, "stream"), np.arange(n), f=s.f, c=s.c,
                visible=visible)
    return (*lifter_arrays(rows, config.model.input_norm), visible)


def split_validation(rows: Rows, val_frames: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train rows, validation rows), positions in ``rows``: S8's subaction-2 sequences (names
    not ending ' 1') are held out, or the rows marked ``extra["validation"]`` (an image
    dataset's validation split); at most ``val_frames`` of them validate."""
    if "validation" in rows.extra:
        held = rows.extra["validation"]
        val_idx = np.flatnonzero(held)
        val_idx = np.sort(np.random.default_rng(seed).choice(val_idx, size=min(val_frames, len(val_idx)), replace=False))
        return np.flatnonzero(~held), val_idx
    held = is_validation(rows.extra["subject"], rows.extra["seq"])
    val_idx = np.flatnonzero(held)
    if len(val_idx) == 0:  # e.g. a run without S8: hold out a random slice instead
        val_idx = np.random.default_rng(seed).choice(len(held), size=min(val_frames, len(held) // 10), replace=False)
        held = np.zeros(len(held), bool)
        held[val_idx] = True
    val_idx = np.sort(np.random.default_rng(seed).choice(val_idx, size=min(val_frames, len(val_idx)), replace=False))
    return np.flatnonzero(~held), val_idx


def validation_arrays(config: Config, data: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The frames a run of ``config`` on ``data`` (as :func:`training_rows` reads it) validates
    on (:func:`split_validation`), as :func:`lifter_arrays` gives them:
    (N, 17, 2) normalised 2D and (N, 17, 3) root-relative metres in the lifter's frame."""
    rows, _ = training_rows(config, data)
    _, val = split_validation(rows, config.train.val_frames, config.train.seed)
    return lifter_arrays(rows[val], config.model.input_norm)


def flip_batch(pose_2d: np.ndarray, pose_3d: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror the rows where ``mask`` holds: image x -> -x with left/right swapped, in 2D and 3D
    (new arrays; the inputs are not modified)."""
    pose_2d, pose_3d = pose_2d.copy(), pose_3d.copy()
    pose_2d[mask] = flip_joints(pose_2d[mask])
    pose_3d[mask] = flip_joints(pose_3d[mask])
    return pose_2d, pose_3d


def learning_rate(tc, epoch: int, iteration: int) -> float:
    """The paper's schedule, lr x decay^epoch, after a linear warm-up over ``warmup_iterations``."""
    warm = min(1.0, (iteration + 1) / tc.warmup_iterations) if tc.warmup_iterations > 0 else 1.0
    return tc.lr * tc.lr_decay ** epoch * warm


def hide_joints(rng: np.random.Generator, n: int, num_joints: int, fraction: float, max_joints: int) -> np.ndarray:
    """Joint dropout: (n, num_joints) visibility with ``fraction`` of the rows hiding
    1..``max_joints`` (uniform) distinct random joints."""
    if fraction <= 0 or max_joints <= 0:
        return np.ones((n, num_joints), bool)
    rows = rng.random(n) < fraction
    k = rng.integers(1, max_joints + 1, size=n)
    return hide_random_joints(rng, np.where(rows, k, 0), num_joints)


def load_initial_weights(lifter: Lifter, path: str | Path) -> list[str]:
    """Start from another checkpoint's weights (fine-tuning); tensors it lacks (e.g. a new
    mask token) keep their initialisation and are returned. Model settings other than
    ``visibility`` must agree (a model trained for another target or scale would load
    silently wrong); shape mismatches are errors too."""
    from ..models.checkpoint import load_state, read_config

    raw = read_config(path).get("model", {})
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: bad config: [model] must be a table, not a {type(raw).__name__}")
    try:  # through ModelConfig, so that JSON lists compare equal to tuples and old files get defaults
        theirs = {k: v for k, v in dataclasses.asdict(ModelConfig(**raw)).items() if k in raw}
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: its model settings are not valid here: {exc}") from exc
    ours = dataclasses.asdict(lifter.config.model)
    differ = sorted(k for k in ours if k not in ("visibility", "dropout") and k in theirs and theirs[k] != ours[k])
    if differ:
        raise ValueError(f"{path}: model settings differ from the config: "
                         + ", ".join(f"{k} {theirs[k]!r} vs {ours[k]!r}" for k in differ))
    return load_state(lifter, path, allow_missing=True)


def validate(lifter: Lifter, pose_2d: np.ndarray, pose_3d: np.ndarray, hypotheses: int, steps: int,
             batch: int = 256, frames=None, workers: int = 0) -> float:
    """MPJPE in mm of the mean of ``hypotheses`` samples (seed 0); an image model samples
    ``frames`` (the ImageFrames of the same rows) instead of ``pose_2d``."""
    lifter.eval()
    if frames is not None:
        from ..models.frames import sample_frames
        pred = sample_frames(lifter, frames, hypotheses, steps, seed=0, batch_size=batch, workers=workers).mean(1)
    else:
        pred = lifter.sample_numpy(pose_2d, hypotheses, steps, seed=0, batch_size=batch).mean(1)
    lifter.train()
    return float(np.mean(mpjpe(pred * 1000, pose_3d * 1000)))


def epoch_seed(tc, epoch: int, rank: int) -> int:
    """The seed of an epoch's torch generators (noise, data-loader workers) on one rank."""
    return int(tc.seed * 1_000_003 + epoch * 1009 + rank)


def _image_loader(frames, rows: np.ndarray, tc, rank: int, per_rank: int, epoch: int, device: torch.device):
    """Batches of this rank's share of ``rows`` (positions in ``frames``), read and
    cropped in ``tc.workers`` processes; flips are seeded inside the dataset."""
    from torch.utils.data import DataLoader

    frames.set_epoch(epoch)
    n = len(rows) // tc.batch_size
    batches = [rows[b * tc.batch_size + rank * per_rank: b * tc.batch_size + (rank + 1) * per_rank].tolist()
               for b in range(n)]
    # Its own generator: the loader's worker seeds then never draw on the global torch stream.
    gen = torch.Generator().manual_seed(epoch_seed(tc, epoch, rank))
    # Pinned batches copy to a GPU while it computes (the copies do not wait: to_device).
    return DataLoader(frames, batch_sampler=batches, num_workers=tc.workers, generator=gen,
                      pin_memory=device.type == "cuda")


def train_step(model: torch.nn.Module, opt: torch.optim.Optimizer, inputs: tuple, generator: torch.Generator,
               device: torch.device) -> torch.Tensor:
    """One optimiser update: ``inputs`` (pose_2d, pose_3d, visible or None[, images,
    crop_joints]) moved to ``device``, the loss under its autocast (bf16 on a GPU that has
    it, fp32 on the CPU), backward, step. ``model`` is a :class:`Lifter` or its DDP wrapper
    (forward() is the loss); ``generator`` draws the noise on the CPU. Returns the loss."""
    pose_2d, pose_3d, visible, *crops = (None if t is None else to_device(t, device) for t in inputs)
    with autocast(device):
        loss = model(pose_2d, pose_3d, generator, visible, *crops)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss


def train(config: Config, data: str | Path, out: str | Path, *, resume: bool = False,
          cache_dir: str | Path | None = None, rows: Rows | None = None,
          keypoints: str | Path | None = None, cameras: str | Path | None = None,
          max_iterations: int | None = None, init: str | Path | None = None,
          backbone_weights: str | Path | None = None, bandai: str | Path | None = None,
          stream: PoseStream | None = None, overwrite: bool = False,
          device: str | torch.device = "auto") -> Lifter:
    """Train ``config`` on ``data`` (the h36m folder, or an image dataset) into ``out``; returns the lifter.

    ``resume`` continues the run in ``out`` from its state.pt (an error if there is none,
    if it is another run's, or if it does not fit ``config``: only ``train.epochs``,
    ``threads`` and ``workers`` may change; :class:`RunFolder`); without it, a folder that
    already holds a run is an error unless ``overwrite``, which deletes that run first.
    Rank 0 holds the folder's lock (:class:`snappose3d.files.FolderLock`) for the whole run.
    ``keypoints`` and ``cameras`` read Human3.6M from VideoPose3D's files (:func:`training_rows`);
    ``rows`` (as :func:`training_rows` gives them) skips the data loading, for tests;
    ``max_iterations`` stops early (a smoke run) after that many iterations (optimiser updates); ``init`` is a
    checkpoint to fine-tune from (ignored when resuming, where state.pt has the weights);
    ``backbone_weights`` an official pose-HRNet state dict for an image model's backbone;
    ``bandai`` the Bandai motion folder of ``mixed`` data (default: beside ``data``);
    ``stream`` a ready :class:`PoseStream` for ``mixed`` data (with ``rows``, for tests);
    ``device`` auto, cpu, cuda or cuda:N (under torchrun a GPU run puts each process on
    ``cuda:LOCAL_RANK``). The lifter is returned on that device.
    """
    if resume and overwrite:
        raise ValueError("resume continues the run in the folder, overwrite replaces it: choose one")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    dev = rank_device(resolve_device(device)) if world > 1 else resolve_device(device)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)  # NCCL and the barriers use the current device
    if world > 1 and not dist.is_initialized():
        # Rank 0 validates and saves alone at the end of each epoch while the others wait at
        # a barrier: a timeout that outlasts an image model's validation and a large state.
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo", timeout=DDP_TIMEOUT)
    rank = dist.get_rank() if world > 1 else 0
    spec = RunSpec(config, data, Path(out), resume, overwrite, cache_dir, rows, keypoints, cameras, max_iterations,
                   init, backbone_weights, bandai, stream, world, rank, dev)
    if resume:
        RunFolder(spec.out).require_state()  # before the lock creates the folder; checked again under it
    with FolderLock(out) if rank == 0 else contextlib.nullcontext():
        return _train(spec)


@dataclass(frozen=True)
class RunSpec:
    """What :func:`train` was asked (see there), with the process's place in the run."""

    config: Config
    data: str | Path
    out: Path
    resume: bool
    overwrite: bool
    cache_dir: str | Path | None
    rows: Rows | None
    keypoints: str | Path | None
    cameras: str | Path | None
    max_iterations: int | None
    init: str | Path | None
    backbone_weights: str | Path | None
    bandai: str | Path | None
    stream: PoseStream | None
    world: int  # processes
    rank: int  # this one's
    device: torch.device


@dataclass
class Counters:
    """Where the run is: the next epoch, the best validation so far (mm), optimiser updates done."""

    epoch: int = 0
    best: float = float("inf")
    iteration: int = 0


@dataclass(frozen=True)
class TrainingData:
    """The rows a run trains and validates on, and the batch sources beside them."""

    pose_2d: np.ndarray  # (N, 17, 2) float32, normalised (lifter_arrays)
    pose_3d: np.ndarray  # (N, 17, 3) float32 metres, the lifter's frame
    frame: np.ndarray  # (N,) each row's frame number (for train.frame_stride)
    train_idx: np.ndarray  # rows trained on (positions)
    val_idx: np.ndarray  # rows validated on
    stream: PoseStream | None  # mixed data: batches drawn from it, the rows only validate
    image_frames: list  # an image model's [train, validation] ImageFrames, else []
    val_frames: object | None  # the validation rows' ImageFrames (an image model)


def _build(spec: RunSpec, folder: RunFolder) -> tuple[Lifter, torch.optim.Optimizer, Counters, bool]:
    """The model (initialised, fine-tuned from ``init``, its backbone loaded, or resumed), its
    optimiser and the counters; and whether the run resumes."""
    config, tc = spec.config, spec.config.train
    st = folder.resume_state(config) if spec.resume else None
    torch.manual_seed(tc.seed)
    lifter = Lifter(config)
    if spec.init is not None and not spec.resume:
        fresh = load_initial_weights(lifter, spec.init)
        if spec.rank == 0:
            print(f"initialised from {spec.init}; new tensors: {', '.join(fresh) or 'none'}", flush=True)
    if spec.backbone_weights is not None:
        if lifter.image_context is None:
            raise ValueError("--backbone-weights is for image models (model.context 'image' or 'both')")
        from ..models.backbone import load_official_hrnet
        load_official_hrnet(lifter.image_context.backbone, spec.backbone_weights)
    elif config.model.uses_image and config.model.backbone_frozen and spec.init is None and not spec.resume:
        raise ValueError("a frozen backbone needs pretrained weights (--backbone-weights pose_hrnet_w32_256x192.pth, "
                         "or --init): frozen at its random initialisation it would give meaningless features; "
                         "set model.backbone_frozen = false to train it from scratch")
    lifter.to(spec.device)  # before the optimiser, whose state (loaded below) then follows the weights there
    opt = torch.optim.Adam([p for p in lifter.parameters() if p.requires_grad], lr=tc.lr)
    counters = Counters()
    if st is not None:  # every rank loads it (to the CPU, then copied to its device)
        check_tensors(st["model"], lifter.state_dict(), folder.state_path)
        try:
            lifter.load_state_dict(st["model"])
            opt.load_state_dict(st["optimizer"])
            counters = Counters(int(st["epoch"]) + 1, float(st["best"]), int(st["iteration"]))
        except (RuntimeError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{folder.state_path}: the training state does not fit the config ({exc})") from exc
    return lifter, opt, counters, st is not None


def _training_data(spec: RunSpec) -> TrainingData:
    """The rows (read, or the caller's), the mixed stream, the split, checked."""
    config, tc = spec.config, spec.config.train
    rows, stream, image_frames = spec.rows, spec.stream, []
    if rows is None:
        rows, image_frames = training_rows(config, spec.data, keypoints=spec.keypoints, cameras=spec.cameras,
                                           cache_dir=spec.cache_dir)
    if stream is None and tc.data == "mixed":
        stream = mixed_stream(config, spec.data, spec.bandai, spec.cache_dir)
    train_idx, val_idx = split_validation(rows, tc.val_frames, tc.seed)
    _check_training_rows(rows, train_idx, tc, stream is not None)
    # An image model validates on the crops of the same rows (they follow the train split's).
    val_frames = image_frames[1].subset(rows.frame[val_idx]) if image_frames else None
    pose_2d, pose_3d = lifter_arrays(rows, config.model.input_norm)
    return TrainingData(pose_2d, pose_3d, rows.frame, train_idx, val_idx, stream, image_frames, val_frames)


def _epoch_batches(spec: RunSpec, data: TrainingData, epoch: int, rng: np.random.Generator
                   ) -> tuple[int, Iterator[tuple]]:
    """This epoch's number of batches and this rank's share of each, as ``train_step``'s
    inputs, from one of three sources: an image model's crops (data-loader processes), the
    mixed stream (drawn afresh each batch), or the rows (this epoch's frames, flips and
    hidden joints drawn from ``rng`` up front, in this order)."""
    config, tc = spec.config, spec.config.train
    per_rank = max(1, tc.batch_size // spec.world)
    phase = rng.integers(tc.frame_stride)
    order = data.train_idx[data.frame[data.train_idx] % tc.frame_stride == phase]  # this epoch's rows
    order = rng.permutation(order)
    n_batches = len(order) // tc.batch_size
    if data.stream is not None:  # drawn afresh each batch; the rows above only validate
        order, n_batches = order[:0], tc.samples_per_epoch // tc.batch_size
    flips = rng.random(len(order)) < 0.5 if tc.flip else np.zeros(len(order), bool)
    if tc.flip and tc.data == "images":  # the draws an image model's dataset makes, row by row
        from ..data.readers.images import mirrored
        flips = mirrored(tc.seed, epoch, order)
    visible = hide_joints(rng, len(order), config.model.num_joints, tc.hide_fraction, tc.hide_max_joints)

    def crops() -> Iterator[tuple]:
        for batch in _image_loader(data.image_frames[0], order, tc, spec.rank, per_rank, epoch, spec.device):
            yield batch["pose_2d"], batch["pose_3d"], None, batch["images"], batch["crop_joints"]

    def streamed() -> Iterator[tuple]:
        sl = slice(spec.rank * per_rank, (spec.rank + 1) * per_rank)
        while True:  # every rank draws the whole batch (one stream), then takes its share
            batch_2d, batch_3d, vis_b = stream_batch(data.stream, config, rng, tc.batch_size)
            flip_b = rng.random(tc.batch_size) < 0.5 if tc.flip else np.zeros(tc.batch_size, bool)
            batch_2d, batch_3d = flip_batch(batch_2d[sl], batch_3d[sl], flip_b[sl])
            vis_b = np.where(flip_b[sl, None], vis_b[sl][:, list(FLIP_PERM)], vis_b[sl])  # hidden joints swap too
            yield torch.from_numpy(batch_2d), torch.from_numpy(batch_3d), torch.from_numpy(vis_b)

    def from_rows() -> Iterator[tuple]:
        for b in range(n_batches):
            sl = slice(b * tc.batch_size + spec.rank * per_rank, b * tc.batch_size + (spec.rank + 1) * per_rank)
            batch_2d, batch_3d = flip_batch(data.pose_2d[order[sl]], data.pose_3d[order[sl]], flips[sl])
            vis = torch.from_numpy(visible[sl]) if tc.hide_max_joints else None
            yield torch.from_numpy(batch_2d), torch.from_numpy(batch_3d), vis

    source = crops if data.image_frames else streamed if data.stream is not None else from_rows
    return n_batches, source()


def _end_epoch(spec: RunSpec, folder: RunFolder, lifter: Lifter, opt: torch.optim.Optimizer, counters: Counters,
               data: TrainingData, epoch: int, losses: list[float], seconds: float, last_epoch: bool) -> None:
    """Rank 0: validate (every ``val_every`` epochs and at the end), save the epoch, print it."""
    tc = spec.config.train
    if spec.rank != 0:
        return
    val = float("nan")
    if (epoch + 1) % tc.val_every == 0 or last_epoch:
        val = validate(lifter, data.pose_2d[data.val_idx], data.pose_3d[data.val_idx], tc.val_hypotheses,
                       tc.val_steps, frames=data.val_frames, workers=tc.workers)
    row = [epoch + 1, counters.iteration, np.mean(losses) if losses else float("nan"), val,
           opt.param_groups[0]["lr"], len(losses) * tc.batch_size / max(seconds, 1e-9), seconds]
    counters.best = folder.end_epoch(lifter, opt, spec.config, row, epoch, counters.best)
    print(f"epoch {epoch + 1}: loss {row[2]:.5f} val MPJPE {val:.1f} mm ({row[5]:.0f} samples/s)", flush=True)


def _check_training_rows(rows: Rows, train_idx: np.ndarray, tc, streamed: bool) -> None:
    """Refuse rows a run would learn nothing from, before any epoch: 3D in another unit than
    metres, NaN in the 3D (a NaN loss), or fewer training rows than one batch (no iteration)."""
    checks.poses_in_metres("the training rows' 3D poses", rows.pose_3d)
    bad = ~np.isfinite(rows.pose_3d).all(axis=(1, 2))
    if bad.any():
        raise ValueError(f"{int(bad.sum())} training rows have NaN or infinite 3D joints (first: row "
                         f"{int(np.argmax(bad))}); every joint of every row is needed")
    if not streamed and len(train_idx) // tc.frame_stride < tc.batch_size:  # frame_stride >= 1 (config)
        raise ValueError(f"{len(train_idx)} training rows (every {tc.frame_stride}th an epoch) make no batch of "
                         f"{tc.batch_size}: lower train.batch_size or bring more rows")


def _train(spec: RunSpec) -> Lifter:
    """Build, read the data (after every check on the folder and the model: those fail in
    seconds), start the folder, then each epoch: its batches through ``train_step``, its end."""
    tc = spec.config.train
    if tc.threads > 0:
        torch.set_num_threads(tc.threads)
    folder = RunFolder(spec.out)
    old_run = folder.old_run(spec.overwrite) if not spec.resume and spec.rank == 0 else []
    lifter, opt, counters, resumed = _build(spec, folder)
    data = _training_data(spec)
    if spec.rank == 0:  # overwrite: the old run deleted only now, once the new one has its data and model
        folder.begin(spec.config, counters.epoch if resumed else None, old_run)
    if spec.world > 1:
        model = DistributedDataParallel(lifter, device_ids=[spec.device.index] if spec.device.type == "cuda" else None)
    else:
        model = lifter
    stop = spec.max_iterations
    for epoch in range(counters.epoch, tc.epochs):
        rng = np.random.default_rng([tc.seed, epoch])
        n_batches, batches = _epoch_batches(spec, data, epoch, rng)
        gen = torch.Generator().manual_seed(epoch_seed(tc, epoch, spec.rank))
        lifter.train()
        t0, losses = time.time(), []
        bar = tqdm(range(n_batches), desc=f"epoch {epoch + 1}/{tc.epochs}", disable=spec.rank != 0, leave=False)
        for b in bar:
            for group in opt.param_groups:
                group["lr"] = learning_rate(tc, epoch, counters.iteration)
            loss = train_step(model, opt, next(batches), gen, spec.device)
            counters.iteration += 1
            losses.append(loss.item())
            if not np.isfinite(losses[-1]):  # every later step would be NaN too: stop before writing this epoch
                raise ValueError(f"the loss became {losses[-1]} at epoch {epoch + 1}, iteration {counters.iteration}: "
                                 "training diverged (lower train.lr) or its inputs hold NaN; the files of the "
                                 "last finished epoch are kept")
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}",
                            samples_s=f"{(b + 1) * tc.batch_size / (time.time() - t0):.0f}")
            if stop is not None and counters.iteration >= stop:
                break
        last_epoch = epoch == tc.epochs - 1 or (stop is not None and counters.iteration >= stop)
        _end_epoch(spec, folder, lifter, opt, counters, data, epoch, losses, time.time() - t0, last_epoch)
        if spec.world > 1:
            dist.barrier()  # the others wait here, not inside the next epoch's first all-reduce
        if last_epoch:
            break
    if spec.world > 1:
        dist.barrier()
        dist.destroy_process_group()
    return lifter
