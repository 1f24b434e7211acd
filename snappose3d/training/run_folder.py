"""A training run's folder, in one place: what it holds, how a run starts, ends an epoch and resumes.

The files: ``run.json`` (the run's id, written when the run is created), ``config.json``,
``log.csv`` (one row an epoch), ``last.safetensors``, ``best.safetensors`` (lowest finite
validation MPJPE) and ``state.pt`` (model, optimiser, epoch, iteration, best, config, run
id) for ``--resume``; each is replaced whole (:mod:`snappose3d.files`), the state last: it
commits the epoch. A resume checks that the state is this folder's (its run id against
``run.json``'s, or where either lacks one, its config against ``config.json``) and was
written for the config given (up to RESUMABLE_CHANGES).
"""
from __future__ import annotations

import csv
import io
import json
import uuid
from pathlib import Path

import numpy as np
import torch

from ..files import write_atomic
from ..models.checkpoint import load_training_state, save_training_state, save_weights
from ..models.config import Config

LOG_FIELDS = ("epoch", "iteration", "loss", "val_mpjpe_mm", "lr", "samples_per_s", "seconds")
# A folder holding any of these holds a run: a new run there needs --overwrite (its run.json,
# an id alone, is replaced by the new run's).
RUN_FILES = ("state.pt", "log.csv", "last.safetensors", "best.safetensors")
# Settings a resumed run may change: how long it runs and how it uses the machine.
RESUMABLE_CHANGES = ("train.epochs", "train.threads", "train.workers")
STATE_KEYS = ("model", "optimizer", "epoch", "best", "iteration")


