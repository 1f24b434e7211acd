"""``train --resume`` / ``--overwrite``: a run folder is never clobbered, and every state,
checkpoint or config that does not fit is a one-line error naming what is wrong."""
import csv
import json
import shutil
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from safetensors.torch import safe_open, save_file

from snappose3d.cli import main
from snappose3d.models.checkpoint import FORMAT, load_lifter
from snappose3d.models.config import load_config
from snappose3d.training.trainer import train

from synthetic import synthetic_rows

RUN_FILES = ("config.json", "log.csv", "last.safetensors", "best.safetensors", "state.pt")
MODEL = {"dim": 8, "p2c_layers": 1, "j2j_layers": 1, "p2c_heads": 1, "j2j_heads": 1, "train_timesteps": 100}
TRAIN = {"epochs": 2, "batch_size": 32, "val_frames": 16, "val_hypotheses": 2, "val_steps": 2, "threads": 1}


def _toml(path: Path, model: dict | None = None, train_: dict | None = None) -> Path:
    """A tiny config as a TOML file (what a user hands ``--config``)."""
    def table(d):
        return "".join(f"{k} = {json.dumps(v)}\n" for k, v in d.items())
    path.write_text('name = "tiny"\n[model]\n' + table({**MODEL, **(model or {})})
                    + "[train]\n" + table({**TRAIN, **(train_ or {})}))
    return path


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished 2-epoch run of the tiny config, trained once for the module."""
    root = tmp_path_factory.mktemp("runs")
    cfg = _toml(root / "tiny.toml")
    train(load_config(cfg), None, root / "run", rows=synthetic_rows(200))
    return root / "run", cfg


@pytest.fixture
def run(finished_run, tmp_path):
    """A copy of the finished run (tests damage it), its config and an empty --data folder."""
    src, cfg = finished_run
    shutil.copytree(src, tmp_path / "run")
    (tmp_path / "data").mkdir()
    return tmp_path / "run", cfg, tmp_path / "data"


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name in RUN_FILES}


def _cli_train(cfg: Path, data: Path, out: Path, *flags: str):
    return CliRunner().invoke(main, ["train", "--config", str(cfg), "--data", str(data), "--out", str(out), *flags])


def _one_error_line(res, *needles: str) -> None:
    assert res.exit_code == 1, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception  # no traceback
    assert "Traceback" not in res.output
    line = res.output.strip().splitlines()[-1]
    assert line.startswith("Error: "), res.output
    for needle in needles:
        assert needle in line, (needle, line)


def test_resume_without_a_state_is_an_error_and_leaves_the_run(run):
    out, cfg, data = run
    (out / "state.pt").unlink()  # the reported case: log.csv and best.safetensors stay
    before = _snapshot(out)
    res = _cli_train(cfg, data, out, "--resume")
    _one_error_line(res, f"cannot resume: {out / 'state.pt'} is missing")
    assert _snapshot(out) == before
    with pytest.raises(FileNotFoundError, match="state.pt is missing"):
        train(load_config(cfg), None, out, resume=True, rows=synthetic_rows(200))
    assert _snapshot(out) == before


def test_resume_on_an_empty_or_absent_folder_is_an_error(tmp_path):
    cfg = _toml(tmp_path / "tiny.toml")
    (tmp_path / "empty").mkdir()
    res = _cli_train(cfg, tmp_path, tmp_path / "empty", "--resume")
    _one_error_line(res, f"{tmp_path / 'empty' / 'state.pt'} is missing")
    res = _cli_train(cfg, tmp_path, tmp_path / "absent", "--resume")
    _one_error_line(res, f"{tmp_path / 'absent' / 'state.pt'} is missing")
    assert not (tmp_path / "absent").exists()  # an error leaves nothing behind


def test_a_folder_holding_a_run_needs_resume_or_overwrite(run):
    out, cfg, data = run
    before = _snapshot(out)
    res = _cli_train(cfg, data, out)
    _one_error_line(res, f"{out} already holds a training run", "state.pt", "log.csv", "best.safetensors",
                    "--resume", "--overwrite")
    assert _snapshot(out) == before
    (out / "state.pt").unlink()  # a log or a checkpoint alone is a run too
    (out / "last.safetensors").unlink()
    res = _cli_train(cfg, data, out)
    _one_error_line(res, "already holds a training run (log.csv, best.safetensors)")
    res = _cli_train(cfg, data, out, "--resume", "--overwrite")
    _one_error_line(res, "--resume", "--overwrite")
    # --overwrite replaces the run (once the new one has its data: here it has none, and the old run stays) ...
    res = _cli_train(cfg, data, out, "--overwrite")
    _one_error_line(res, "mocap folder not found")
    assert (out / "best.safetensors").read_bytes() == before["best.safetensors"]
    # ... and with data, the old run is gone: one epoch, one log row, checkpoints of that epoch.
    train(load_config(_toml(out.parent / "one.toml", train_={"epochs": 1})), None, out, overwrite=True,
          rows=synthetic_rows(200))
    assert [r["epoch"] for r in csv.DictReader((out / "log.csv").open())] == ["1"]
    with safe_open(str(out / "best.safetensors"), framework="pt") as fh:
        assert fh.metadata()["epoch"] == "1"
    assert torch.load(out / "state.pt", weights_only=False)["epoch"] == 0


def test_truncated_state_is_an_error(run):
    out, cfg, data = run
    state = out / "state.pt"
    state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    before = _snapshot(out)
    res = _cli_train(cfg, data, out, "--resume")
    _one_error_line(res, f"{state}: not a readable training state (truncated or damaged")
    assert _snapshot(out) == before
    state.write_bytes(b"")
    _one_error_line(_cli_train(cfg, data, out, "--resume"), f"{state}: not a readable training state")
    torch.save([1, 2, 3], state)  # readable, but not a state
    _one_error_line(_cli_train(cfg, data, out, "--resume"), f"{state}: not a training state")


def test_state_with_other_tensor_shapes_is_an_error(run):
    out, cfg, data = run
    # A state that does not say its config (as states written before this check) and no config.json:
    # the tensors themselves must fit.
    st = torch.load(out / "state.pt", weights_only=False)
    del st["config"]
    torch.save(st, out / "state.pt")
    (out / "config.json").unlink()
    wide = _toml(out.parent / "wide.toml", model={"dim": 16})
    res = _cli_train(wide, data, out, "--resume")
    _one_error_line(res, f"{out / 'state.pt'}: tensor", "has shape", "the config needs")
    with pytest.raises(ValueError, match=r"tensor '.+' has shape \(\d+.*\), the config needs"):
        train(load_config(wide), None, out, resume=True, rows=synthetic_rows(200))


def test_resume_with_another_config_is_an_error_naming_the_difference(run):
    out, cfg, data = run
    before = _snapshot(out)
    res = _cli_train(_toml(out.parent / "lr.toml", train_={"lr": 0.001}), data, out, "--resume")
    _one_error_line(res, "trained with another config", "train.lr 0.0006 vs 0.001")
    with pytest.raises(ValueError, match=r"model\.dim 8 vs 16"):
        train(load_config(_toml(out.parent / "wide.toml", model={"dim": 16})), None, out, resume=True,
              rows=synthetic_rows(200))
    # The config.json of the run is the reference when the state does not say (an older state).
    st = torch.load(out / "state.pt", weights_only=False)
    del st["config"]
    torch.save(st, out / "state.pt")
    res = _cli_train(_toml(out.parent / "seed.toml", train_={"seed": 3}), data, out, "--resume")
    _one_error_line(res, "train.seed 0 vs 3")
    assert {k: v for k, v in _snapshot(out).items() if k != "state.pt"} == \
        {k: v for k, v in before.items() if k != "state.pt"}
    # More epochs is what resuming is for.
    train(load_config(_toml(out.parent / "longer.toml", train_={"epochs": 3})), None, out, resume=True,
          rows=synthetic_rows(200))
    assert [r["epoch"] for r in csv.DictReader((out / "log.csv").open())] == ["1", "2", "3"]


def test_a_state_copied_in_from_another_run_is_an_error(run, tmp_path):
    # Run B leaves its state.pt in run A's folder; resuming there would continue B over A's
    # log and best weights. B has A's config: only the run ids tell them apart.
    out, cfg, data = run
    train(load_config(cfg), None, tmp_path / "b", rows=synthetic_rows(200))
    ids = [json.loads((folder / "run.json").read_text())["run_id"] for folder in (out, tmp_path / "b")]
    assert ids[0] != ids[1] and all(len(i) == 32 for i in ids)
    assert torch.load(out / "state.pt", weights_only=False)["run_id"] == ids[0]
    shutil.copy(tmp_path / "b" / "state.pt", out / "state.pt")
    before = _snapshot(out)
    res = _cli_train(cfg, data, out, "--resume")
    _one_error_line(res, f"belongs to run '{ids[1]}', not to this folder's run '{ids[0]}'")
    assert _snapshot(out) == before
    # A folder from before run ids (no run.json): a state of another config is told by it.
    other_cfg = _toml(tmp_path / "c.toml", train_={"seed": 3})
    train(load_config(other_cfg), None, tmp_path / "c", rows=synthetic_rows(200))
    shutil.copy(tmp_path / "c" / "state.pt", out / "state.pt")
    (out / "run.json").unlink()
    res = _cli_train(other_cfg, data, out, "--resume")
    _one_error_line(res, "was written by another run", "train.seed 0 vs 3")


def test_a_run_from_before_run_ids_resumes_and_gets_one(run):
    out, cfg, data = run
    (out / "run.json").unlink()
    st = torch.load(out / "state.pt", weights_only=False)
    del st["run_id"]
    torch.save(st, out / "state.pt")
    train(load_config(_toml(out.parent / "longer.toml", train_={"epochs": 3})), None, out, resume=True,
          rows=synthetic_rows(200))
    run_id = json.loads((out / "run.json").read_text())["run_id"]
    assert torch.load(out / "state.pt", weights_only=False)["run_id"] == run_id
    assert [r["epoch"] for r in csv.DictReader((out / "log.csv").open())] == ["1", "2", "3"]


@pytest.mark.parametrize("section,key,value,message", [
    ("train", "batch_size", 0, "train.batch_size must be an integer >= 1, not 0"),
    ("train", "epochs", 0, "train.epochs must be an integer >= 1, not 0"),
    ("train", "val_every", 0, "train.val_every must be an integer >= 1, not 0"),
    ("train", "frame_stride", 1.5, "train.frame_stride must be an integer >= 1, not 1.5"),
    ("train", "lr", 0.0, "train.lr must be > 0, not 0.0"),
    ("train", "lr_decay", 1.5, "train.lr_decay must be in (0, 1], not 1.5"),
    ("train", "threads", -1, "train.threads must be an integer >= 0, not -1"),
    ("model", "dim", 0, "model.dim must be an integer >= 1, not 0"),
    ("model", "dropout", 1.0, "model.dropout must be in [0, 1), not 1.0"),
    ("model", "train_timesteps", 0, "model.train_timesteps must be an integer >= 1, not 0"),
])
def test_config_values_out_of_range_are_errors_at_load(tmp_path, section, key, value, message):
    cfg = _toml(tmp_path / "bad.toml", **{("model" if section == "model" else "train_"): {key: value}})
    with pytest.raises(ValueError) as info:
        load_config(cfg)
    assert str(info.value) == message
    res = _cli_train(cfg, tmp_path, tmp_path / "run")
    _one_error_line(res, message)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("config,message", [
    ("[1, 2]", "its config metadata must be a JSON object, not a list"),
    ('"cpu"', "its config metadata must be a JSON object, not a str"),
    ("{not json", "its config metadata is not valid JSON"),
    ('{"model": [1]}', "[model] must be a table, not a list"),
])
def test_checkpoint_whose_config_is_not_an_object(tmp_path, config, message):
    bad = tmp_path / "bad.safetensors"
    save_file({"w": torch.zeros(2)}, str(bad), metadata={"format": FORMAT, "config": config})
    with pytest.raises(ValueError) as info:
        load_lifter(bad)
    assert str(bad) in str(info.value) and message in str(info.value)
    res = CliRunner().invoke(main, ["export", "--onnx", str(tmp_path / "m.onnx"), "--checkpoint", str(bad)])
    _one_error_line(res, str(bad), message)
    assert not (tmp_path / "m.onnx").exists()
    res = CliRunner().invoke(main, ["train", "--config", str(_toml(tmp_path / "t.toml")), "--data", str(tmp_path),
                                    "--out", str(tmp_path / "run"), "--init", str(bad)])
    _one_error_line(res, str(bad), message)
