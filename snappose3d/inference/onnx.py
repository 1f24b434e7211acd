"""The ONNX Runtime lifter: an exported denoising step (``snappose3d export``, see
:mod:`snappose3d.models.export`) run by the shared DDIM loop, without torch."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..checks import InputError
from ..diffusion.ddim import sample_batched, sample_loop
from ..models.config import ONNX_CONFIG_KEY, Config
from ..skeleton import root_relative


def cpu_session(path: Path, threads: int = 0):
    """An ONNX Runtime session on the CPU with ``threads`` threads (0: its default); an
    unreadable file is a ValueError naming it."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    if threads > 0:
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # ORT raises its own exception types for unreadable files
        raise InputError(f"{path}: not a readable ONNX model ({exc})") from exc


class OnnxLifter:
    """An exported step run by ONNX Runtime; ``sample_numpy`` matches the torch lifter's
    (the same noise from the same seed, so the same hypotheses within float tolerance)."""

    def __init__(self, path: str | Path, threads: int = 0):
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"ONNX model not found: {path}")
        self.session = cpu_session(path, threads)
        meta = self.session.get_modelmeta().custom_metadata_map
        if ONNX_CONFIG_KEY not in meta:
            raise InputError(f"{path}: not a snappose3d ONNX export (metadata {ONNX_CONFIG_KEY!r} missing)")
        try:
            config = json.loads(meta[ONNX_CONFIG_KEY])
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: its config metadata is not JSON ({exc})") from exc
        if not isinstance(config, dict):
            raise InputError(f"{path}: its config metadata must be a JSON object, not a {type(config).__name__}")
        self.config = Config.from_dict(config)
        self._inputs = {i.name for i in self.session.get_inputs()}  # "visible" is pruned where unused

    def eval(self) -> "OnnxLifter":
        return self

    def sample_numpy(self, pose_2d: np.ndarray, hypotheses: int, steps: int, seed: int = 0,
                     batch_size: int = 64, progress: str | None = None,
                     visible: np.ndarray | None = None) -> np.ndarray:
        """(N, J, 2) normalised 2D [, (N, J) bool] -> (N, H, J, 3) float64 metres."""
        x2d = np.asarray(pose_2d, dtype=np.float32)
        vis = np.ones(x2d.shape[:2], bool) if visible is None else np.asarray(visible, dtype=bool)
        model = self.config.model
        sampler = model.sampler(steps)

        def run(rows: slice, noise: np.ndarray) -> np.ndarray:
            b, h, j, _ = noise.shape
            feed = {"pose_2d": np.repeat(x2d[rows], h, axis=0), "visible": np.repeat(vis[rows], h, axis=0)}
            feed = {k: v for k, v in feed.items() if k in self._inputs}

            def denoise(x_t: np.ndarray, t: int) -> np.ndarray:
                return self.session.run(None, dict(feed, x_t=x_t, t=np.full(b * h, t, np.int64)))[0]
            x = sample_loop(denoise, noise.reshape(b * h, j, 3), sampler)
            return root_relative(x.reshape(b, h, j, 3) / model.pose_scale)
        return sample_batched(run, len(x2d), hypotheses, model.num_joints, seed, batch_size, progress)
