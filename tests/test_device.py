"""Devices: the --device helper, CPU runs through the CLI and the API, the documented torchrun
form, and (skipped without a GPU) training and sampling on CUDA."""
import csv
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from safetensors.torch import load_file

from snappose3d.cli import main
from snappose3d.models.config import Config, ModelConfig, TrainConfig
from snappose3d.models.device import autocast, rank_device, resolve_device, uses_bf16
from snappose3d.models.lifter import Lifter
from snappose3d.training.trainer import train

from conftest import DATA_MISSING, H36M, TINY_MODEL_TOML
from image_data import write_toolbox
from synthetic import synthetic_inputs, synthetic_rows

TINY = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100)
FRAMES = H36M / "real_frames"
NPZ = "test_h36m_body3d.npz"
needs_gpu = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
needs_frames = pytest.mark.skipif(not (FRAMES / NPZ).is_file(), reason=f"{DATA_MISSING}real frames not found at {FRAMES / NPZ}")
# A pose-only model on an image dataset reads the annotations alone: a CLI run in seconds.
TINY_TOML = """
name = "tiny_images"
""" + TINY_MODEL_TOML + """[train]
data = "images"
epochs = 1
batch_size = 16
val_frames = 8
val_hypotheses = 2
val_steps = 2
threads = 1
workers = 0
"""


def _cfg(epochs: int = 1) -> Config:
    return Config("t", TINY, TrainConfig(epochs=epochs, batch_size=32, val_frames=16, val_hypotheses=2,
                                         val_steps=2, threads=1))


@pytest.fixture
def image_run(tmp_path):
    """(config TOML, a 64-row image dataset) for CLI runs."""
    toml = tmp_path / "tiny.toml"
    toml.write_text(TINY_TOML)
    return toml, write_toolbox(FRAMES, NPZ, tmp_path / "tb", copies=16)


# ---- the helper ----

def test_auto_is_a_gpu_when_there_is_one_else_the_cpu():
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")


def test_cpu_and_torch_devices_resolve():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(" CPU ") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
@pytest.mark.parametrize("spec", ["cuda", "cuda:0"])
def test_cuda_without_a_gpu_is_a_clear_error(spec):
    with pytest.raises(ValueError, match="CUDA is not available"):
        resolve_device(spec)


@pytest.mark.parametrize("spec", ["tpu", "gpu", "cuda:x", "cuda:-1", "", "mps"])
def test_other_names_are_refused(spec):
    with pytest.raises(ValueError, match="device must be auto, cpu, cuda or cuda:N"):
        resolve_device(spec)


def test_each_torchrun_process_takes_the_gpu_of_its_local_rank(monkeypatch):
    monkeypatch.setenv("LOCAL_RANK", "1")
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 4)  # a machine with 4 GPUs
    assert rank_device(torch.device("cuda")) == torch.device("cuda", 1)
    assert rank_device(torch.device("cpu")) == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)  # each process given its own GPU by the launcher
    assert rank_device(torch.device("cuda")) == torch.device("cuda", 0)
    monkeypatch.setenv("LOCAL_RANK", "3")
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    with pytest.raises(ValueError, match="local rank 3 has no GPU: torch sees 2"):
        rank_device(torch.device("cuda"))
    monkeypatch.delenv("LOCAL_RANK")
    assert rank_device(torch.device("cuda", 0)) == torch.device("cuda", 0)


def test_no_autocast_on_the_cpu():
    assert not uses_bf16(torch.device("cpu"))
    with autocast(torch.device("cpu")):
        assert not torch.is_autocast_enabled("cpu")


# ---- CPU runs ----

def test_train_on_cpu_equals_the_default_run(tmp_path):
    rows = synthetic_rows(200)
    default = train(_cfg(), None, tmp_path / "default", rows=rows, max_iterations=3)
    cpu = train(_cfg(), None, tmp_path / "cpu", rows=rows, max_iterations=3, device="cpu")
    assert cpu.device == torch.device("cpu")
    if default.device.type == "cpu":  # auto is the CPU here
        for k, v in default.state_dict().items():
            assert torch.equal(v, cpu.state_dict()[k]), k


def test_sample_returns_on_the_inputs_device():
    torch.manual_seed(0)
    lifter = Lifter(Config("t", TINY)).eval()
    out = lifter.sample(torch.zeros(2, 17, 2), 3, 2, torch.Generator().manual_seed(0))
    assert out.device == torch.device("cpu") and out.dtype == torch.float32 and out.shape == (2, 3, 17, 3)


