import numpy as np
import pytest
import torch

from snappose3d.camera import normalize_screen, project
from snappose3d.data.rows import Rows
from snappose3d.diffusion.sampler import PoseDiffusion
from snappose3d.metrics import mpjpe
from snappose3d.models.config import Config, ModelConfig, load_config
from snappose3d.models.denoiser import Denoiser, count_parameters
from snappose3d.models.lifter import Lifter
from snappose3d.skeleton import flip_joints
from snappose3d.training.trainer import flip_batch
from synthetic import synthetic_inputs

TINY = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100)
TINY_X0 = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100,
                      prediction_type="sample")


def test_shipped_configs_parameter_counts():
    paper = Denoiser(load_config("paper").model)
    cpu = Denoiser(load_config("cpu").model)
    assert count_parameters(paper) > 100_000_000  # d = 128: tokens of 17 * 128 = 2176
    assert count_parameters(cpu) < 5_000_000
    assert load_config("cpu_twin").model.objective == "regression"


def test_sample_shapes_root_and_batch_of_one():
    torch.manual_seed(0)
    lifter = Lifter(Config("t", TINY)).eval()
    for b in (1, 3):
        out = lifter.sample(torch.zeros(b, 17, 2), hypotheses=4, steps=3, generator=torch.Generator().manual_seed(0))
        assert out.shape == (b, 4, 17, 3)
        assert torch.all(out[:, :, 0] == 0)  # root-relative
    out, traj = lifter.sample(torch.zeros(2, 17, 2), 4, 3, torch.Generator().manual_seed(0), return_trajectory=True)
    assert traj.shape == (3, 2, 4, 17, 3)


def test_seeded_and_reproducible():
    torch.manual_seed(0)
    lifter = Lifter(Config("t", TINY)).eval()
    x = torch.randn(2, 17, 2)
    a = lifter.sample(x, 5, 4, torch.Generator().manual_seed(7))
    b = lifter.sample(x, 5, 4, torch.Generator().manual_seed(7))
    c = lifter.sample(x, 5, 4, torch.Generator().manual_seed(8))
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)
    assert not torch.allclose(a[:, 0], a[:, 1])  # hypotheses differ from each other


def test_context_computed_once_per_call(monkeypatch):
    lifter = Lifter(Config("t", TINY)).eval()
    calls = []
    original = lifter.denoiser.encode_context
    monkeypatch.setattr(lifter.denoiser, "encode_context", lambda *a: calls.append(1) or original(*a))
    lifter.sample(torch.zeros(2, 17, 2), hypotheses=6, steps=5)
    assert len(calls) == 1


