"""Generic npz for scoring your own data: ``k2d`` (N, 17, 2) px, ``p3d`` (N, 17, 3) mm in the
camera frame, ``wh`` (2,) or (N, 2) image width and height, optional ``f`` and ``c`` (2,) or
(N, 2) focal lengths and principal point px (the intrinsics), ``visible`` (N, K) joints the
lifter may read, ``baseline_3d`` (N, K, 3) mm another method's 3D to score beside it, ``seq`` (N,) labels and
``layout`` (a name of :data:`snappose3d.skeleton.LAYOUTS`, default h36m). NaN marks joints
a dataset lacks in ``p3d``; they are left out of every score."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import checks
from ..skeleton import convert, convert_scores


def load_generic_npz(path: str | Path) -> dict[str, np.ndarray]:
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
    k2d = convert(z["k2d"], layout)
    p3d = convert(z["p3d"], layout) / 1000.0
    n = len(k2d)
    if len(p3d) != n:
        raise ValueError(f"{path}: k2d has {n} frames, p3d {len(p3d)}")
    try:
        wh = checks.image_sizes(z["wh"], n, "wh").astype(np.float32)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    root = p3d[:, :1]
    if np.isnan(root).any():
        raise ValueError(f"{path}: p3d lacks the pelvis (joint 0) in some frames; poses are scored root-relative")
    seq = z["seq"].astype(str) if "seq" in z else np.full(n, "all")
    rows = {"k2d": k2d.astype(np.float32), "p3d": (p3d - root).astype(np.float32), "wh": wh, "seq": seq,
            "frame": np.arange(n)}
    if "visible" in z:  # (N, K) bool in the file's layout: hidden joints are never read
        vis = convert_scores(np.asarray(z["visible"], dtype=np.float64), layout) >= 0.5
        rows["visible"] = vis
        rows["k2d"] = np.where(vis[..., None], np.nan_to_num(k2d), 0.0).astype(np.float32)
    if "baseline_3d" in z:  # another method's 3D of the same rows, mm, scored beside the lifter
        base = convert(z["baseline_3d"], layout) / 1000.0
        rows["baseline_3d"] = base - base[:, :1]
    if ("f" in z) != ("c" in z):
        raise ValueError(f"{path}: give both f and c (the intrinsics) or neither")
    if "f" in z:
        try:
            rows["f"], rows["c"] = checks.intrinsics(z["f"], z["c"], n)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
    return rows
