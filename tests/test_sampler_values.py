"""sampler: PoseDiffusion's training loss and sampler with stand-in denoisers, against values
worked out by hand (issue #29, item 2), never produced by the code under test."""
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from snappose3d.diffusion.ddim import DDIM
from snappose3d.diffusion.sampler import PoseDiffusion, _draw_device

T = 50


@dataclass(frozen=True)
class Cfg:
    prediction_type: str = "sample"
    pose_scale: float = 2.0
    train_timesteps: int = T
    beta_schedule: str = "linear"
    diffusion_loss: str = "mse"

    def sampler(self, steps):
        return DDIM(self.train_timesteps, self.beta_schedule, self.prediction_type, 10.0, steps)


def _alpha_bar():
    # diffusers' linear schedule: betas linspace(1e-4, 0.02, T) (float32), alpha_bar = prod(1 - beta).
    return torch.cumprod(1.0 - torch.linspace(1e-4, 0.02, T, dtype=torch.float32), 0)


def test_draw_device():
    assert _draw_device(None) == torch.device("cpu")
    assert _draw_device(torch.Generator()) == torch.device("cpu")


def test_the_training_scheduler_follows_the_config():
    s = PoseDiffusion(Cfg("epsilon")).train_scheduler.config
    assert (s.num_train_timesteps, s.beta_schedule, s.clip_sample, s.prediction_type) == (T, "linear", False, "epsilon")


@pytest.mark.parametrize("prediction", ["sample", "epsilon"])
def test_loss_of_a_zero_denoiser(prediction):
    seen = []

    def model(context, x_t, t):
        seen.append((context, x_t, t))
        return torch.zeros(x_t.shape, dtype=torch.float16)  # e.g. under autocast: the loss is fp32

    diff = PoseDiffusion(Cfg(prediction))
    context = torch.zeros(3, 1, 17, 4)
    pose = torch.full((3, 17, 3), 0.5)
    loss = diff.loss(model, context, pose, torch.Generator().manual_seed(7))
    # The draws, in this order from the generator: the noise (B, J, 3), then a timestep per sample.
    g = torch.Generator().manual_seed(7)
    noise = torch.randn((3, 17, 3), generator=g)
    t = torch.randint(0, T, (3,), generator=g)
    (ctx, x_t, t_seen), = seen
    assert ctx is context
    assert torch.equal(t_seen, t)
    # x0 = 0.5 m x pose_scale 2 = 1; x_t = sqrt(a_t) x0 + sqrt(1 - a_t) noise.
    a = _alpha_bar()[t][:, None, None]
    torch.testing.assert_close(x_t, a.sqrt() * 1.0 + (1 - a).sqrt() * noise, rtol=1e-5, atol=1e-6)
    assert loss.dtype == torch.float32
    # The denoiser predicts 0: the loss is the mean square of the target, x0 = 1 or the noise.
    want = 1.0 if prediction == "sample" else float((noise ** 2).mean())
    assert float(loss) == pytest.approx(want, rel=1e-6)


def test_sample_with_a_denoiser_that_predicts_the_context():
    # A "sample" denoiser that predicts its context's first channel: the last DDIM step
    # (alpha_bar 1) returns that clean estimate, so every hypothesis of frame b is its frame's
    # context / pose_scale: frame 0 1.0 / 2, frame 1 3.0 / 2 (the context repeated per hypothesis).
    calls = []

    def model(ctx, x_t, t):
        calls.append((x_t.clone(), t.clone(), ctx.shape))
        return ctx[:, 0, :, :3]

    context = torch.ones(2, 1, 17, 4)
    context[1] = 3.0
    noise = np.arange(2 * 3 * 17 * 3, dtype=np.float64).reshape(2, 3, 17, 3) / 1000
    diff = PoseDiffusion(Cfg())
    poses, traj = diff.sample(model, context, 3, 4, noise=torch.from_numpy(noise), return_trajectory=True)
    assert poses.shape == (2, 3, 17, 3) and poses.dtype == torch.float32
    torch.testing.assert_close(poses[0], torch.full((3, 17, 3), 0.5))
    torch.testing.assert_close(poses[1], torch.full((3, 17, 3), 1.5))
    # The trajectory: each of the 4 steps' clean estimate, the same context / 2.
    assert traj.shape == (4, 2, 3, 17, 3)
    torch.testing.assert_close(traj[:, 0], torch.full((4, 3, 17, 3), 0.5))
    torch.testing.assert_close(traj[:, 1], torch.full((4, 3, 17, 3), 1.5))
    # The denoiser sees (B H, ...) rows: the given noise, float32, first; each timestep as a
    # (B H,) tensor, the 4 trailing timesteps of 50: round(50 - 12.5 k) - 1, rounding half to
    # even: 49, 37 (round(37.5) = 38), 24, 11 (round(12.5) = 12).
    assert [c[2] for c in calls] == [(6, 1, 17, 4)] * 4
    torch.testing.assert_close(calls[0][0], torch.from_numpy(noise.reshape(6, 17, 3)).float())
    assert calls[0][0].dtype == torch.float32
    assert [c[1].tolist() for c in calls] == [[49] * 6, [37] * 6, [24] * 6, [11] * 6]
    # Without return_trajectory: the poses alone.
    out = diff.sample(model, context, 3, 4, noise=torch.from_numpy(noise))
    assert isinstance(out, torch.Tensor) and out.shape == (2, 3, 17, 3)


