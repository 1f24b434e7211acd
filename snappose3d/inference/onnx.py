"""ONNX export of a diffusion lifter and an ONNX Runtime lifter with the torch lifter's interface.

The exported graph is one denoising step, ``(pose_2d (N, J, 2), visible (N, J) bool,
x_t (N, J, 3), t (N,) int64) -> (N, J, 3)``, N = frames x hypotheses, with the config in
the model's metadata (``snappose3d_config``). For the pose-only model the conditioning
is one linear layer, so computing it inside the step costs nothing measurable; the DDIM
loop stays in Python with diffusers' scheduler, exactly as in :class:`PoseDiffusion`.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..diffusion.sampler import PoseDiffusion
from ..models.config import Config
from ..models.lifter import Lifter, root_relative

METADATA_KEY = "snappose3d_config"


class _Step(nn.Module):
    def __init__(self, lifter: Lifter):
        super().__init__()
        self.denoiser = lifter.denoiser

    def forward(self, pose_2d, visible, x_t, t):
        return self.denoiser(self.denoiser.encode_context(pose_2d, visible), x_t, t)


def export_onnx(lifter: Lifter, path: str | Path, opset: int = 17) -> Path:
    """Write ``lifter`` (a diffusion model) as an ONNX denoising step to ``path``."""
    import onnx

    if lifter.diffusion is None:
        raise ValueError("only diffusion lifters are exported (the twin is a single forward pass)")
    if lifter.image_context is not None:
        raise ValueError("only pose-only lifters are exported: an image model's backbone and DCE run in torch")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    j = lifter.config.model.num_joints
    visible = torch.ones(4, j, dtype=torch.bool)
    visible[0, 0] = not lifter.config.model.visibility  # trace the masked branch where the model has one
    args = (torch.zeros(4, j, 2), visible, torch.zeros(4, j, 3), torch.full((4,), 10, dtype=torch.int64))
    names = ["pose_2d", "visible", "x_t", "t"]
    step = _Step(lifter).eval()
    # Traced with grad mode on: under no_grad torch picks its fused encoder kernel, which ONNX lacks.
    # The masked branch of encode_context is traced for visibility models; it also serves
    # frames that hide nothing.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        torch.onnx.export(step, args, str(path), input_names=names, output_names=["pred"], opset_version=opset,
                          dynamic_axes={n: {0: "n"} for n in names + ["pred"]}, dynamo=False)
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(lifter.config.to_dict())
    onnx.save(model, str(path))
    return path


class OnnxLifter:
    """Runs an exported step with ONNX Runtime; ``sample_numpy`` matches :class:`Lifter`'s
    (same noise from the same seed, so the same hypotheses within float tolerance)."""

    def __init__(self, path: str | Path, threads: int = 0):
        import onnxruntime as ort

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"ONNX model not found: {path}")
        opts = ort.SessionOptions()
        if threads > 0:
            opts.intra_op_num_threads = threads
            opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # ORT raises its own exception types for unreadable files
            raise ValueError(f"{path}: not a readable ONNX model ({exc})") from exc
        meta = self.session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in meta:
            raise ValueError(f"{path}: not a snappose3d ONNX export (metadata {METADATA_KEY!r} missing)")
        self.config = Config.from_dict(json.loads(meta[METADATA_KEY]))
        self._inputs = {i.name for i in self.session.get_inputs()}  # "visible" is pruned where unused
        self.diffusion = PoseDiffusion(self.config.model)

    def eval(self) -> "OnnxLifter":
        return self

    def sample_numpy(self, pose_2d: np.ndarray, hypotheses: int, steps: int, seed: int = 0,
                     batch_size: int = 64, progress: str | None = None,
                     visible: np.ndarray | None = None) -> np.ndarray:
        """(N, J, 2) normalised 2D [, (N, J) bool] -> (N, H, J, 3) float64 metres."""
        gen = torch.Generator().manual_seed(int(seed))
        x2d = np.asarray(pose_2d, dtype=np.float32)
        vis = np.ones(x2d.shape[:2], bool) if visible is None else np.asarray(visible, dtype=bool)
        j, scale = self.config.model.num_joints, self.config.model.pose_scale
        out = []
        for i in range(0, len(x2d), batch_size):
            b = len(x2d[i:i + batch_size])
            feed_2d = np.repeat(x2d[i:i + batch_size], hypotheses, axis=0)
            feed_vis = np.repeat(vis[i:i + batch_size], hypotheses, axis=0)
            x = torch.randn((b * hypotheses, j, 3), generator=gen)  # the torch sampler's draw
            sched = self.diffusion.sampling_scheduler(steps)
            for t in sched.timesteps:
                feed = {"pose_2d": feed_2d, "visible": feed_vis, "x_t": x.numpy(),
                        "t": np.full(b * hypotheses, int(t), np.int64)}
                pred = self.session.run(None, {k: v for k, v in feed.items() if k in self._inputs})[0]
                x = sched.step(torch.from_numpy(pred), t, x, eta=0.0).prev_sample
            out.append(root_relative(x.reshape(b, hypotheses, j, 3) / scale).numpy())
        return np.concatenate(out).astype(np.float64) if out else np.zeros((0, hypotheses, j, 3))
