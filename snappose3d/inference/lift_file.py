"""``snappose3d lift``: a keypoint array of any length lifted in chunks, into .npy files on disk.

The input is an ``.npy`` of (N, K, 2 or 3) px (the third value a score), memory-mapped so that
only a chunk is read at a time, or an ``.npz`` with ``keypoints`` and optional ``scores``
(N, K) and ``layout`` (read whole). The outputs, in ``out``: ``pose_3d.npy`` (N, 17, 3),
``joint_std.npy`` (N, 17), ``confidence.npy`` (N,), ``root_camera.npy`` (N, 3), optionally
``hypotheses.npy`` (N, H, 17, 3), float32 in the units of :data:`.api.RECORD_UNITS`, NaN
where a row was refused, and ``lift.json`` (the options, the units, the refused rows with
their reasons). The arrays are written through memory maps (bounded memory) under
temporary names, and land, with ``lift.json`` last, only when every row is done.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import checks
from ..checks import InputError
from ..files import AtomicFile, FolderLock, write_atomic
from ..skeleton import NUM_JOINTS
from .api import RECORD_UNITS, SnapPose3D

MAX_REASONS = 1000  # refused rows listed with their reasons in lift.json (the count is always there)


def read_keypoints(path: Path) -> tuple[np.ndarray, np.ndarray | None, str | None]:
    """(keypoints (N, K, 2) px, scores (N, K) or None, the file's layout or None)."""
    if path.suffix.lower() not in (".npy", ".npz"):
        raise InputError(f"{path}: keypoints must be an .npy or .npz file")
    try:
        if path.suffix.lower() == ".npy":
            kp, scores, layout = np.load(path, mmap_mode="r", allow_pickle=False), None, None
        else:
            with np.load(path, allow_pickle=False) as z:
                kp = z["keypoints"]
                scores = z["scores"] if "scores" in z.files else None
                layout = str(z["layout"]) if "layout" in z.files else None
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: not a readable keypoint array ({exc})") from exc
    if kp.ndim != 3 or kp.shape[-1] not in (2, 3):
        raise InputError(f"{path}: keypoints must be (N, K, 2 or 3), got {kp.shape}")
    if kp.shape[-1] == 3 and scores is None:
        scores = kp[..., 2]
    return kp[..., :2], scores, layout


def lift_file(path: Path, image_size: tuple[float, float], out: Path, *, checkpoint: str | Path | None = None,
              layout: str = "h36m", chunk_size: int = 4096, write_hypotheses: bool = False, progress: bool = True,
              **options) -> dict:
    """Lift every row of the keypoint file ``path`` into ``out`` (see the module); ``options``
    are :meth:`SnapPose3D.lift`'s. Returns lift.json's content."""
    from tqdm import tqdm

    path, out = Path(path), Path(out)
    kp, scores, stored = read_keypoints(path)
    layout = checks.stated_layout(path, stored, layout)
    model = SnapPose3D.load(checkpoint)
    n, h = len(kp), options.get("hypotheses", 20)
    shapes = {"pose_3d": (n, NUM_JOINTS, 3), "joint_std": (n, NUM_JOINTS), "confidence": (n,), "root_camera": (n, 3)}
    if write_hypotheses:
        shapes["hypotheses"] = (n, h, NUM_JOINTS, 3)
    with FolderLock(out):
        files = {name: AtomicFile(out / f"{name}.npy") for name in shapes}
        try:
            arrays = {name: np.lib.format.open_memmap(files[name].temporary, mode="w+", dtype=np.float32, shape=shape)
                      for name, shape in shapes.items()}
            refused: dict[int, str] = {}
            with tqdm(total=n, desc=path.name, unit="row", disable=not progress) as bar:
                for rows, res, bad in model.lift_chunks(kp, image_size, visible=scores, layout=layout,
                                                        chunk_size=chunk_size, skip_refused=True, **options):
                    for name, array in arrays.items():
                        array[rows] = getattr(res, name)
                    refused.update(bad)
                    bar.update(rows.stop - rows.start)
            for array in arrays.values():
                array.flush()
            del arrays
            for f in files.values():
                f.commit()
        except BaseException:
            for f in files.values():
                f.discard()
            raise
        summary = {"source": str(path), "rows": n, "image_size": list(image_size), "layout": layout,
                   "options": options, "chunk_size": chunk_size,
                   "units": {k: v for k, v in RECORD_UNITS.items() if k in shapes},
                   "files": [f"{name}.npy" for name in shapes], "refused": len(refused),
                   "refused_rows": {str(k): v for k, v in list(refused.items())[:MAX_REASONS]}}
        write_atomic(out / "lift.json", json.dumps(summary, indent=1))
    return summary
