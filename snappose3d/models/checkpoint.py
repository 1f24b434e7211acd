"""Checkpoints: weights in safetensors with the config in its metadata; training state
(optimiser, epoch, RNG) beside them for ``--resume``. Every write is atomic."""
from __future__ import annotations

import json
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from ..files import AtomicFile, make_folder
from .config import Config
from .lifter import Lifter

FORMAT = "snappose3d/1"


def _save(path: str | Path, write) -> None:
    """``write(tmp)`` then rename into place: a kill during the write leaves the old file intact."""
    path = Path(path)
    make_folder(path.parent)
    with AtomicFile(path) as tmp:
        write(tmp)


def save_weights(lifter: Lifter, path: str | Path, meta: dict | None = None) -> None:
    tensors = {k: v.detach().contiguous().cpu() for k, v in lifter.state_dict().items()}
    metadata = {"format": FORMAT, "config": json.dumps(lifter.config.to_dict())}
    metadata.update({k: str(v) for k, v in (meta or {}).items()})
    _save(path, lambda p: save_file(tensors, str(p), metadata=metadata))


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
    config_dict(meta["config"], path)
    return meta


def config_dict(text: str, source: str | Path) -> dict:
    """The config JSON of a checkpoint's metadata, which must be an object."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: its config metadata is not valid JSON ({exc})") from exc
    if not isinstance(d, dict):
        raise ValueError(f"{source}: its config metadata must be a JSON object, not a {type(d).__name__}")
    return d


def read_config(path: str | Path) -> dict:
    """The config (as a dict) stored in checkpoint ``path``."""
    return config_dict(read_metadata(path)["config"], path)


def load_lifter(path: str | Path) -> Lifter:
    """Build the lifter described by a checkpoint's config and load its weights; a
    missing, unexpected or mis-shaped tensor is named in the error."""
    d = read_config(path)
    try:
        config = Config.from_dict(d)
    except ValueError as exc:
        raise ValueError(f"{path}: its config is not valid here: {exc}") from exc
    lifter = Lifter(config)
    load_state(lifter, path)
    return lifter.eval()


def check_tensors(state: Mapping[str, torch.Tensor], own: Mapping[str, torch.Tensor], source: str | Path,
                  allow_missing: bool = False) -> list[str]:
    """Compare the tensors of ``state`` (read from ``source``) with a model's ``own``: a
    missing (unless ``allow_missing``), unexpected or mis-shaped tensor is a ValueError
    naming it. Returns the names of ``own``'s tensors that ``state`` lacks."""
    if not isinstance(state, Mapping):
        raise ValueError(f"{source}: holds no tensors by name (a {type(state).__name__})")
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if unexpected or (missing and not allow_missing):
        raise ValueError(f"{source}: tensors do not match the config: missing {missing[:5]}, "
                         f"unexpected {unexpected[:5]}")
    for k, v in state.items():
        if not isinstance(v, torch.Tensor):
            raise ValueError(f"{source}: entry {k!r} is not a tensor")
        if v.shape != own[k].shape:
            raise ValueError(f"{source}: tensor {k!r} has shape {tuple(v.shape)}, the config needs {tuple(own[k].shape)}")
    return missing


def load_state(lifter: Lifter, path: str | Path, allow_missing: bool = False) -> list[str]:
    """Load the tensors of checkpoint ``path`` into ``lifter``; a missing (unless
    ``allow_missing``), unexpected or mis-shaped tensor is named in the error. Returns the
    names of the lifter's tensors the file lacks (they keep their initialisation)."""
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError) as exc:
        raise ValueError(f"{path}: not a readable safetensors checkpoint ({exc})") from exc
    missing = check_tensors(state, lifter.state_dict(), path, allow_missing)
    lifter.load_state_dict(state, strict=not allow_missing)
    return missing


def save_training_state(path: str | Path, state: dict) -> None:
    _save(path, lambda p: torch.save(state, p))


def load_training_state(path: str | Path) -> dict:
    """The dict :func:`save_training_state` wrote; a missing file is a FileNotFoundError, one
    that is truncated, unreadable or not such a dict a ValueError naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"training state not found: {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError, AttributeError,
            ImportError, IndexError, KeyError, TypeError) as exc:  # what torch.load raises on a damaged file
        why = str(exc).split(". ")[0]  # torch's first sentence; the rest is advice on saving
        raise ValueError(f"{path}: not a readable training state (truncated or damaged: {why})") from exc
    if not isinstance(state, dict):
        raise ValueError(f"{path}: not a training state (a {type(state).__name__}, not a dict)")
    return state
