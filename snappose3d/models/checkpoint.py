"""Checkpoints: weights in safetensors with the config in its metadata; training state
(optimiser, epoch, RNG) beside them for ``--resume``. Every write is atomic."""
from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from .config import Config
from .lifter import Lifter

FORMAT = "snappose3d/1"


def _atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    write(tmp)
    os.chmod(tmp, 0o644)  # writers may create 0600 files; checkpoints are meant to be shared
    os.replace(tmp, path)  # a kill during the write leaves the old file intact


def save_weights(lifter: Lifter, path: str | Path, meta: dict | None = None) -> None:
    tensors = {k: v.detach().contiguous().cpu() for k, v in lifter.state_dict().items()}
    metadata = {"format": FORMAT, "config": json.dumps(lifter.config.to_dict())}
    metadata.update({k: str(v) for k, v in (meta or {}).items()})
    _atomic(Path(path), lambda p: save_file(tensors, str(p), metadata=metadata))


def read_metadata(path: str | Path) -> dict[str, str]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        with safe_open(str(path), framework="pt") as fh:
            meta = fh.metadata() or {}
    except (SafetensorError, OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable safetensors checkpoint ({exc})") from exc
    if meta.get("format") != FORMAT or "config" not in meta:
        raise ValueError(f"{path}: not a snappose3d checkpoint (metadata field 'format' is {meta.get('format')!r})")
    return meta


def load_lifter(path: str | Path) -> Lifter:
    """Build the lifter described by a checkpoint's config and load its weights; a
    missing, unexpected or mis-shaped tensor is named in the error."""
    meta = read_metadata(path)
    lifter = Lifter(Config.from_dict(json.loads(meta["config"])))
    load_state(lifter, path)
    return lifter.eval()


def load_state(lifter: Lifter, path: str | Path, allow_missing: bool = False) -> list[str]:
    """Load the tensors of checkpoint ``path`` into ``lifter``; a missing (unless
    ``allow_missing``), unexpected or mis-shaped tensor is named in the error. Returns the
    names of the lifter's tensors the file lacks (they keep their initialisation)."""
    state, own = load_file(str(path)), lifter.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if unexpected or (missing and not allow_missing):
        raise ValueError(f"{path}: tensors do not match the config: missing {missing[:5]}, unexpected {unexpected[:5]}")
    for k, v in state.items():
        if v.shape != own[k].shape:
            raise ValueError(f"{path}: tensor {k!r} has shape {tuple(v.shape)}, the config needs {tuple(own[k].shape)}")
    lifter.load_state_dict(state, strict=not allow_missing)
    return missing


def save_training_state(path: str | Path, state: dict) -> None:
    _atomic(Path(path), lambda p: torch.save(state, p))


def load_training_state(path: str | Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)