def test_sample_draws_its_noise_from_the_generator():
    first = []

    def model(ctx, x_t, t):
        if not first:
            first.append(x_t.clone())
        return torch.zeros_like(x_t)

    PoseDiffusion(Cfg()).sample(model, torch.zeros(2, 1, 17, 4), 3, 1, torch.Generator().manual_seed(5))
    want = torch.randn((2, 3, 17, 3), generator=torch.Generator().manual_seed(5), dtype=torch.float32)
    torch.testing.assert_close(first[0], want.reshape(6, 17, 3))


def test_sample_bad_counts():
    diff = PoseDiffusion(Cfg())
    for h, k in ((0, 4), (3, 0)):
        with pytest.raises(ValueError, match=f"^hypotheses and steps must be >= 1, got {h} and {k}$"):
            diff.sample(lambda *a: None, torch.zeros(1, 1, 17, 4), h, k)


def test_the_training_scheduler_takes_the_prediction_type():
    assert PoseDiffusion(Cfg("sample")).train_scheduler.config.prediction_type == "sample"


def test_loss_is_the_mean_square_of_the_error():
    # A denoiser predicting 0.5 everywhere, target x0 = 0.5 m x 2 = 1: (0.5 - 1)^2 = 0.25.
    diff = PoseDiffusion(Cfg("sample"))
    loss = diff.loss(lambda c, x, t: torch.full(x.shape, 0.5), torch.zeros(3, 1, 17, 4), torch.full((3, 17, 3), 0.5),
                     torch.Generator().manual_seed(1))
    assert float(loss) == pytest.approx(0.25, rel=1e-6)


def test_mpjpe_loss_is_the_mean_joint_distance_in_metres():
    # Target x0 = 0.5 m x 2 = 1 per coordinate. The denoiser predicts (1, 1, 1) + (0.3, 0.4, 0)
    # in scaled units on joint 0 and the target elsewhere: joint 0 is 0.5 / 2 = 0.25 m off, the
    # other 16 exact, so the mean over 17 joints is 0.25 / 17 m.
    def model(context, x_t, t):
        out = torch.ones(x_t.shape)
        out[:, 0] += torch.tensor([0.3, 0.4, 0.0])
        return out

    diff = PoseDiffusion(Cfg("sample", diffusion_loss="mpjpe"))
    loss = diff.loss(model, torch.zeros(3, 1, 17, 4), torch.full((3, 17, 3), 0.5), torch.Generator().manual_seed(1))
    assert float(loss) == pytest.approx(0.25 / 17, rel=1e-6)


def test_mpjpe_loss_needs_the_clean_pose_as_target():
    from snappose3d.models.config import ModelConfig
    with pytest.raises(ValueError, match="diffusion_loss 'mpjpe' needs prediction_type 'sample'"):
        ModelConfig(prediction_type="epsilon", diffusion_loss="mpjpe")
    with pytest.raises(ValueError, match="^model.diffusion_loss must be 'mse' or 'mpjpe', not 'l1'$"):
        ModelConfig(prediction_type="sample", diffusion_loss="l1")