class RunFolder:
    """The folder ``out`` of one training run (rank 0 writes it; the caller holds its lock)."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.state_path, self.log_path = self.out / "state.pt", self.out / "log.csv"
        self.config_path, self.id_path = self.out / "config.json", self.out / "run.json"
        self.run_id: str | None = None

    def require_state(self) -> Path:
        if not self.state_path.is_file():
            raise FileNotFoundError(f"cannot resume: {self.state_path} is missing (no training state in {self.out}); "
                                    "start a new run without --resume")
        return self.state_path

    def resume_state(self, config: Config) -> dict:
        """The run's state.pt, checked: it exists, reads, has what a resume needs, belongs to
        this folder, and was written for ``config`` (up to RESUMABLE_CHANGES)."""
        st = load_training_state(self.require_state())
        lacking = [k for k in STATE_KEYS if k not in st]
        if lacking:
            raise ValueError(f"{self.state_path}: not a training state (no {', '.join(lacking)})")
        folder_id, state_id = self._folder_id(), st.get("run_id")
        if folder_id is not None and state_id is not None and state_id != folder_id:
            raise ValueError(f"{self.state_path} belongs to run {state_id!r}, not to this folder's run "
                             f"{folder_id!r} ({self.id_path}); put it back in its own run folder")
        identified = folder_id is not None and state_id is not None
        self.run_id = folder_id or state_id
        if "config" in st:
            saved, source = st["config"], self.state_path
        elif self.config_path.is_file():  # a state written before states held their config
            source = self.config_path
            saved = self._read_json(source)
        else:
            return st  # the tensor shapes are still checked
        try:
            theirs = Config.from_dict(saved).to_dict()  # defaults filled in, lists as tuples
        except ValueError as exc:
            raise ValueError(f"{source}: the run's config is not valid: {exc}") from exc
        if not identified and source == self.state_path and self.config_path.is_file():
            # Without both ids, a state.pt copied in from another run is told by its config.
            try:
                folder = Config.from_dict(self._read_json(self.config_path)).to_dict()
            except ValueError as exc:
                raise ValueError(f"{self.config_path}: not this run's config ({exc})") from exc
            mixed = _config_differences(folder, theirs)
            if mixed:
                raise ValueError(f"{self.state_path} was written by another run than {self.config_path} describes "
                                 f"(config.json vs state.pt: {'; '.join(mixed)}); put it back in its own run folder")
        differ = _config_differences(theirs, config.to_dict())
        if differ:
            raise ValueError(f"{self.out}: this run was trained with another config (run's vs given: "
                             f"{'; '.join(differ)}); resume it with its own config, or start a new run "
                             "(--overwrite replaces this one)")
        return st

    def old_run(self, overwrite: bool) -> list[str]:
        """A new run: the files of the run already in the folder, to delete (an error unless ``overwrite``)."""
        found = [name for name in RUN_FILES if (self.out / name).exists()]
        if found and not overwrite:
            raise FileExistsError(f"{self.out} already holds a training run ({', '.join(found)}): continue it with "
                                  "--resume, or replace it with --overwrite")
        return found

    def begin(self, config: Config, resumed_epochs: int | None, old_run: list[str]) -> None:
        """Write the run's start: a new run (``resumed_epochs`` None) deletes ``old_run``'s files
        and gets an id and a log header; a resumed one keeps the log rows of its finished epochs."""
        for name in old_run:
            (self.out / name).unlink(missing_ok=True)
        if self.run_id is None:  # a new run, or a resumed one from before run ids
            self.run_id = uuid.uuid4().hex
        write_atomic(self.id_path, json.dumps({"run_id": self.run_id}))
        write_atomic(self.config_path, json.dumps(config.to_dict(), indent=2))
        if resumed_epochs is None:
            write_atomic(self.log_path, _csv_line(LOG_FIELDS))
        else:
            self._truncate_log(resumed_epochs)

    def end_epoch(self, lifter: torch.nn.Module, opt: torch.optim.Optimizer, config: Config, row: list,
                  epoch: int, best: float) -> float:
        """Save an epoch (``row`` as LOG_FIELDS, ``epoch`` 0-based): the last weights, the best
        when its finite validation beats ``best``, the log row, then the state. The new best."""
        epoch_1, iteration, val = row[0], row[1], row[3]
        meta = {"epoch": epoch_1, "iteration": iteration, "val_mpjpe_mm": val}
        save_weights(lifter, self.out / "last.safetensors", meta)
        if np.isfinite(val) and val < best:
            best = val
            save_weights(lifter, self.out / "best.safetensors", meta)
        self._append_log([f"{v:.6g}" if isinstance(v, float) else v for v in row])
        # The state comes last: it commits the epoch. A kill before it redoes this epoch on
        # resume, which drops the log rows past the saved state, so that the log holds every
        # epoch once (each file itself is replaced whole, never torn).
        save_training_state(self.state_path, {"model": lifter.state_dict(), "optimizer": opt.state_dict(),
                                              "epoch": epoch, "best": best, "iteration": iteration,
                                              "config": config.to_dict(), "run_id": self.run_id})
        return best

    def _folder_id(self) -> str | None:
        if not self.id_path.is_file():
            return None
        doc = self._read_json(self.id_path)
        if not isinstance(doc, dict) or not isinstance(doc.get("run_id"), str):
            raise ValueError(f"{self.id_path}: not a run id file (expected {{\"run_id\": \"...\"}})")
        return doc["run_id"]

    @staticmethod
    def _read_json(path: Path):
        try:
            return json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from exc

    def _append_log(self, values: list) -> None:
        """Add one row to the log. The file is rewritten whole and renamed into place
        (:func:`write_atomic`) rather than appended to: a kill or a full disk then leaves the
        previous log, never a torn last line, and at one row an epoch the rewrite costs nothing."""
        text = self.log_path.read_text() if self.log_path.is_file() else _csv_line(LOG_FIELDS)
        write_atomic(self.log_path, text + _csv_line(values))

    def _truncate_log(self, epochs_kept: int) -> None:
        """Keep the header and the rows of the first ``epochs_kept`` epochs (a header alone if
        the log is missing)."""
        if not self.log_path.is_file():
            write_atomic(self.log_path, _csv_line(LOG_FIELDS))
            return
        lines = self.log_path.read_text().splitlines()
        kept = [_csv_line(LOG_FIELDS).rstrip("\n")]
        for n, line in enumerate(lines[1:], start=2):
            try:
                epoch = int(line.split(",")[0]) if line else None
            except ValueError:
                raise ValueError(f"{self.log_path}: line {n} is not a row of the training log: {line[:60]!r}") from None
            if epoch is not None and epoch <= epochs_kept:
                kept.append(line)
        write_atomic(self.log_path, "\n".join(kept) + "\n")


def _csv_line(values) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()


def _config_differences(theirs: dict, ours: dict) -> list[str]:
    """'section.key run's-value vs given-value' for the settings a resumed run may not change."""
    differ = []
    for section in ("model", "train", "synthesis"):
        a, b = theirs.get(section, {}), ours.get(section, {})
        for key in sorted(set(a) | set(b)):
            if f"{section}.{key}" not in RESUMABLE_CHANGES and a.get(key) != b.get(key):
                differ.append(f"{section}.{key} {a.get(key)!r} vs {b.get(key)!r}")
    return differ