def test_ddim_recovers_the_pose_with_an_exact_noise_oracle():
    diff = PoseDiffusion(TINY)
    x0 = torch.randn(2, 17, 3) * 0.3
    abar = diff.train_scheduler.alphas_cumprod

    class Oracle(torch.nn.Module):
        def forward(self, ctx, x, t):
            a = abar[t].float()[:, None, None]
            target = x0.repeat_interleave(ctx.shape[0] // 2, 0) * TINY.pose_scale
            return (x - a.sqrt() * target) / (1 - a).sqrt()

    out = diff.sample(Oracle(), torch.zeros(2, 1, 17, 8), 3, 10, torch.Generator().manual_seed(0))
    assert (out - x0[:, None]).abs().max() < 1e-4


def test_ddim_with_an_exact_clean_pose_oracle():
    diff = PoseDiffusion(TINY_X0)
    x0 = torch.randn(2, 17, 3) * 0.3

    class Oracle(torch.nn.Module):
        def forward(self, ctx, x, t):
            return x0.repeat_interleave(ctx.shape[0] // 2, 0) * TINY_X0.pose_scale

    for steps in (1, 4):
        out = diff.sample(Oracle(), torch.zeros(2, 1, 17, 8), 3, steps, torch.Generator().manual_seed(0))
        assert (out - x0[:, None]).abs().max() < 1e-5


def test_flip_is_consistent_with_projection():
    # Mirroring the 3D pose (x -> -x, left <-> right) and the normalised 2D (x -> -x,
    # swap) describe the same mirrored scene when the principal point is centred.
    _, pose_3d = synthetic_inputs(4, seed=1)
    cam3d = pose_3d + np.array([0.1, -0.2, 5.0], np.float32)  # camera frame, metres
    x = normalize_screen(project(cam3d, f=[1150, 1150], c=[500, 500]), 1000, 1000).astype(np.float32)
    x_flip, y_flip = flip_batch(x, pose_3d, np.ones(4, bool))
    mirrored = normalize_screen(project(flip_joints(cam3d), f=[1150, 1150], c=[500, 500]), 1000, 1000)
    np.testing.assert_allclose(x_flip, mirrored, atol=1e-5)
    np.testing.assert_allclose(y_flip, flip_joints(pose_3d))
    x_same, _ = flip_batch(x, pose_3d, np.zeros(4, bool))
    np.testing.assert_array_equal(x_same, x)


@pytest.mark.parametrize("cfg", [TINY, TINY_X0], ids=["epsilon", "sample"])
def test_tiny_diffusion_overfits_one_pose(cfg):
    torch.manual_seed(0)
    pose_2d, pose_3d = synthetic_inputs(1, seed=0)
    lifter = Lifter(Config("t", cfg))
    opt = torch.optim.Adam(lifter.parameters(), 1e-2)
    x = torch.from_numpy(pose_2d).repeat(64, 1, 1)
    y = torch.from_numpy(pose_3d).repeat(64, 1, 1)
    gen = torch.Generator().manual_seed(0)

    def error() -> float:
        p = lifter.sample(x[:1], 5, 10, torch.Generator().manual_seed(0)).mean(1).numpy()
        return float(mpjpe(p * 1000, pose_3d * 1000)[0])

    before = error()
    for _ in range(800):
        loss = lifter(x, y, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = error()
    assert after < 60.0 and after < 0.3 * before


def test_tiny_twin_overfits():
    torch.manual_seed(0)
    pose_2d, pose_3d = synthetic_inputs(4, seed=0)
    lifter = Lifter(Config("t", ModelConfig(objective="regression", dim=8, p2c_layers=1, j2j_layers=1,
                                            p2c_heads=1, j2j_heads=1)))
    opt = torch.optim.Adam(lifter.parameters(), 3e-3)
    x, y = torch.from_numpy(pose_2d), torch.from_numpy(pose_3d)
    for _ in range(400):
        loss = lifter(x, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    pred = lifter.sample(x).numpy()[:, 0]
    assert mpjpe(pred * 1000, pose_3d * 1000).mean() < 20.0


def test_bad_config_rejected():
    with pytest.raises(ValueError, match="objective"):
        ModelConfig(objective="gan")
    with pytest.raises(ValueError, match="bad config"):
        Config.from_dict({"model": {"width": 3}})


def test_token_widths_are_the_papers():
    # Pose-to-Context: each of the c channels is a token of J x d values; Joint-to-Joint: each
    # of the J joints is a token of c x d values (c = context channels + the noisy pose).
    cfg = ModelConfig(dim=8, context_channels=1, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1)
    d = Denoiser(cfg)
    assert d.p2c.layers[0].self_attn.embed_dim == 17 * 8
    assert d.j2j.layers[0].self_attn.embed_dim == 2 * 8


def test_the_prediction_depends_on_the_timestep():
    torch.manual_seed(0)
    d = Denoiser(ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1)).eval()
    ctx = d.encode_context(torch.randn(3, 17, 2))
    x_t = torch.randn(3, 17, 3)
    with torch.no_grad():
        early, late = d(ctx, x_t, torch.full((3,), 5)), d(ctx, x_t, torch.full((3,), 900))
    assert (early - late).abs().max() > 1e-4


def test_the_validation_split_never_overlaps_training():
    from snappose3d.training.trainer import split_validation

    subjects = np.array(["S1"] * 4 + ["S8"] * 6)
    seqs = np.array(["Walking 1", "Walking", "Eating", "Eating 1", "Walking 1", "Walking", "Walking",
                     "Eating 1", "Eating", "Eating"])
    n = len(seqs)
    rows = Rows(np.full((n, 17, 2), 500.0), np.zeros((n, 17, 3)), np.full((n, 2), 1000.0), seqs, np.arange(n),
                extra={"subject": subjects, "seq": seqs})
    train, val = split_validation(rows, val_frames=10, seed=0)
    assert set(train).isdisjoint(val) and len(train) + len(val) == 10
    # By hand: S8's sequences whose names do not end in " 1" (rows 5, 6, 8, 9) are validation.
    assert sorted(val.tolist()) == [5, 6, 8, 9]