def test_loss_draws_float32_noise_whatever_the_default_dtype():
    # Under a float64 default dtype the noise is still drawn as float32 (the same numbers for
    # the same seed), so x_t is float32 and equal to the float32 draw.
    seen = []
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        def model(context, x_t, t):
            seen.append(x_t)
            return torch.zeros(x_t.shape, dtype=torch.float32)

        PoseDiffusion(Cfg("sample")).loss(model, torch.zeros(3, 1, 17, 4), torch.zeros((3, 17, 3), dtype=torch.float32),
                                          torch.Generator().manual_seed(7))
    finally:
        torch.set_default_dtype(old)
    g = torch.Generator().manual_seed(7)
    noise = torch.randn((3, 17, 3), generator=g, dtype=torch.float32)
    t = torch.randint(0, T, (3,), generator=g)
    a = _alpha_bar()[t][:, None, None]
    assert seen[0].dtype == torch.float32
    torch.testing.assert_close(seen[0], (1 - a).sqrt() * noise, rtol=1e-5, atol=1e-6)  # x0 = 0


def test_loss_moves_the_draws_to_the_pose_device():
    # Drawn on the generator's device (the CPU), then moved to the pose's: on the "meta" device
    # (shapes only) the noise would not mix with the pose, nor the timesteps reach the model there.
    seen = []

    def model(context, x_t, t):
        seen.append((x_t.device, t.device))
        return torch.zeros(x_t.shape, device=x_t.device)

    pose = torch.zeros((3, 17, 3), device="meta")
    PoseDiffusion(Cfg("sample")).loss(model, torch.zeros(3, 1, 17, 4, device="meta"), pose, torch.Generator().manual_seed(0))
    assert seen == [(torch.device("meta"), torch.device("meta"))]


class _OnDevice:
    """A stand-in for a generator that lives on another device than the CPU (a CUDA one, say):
    only its ``device`` is read by the code that picks where to draw."""

    def __init__(self, device):
        self.device = torch.device(device)


def test_draw_device_is_the_generators_own():
    # Not the CPU whenever the generator is elsewhere: "meta" stands for a GPU here.
    assert _draw_device(_OnDevice("meta")) == torch.device("meta")


def test_loss_draws_on_the_generators_device(monkeypatch):
    # The noise and the timesteps are asked for on the generator's device (here a stand-in on
    # "meta", as a CUDA generator would be), with that generator, then moved to the pose's.
    # The spies record what was asked and draw the values on the CPU with a seeded generator.
    asked = []
    real_randn, real_randint = torch.randn, torch.randint
    cpu = torch.Generator().manual_seed(3)

    def randn(shape, *, generator=None, dtype=None, device=None):
        asked.append(("randn", generator, device, dtype))
        return real_randn(shape, generator=cpu, dtype=dtype)

    def randint(*bounds_and_size, generator=None, device=None):  # (high, size) or (low, high, size)
        asked.append(("randint", generator, device, None))
        return real_randint(*bounds_and_size, generator=cpu)

    monkeypatch.setattr(torch, "randn", randn)
    monkeypatch.setattr(torch, "randint", randint)
    gen = _OnDevice("meta")
    loss = PoseDiffusion(Cfg("sample")).loss(lambda c, x, t: torch.zeros(x.shape), torch.zeros(2, 1, 17, 4),
                                             torch.full((2, 17, 3), 0.5), gen)
    meta = torch.device("meta")
    assert asked == [("randn", gen, meta, torch.float32), ("randint", gen, meta, None)]
    assert float(loss) == pytest.approx(1.0, rel=1e-6)  # target x0 = 0.5 x 2 = 1, the model predicts 0


def test_loss_draws_on_the_cpu_whatever_the_default_device():
    # With a CPU generator the draws are made on the CPU even when torch's default device is
    # another ("meta" here, as a GPU default would be): drawn there they could not be moved to
    # the CPU pose (a meta tensor has no data), and a CPU generator cannot draw on a GPU.
    seen = []

    def model(context, x_t, t):
        seen.append((x_t.clone(), t.clone()))
        return torch.zeros_like(x_t)

    pose = torch.zeros((3, 17, 3), device="cpu")
    context = torch.zeros(3, 1, 17, 4, device="cpu")
    diff = PoseDiffusion(Cfg("sample"))
    torch.set_default_device("meta")
    try:
        diff.loss(model, context, pose, torch.Generator(device="cpu").manual_seed(7))
    finally:
        torch.set_default_device("cpu")
    g = torch.Generator().manual_seed(7)
    noise = torch.randn((3, 17, 3), generator=g, dtype=torch.float32)
    t = torch.randint(0, T, (3,), generator=g)
    (x_t, t_seen), = seen
    assert torch.equal(t_seen, t)
    a = _alpha_bar()[t][:, None, None]
    torch.testing.assert_close(x_t, (1 - a).sqrt() * noise, rtol=1e-5, atol=1e-6)  # x0 = 0
