"""Smoothing of lifted video poses, driven by the lifter's own uncertainty.

Every joint coordinate follows a constant-velocity model (state: position and velocity)
driven by white acceleration noise of spectral density ``process_noise`` q, in
m^2/s^3 (that is, (m/s^2)^2 per Hz: the velocity's variance grows by q per second).
A frame's measurement of a joint is its lifted position, with noise variance
``max(spread, min_spread)^2``, the same for the joint's 3 coordinates: a frame whose
hypotheses disagree counts less. A NaN position (or spread) is a missing measurement:
the state is only predicted, so gaps are bridged at the estimated velocity.
A frame may also measure a joint's *velocity* (``smooth(..., velocity=, velocity_std=)``, m/s,
the same for its 3 coordinates): a pseudo-measurement, such as the root's velocity while a
foot is planted (:mod:`snappose3d.contacts`); a NaN velocity is none.

``smooth(..., online=False)`` runs the Kalman filter and then its Rauch-Tung-Striebel
backward pass over the whole video; ``online=True`` (or :class:`OnlineSmoother`, one
frame at a time) is the filter alone: causal, its output at frame t uses frames <= t.
For the constant-noise baseline, pass ``constant_spread(spread)``.

The default process noise, one offline and one online, is the value of lowest MPJPE in a
sweep on the Human3.6M training subjects (S1, S5, S6, S7, S8) only, never on the test
subjects S9/S11, for the shipped lifter (H = 20, K = 2) with detector-like 2D noise at
50 Hz (``scripts/measure_smoothing.py``, ``docs/results/smoothing``). That noise is
independent per frame; a real detector's errors persist over frames, so its best q is
likely larger. The spread floor is not tuned (training MPJPE is flat from 1 to 10 mm).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

DEFAULT_PROCESS_NOISE = 0.178  # m^2/s^3, acceleration spectral density, offline (RTS)
DEFAULT_ONLINE_PROCESS_NOISE = 0.0562  # m^2/s^3, the filter alone: it cannot average the future
MIN_SPREAD = 0.005  # m: a frame whose hypotheses happen to agree is still not exact
# The prior before a joint's first measurement: 100 m and 100 m/s sd, i.e. no knowledge,
# yet small enough that float64 still resolves R = min_spread^2 in P + R.
_DIFFUSE = 1e4


def _check(positions, spread, fps: float, process_noise: float, min_spread: float) -> tuple[np.ndarray, np.ndarray]:
    """Parameters and arrays checked: float64 positions (F, J, 3) and spread (F, J)."""
    _check_params(fps, process_noise, min_spread)
    try:
        x = np.asarray(positions, dtype=np.float64)
        s = np.asarray(spread, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"positions and spread must be numeric arrays: {exc}") from exc
    if x.ndim != 3 or x.shape[2] != 3 or x.shape[0] == 0:
        raise ValueError(f"positions must have shape (F, J, 3) with F >= 1, got {x.shape}")
    if s.shape != x.shape[:2]:
        raise ValueError(f"spread must have shape {x.shape[:2]} (frames, joints of positions), got {s.shape}")
    if np.isinf(x).any():
        raise ValueError("positions hold infinite values (NaN marks a missing joint)")
    if (s < 0).any():
        raise ValueError("spread holds negative values")
    return x, s


def _check_params(fps: float, process_noise: float, min_spread: float) -> None:
    for name, v in (("fps", fps), ("process_noise", process_noise), ("min_spread", min_spread)):
        if not isinstance(v, (int, float, np.integer, np.floating)) or isinstance(v, bool) or not np.isfinite(v) or v <= 0:
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


class OnlineSmoother:
    """The causal filter, one frame at a time: ``update(pose (J, 3), spread (J,)) -> (J, 3)``.

    The state is per joint: position and velocity (J, 3) each and their 2x2 covariance
    (p00, p01, p11), shared by the joint's 3 coordinates since they share the noise. A
    joint outputs NaN until its first measurement.
    """

    def __init__(self, fps: float, process_noise: float = DEFAULT_ONLINE_PROCESS_NOISE, min_spread: float = MIN_SPREAD):
        _check_params(fps, process_noise, min_spread)
        self.dt = 1.0 / float(fps)
        self.q = float(process_noise)
        self.min_spread = float(min_spread)
        self.joints: int | None = None

    def reset(self, joints: int) -> None:
        self.joints = joints
        self.pos = np.zeros((joints, 3))
        self.vel = np.zeros((joints, 3))
        self.p00 = np.full(joints, _DIFFUSE)
        self.p01 = np.zeros(joints)
        self.p11 = np.full(joints, _DIFFUSE)
        self.seen = np.zeros(joints, bool)

    def predict(self) -> None:
        dt, q = self.dt, self.q
        self.pos = self.pos + dt * self.vel
        # F P F^T + Q for F = [[1, dt], [0, 1]] and the white-acceleration Q.
        self.p00 = self.p00 + 2 * dt * self.p01 + dt * dt * self.p11 + q * dt ** 3 / 3
        self.p01 = self.p01 + dt * self.p11 + q * dt * dt / 2
        self.p11 = self.p11 + q * dt

    def correct(self, pose: np.ndarray, spread: np.ndarray, velocity: np.ndarray | None = None,
                velocity_std: np.ndarray | None = None) -> None:
        """The measurement update of one frame: positions ``pose`` (J, 3) of sd ``spread`` (J,)
        (floored at min_spread), then, given them, velocities (J, 3) m/s of sd
        ``velocity_std`` (J,) m/s (not floored); NaN: no measurement."""
        self._correct_position(pose, spread)
        if velocity is not None:
            self._correct_velocity(velocity, velocity_std)

    def _correct_position(self, pose: np.ndarray, spread: np.ndarray) -> None:
        ok = measured(pose, spread)
        r = np.where(ok, np.maximum(np.where(ok, spread, 1.0), self.min_spread) ** 2, 1.0)
        s = self.p00 + r
        # P00 and P01 as ratios of R: no 1 - K0 that rounds to 0 when P00 >> R.
        k0 = np.where(ok, self.p00 / s, 0.0)
        k1 = np.where(ok, self.p01 / s, 0.0)
        innov = np.where(ok[:, None], pose, 0.0) - self.pos
        self.pos = self.pos + k0[:, None] * innov
        self.vel = self.vel + k1[:, None] * innov
        self.p11 = self.p11 - np.where(ok, self.p01 * self.p01 / s, 0.0)
        self.p00 = np.where(ok, self.p00 * r / s, self.p00)
        self.p01 = np.where(ok, self.p01 * r / s, self.p01)
        self.seen |= ok

    def _correct_velocity(self, velocity: np.ndarray, velocity_std: np.ndarray) -> None:
        # H = [0, 1]: S = P11 + R, K = (P01, P11) / S, P <- P - K H P.
        ok = measured(velocity, velocity_std)
        r = np.where(ok, velocity_std, 1.0) ** 2
        s = self.p11 + r
        k0 = np.where(ok, self.p01 / s, 0.0)
        k1 = np.where(ok, self.p11 / s, 0.0)
        innov = np.where(ok[:, None], velocity, 0.0) - self.vel
        self.pos = self.pos + k0[:, None] * innov
        self.vel = self.vel + k1[:, None] * innov
        self.p00 = self.p00 - np.where(ok, self.p01 * self.p01 / s, 0.0)
        self.p01 = np.where(ok, self.p01 * r / s, self.p01)
        self.p11 = np.where(ok, self.p11 * r / s, self.p11)

    def update(self, pose: ArrayLike, spread: ArrayLike, velocity: ArrayLike | None = None,
               velocity_std: ArrayLike | None = None) -> np.ndarray:
        """Add one frame (a NaN joint is missing), with velocity pseudo-measurements (J, 3)
        m/s of sd ``velocity_std`` (J,) where given (NaN: none), and return the filtered
        pose (J, 3)."""
        x, s = _check(np.asarray(pose, dtype=np.float64)[None], np.asarray(spread, dtype=np.float64)[None],
                      1.0 / self.dt, self.q, self.min_spread)
        v, vs = _check_velocity(None if velocity is None else np.asarray(velocity, dtype=np.float64)[None],
                                None if velocity_std is None else np.asarray(velocity_std, dtype=np.float64)[None],
                                x.shape, 1.0 / self.dt, self.q, self.min_spread)
        if self.joints is None:
            self.reset(x.shape[1])
        elif x.shape[1] != self.joints:
            raise ValueError(f"pose has {x.shape[1]} joints, but this smoother tracks {self.joints}")
        else:
            self.predict()  # the first frame is the prior's own time: nothing to predict
        self.correct(x[0], s[0], None if v is None else v[0], None if vs is None else vs[0])
        return np.where(self.seen[:, None], self.pos, np.nan)


def _check_velocity(velocity, velocity_std, shape: tuple[int, ...], fps: float, process_noise: float,
                    min_spread: float) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Velocity pseudo-measurements checked against positions of ``shape`` (F, J, 3): float64
    (F, J, 3) and (F, J), or (None, None) when neither is given."""
    if velocity is None and velocity_std is None:
        return None, None
    if velocity is None or velocity_std is None:
        raise ValueError("velocity and velocity_std come together")
    try:
        v, vs = _check(velocity, velocity_std, fps, process_noise, min_spread)
    except ValueError as exc:
        raise ValueError(f"velocity pseudo-measurements: {exc}") from exc
    if v.shape != shape:
        raise ValueError(f"velocity must have the positions' shape {shape}, got {v.shape}")
    if (vs == 0).any():
        raise ValueError("velocity_std holds zeros: a velocity is never known exactly (NaN: no measurement)")
    return v, vs


