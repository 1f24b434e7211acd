"""2D like a detector's: systematic offsets, jitter, gross errors, left/right swaps, hidden joints.

Sizes are fractions of the person's size in the image, ``s`` = the longer side of the
box around their true 2D joints, so that the noise shrinks with the person. Offsets live
in the body's own 2D frame: *down* is the unit vector from the thorax to the pelvis and
*out* is perpendicular to it, pointing to the body's right for right-side and central
joints and to its left for left-side joints; an offset of (0.02, 0.01) moves a hip 2 % of
s down and 1 % of s away from the body's midline. Defaults are fitted to MediaPipe Pose
against the true 2D of real frames (``docs/results/detector_noise``).

Per row, :meth:`DetectorNoise.apply` draws a noise level and an offset strength, so that
a model sees clean 2D, a detector's 2D and worse, and learns not to trust any one of them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...skeleton import FLIP_PERM, LEFT, NUM_JOINTS, RIGHT, ROOT, THORAX

# Fitted by scripts/measure_detector_noise.py (docs/results/detector_noise/measured.json).
# (down, out) mean offsets per joint, fraction of s, H36M order: MediaPipe against the true
# 2D of the real Human3.6M frames, i.e. the difference between its joint definitions and
# ours (its hips and pelvis about 5 % of s lower, for one).
DEFAULT_OFFSETS: tuple[tuple[float, float], ...] = (
    (0.053, -0.018), (0.059, -0.037), (0.019, 0.002), (-0.012, -0.019), (0.046, -0.001), (-0.003, -0.006),
    (-0.023, 0.012), (0.042, -0.033), (0.054, 0.012), (-0.01, -0.011), (0.044, -0.024), (0.018, 0.01),
    (0.004, -0.004), (-0.001, 0.008), (0.021, 0.032), (0.015, -0.005), (-0.017, 0.01),
)
# Per-joint jitter sd, fraction of s: the median of the three sources' sd (real Human3.6M
# and 3DHP frames against their true 2D, Pose2Sim views against the triangulation).
DEFAULT_JITTER: tuple[float, ...] = (
    0.031, 0.022, 0.022, 0.049, 0.035, 0.051, 0.071, 0.029, 0.019, 0.016, 0.037, 0.023, 0.02, 0.012,
    0.018, 0.037, 0.033
)
# Limb pairs that a left/right swap exchanges: the legs, or the arms (a detector's usual confusion).
SWAP_GROUPS: tuple[tuple[int, ...], ...] = ((1, 2, 3, 4, 5, 6), (11, 12, 13, 14, 15, 16))


@dataclass(frozen=True)
class DetectorNoise:
    offsets: tuple[tuple[float, float], ...] = DEFAULT_OFFSETS
    jitter: tuple[float, ...] = DEFAULT_JITTER
    clean_fraction: float = 0.1  # rows left exactly as they are
    level: tuple[float, float] = (0.3, 2.5)  # per-row jitter multiplier, log-uniform
    offset_strength: tuple[float, float] = (0.0, 1.5)  # per-row offset multiplier, uniform
    # Per joint: the joint lands on another joint's position (+ jitter); measured: 3.5 % are
    # off by more than s / 4.
    gross_rate: float = 0.03
    gross_hidden: float = 0.5  # of those, this fraction is flagged (hidden), as a low score would
    swap_rate: float = 0.03  # per row: the legs or the arms swap sides (measured 6 %, an overcount)

    def apply(self, rng: np.random.Generator, k2d: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 17, 2) true px and (n, 17) visibility -> noisy px and visibility (new arrays)."""
        k2d = np.asarray(k2d, dtype=np.float64)
        n = len(k2d)
        size, down, out_r = body_frame(k2d)
        noisy = rng.random(n) >= self.clean_fraction
        # Systematic offsets, in the body frame; left joints' "out" points the other way.
        side = np.where(np.isin(np.arange(NUM_JOINTS), LEFT), -1.0, 1.0)
        off = np.asarray(self.offsets, dtype=np.float64)  # (17, 2)
        strength = rng.uniform(*self.offset_strength, n) * noisy
        delta = (off[None, :, 0, None] * down[:, None] + (off[:, 1] * side)[None, :, None] * out_r[:, None])
        delta = delta * (strength * size)[:, None, None]
        lo, hi = np.log(self.level)
        level = np.exp(rng.uniform(lo, hi, n)) * noisy
        sd = np.asarray(self.jitter)[None, :, None] * (level * size)[:, None, None]
        out = k2d + delta + rng.normal(size=k2d.shape) * sd
        vis = np.asarray(visible, bool).copy()
        # Gross errors: a joint takes the position of another joint of the same person.
        gross = (rng.random((n, NUM_JOINTS)) < self.gross_rate) & noisy[:, None]
        other = (np.arange(NUM_JOINTS) + rng.integers(1, NUM_JOINTS, (n, NUM_JOINTS))) % NUM_JOINTS
        rows = np.arange(n)[:, None]
        out = np.where(gross[..., None], out[rows, other] + rng.normal(size=k2d.shape) * sd, out)
        vis &= ~(gross & (rng.random((n, NUM_JOINTS)) < self.gross_hidden))
        # Left/right swaps of the legs or the arms.
        swap = (rng.random(n) < self.swap_rate) & noisy
        group = rng.integers(len(SWAP_GROUPS), size=n)
        for g, joints in enumerate(SWAP_GROUPS):
            m = swap & (group == g)
            perm = np.arange(NUM_JOINTS)
            perm[list(joints)] = np.asarray(FLIP_PERM)[list(joints)]
            out[m] = out[m][:, perm]
            vis[m] = vis[m][:, perm]
        return out, vis


def body_frame(k2d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 17, 2) px -> person size s (n,), unit *down* (n, 2) and unit body-right (n, 2) axes."""
    size = (k2d.max(1) - k2d.min(1)).max(-1)
    down = k2d[:, ROOT] - k2d[:, THORAX]  # thorax -> pelvis
    down = down / np.maximum(np.linalg.norm(down, axis=-1, keepdims=True), 1e-9)
    perp = np.stack([-down[:, 1], down[:, 0]], -1)
    hips = k2d[:, RIGHT[0]] - k2d[:, LEFT[0]]  # l_hip -> r_hip, the body's right
    right = perp * np.where((perp * hips).sum(-1, keepdims=True) < 0, -1.0, 1.0)
    return size, down, right
