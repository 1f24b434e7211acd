"""``snappose3d predict`` over many inputs: worker processes, resumable, one failure never stops the rest.

The inputs (:func:`expand`) are videos and images from folders, glob patterns and list files;
each is predicted as one :func:`.predict.predict` would, into ``<out>/<stem>.*``, by one of
``workers`` processes (each with its own ONNX Runtime and LiteRT sessions, ``threads`` =
cores // workers threads, so that workers x threads <= cores), while the parent holds the
folder's lock. An input whose outputs are complete and were made with the same options (its
JSON's header) is skipped, so that a rerun does only what is left or failed; every file lands
whole (:mod:`snappose3d.files`), so that a killed batch leaves no half-written output. On a Ray
cluster (:func:`run_ray`, the ``cluster`` extra) each input is a Ray task instead, retried on
another worker when its worker dies.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import glob
import json
import multiprocessing
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from ..checks import InputError
from ..files import FolderLock
from .media import IMAGE_SUFFIXES, Media
from .predict import Options, options_header

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
LIST_SUFFIXES = (".txt", ".lst")  # a list file: one input path a line (# comments)
# The header fields that make two runs' outputs the same (the options), compared on a rerun.
SAME_RUN_FIELDS = ("format", "source", "hypotheses", "steps", "seed", "aggregation", "visibility_threshold",
                   "input_norm", "smoothing", "intrinsics", "assumed_fov_deg")


@dataclass
class BatchSummary:
    done: list[Path] = field(default_factory=list)
    skipped: list[Path] = field(default_factory=list)  # complete already, with the same options
    failed: list[tuple[Path, str]] = field(default_factory=list)  # (input, error)
    frames: int = 0
    people: int = 0

    def add(self, path: Path, result: Callable[[], tuple[int, int]]) -> None:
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


def expand(sources: list[str | Path]) -> list[Path]:
    """Every input named by ``sources``: a video or image file; a folder (its videos and
    images, sorted, not its subfolders); a glob pattern; a list file (LIST_SUFFIXES, one path
    a line, relative to the list's folder). Repeats are kept once; nothing found is an error."""
    found: list[Path] = []
    for source in map(str, sources):
        path = Path(source)
        if path.is_file() and path.suffix.lower() in LIST_SUFFIXES:
            lines = [ln.strip() for ln in path.read_text().splitlines()]
            listed = [Path(ln) for ln in lines if ln and not ln.startswith("#")]
            listed = [p if p.is_absolute() else path.parent / p for p in listed]
            if not any(p.is_file() for p in listed):  # not a list at all, most likely
                raise InputError(f"{path}: read as a list of inputs (one path a line), but none of its "
                                 f"{len(listed)} entries is a file")
            found += listed
        elif path.is_dir():
            found += sorted(p for p in path.iterdir() if p.is_file() and _is_media(p))
        elif not path.exists() and glob.has_magic(source):
            matches = sorted(Path(p) for p in glob.glob(source))
            if not matches:
                raise InputError(f"{source}: no file matches this pattern")
            found += [p for p in matches if p.is_file() and _is_media(p)]
        else:
            found.append(path)  # a missing file fails as its own input, named
    unique = list(dict.fromkeys(found))
    if not unique:
        raise InputError(f"no videos or images in {', '.join(map(str, sources))} (videos: {', '.join(VIDEO_SUFFIXES)}; "
                         f"images: {', '.join(IMAGE_SUFFIXES)})")
    stems: dict[str, Path] = {}
    for p in unique:
        if p.stem in stems:
            raise InputError(f"{stems[p.stem]} and {p} would both write {p.stem}.json into the output folder: "
                             "rename one, or run them into two folders")
        stems[p.stem] = p
    return unique


def _is_media(path: Path) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES + IMAGE_SUFFIXES


def complete(path: Path, out: Path, opts: Options, input_norm: str) -> bool:
    """Whether ``path``'s outputs in ``out`` are complete and made with ``opts``: its JSON
    (finished: it has its end's ``warnings``) with the same SAME_RUN_FIELDS, and each picture,
    viewer and motion file the options ask for."""
    doc_path = out / f"{path.stem}.json"
    try:
        doc = json.loads(doc_path.read_text())
    except (OSError, ValueError):
        return False
    kind = "video" if path.suffix.lower() not in IMAGE_SUFFIXES else "image"
    want = options_header(opts, path, kind, input_norm)
    if "warnings" not in doc or any(doc.get(k) != want[k] for k in SAME_RUN_FIELDS):
        return False
    needed = [out / f"{path.stem}.html"] if opts.viewer else []
    if opts.pictures:
        needed.append(out / f"{path.stem}.{'mp4' if kind == 'video' else 'png'}")
    lifted = any(p.get("pose_3d") is not None for f in doc["frames"] for p in f["people"])
    if opts.export and lifted and not all(list(out.glob(f"{path.stem}_track*.{ext}")) for ext in opts.export):
        return False
    return all(p.is_file() for p in needed)


def default_runtime(checkpoint: Path | None, max_people: int, threads: int) -> tuple:
    """The CLI's model and detector for a worker with ``threads`` threads (picklable with
    functools.partial, as a spawned worker needs)."""
    from .api import SnapPose3D
    from .detect import BlazePoseDetector

    return SnapPose3D.load(checkpoint, threads=threads), BlazePoseDetector(max_people, threads=threads)


# One worker's model and detector, made once by its initializer.
_worker: dict = {}


def _init_worker(make: Callable[[int], tuple], threads: int) -> None:
    _worker["model"], _worker["detector"] = make(threads)


def _one(path: Path, out: Path, opts: Options, calibrated: tuple[float, float] | None) -> tuple[int, int]:
    """Predict one input in a worker: (frames, people). ``calibrated``: the (w, h) px the
    intrinsics are for, checked against the input's first frame."""
    from .predict import check_calibration, check_media, predict_locked

    media = Media(path)
    check_media(opts, media)
    check_calibration(path, calibrated)
    summary = predict_locked(media, out, _worker["model"], _worker["detector"], opts)
    if summary.skipped:
        raise InputError(f"{path}: cannot be read ({summary.skipped[0][1]})")
    return summary.frames, summary.people


def run(inputs: list[Path], out: Path, opts: Options, make: Callable[[int], tuple], input_norm: str,
        workers: int = 0, progress: bool = True, calibrated: tuple[float, float] | None = None) -> BatchSummary:
    """Predict every input not complete already (:func:`complete`) in ``workers`` processes
    (0: one a core), each making its model and detector once with ``make(threads)``; the
    summary names every input done, skipped and failed (with its error)."""
    from tqdm import tqdm

    cores = os.cpu_count() or 1
    workers = workers or cores
    threads = max(1, cores // workers)
    with _batch(inputs, out, opts, input_norm) as (summary, todo, opts):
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
def _batch(inputs: list[Path], out: Path, opts: Options,
           input_norm: str) -> Iterator[tuple[BatchSummary, list[Path], Options]]:
    """A batch's frame, for the local pool and Ray alike: ``out``'s lock held; (the summary with
    the inputs complete already skipped, the inputs to do, the options for the workers: one
    progress bar for the batch, none an input); at the end the temporaries of workers that died
    mid-file removed and the summary in the inputs' order."""
    summary = BatchSummary()
    opts = dataclasses.replace(opts, progress=False)
    lock = FolderLock(out)
    with lock:
        todo = []
        for path in inputs:
            (summary.skipped if complete(path, out, opts, input_norm) else todo).append(path)
        yield summary, todo, opts
        lock.remove_stale_temporaries()
    order = {p: i for i, p in enumerate(inputs)}
    summary.done.sort(key=order.get)
    summary.failed.sort(key=lambda f: order[f[0]])


def _ray_one(path: Path, out: Path, opts: Options, calibrated, make: Callable[[int], tuple], threads: int):
    """One input as a Ray task: the worker process makes its model and detector once."""
    if not _worker:
        _init_worker(make, threads)
    return _one(path, out, opts, calibrated)


def run_ray(inputs: list[Path], out: Path, opts: Options, make: Callable[[int], tuple], input_norm: str,
            address: str = "auto", progress: bool = True, calibrated: tuple[float, float] | None = None,
            threads: int = 1, max_retries: int = 2) -> BatchSummary:
    """:func:`run` on a Ray cluster: each input not complete already is a task of ``threads``
    CPU, retried up to ``max_retries`` times when its worker dies (its files then land whole
    from the retry); an input whose task raises fails alone. ``address``: "auto" (the cluster
    this machine runs or belongs to) or HOST:PORT; a Ray already initialised is used as it
    is. The workers must see ``out`` and the inputs at the same paths (a shared folder)."""
    import ray
    from tqdm import tqdm

    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)
    task = ray.remote(num_cpus=threads, max_retries=max_retries)(_ray_one)
    with _batch(inputs, out, opts, input_norm) as (summary, todo, opts):
        refs = {task.remote(path, out, opts, calibrated, make, threads): path for path in todo}
        with tqdm(total=len(todo), desc="inputs", unit="input", disable=not progress) as bar:
            pending = list(refs)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                summary.add(refs[ready[0]], functools.partial(ray.get, ready[0]))  # a dead worker past its retries fails
                bar.update(1)
    return summary