def test_api_device_keyword():
    from snappose3d.inference.api import DEFAULT_ONNX, DEFAULT_WEIGHTS, SnapPose3D

    assert SnapPose3D.load(DEFAULT_WEIGHTS, device="cpu").lifter.device == torch.device("cpu")
    with pytest.raises(ValueError, match="device must be"):
        SnapPose3D.load(DEFAULT_WEIGHTS, device="tpu")
    if DEFAULT_ONNX.is_file():
        with pytest.raises(ValueError, match="ONNX export runs on the CPU"):
            SnapPose3D.load(DEFAULT_ONNX, device="cuda")


def test_cli_bad_device_is_one_line(tmp_path):
    res = CliRunner().invoke(main, ["train", "--config", "cpu", "--data", str(tmp_path), "--out", str(tmp_path / "r"),
                                    "--device", "tpu"])
    assert res.exit_code != 0 and "device must be auto, cpu, cuda or cuda:N" in res.output


@needs_frames
def test_cli_train_and_evaluate_with_device_cpu(tmp_path, image_run):
    toml, data = image_run
    runs = {}
    for name, extra in (("default", []), ("cpu", ["--device", "cpu"])):
        res = CliRunner().invoke(main, ["train", "--config", str(toml), "--data", str(data),
                                        "--out", str(tmp_path / name), "--max-iterations", "2", *extra])
        assert res.exit_code == 0, res.output
        runs[name] = load_file(str(tmp_path / name / "last.safetensors"))
    if not torch.cuda.is_available():  # auto is the CPU: the same run
        assert all(torch.equal(v, runs["cpu"][k]) for k, v in runs["default"].items())
    res = CliRunner().invoke(main, ["evaluate", "--checkpoint", str(tmp_path / "cpu" / "last.safetensors"),
                                    "--dataset", "images", "--data", str(data), "--out", str(tmp_path / "eval"),
                                    "-H", "2", "-K", "2", "--device", "cpu"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "eval" / "results.json").is_file()


@needs_frames
def test_documented_torchrun_form_runs_the_cli(tmp_path, image_run):
    """docs/training.md: torchrun --standalone --nproc_per_node N -m snappose3d.cli train ..."""
    toml, data = image_run
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "snappose3d.cli", "train", "--config", str(toml), "--data", str(data), "--out", str(out),
           "--device", "cpu"]
    res = subprocess.run(cmd, env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert [r["epoch"] for r in csv.DictReader((out / "log.csv").open())] == ["1"]
    assert (out / "state.pt").is_file()


# ---- CUDA (skipped without a GPU) ----

@needs_gpu
def test_training_on_cuda_gives_a_finite_loss(tmp_path):
    lifter = train(_cfg(), None, tmp_path, rows=synthetic_rows(200), max_iterations=3, device="cuda")
    assert lifter.device.type == "cuda"
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    assert np.isfinite(float(rows[0]["loss"]))


@needs_gpu
def test_bf16_autocast_is_active_on_cuda():
    dev = resolve_device("cuda")
    if not torch.cuda.is_bf16_supported():
        pytest.skip("this GPU has no bf16: training stays in fp32")
    torch.manual_seed(0)
    lifter = Lifter(Config("t", TINY)).to(dev)
    seen = []
    lifter.denoiser.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    x, y = (torch.from_numpy(a).to(dev) for a in synthetic_inputs(8))
    with autocast(dev):
        loss = lifter(x, y, torch.Generator().manual_seed(0))
    assert seen == [torch.bfloat16] and loss.dtype == torch.float32 and torch.isfinite(loss)


@needs_gpu
def test_sampling_on_cuda_matches_the_cpu():
    torch.manual_seed(0)
    lifter = Lifter(Config("t", TINY)).eval()
    x = synthetic_inputs(32)[0]
    cpu = lifter.sample_numpy(x, 4, 5, seed=3)
    cuda = lifter.to("cuda").sample_numpy(x, 4, 5, seed=3)  # the noise is drawn on the CPU either way
    assert np.abs(cuda - cpu).mean() < 5e-3  # bf16 forward passes, fp32 DDIM updates
    np.testing.assert_allclose(cuda, cpu, atol=5e-2)