def measured(positions: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """Which joints (..., J) hold a measurement: finite position and spread (an infinite
    spread is infinitely uncertain, i.e. missing)."""
    return ~np.isnan(positions).any(-1) & np.isfinite(spread)


def root_spread(std: ArrayLike) -> np.ndarray:
    """(..., 3) per-axis spread -> (..., 1): one noise level for a point's three coordinates
    (their RMS), as the root is smoothed."""
    return np.sqrt(np.mean(np.asarray(std, dtype=np.float64) ** 2, axis=-1, keepdims=True))


def smooth(positions: ArrayLike, spread: ArrayLike, fps: float, process_noise: float | None = None, online: bool = False,
           min_spread: float = MIN_SPREAD, velocity: ArrayLike | None = None,
           velocity_std: ArrayLike | None = None) -> np.ndarray:
    """Smoothed positions (F, J, 3) of ``positions`` (F, J, 3) given ``spread`` (F, J), the
    per-joint sd of the measurement (the lifter's ``joint_std``, in the positions' unit,
    metres for the default parameters). ``fps``: frames per second; ``process_noise``:
    m^2/s^3 (module docstring), None for the mode's default. Offline (the default):
    filter + RTS over the whole video; a joint never measured stays NaN, and frames before
    its first measurement are extrapolated back. ``online``: the filter alone, NaN before
    a joint's first measurement. ``velocity`` (F, J, 3) m/s with ``velocity_std`` (F, J) m/s
    (> 0): velocity pseudo-measurements (module docstring), NaN where there is none; they
    shape the track between position measurements but do not make a joint measured.
    """
    if process_noise is None:
        process_noise = DEFAULT_ONLINE_PROCESS_NOISE if online else DEFAULT_PROCESS_NOISE
    x, s = _check(positions, spread, fps, process_noise, min_spread)
    v, vs = _check_velocity(velocity, velocity_std, x.shape, fps, process_noise, min_spread)
    f = OnlineSmoother(fps, process_noise, min_spread)
    f.reset(x.shape[1])
    n = len(x)
    filt = np.empty((n, 2) + x.shape[1:])  # (F, position/velocity, J, 3)
    pred = np.empty_like(filt)
    cov_f = np.empty((n, 3, x.shape[1]))  # (F, p00/p01/p11, J)
    cov_p = np.empty_like(cov_f)
    for t in range(n):
        if t:
            f.predict()
        pred[t] = f.pos, f.vel
        cov_p[t] = f.p00, f.p01, f.p11
        f.correct(x[t], s[t], None if v is None else v[t], None if vs is None else vs[t])
        filt[t] = f.pos, f.vel
        cov_f[t] = f.p00, f.p01, f.p11
    if online:
        seen = np.logical_or.accumulate(measured(x, s), axis=0)
        return np.where(seen[..., None], filt[:, 0], np.nan)
    # RTS: x_s(t) = x_f(t) + C (x_s(t+1) - x_pred(t+1)), C = P_f(t) F^T P_pred(t+1)^-1.
    # The smoothed means need no smoothed covariances.
    dt = 1.0 / float(fps)
    out = filt.copy()
    for t in range(n - 2, -1, -1):
        f00, f01, f11 = cov_f[t]
        a, b, d = cov_p[t + 1]
        m00, m01, m10, m11 = f00 + dt * f01, f01, f01 + dt * f11, f11  # P_f F^T
        det = a * d - b * b
        c00, c01 = (m00 * d - m01 * b) / det, (m01 * a - m00 * b) / det
        c10, c11 = (m10 * d - m11 * b) / det, (m11 * a - m10 * b) / det
        dp, dv = out[t + 1, 0] - pred[t + 1, 0], out[t + 1, 1] - pred[t + 1, 1]
        out[t, 0] = filt[t, 0] + c00[:, None] * dp + c01[:, None] * dv
        out[t, 1] = filt[t, 1] + c10[:, None] * dp + c11[:, None] * dv
    ever = measured(x, s).any(0)  # (J,)
    return np.where(ever[None, :, None], out[:, 0], np.nan)


def constant_spread(spread: ArrayLike, per_joint: bool = False) -> np.ndarray:
    """The baseline's measurement noise: ``spread`` (F, J) replaced by its mean over the
    video (over frames and joints; over frames only per joint with ``per_joint``), NaN
    kept where the spread is NaN, so that missing frames stay missing."""
    s = np.asarray(spread, dtype=np.float64)
    if s.ndim != 2:
        raise ValueError(f"spread must have shape (F, J), got {s.shape}")
    mean = np.nanmean(s, axis=0, keepdims=True) if per_joint else np.nanmean(s)
    return np.where(np.isnan(s), np.nan, np.broadcast_to(mean, s.shape))
