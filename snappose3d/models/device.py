"""Where a lifter runs: the ``--device`` string resolved to a torch device, and the mixed
precision that device gets. Here, below training, evaluation and inference, so that all
three take the same choice."""
from __future__ import annotations

import contextlib
import os

import torch

DEVICE_CHOICES = "auto, cpu, cuda or cuda:N"


def resolve_device(spec: str | torch.device = "auto") -> torch.device:
    """``auto`` (a GPU when torch sees one, else the CPU), ``cpu``, ``cuda`` or ``cuda:N`` as a
    torch device, a GPU always with its index (``cuda`` is the current GPU, as
    ``torch.cuda.set_device`` needs); a CUDA device that is not there, or any other name, is
    a ValueError."""
    if isinstance(spec, torch.device):
        spec = str(spec)
    name = str(spec).strip().lower()
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cpu":
        return torch.device("cpu")
    kind, _, index = name.partition(":")
    if kind != "cuda" or (index and not index.isdigit()):
        raise ValueError(f"device must be {DEVICE_CHOICES}, not {spec!r}")
    if not torch.cuda.is_available():
        raise ValueError(f"device {spec!r}: CUDA is not available here (torch {torch.__version__} sees no GPU); "
                         "use --device cpu or auto")
    if index and int(index) >= torch.cuda.device_count():
        raise ValueError(f"device {spec!r}: there is no GPU {index} (torch sees {torch.cuda.device_count()})")
    return torch.device("cuda", int(index) if index else torch.cuda.current_device())


def rank_device(device: torch.device) -> torch.device:
    """Under torchrun each process takes the GPU of its local rank (``LOCAL_RANK``); the CPU
    stays the CPU."""
    if device.type != "cuda" or "LOCAL_RANK" not in os.environ:
        return device
    local, count = int(os.environ["LOCAL_RANK"]), torch.cuda.device_count()
    if count == 1:  # a launcher that gives each process its own GPU (CUDA_VISIBLE_DEVICES): it is GPU 0
        return torch.device("cuda", 0)
    if local >= count:
        raise ValueError(f"local rank {local} has no GPU: torch sees {count}; start at most {count} processes "
                         "a machine")
    return torch.device("cuda", local)


def to_device(t: torch.Tensor, device: torch.device) -> torch.Tensor:
    """``t`` on ``device``; a copy to a GPU does not wait (from pinned memory it overlaps the
    compute), one back to the CPU does, so that its values are there when read."""
    return t.to(device, non_blocking=device.type == "cuda")


def uses_bf16(device: torch.device) -> bool:
    """bf16 autocast on a GPU that has it; fp32 otherwise, and always on the CPU (where the
    results must stay what they were)."""
    return device.type == "cuda" and torch.cuda.is_bf16_supported()


def autocast(device: torch.device) -> contextlib.AbstractContextManager:
    """The mixed-precision context of a forward pass on ``device`` (a no-op where fp32)."""
    if uses_bf16(device):
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()
