"""The framework-free DDIM scheduler, its loop and the batching helper."""
import numpy as np
import pytest

from snappose3d.diffusion.ddim import DDIM, alphas_cumprod, sample_batched, sample_loop


@pytest.mark.parametrize("steps, expect", [(1, [999]), (2, [999, 499]), (20, list(range(999, 0, -50)))])
def test_trailing_timesteps(steps, expect):
    # Trailing spacing ends on the last training step: 1000 / K apart, minus one.
    assert DDIM(1000, "squaredcos_cap_v2", "sample", 4.5, steps).timesteps.tolist() == expect


def test_every_step_count_gives_its_steps_in_range():
    for steps in range(1, 1001):
        t = DDIM(1000, "linear", "epsilon", 1.0, steps).timesteps
        assert len(t) == steps and t[0] == 999 and t.min() >= 0 and (np.diff(t) < 0).all(), steps


def test_a_step_goes_to_the_next_timestep():
    # K = 3 does not divide T: the steps are 999 -> 666 -> 332 -> the clean end. Predicting the
    # clean pose p exactly, a step lands on sqrt(a_next) p + sqrt(1 - a_next) eps.
    sched = DDIM(1000, "linear", "sample", 10.0, 3)
    assert sched.timesteps.tolist() == [999, 666, 332]
    ac = sched.alphas_cumprod
    p, x = np.full((1, 17, 3), 0.5), np.zeros((1, 17, 3))
    prev, _ = sched.step(p, 666, x)
    eps = (x - np.sqrt(ac[666]) * p) / np.sqrt(1 - ac[666])
    np.testing.assert_allclose(prev, np.sqrt(ac[332]) * p + np.sqrt(1 - ac[332]) * eps, rtol=1e-6)


def test_cosine_schedule_by_hand():
    # The product of (1 - beta_i) = f((i+1)/T) / f(i/T) telescopes to f((t+1)/T) / f(0), with
    # f(u) = cos((u + 0.008) / 1.008 * pi/2)^2 (no beta reaches the 0.999 cap at t < T-1).
    f = lambda u: np.cos((u + 0.008) / 1.008 * np.pi / 2) ** 2  # noqa: E731
    ac = alphas_cumprod(4, "squaredcos_cap_v2")
    assert ac[0] == pytest.approx(f(0.25) / f(0.0), rel=1e-6)
    assert ac[2] == pytest.approx(f(0.75) / f(0.0), rel=1e-5)


@pytest.mark.parametrize("prediction", ["epsilon", "sample"])
@pytest.mark.parametrize("schedule", ["squaredcos_cap_v2", "linear"])
def test_step_matches_diffusers(prediction, schedule):
    torch = pytest.importorskip("torch")
    diffusers = pytest.importorskip("diffusers")
    ref = diffusers.DDIMScheduler(num_train_timesteps=1000, beta_schedule=schedule, clip_sample=True,
                                  clip_sample_range=2.0, set_alpha_to_one=True, timestep_spacing="trailing",
                                  prediction_type=prediction)
    ref.set_timesteps(5)
    ours = DDIM(1000, schedule, prediction, 2.0, 5)
    assert ours.timesteps.tolist() == ref.timesteps.tolist()
    rng = np.random.default_rng(0)
    x = rng.standard_normal((6, 17, 3)).astype(np.float32)
    xr = torch.from_numpy(x)
    for t in ours.timesteps:
        pred = (rng.standard_normal(x.shape) * 1.5).astype(np.float32)  # some estimates fall outside the clip
        out = ref.step(torch.from_numpy(pred), int(t), xr, eta=0.0)
        x, x0 = ours.step(pred, int(t), x)
        xr = out.prev_sample
        np.testing.assert_allclose(x, xr.numpy(), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(x0, out.pred_original_sample.numpy(), rtol=1e-5, atol=1e-5)


def test_loop_feeds_each_timestep_and_lands_on_the_clean_estimate():
    # A denoiser that always predicts the clean pose p: with alpha_bar -> 1 at the end, DDIM returns p.
    p = np.full((2, 17, 3), 0.3, np.float32)
    seen, traj = [], []

    def denoise(x, t):
        seen.append(t)
        return p
    sched = DDIM(1000, "squaredcos_cap_v2", "sample", 4.5, 4)
    out = sample_loop(denoise, np.ones_like(p) * 5, sched, traj)
    assert seen == sched.timesteps.tolist() == [999, 749, 499, 249]
    np.testing.assert_allclose(out, p, atol=1e-6)
    assert len(traj) == 4


def test_estimate_is_clipped():
    sched = DDIM(1000, "squaredcos_cap_v2", "sample", 1.0, 1)
    _, x0 = sched.step(np.full((1, 17, 3), 9.0), 999, np.zeros((1, 17, 3)))
    assert x0.max() == 1.0


def _run_recorder(calls):
    def run(rows, noise):
        calls.append((rows.stop - rows.start) * noise.shape[1])
        # Depends on the frame index and the noise, as a real sampler does.
        return noise.astype(np.float64) + np.arange(rows.start, rows.stop)[:, None, None, None]
    return run


def test_batching_does_not_change_the_hypotheses():
    a = sample_batched(_run_recorder([]), 7, 5, 17, seed=3, batch_size=7)
    b = sample_batched(_run_recorder([]), 7, 5, 17, seed=3, batch_size=2)
    c = sample_batched(_run_recorder([]), 7, 5, 17, seed=3, batch_size=7, max_rows=3)  # each frame split
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a, sample_batched(_run_recorder([]), 7, 5, 17, seed=4, batch_size=7))


def test_rows_per_call_are_bounded():
    calls = []
    out = sample_batched(_run_recorder(calls), 3, 5000, 17, seed=0, batch_size=256, max_rows=1024)
    assert out.shape == (3, 5000, 17, 3)
    assert max(calls) <= 1024 and sum(calls) == 3 * 5000


def test_bad_batch_size():
    with pytest.raises(ValueError, match="batch_size"):
        sample_batched(_run_recorder([]), 3, 2, 17, seed=0, batch_size=0)


def test_steps_out_of_range():
    with pytest.raises(ValueError, match="steps must be in 1..1000"):
        DDIM(1000, "linear", "epsilon", 1.0, 0)
