"""ddim: the scheduler's last step, the loop and the batching helper against values worked
out by hand (issue #29, item 2), never produced by the code under test."""
import math

import numpy as np
import pytest

from snappose3d.diffusion.ddim import DDIM, sample_batched, sample_loop


def test_the_step_onto_timestep_0_uses_its_alpha_bar():
    # T = 10 linear: betas 1e-4 + i * (0.02 - 1e-4) / 9, so beta_0 = 1e-4 and beta_1 =
    # 1e-4 + 0.0199 / 9; alpha_bar_0 = 1 - beta_0 = 0.9999, alpha_bar_1 = 0.9999 (1 - beta_1).
    # With K = T every timestep is a step: 9, 8, ..., 0, and the step from 1 goes to 0 (its
    # alpha_bar, not 1: only the step from the last timestep goes to alpha_bar = 1).
    sched = DDIM(10, "linear", "sample", 10.0, 10)
    assert sched.timesteps.tolist() == list(range(9, -1, -1))
    a0 = 1 - 1e-4
    a1 = a0 * (1 - (1e-4 + 0.0199 / 9))
    # Predicting x0 = 0 from x_t = 1: eps = (1 - sqrt(a1) 0) / sqrt(1 - a1); the step lands on
    # sqrt(a0) 0 + sqrt(1 - a0) eps = 0.01 / sqrt(1 - a1) = 0.2036...
    prev, x0 = sched.step(np.zeros(3), 1, np.ones(3))
    np.testing.assert_allclose(x0, 0.0)
    # (alpha_bar is float32, as diffusers computes it: 1 - alpha_bar_0 keeps only about 4 digits.)
    np.testing.assert_allclose(prev, math.sqrt(1 - a0) / math.sqrt(1 - a1), rtol=1e-3)
    # From timestep 0, the last: alpha_bar = 1, the clean estimate itself.
    prev, _ = sched.step(np.full(3, 0.25), 0, np.ones(3))
    np.testing.assert_allclose(prev, 0.25, rtol=0, atol=1e-7)


def test_bad_prediction_type_message():
    with pytest.raises(ValueError, match="^prediction_type must be 'epsilon' or 'sample', not 'noise'$"):
        DDIM(1000, "linear", "noise", 1.0, 4)


def test_loop_feeds_the_current_sample_and_records_each_estimate():
    # A "sample" denoiser predicting x_t / 2, one step (999 -> alpha_bar 1): the step returns the
    # clean estimate x0 = x_t / 2 = 2 from x_t = 4, and the trajectory holds that estimate.
    sched = DDIM(1000, "linear", "sample", 10.0, 1)
    seen, traj = [], []

    def denoise(x, t):
        seen.append((x.copy(), t))
        return x / 2

    out = sample_loop(denoise, np.full((1, 2, 3), 4.0), sched, traj)
    np.testing.assert_allclose(out, 2.0, rtol=0, atol=1e-7)
    assert len(seen) == 1 and seen[0][1] == 999
    np.testing.assert_array_equal(seen[0][0], np.full((1, 2, 3), 4.0))
    assert len(traj) == 1
    np.testing.assert_array_equal(traj[0], np.full((1, 2, 3), 2.0))


def _run(calls):
    def run(rows, noise):
        calls.append((rows.start, rows.stop, noise.shape[1], noise.dtype))
        return np.zeros((rows.stop - rows.start,) + noise.shape[1:])
    return run


def test_sample_batched_limits_of_one():
    # batch_size = 1 and max_rows = 1 are allowed: one frame and one hypothesis a call.
    calls = []
    out = sample_batched(_run(calls), 2, 2, 1, seed=0, batch_size=1, max_rows=1)
    assert out.shape == (2, 2, 1, 3)
    assert [c[:3] for c in calls] == [(0, 1, 1), (0, 1, 1), (1, 2, 1), (1, 2, 1)]
    with pytest.raises(ValueError, match="^batch_size and max_rows must be >= 1, got 1 and 0$"):
        sample_batched(_run([]), 2, 2, 1, seed=0, batch_size=1, max_rows=0)


def test_sample_batched_frames_per_batch_by_whole_rows():
    # max_rows 3, 2 hypotheses: 3 // 2 = 1 frame a batch (batch_size 10 allows more), 3 frames:
    # 3 calls of one frame, both hypotheses each; the noise is float32 (the runtimes' input).
    calls = []
    sample_batched(_run(calls), 3, 2, 4, seed=0, batch_size=10, max_rows=3)
    assert calls == [(0, 1, 2, np.float32), (1, 2, 2, np.float32), (2, 3, 2, np.float32)]


def test_sample_batched_progress_bar(capsys, monkeypatch):
    import tqdm

    # No tqdm monitor thread: it would outlive the test (and hold tqdm's lock across a fork).
    monkeypatch.setattr(tqdm.tqdm, "monitor_interval", 0)
    sample_batched(_run([]), 3, 2, 1, seed=0, batch_size=1)
    assert capsys.readouterr().err == ""  # no label, no bar
    sample_batched(_run([]), 3, 2, 1, seed=0, batch_size=1, progress="lift")
    err = capsys.readouterr().err
    # tqdm's bar: the label, 3 batches, the rate in batches ("?batch/s" before the first), and
    # left=False: cleared at the end, never drawn at 100 %.
    assert "lift:" in err and "0/3" in err and "?batch/s" in err
    assert "100%" not in err
