"""``snappose3d predict`` over many inputs: worker processes, resumable, one failure never stops the rest.

The inputs (:func:`expand`) are videos and images from folders, glob patterns and list files;
each is predicted as one :func:`.predict.predict` would, into ``<out>/<stem>.*``, by one of
``workers`` processes (each with its own ONNX Runtime and LiteRT sessions, ``threads`` =
cores // workers threads, so that workers x threads <= cores), while the parent holds the
folder's lock. An input whose outputs are complete and were made with the same options (its
JSON's header) is skipped, so that a rerun does only what is left or failed; every file lands
whole (:mod:`snappose3d.files`), so that a killed batch leaves no half-written output. On a Ray
cluster (:func:`run_ray`, the ``cluster`` extra) each input is a Ray task instead, retried on
another worker when its worker dies. Inputs and the output folder may be fsspec URLs
(:mod:`.urls`: s3://, gs://, ...): each worker copies its input in and uploads its finished
outputs. :class:`LiftKeypoints` lifts 2D keypoint rows in a Ray Data pipeline.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import glob
import multiprocessing
import os
from collections.abc import Callable, Collection, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..checks import InputError
from ..files import FolderLock
from . import DEFAULT_HYPOTHESES, DEFAULT_STEPS
from .api import RECORD_UNITS, LiftResult, SnapPose3D
from .media import IMAGE_SUFFIXES, Media
from .predict import Intrinsics, Options, options_header
from .outputs.sinks import fields
from .urls import Url, location, staged

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
LIST_SUFFIXES = (".txt", ".lst")  # a list file: one input path a line (# comments)
# The header fields that make two runs' outputs the same (the options), compared on a rerun.
SAME_RUN_FIELDS = ("format", "source", "hypotheses", "steps", "seed", "aggregation", "visibility_threshold",
                   "model", "input_norm", "smoothing", "intrinsics", "assumed_fov_deg")
Input = Path | Url  # a local file or folder, or one at an fsspec URL (:mod:`.urls`)


@dataclass
class BatchSummary:
    done: list[Input] = field(default_factory=list)
    skipped: list[Input] = field(default_factory=list)  # complete already, with the same options
    failed: list[tuple[Input, str]] = field(default_factory=list)  # (input, error)
    frames: int = 0
    people: int = 0

    def add(self, path: Input, result: Callable[[], tuple[int, int]]) -> None:
        """One input's end: ``result()`` gives its (frames, people) or raises what failed it."""
        try:
            frames, people = result()
        except BrokenProcessPool as exc:
            self.failed.append((path, f"its worker process died ({exc})"))
        except Exception as exc:  # one input's failure is reported, never the batch's end
            cause = getattr(exc, "cause", None) or exc  # a Ray task's error holds the task's own
            self.failed.append((path, f"{type(cause).__name__}: {cause}"))
        else:
            self.done.append(path)
            self.frames += frames
            self.people += people


def expand(sources: list[str | Input]) -> list[Input]:
    """Every input named by ``sources``, local paths or fsspec URLs alike: a video or image
    file; a folder (its videos and images, sorted, not its subfolders); a glob pattern; a list
    file (LIST_SUFFIXES, one path or URL a line, a path relative to the list's folder). Repeats
    are kept once; nothing found is an error."""
    found: list[Input] = []
    for source in sources:
        path = location(source)
        source = str(source)
        if path.is_file() and path.suffix.lower() in LIST_SUFFIXES:
            lines = [ln.strip() for ln in path.read_text().splitlines()]
            listed = [location(ln) for ln in lines if ln and not ln.startswith("#")]
            listed = [p if p.is_absolute() else path.parent / p for p in listed]
            if not any(p.is_file() for p in listed):  # not a list at all, most likely
                raise InputError(f"{path}: read as a list of inputs (one path a line), but none of its "
                                 f"{len(listed)} entries is a file")
            found += listed
        elif path.is_dir():
            found += sorted(p for p in path.iterdir() if p.is_file() and _is_media(p))
        elif not path.exists() and glob.has_magic(source):
            matches = sorted(path.matches() if isinstance(path, Url) else map(Path, glob.glob(source)))
            if not matches:
                raise InputError(f"{source}: no file matches this pattern")
            found += [p for p in matches if p.is_file() and _is_media(p)]
        else:
            found.append(path)  # a missing file fails as its own input, named
    unique = list(dict.fromkeys(found))
    if not unique:
        raise InputError(f"no videos or images in {', '.join(map(str, sources))} (videos: {', '.join(VIDEO_SUFFIXES)}; "
                         f"images: {', '.join(IMAGE_SUFFIXES)})")
    stems: dict[str, Input] = {}
    for p in unique:
        if p.stem in stems:
            raise InputError(f"{stems[p.stem]} and {p} would both write {p.stem}.json into the output folder: "
                             "rename one, or run them into two folders")
        stems[p.stem] = p
    return unique


