"""DDIM sampling (eta = 0) without a framework: one scheduler, one loop, one batching helper.

:class:`DDIM` computes what diffusers' ``DDIMScheduler`` computes with this project's
settings (``timestep_spacing="trailing"``, ``set_alpha_to_one=True``, ``clip_sample=True``,
eta = 0; a test checks the two step for step), in plain Python floats, so that a step works
on numpy arrays and torch tensors alike. The torch lifter and the ONNX Runtime lifter pass
their denoiser to :func:`sample_loop`; :func:`sample_batched` draws the starting noise of
every frame from one numpy generator, so that the same seed gives the same hypotheses
whichever runtime runs the model and however the frames are batched.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import TypeVar

import numpy as np

Array = TypeVar("Array")  # a numpy array or a torch tensor: the step only adds, scales and clips
BETA_START, BETA_END = 1e-4, 0.02  # diffusers' defaults for the linear schedules
MAX_BETA = 0.999  # the cosine schedule's cap (the "cap" of squaredcos_cap_v2)
# Rows (frames x hypotheses) sent through the denoiser at once: bounds the runtime's peak
# memory whatever H and N (about 0.2 GB for the shipped model).
MAX_ROWS = 4096


@functools.lru_cache(maxsize=8)
def alphas_cumprod(train_timesteps: int, beta_schedule: str) -> np.ndarray:
    """alpha_bar_t for t = 0 .. T-1 (float32, as diffusers computes it), read-only.

    Cached: the cosine schedule is a Python loop over T (about 4 ms at T = 1000), and a video
    builds a scheduler for every frame's lift."""
    if beta_schedule == "squaredcos_cap_v2":
        def alpha_bar(t: float) -> float:
            return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2
        betas = np.array([min(1 - alpha_bar((i + 1) / train_timesteps) / alpha_bar(i / train_timesteps), MAX_BETA)
                          for i in range(train_timesteps)], np.float32)
    elif beta_schedule == "linear":
        betas = np.linspace(BETA_START, BETA_END, train_timesteps, dtype=np.float32)
    elif beta_schedule == "scaled_linear":
        betas = np.linspace(BETA_START ** 0.5, BETA_END ** 0.5, train_timesteps, dtype=np.float32) ** 2
    else:
        raise ValueError(f"beta_schedule must be squaredcos_cap_v2, linear or scaled_linear, not {beta_schedule!r}")
    out = np.cumprod(1.0 - betas, dtype=np.float32)
    out.flags.writeable = False  # shared by every scheduler of the same schedule
    return out


class DDIM:
    """Deterministic DDIM over ``steps`` trailing timesteps of a ``train_timesteps`` schedule.

    ``prediction_type`` says what the denoiser predicts ("epsilon": the noise, "sample": the
    clean pose); the clean-pose estimate is clipped to +-``clip_range`` before each step.
    """

    def __init__(self, train_timesteps: int, beta_schedule: str, prediction_type: str, clip_range: float,
                 steps: int):
        if steps < 1 or steps > train_timesteps:
            raise ValueError(f"steps must be in 1..{train_timesteps}, got {steps}")
        if prediction_type not in ("epsilon", "sample"):
            raise ValueError(f"prediction_type must be 'epsilon' or 'sample', not {prediction_type!r}")
        self.alphas_cumprod = alphas_cumprod(train_timesteps, beta_schedule)
        self.prediction_type, self.clip_range = prediction_type, float(clip_range)
        # Trailing spacing: K timesteps ending on the last training step. (Written with arange
        # over the step count: a float arange over the timesteps gains an element for some K.)
        self.timesteps = (np.round(train_timesteps - np.arange(steps) * train_timesteps / steps) - 1).astype(np.int64)
        # Each step goes to the next timestep of the list (diffusers goes T // K back, which is
        # the same when K divides T and past the next one otherwise), the last to alpha_bar = 1.
        self._previous = dict(zip(self.timesteps.tolist(), self.timesteps[1:].tolist() + [-1]))

    def step(self, pred: Array, t: int, x_t: Array) -> tuple[Array, Array]:
        """One step from x_t, t one of ``timesteps``: (x at the next timestep, the clipped
        clean-pose estimate)."""
        a_t = float(self.alphas_cumprod[t])
        prev = self._previous[t]
        a_prev = float(self.alphas_cumprod[prev]) if prev >= 0 else 1.0  # set_alpha_to_one
        if self.prediction_type == "epsilon":
            x0, eps = (x_t - math.sqrt(1 - a_t) * pred) / math.sqrt(a_t), pred
        else:
            x0 = pred
            eps = (x_t - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        x0 = x0.clip(-self.clip_range, self.clip_range)  # eps keeps the unclipped estimate, as diffusers does
        return math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps, x0


def sample_loop(denoise: Callable[[Array, int], Array], noise: Array, scheduler: DDIM,
                trajectory: list | None = None) -> Array:
    """Run ``denoise(x_t, t) -> prediction`` from ``noise`` down the scheduler's timesteps.

    Every clean-pose estimate is appended to ``trajectory`` when one is given.
    """
    x = noise
    for t in scheduler.timesteps:
        x, x0 = scheduler.step(denoise(x, int(t)), int(t), x)
        if trajectory is not None:
            trajectory.append(x0)
    return x


def sample_batched(run: Callable[[slice, np.ndarray], np.ndarray], frames: int, hypotheses: int, num_joints: int,
                   seed: int, batch_size: int, progress: str | None = None, max_rows: int = MAX_ROWS) -> np.ndarray:
    """Sample ``hypotheses`` for each of ``frames`` frames in batches, one generator for the pass.

    ``run(rows, noise)`` samples the frames ``rows`` (a slice) from ``noise`` (b, h, J, 3) and
    returns (b, h, J, 3). A batch holds at most ``batch_size`` frames and ``max_rows`` frames x
    hypotheses (one frame's hypotheses are split where H alone exceeds it). The noise of each
    frame is drawn in frame order, so the result does not depend on the batching.
    Returns (frames, hypotheses, J, 3) float64. ``progress`` labels a progress bar.
    """
    if batch_size < 1 or max_rows < 1:
        raise ValueError(f"batch_size and max_rows must be >= 1, got {batch_size} and {max_rows}")
    rng = np.random.default_rng(int(seed))
    per_batch = max(1, min(batch_size, max_rows // hypotheses))
    per_run = min(hypotheses, max_rows)  # hypotheses per call when a frame is split
    starts = range(0, frames, per_batch)
    if progress is not None:
        from tqdm import tqdm

        starts = tqdm(starts, desc=progress, unit="batch", leave=False)
    out = np.zeros((frames, hypotheses, num_joints, 3))
    for i in starts:
        rows = slice(i, min(i + per_batch, frames))
        noise = rng.standard_normal((rows.stop - rows.start, hypotheses, num_joints, 3), dtype=np.float32)
        for h in range(0, hypotheses, per_run):
            out[rows, h:h + per_run] = run(rows, noise[:, h:h + per_run])
    return out
