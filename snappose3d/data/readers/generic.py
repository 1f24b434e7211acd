"""Generic npz for scoring your own data: ``k2d`` (N, 17, 2) px, ``p3d`` (N, 17, 3) mm in the
camera frame, ``wh`` (2,) or (N, 2) image width and height, optional ``f`` and ``c`` (2,) or
(N, 2) focal lengths and principal point px (the intrinsics), ``visible`` (N, K) joints the
lifter may read, ``baseline_3d`` (N, K, 3) mm another method's 3D to score beside it, ``seq`` (N,) labels and
``layout`` (a name of :data:`snappose3d.skeleton.LAYOUTS`, default h36m). NaN marks joints
a dataset lacks in ``p3d``; they are left out of every score."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ... import checks
from ...skeleton import LAYOUTS, convert, convert_scores
from ..rows import Rows


def load_generic_npz(path: str | Path) -> Rows:
    """The file's rows (``group`` its ``seq``; ``baseline_3d`` (N, 17, 3) m and ``seq`` in ``extra``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"npz not found: {path}")
    try:
        z = dict(np.load(path, allow_pickle=False))
    except (ValueError, OSError) as exc:
        raise ValueError(f"{path}: not a readable npz ({exc})") from exc
    for key in ("k2d", "p3d", "wh"):
        if key not in z:
            raise ValueError(f"{path}: lacks the array {key!r} (needs k2d, p3d, wh)")
    layout = str(z["layout"]) if "layout" in z else "h36m"
    n = len(z["k2d"]) if np.ndim(z["k2d"]) else 0
    for key, value in z.items():  # named by the file's own keys, before they become Rows fields
        per_camera = key in ("wh", "f", "c") and np.shape(value) == (2,)
        if key != "layout" and not per_camera and (np.ndim(value) == 0 or len(value) != n):
            raise ValueError(f"{path}: {key} has {len(value) if np.ndim(value) else 'no'} rows, k2d {n}")
    if layout not in LAYOUTS:
        raise ValueError(f"{path}: layout {layout!r} is not one of {', '.join(LAYOUTS)}")
    for key, last in (("k2d", 2), ("p3d", 3)):
        want = (LAYOUTS[layout].num_joints, last)
        if np.ndim(z[key]) != 3 or np.shape(z[key])[1:] != want:
            raise ValueError(f"{path}: {key} must have shape (N, {want[0]}, {last}), got {np.shape(z[key])}")
    k2d = convert(z["k2d"], layout)
    p3d = convert(z["p3d"], layout) / 1000.0
    try:
        wh = checks.image_sizes(z["wh"], n, "wh").astype(np.float32)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    root = p3d[:, :1]
    if np.isnan(root).any():
        raise ValueError(f"{path}: p3d lacks the pelvis (joint 0) in some frames; poses are scored root-relative")
    seq = z["seq"].astype(str) if "seq" in z else np.full(n, "all")
    extra = {"seq": seq}
    visible = None
    if "visible" in z:  # (N, K) bool in the file's layout: hidden joints are never read
        visible = convert_scores(np.asarray(z["visible"], dtype=np.float64), layout) >= 0.5
        k2d = np.where(visible[..., None], np.nan_to_num(k2d), 0.0)
    if "baseline_3d" in z:  # another method's 3D of the same rows, mm, scored beside the lifter
        base = convert(z["baseline_3d"], layout) / 1000.0
        extra["baseline_3d"] = base - base[:, :1]
    if ("f" in z) != ("c" in z):
        raise ValueError(f"{path}: give both f and c (the intrinsics) or neither")
    f = c = None
    if "f" in z:
        try:
            f, c = checks.intrinsics(z["f"], z["c"], n)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
    return Rows(k2d.astype(np.float32), (p3d - root).astype(np.float32), wh, seq, np.arange(n), f=f, c=c,
                visible=visible, extra=extra)