def _is_media(path: Input) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES + IMAGE_SUFFIXES


def complete(path: Input, out: Path | Url, opts: Options, identity: dict[str, str], present: Collection[str]) -> bool:
    """Whether ``path``'s outputs in ``out`` (whose file names are ``present``, listed once for
    the batch) are complete and made with ``opts``: its JSON (finished: it has its end's
    ``warnings``) with the same SAME_RUN_FIELDS, and each picture, viewer and motion file the
    options ask for (the motion files its ``exported`` record lists, made with the same
    ``export`` options)."""
    stem = path.stem
    if f"{stem}.json" not in present:
        return False
    try:
        with (out / f"{stem}.json").open("rb") as fh:
            doc, lifted = fields(fh)  # a line at a time: a long video's JSON is never parsed whole
    except (OSError, ValueError, KeyError, TypeError):
        return False
    kind = "video" if path.suffix.lower() not in IMAGE_SUFFIXES else "image"
    want = options_header(opts, path, kind, identity)
    if "warnings" not in doc or any(doc.get(k) != want[k] for k in SAME_RUN_FIELDS):
        return False
    needed = [f"{stem}.html"] if opts.viewer else []
    if opts.pictures:
        needed.append(f"{stem}.{'mp4' if kind == 'video' else 'png'}")
    if opts.export:  # the motion files its end planned (exported), in the frame and length asked
        if doc.get("export") != want["export"] or (lifted and not isinstance(doc.get("exported"), dict)):
            return False
        needed += [f"{stem}_track{e['track']}.{ext}" for e in (doc.get("exported") or {}).get("tracks", [])
                   for ext in opts.export]
    return all(n in present for n in needed)


def _names(out: Path | Url) -> set[str]:
    """The names in the output folder (none where it does not exist yet)."""
    try:
        return {p.name for p in out.iterdir()}
    except FileNotFoundError:
        return set()


def default_runtime(checkpoint: str | Path | None, max_people: int, threads: int) -> tuple:
    """The CLI's model and detector for a worker with ``threads`` threads (picklable with
    functools.partial, as a spawned worker needs)."""
    from .api import SnapPose3D
    from .detection.detect import BlazePoseDetector

    return SnapPose3D.load(checkpoint, threads=threads), BlazePoseDetector(max_people, threads=threads)


# One worker's model and detector, made once by its initializer.
_worker: dict = {}


def _init_worker(make: Callable[[int], tuple], threads: int) -> None:
    _worker["model"], _worker["detector"] = make(threads)


def _one(source: Input, out: Path | Url, opts: Options, calibrated: tuple[float, float] | None) -> tuple[int, int]:
    """Predict one input in a worker, on local copies where ``source`` or ``out`` is a URL
    (:func:`.urls.staged`): (frames, people). ``calibrated``: the (w, h) px the intrinsics are
    for, checked against the input's first frame."""
    from .predict import check_calibration, check_media, predict_locked

    with staged(source, out) as (path, folder):
        media = Media(path, source=str(source))
        check_media(opts, media)
        check_calibration(path, calibrated)
        summary = predict_locked(media, folder, _worker["model"], _worker["detector"], opts)
        if summary.skipped:
            raise InputError(f"{source}: cannot be read ({summary.skipped[0][1]})")
    return summary.frames, summary.people


