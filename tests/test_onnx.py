"""ONNX export: the exported step run by ONNX Runtime gives the torch lifter's hypotheses."""
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from snappose3d import SnapPose3D
from snappose3d.cli import main
from snappose3d.inference import SHIPPED_MODELS
from snappose3d.inference.onnx import OnnxLifter
from snappose3d.models.export import export_onnx
from snappose3d.models.checkpoint import save_weights
from snappose3d.models.config import Config, ModelConfig, TrainConfig
from snappose3d.models.lifter import Lifter

TINY = dict(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100)


@pytest.mark.parametrize("visibility", [False, True])
def test_onnx_matches_torch(tmp_path, visibility):
    torch.manual_seed(0)
    train = TrainConfig(hide_fraction=0.5, hide_max_joints=3) if visibility else TrainConfig()
    lifter = Lifter(Config("t", ModelConfig(visibility=visibility, **TINY), train)).eval()
    if visibility:
        with torch.no_grad():
            lifter.denoiser.mask_token.normal_()
    path = export_onnx(lifter, tmp_path / "m.onnx")
    onnx_lifter = OnnxLifter(path, threads=1)
    assert onnx_lifter.config == lifter.config
    x = np.random.default_rng(0).uniform(-0.6, 0.6, size=(3, 17, 2)).astype(np.float32)
    vis = np.ones((3, 17), bool)
    if visibility:
        vis[1, [2, 9]] = False
    a = lifter.sample_numpy(x, 5, 4, seed=3, batch_size=2, visible=vis)
    b = onnx_lifter.sample_numpy(x, 5, 4, seed=3, batch_size=2, visible=vis)
    assert b.shape == (3, 5, 17, 3)
    # float32 kernels differ; a random tiny model amplifies that at a few joints (< 1 mm)
    np.testing.assert_allclose(b, a, atol=1e-3)
    assert np.abs(b - a).mean() < 1e-5
    assert np.abs(a).max() > 1e-3  # not trivially zero


def test_cli_export_then_lift_through_the_api(tmp_path):
    torch.manual_seed(0)
    ckpt = tmp_path / "m.safetensors"
    save_weights(Lifter(Config("t", ModelConfig(**TINY))), ckpt)
    res = CliRunner().invoke(main, ["export", "--onnx", str(tmp_path / "m.onnx"), "--checkpoint", str(ckpt)])
    assert res.exit_code == 0, res.output
    k = np.random.default_rng(1).uniform(300, 700, size=(2, 17, 2))
    a = SnapPose3D.load(ckpt).lift(k, (1000, 1000), hypotheses=4, steps=3, seed=2)
    b = SnapPose3D.load(tmp_path / "m.onnx").lift(k, (1000, 1000), hypotheses=4, steps=3, seed=2)
    np.testing.assert_allclose(b.pose_3d, a.pose_3d, atol=1e-5)


def test_onnx_errors(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a readable ONNX"):
        OnnxLifter(bad)
    with pytest.raises(FileNotFoundError):
        OnnxLifter(tmp_path / "absent.onnx")
    twin = Lifter(Config("twin", ModelConfig(objective="regression", **TINY)))
    with pytest.raises(ValueError, match="only diffusion"):
        export_onnx(twin, tmp_path / "twin.onnx")


@pytest.mark.parametrize("name", SHIPPED_MODELS)
def test_shipped_onnx_is_the_shipped_model(name):
    """Each shipped model's default backend (its .onnx) lifts as its safetensors does."""
    from snappose3d.inference.api import shipped_weights
    from snappose3d.models.checkpoint import load_lifter

    weights = shipped_weights(name)
    onnx_path = weights.with_suffix(".onnx")
    if not (onnx_path.is_file() and weights.is_file()):
        pytest.skip(f"no shipped model {name!r} in this checkout")
    onnx_lifter, torch_lifter = OnnxLifter(onnx_path, threads=1), load_lifter(weights)
    assert onnx_lifter.config == torch_lifter.config
    x = np.random.default_rng(2).uniform(-0.4, 0.4, size=(4, 17, 2)).astype(np.float32)
    vis = np.ones((4, 17), bool)
    vis[2, [3, 16]] = False
    np.testing.assert_allclose(onnx_lifter.sample_numpy(x, 6, 5, seed=1, visible=vis),
                               torch_lifter.sample_numpy(x, 6, 5, seed=1, visible=vis), atol=1e-4)
    assert isinstance(SnapPose3D.load(name).lifter, OnnxLifter)
