"""ONNX export of a pose-only diffusion lifter: one denoising step as a graph.

The graph is ``(pose_2d (N, J, 2), visible (N, J) bool, x_t (N, J, 3), t (N,) int64) ->
(N, J, 3)``, N = frames x hypotheses, with the config as JSON in the model's metadata
(``ONNX_CONFIG_KEY``). For the pose-only model the conditioning is one linear layer, so
computing it inside the step costs nothing measurable; the DDIM loop stays outside the graph
(:mod:`snappose3d.diffusion.ddim`), shared with the torch lifter.
"""
from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from ..files import AtomicFile, make_folder
from .config import ONNX_CONFIG_KEY
from .lifter import Lifter

ONNX_INPUTS = ("pose_2d", "visible", "x_t", "t")


class _EncoderLayer(nn.Module):
    """An ``nn.TransformerEncoderLayer`` (pre-norm, GELU, no mask, eval mode) written with the
    ops ONNX Runtime runs fastest: torch's own export of it spends most of its time in
    transposes (37 % of the shipped model's step, ORT's profiler). The same function; the
    export test checks the two agree."""

    def __init__(self, layer: nn.TransformerEncoderLayer):
        super().__init__()
        if not layer.norm_first or layer.activation is not F.gelu:
            raise ValueError("the export form is written for pre-norm GELU encoder layers (models.denoiser)")
        attn, w = layer.self_attn, layer.self_attn.embed_dim
        self.heads = attn.num_heads
        scale = (w // self.heads) ** -0.5  # folded into the query projection
        wq, wk, wv = attn.in_proj_weight.detach().split(w)
        bq, bk, bv = attn.in_proj_bias.detach().split(w)
        self.q, self.k, self.v = (nn.Linear(w, w) for _ in range(3))
        for lin, weight, bias in ((self.q, wq * scale, bq * scale), (self.k, wk, bk), (self.v, wv, bv)):
            lin.weight.data.copy_(weight)
            lin.bias.data.copy_(bias)
        self.out, self.norm1, self.norm2 = attn.out_proj, layer.norm1, layer.norm2
        self.linear1, self.linear2 = layer.linear1, layer.linear2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, w = x.shape
        y = self.norm1(x)
        q, k, v = (lin(y).reshape(b, t, self.heads, w // self.heads) for lin in (self.q, self.k, self.v))
        if t <= 2:  # Pose-to-Context: two tokens, so products and sums beat batched matmuls
            o = ((q[:, :, None] * k[:, None]).sum(-1).softmax(2)[..., None] * v[:, None]).sum(2)
        else:  # (b, heads, t, dh) for batched matmuls
            q, k, v = (z.transpose(1, 2) for z in (q, k, v))
            o = ((q @ k.transpose(-1, -2)).softmax(-1) @ v).transpose(1, 2)
        x = x + self.out(o.reshape(b, t, w))
        return x + self.linear2(F.gelu(self.linear1(self.norm2(x))))


class _Step(nn.Module):
    def __init__(self, lifter: Lifter, rewrite_attention: bool):
        super().__init__()
        self.denoiser = copy.deepcopy(lifter.denoiser)
        for name in ("p2c", "j2j") if rewrite_attention else ():
            encoder = getattr(self.denoiser, name)
            setattr(self.denoiser, name, nn.Sequential(*(_EncoderLayer(layer) for layer in encoder.layers)))

    def forward(self, pose_2d, visible, x_t, t):
        return self.denoiser(self.denoiser.encode_context(pose_2d, visible), x_t, t)


def export_onnx(lifter: Lifter, path: str | Path, opset: int = 17, *, rewrite_attention: bool = True) -> Path:
    """Write ``lifter`` (a pose-only diffusion model) as an ONNX denoising step to ``path``.
    ``rewrite_attention=False`` exports torch's own encoder layers (slower; the benchmarks
    compare the two)."""
    import onnx

    if lifter.diffusion is None:
        raise ValueError("only diffusion lifters are exported (the twin is a single forward pass)")
    if lifter.image_context is not None:
        raise ValueError("only pose-only lifters are exported: an image model's backbone and DCE run in torch")
    path = Path(path)
    make_folder(path.parent)
    j = lifter.config.model.num_joints
    visible = torch.ones(4, j, dtype=torch.bool)
    visible[0, 0] = not lifter.config.model.visibility  # trace the masked branch where the model has one
    args = (torch.zeros(4, j, 2), visible, torch.zeros(4, j, 3), torch.full((4,), 10, dtype=torch.int64))
    step = _Step(lifter, rewrite_attention).eval()
    # Written under a temporary name and renamed when complete: an earlier export at path
    # stays whole until the new one is (AtomicFile).
    with AtomicFile(path) as tmp:
        # Traced with grad mode on: under no_grad torch picks its fused encoder kernel, which ONNX lacks.
        # The masked branch of encode_context is traced for visibility models; it also serves
        # frames that hide nothing.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            torch.onnx.export(step, args, str(tmp), input_names=list(ONNX_INPUTS), output_names=["pred"],
                              opset_version=opset, dynamic_axes={n: {0: "n"} for n in ONNX_INPUTS + ("pred",)},
                              dynamo=False)
        model = onnx.load(str(tmp))
        entry = model.metadata_props.add()
        entry.key, entry.value = ONNX_CONFIG_KEY, json.dumps(lifter.config.to_dict())
        onnx.save(model, str(tmp))
    return path