def run(inputs: list[Input], out: Path | Url, opts: Options, make: Callable[[int], tuple], identity: dict[str, str],
        workers: int = 0, progress: bool = True, calibrated: tuple[float, float] | None = None) -> BatchSummary:
    """Predict every input not complete already (:func:`complete`) in ``workers`` processes
    (0: one a core), each making its model and detector once with ``make(threads)``; the
    summary names every input done, skipped and failed (with its error). ``inputs`` and
    ``out`` may be fsspec URLs (:mod:`.urls`)."""
    from tqdm import tqdm

    cores = os.cpu_count() or 1
    workers = workers or cores
    threads = max(1, cores // workers)
    with _batch(inputs, out, opts, identity) as (summary, todo, opts):
        bar = tqdm(total=len(todo), desc="inputs", unit="input", disable=not progress)
        # spawn: a forked child would share the parent's ONNX Runtime and LiteRT thread pools.
        with ProcessPoolExecutor(max_workers=min(workers, max(1, len(todo))), initializer=_init_worker,
                                 initargs=(make, threads), mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(_one, path, out, opts, calibrated): path for path in todo}
            for future in as_completed(futures):
                summary.add(futures[future], future.result)
                bar.update(1)
        bar.close()
    return summary


@contextlib.contextmanager
def _batch(inputs: list[Input], out: Path | Url, opts: Options,
           identity: dict[str, str]) -> Iterator[tuple[BatchSummary, list[Input], Options]]:
    """A batch's frame, for the local pool and Ray alike: a local ``out``'s lock held (a URL
    folder has none: one batch at a time into it); (the summary with the inputs complete
    already skipped, the inputs to do, the options for the workers: one progress bar for the
    batch, none an input); at the end the temporaries of workers that died mid-file removed and
    the summary in the inputs' order."""
    summary = BatchSummary()
    opts = dataclasses.replace(opts, progress=False)
    with _held(out) as folder:
        present = _names(out)
        todo = []
        for path in inputs:
            (summary.skipped if complete(path, out, opts, identity, present) else todo).append(path)
        yield summary, todo, opts
        folder.remove_stale_temporaries()
    order = {p: i for i, p in enumerate(inputs)}
    summary.done.sort(key=order.get)
    summary.failed.sort(key=lambda f: order[f[0]])


@contextlib.contextmanager
def _held(out: Path | Url) -> Iterator[FolderLock | Url]:
    """``out`` held for a batch: a local folder locked (:class:`FolderLock`); a URL folder as it
    is (an object store has no lock). Yields what removes the temporaries of dead workers."""
    if isinstance(out, Url):
        yield out
        return
    lock = FolderLock(out)
    with lock:
        yield lock


def _ray_one(path: Input, out: Path | Url, opts: Options, calibrated, make: Callable[[int], tuple], threads: int):
    """One input as a Ray task: the worker process makes its model and detector once."""
    if not _worker:
        _init_worker(make, threads)
    return _one(path, out, opts, calibrated)


def run_ray(inputs: list[Input], out: Path | Url, opts: Options, make: Callable[[int], tuple], identity: dict[str, str],
            address: str = "auto", progress: bool = True, calibrated: tuple[float, float] | None = None,
            threads: int = 1, max_retries: int = 2) -> BatchSummary:
    """:func:`run` on a Ray cluster: each input not complete already is a task of ``threads``
    CPU, retried up to ``max_retries`` times when its worker dies (its files then land whole
    from the retry); an input whose task raises fails alone. ``address``: "auto" (the cluster
    this machine runs or belongs to) or HOST:PORT; a Ray already initialised is used as it
    is. The workers must see ``out`` and the inputs at the same paths (a shared folder), or
    at fsspec URLs (:mod:`.urls`), which each worker reads and writes itself."""
    import ray
    from tqdm import tqdm

    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)
    task = ray.remote(num_cpus=threads, max_retries=max_retries)(_ray_one)
    with _batch(inputs, out, opts, identity) as (summary, todo, opts):
        refs = {task.remote(path, out, opts, calibrated, make, threads): path for path in todo}
        with tqdm(total=len(todo), desc="inputs", unit="input", disable=not progress) as bar:
            pending = list(refs)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                summary.add(refs[ready[0]], functools.partial(ray.get, ready[0]))  # a dead worker past its retries fails
                bar.update(1)
    return summary


class LiftKeypoints:
    """2D keypoint rows -> 3D poses in a Ray Data pipeline, the model loaded once per actor::

        ds.map_batches(LiftKeypoints, fn_constructor_kwargs={"image_size": (1920, 1080)},
                       concurrency=4, batch_size=256)

    A batch (Ray Data's default numpy format) holds ``keypoints`` (N, K, 2) px in ``layout``,
    optional ``scores`` (N, K) (a joint scoring below VISIBLE_THRESHOLD is hidden), and optional
    per-row ``image_size`` (N, 2) (w, h) px and ``intrinsics`` (N, 4) (fx, fy, cx, cy) px, which
    replace the constructor's ``image_size`` and ``intrinsics`` (those :meth:`SnapPose3D.lift`
    takes). It comes back with its own columns and those of :data:`UNITS` (``hypotheses`` with
    ``hypotheses_out``). A batch's rows of one image size and camera are lifted together as
    ``SnapPose3D.lift`` lifts them, from ``seed``: the same seed and the same batches give the
    same output (Ray Data cuts batches from its blocks, up to ``batch_size``). A group holding a
    row the lifter refuses is lifted row by row instead, each row from ``seed``
    (:meth:`SnapPose3D.lift_chunks`' ``skip_refused``): the refused row NaN, its reason in
    ``note``, so that one bad row never fails the pipeline. The model (``checkpoint``; default:
    the shipped one) runs on ``threads`` ONNX Runtime threads: give ``map_batches`` as many
    ``num_cpus``.
    """

    UNITS = {**{k: RECORD_UNITS[k] for k in ("pose_3d", "joint_std", "confidence", "root_camera", "root_camera_std",
                                             "hypotheses")},
             "visible": "bool, per joint: the joints the lifter saw",
             "note": "why the row was not lifted (its values NaN); empty when it was"}

    def __init__(self, image_size: tuple[float, float] | None = None, *, intrinsics: Intrinsics | None = None,
                 layout: str = "h36m",
                 checkpoint: str | Path | None = None, hypotheses: int = DEFAULT_HYPOTHESES, steps: int = DEFAULT_STEPS,
                 aggregation: str = "median", seed: int = 0, threads: int = 1, hypotheses_out: bool = False,
                 test_flip: bool = True):
        self.sampling = SnapPose3D.check_options(hypotheses, steps, seed, aggregation, intrinsics, test_flip)
        self.image_size, self.layout, self.hypotheses_out = image_size, layout, hypotheses_out
        self.model = SnapPose3D.load(checkpoint, threads=threads)

    def __call__(self, batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if "keypoints" not in batch:
            raise InputError(f"LiftKeypoints needs a 'keypoints' column of (K, 2) px rows; the batch has "
                             f"{', '.join(batch) or 'no columns'}")
        s = self.sampling
        k2d = _column(batch["keypoints"])
        scores = _column(batch["scores"]) if "scores" in batch else None
        out, notes = LiftResult.nan(len(k2d), s.hypotheses), np.full(len(k2d), "", dtype=object)
        for (size, camera), rows in self._groups(batch, len(k2d)).items():
            _, res, refused = next(self.model.lift_chunks(
                k2d[rows], size, chunk_size=len(rows), visible=None if scores is None else scores[rows], seed=s.seed,
                skip_refused=True, hypotheses=s.hypotheses, steps=s.steps, aggregation=s.aggregation,
                layout=self.layout, intrinsics=camera, test_flip=s.test_flip))
            for name in ("pose_3d", "hypotheses", "joint_std", "confidence", "visible", "root_camera", "root_camera_std"):
                getattr(out, name)[rows] = getattr(res, name)
            for i, why in refused.items():
                notes[rows[i]] = why
        columns = {name: getattr(out, name) for name in self.UNITS if name != "note"}
        if not self.hypotheses_out:
            del columns["hypotheses"]  # H x the rest: asked for, not sent by default
        return {**batch, **columns, "note": notes}

    def _groups(self, batch: dict[str, np.ndarray], n: int) -> dict[tuple, list[int]]:
        """The rows of each (image size, intrinsics), in the batch's order: lift takes one of each."""
        if self.image_size is None and "image_size" not in batch:
            raise InputError("no image size: give LiftKeypoints(image_size=(w, h)) or an 'image_size' column (w, h) px")
        sizes = _column(batch["image_size"]) if "image_size" in batch else [self.image_size] * n
        cameras = ([((fx, fy), (cx, cy)) for fx, fy, cx, cy in _column(batch["intrinsics"]).tolist()]
                   if "intrinsics" in batch else [self.sampling.intrinsics] * n)
        groups: dict[tuple, list[int]] = {}
        for i, (size, camera) in enumerate(zip(sizes, cameras)):
            groups.setdefault((tuple(map(float, size)), camera), []).append(i)
        return groups


def _column(values: np.ndarray) -> np.ndarray:
    """A column as one numeric array: one read from pandas or Parquet may come as an object
    array of per-row arrays."""
    return np.stack(list(values)).astype(float) if values.dtype == object else np.asarray(values, dtype=float)
