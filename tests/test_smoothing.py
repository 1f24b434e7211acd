"""snappose3d.smoothing against numbers worked out independently: least-squares line fits
(the limit of no process noise) and a dense solve of the smoother's quadratic objective."""
import numpy as np
import pytest

from snappose3d.smoothing import MIN_SPREAD, OnlineSmoother, constant_spread, smooth

FPS = 50.0
TINY_Q = 1e-12  # m^2/s^3: far below the fitted slope's variance over seconds: a straight line


def line(frames: int, joints: int = 17, seed: int = 0) -> np.ndarray:
    """(F, J, 3) metres: every coordinate moves at its own constant velocity."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / FPS
    return rng.uniform(-1, 1, (joints, 3)) + rng.uniform(-0.5, 0.5, (joints, 3)) * t[:, None, None]


def dense_smoother(z: np.ndarray, r: np.ndarray, q: float, fps: float = FPS,
                   u: np.ndarray | None = None, rv: np.ndarray | None = None) -> np.ndarray:
    """The offline smoother's mean for one coordinate, as the minimiser of its objective:
    sum over measured frames of (z - p)^2 / r (and, given ``u``, of velocity measurements
    (u - v)^2 / rv; NaN: none), plus the process noise w_t = x_t - F x_{t-1} weighted by
    Q^-1, plus the diffuse prior x_0 ~ N(0, 1e4 I); by one normal-equation solve."""
    n, dt = len(z), 1.0 / fps
    fm = np.array([[1.0, dt], [0.0, 1.0]])
    qinv = np.linalg.inv(q * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]]))
    a = np.zeros((2 * n, 2 * n))
    b = np.zeros(2 * n)
    a[:2, :2] += np.eye(2) / 1e4
    for t in range(1, n):
        d = np.zeros((2, 2 * n))
        d[:, 2 * t:2 * t + 2] = np.eye(2)
        d[:, 2 * t - 2:2 * t] = -fm
        a += d.T @ qinv @ d
    for t in np.flatnonzero(~np.isnan(z)):
        a[2 * t, 2 * t] += 1 / r[t]
        b[2 * t] += z[t] / r[t]
    for t in [] if u is None else np.flatnonzero(~np.isnan(u)):
        a[2 * t + 1, 2 * t + 1] += 1 / rv[t]
        b[2 * t + 1] += u[t] / rv[t]
    return np.linalg.solve(a, b)[::2]


def test_noisy_line_recovered_by_the_least_squares_factor():
    # With q -> 0 the offline smoother is the least-squares line through all F frames; its
    # fitted values have mean variance sigma^2 * 2 / F (trace of the hat matrix = 2), so the
    # RMSE falls from sigma to sigma * sqrt(2 / F): 0.0707 for F = 400.
    f, sigma = 400, 0.02
    truth = line(f)
    z = truth + np.random.default_rng(1).normal(size=truth.shape) * sigma
    out = smooth(z, np.full((f, 17), sigma), FPS, process_noise=TINY_Q)
    ratio = np.sqrt(np.mean((out - truth) ** 2)) / np.sqrt(np.mean((z - truth) ** 2))
    assert ratio == pytest.approx(np.sqrt(2 / f), rel=0.2)  # 51 coordinates: the MSE's sd is ~14 %
    t = np.arange(f)
    fit = np.polyval(np.polyfit(t, z[:, 5, 1], 1), t)
    np.testing.assert_allclose(out[:, 5, 1], fit, atol=1e-6)
    # Any process noise still helps on a straight line, just less.
    default = smooth(z, np.full((f, 17), sigma), FPS)
    assert np.sqrt(np.mean((default - truth) ** 2)) < 0.8 * sigma


def test_spread_weights_as_weighted_least_squares():
    f = 120
    rng = np.random.default_rng(2)
    sd = rng.uniform(0.01, 0.2, (f, 1))
    z = line(f, 1) + rng.normal(size=(f, 1, 3)) * sd[..., None]
    out = smooth(z, sd, FPS, process_noise=TINY_Q)
    t = np.arange(f)
    for c in range(3):
        fit = np.polyval(np.polyfit(t, z[:, 0, c], 1, w=1 / sd[:, 0]), t)  # polyfit's w is 1 / sigma
        np.testing.assert_allclose(out[:, 0, c], fit, atol=1e-6)


def test_offline_equals_the_dense_solution_with_gaps_and_varying_noise():
    f, q = 60, 10.0
    rng = np.random.default_rng(3)
    z = np.cumsum(rng.normal(size=f)) * 0.01
    sd = rng.uniform(0.002, 0.05, f)
    z[[0, 1, 17, 18, 19, 59]] = np.nan  # missing at both ends and inside
    out = smooth(z[:, None, None].repeat(3, 2), sd[:, None], FPS, process_noise=q)
    ref = dense_smoother(z, np.maximum(sd, MIN_SPREAD) ** 2, q)  # the floor raises the smallest spreads
    np.testing.assert_allclose(out[:, 0, 0], ref, atol=1e-7)
    np.testing.assert_allclose(out[:, 0, 2], ref, atol=1e-7)


def test_outlier_with_a_huge_spread_is_ignored_but_not_with_constant_noise():
    f, k, q = 100, 50, 10.0
    z = np.zeros((f, 1, 3))
    z[k, 0] = 1.0  # a 1.7 m outlier, e.g. a left/right swap
    sd = np.full((f, 1), 0.02)
    sd[k] = 10.0
    driven = smooth(z, sd, FPS, process_noise=q)
    const = smooth(z, constant_spread(sd), FPS, process_noise=q)
    assert np.abs(driven).max() < 1e-4  # weight (0.02 / 10)^2: nothing
    # With the constant noise (the mean spread, 0.1198 m) the outlier moves its own frame by the
    # smoother's hat-matrix diagonal at k: worked out by the dense solve, then checked as large.
    e = np.zeros(f)
    e[k] = 1.0
    hat = dense_smoother(e, np.full(f, np.mean(sd) ** 2), q)[k]
    assert const[k, 0, 0] == pytest.approx(hat, rel=1e-6)
    assert hat > 0.05  # 5 cm or more from a single frame's error


def test_gaps_bridged_at_the_velocity():
    f = 80
    truth = line(f, 4)
    z = truth.copy()
    z[30:50] = np.nan  # the whole pose missing for 20 frames
    z[60:65, 2] = np.nan  # one joint missing for 5
    sd = np.full((f, 4), 0.03)
    for online in (False, True):
        out = smooth(z, sd, FPS, online=online)
        # Noise-free constant velocity: the line has no process or measurement cost, so it is
        # the estimate, gaps included (up to the diffuse prior's 1e-4 weight).
        np.testing.assert_allclose(out, truth, atol=1e-5)


def test_online_is_causal_and_equals_the_frame_by_frame_smoother():
    f = 50
    rng = np.random.default_rng(4)
    z = line(f) + rng.normal(size=(f, 17, 3)) * 0.02
    sd = rng.uniform(0.005, 0.05, (f, 17))
    z[10, 3] = np.nan
    out = smooth(z, sd, FPS, online=True)
    t = 29
    z2, sd2 = z.copy(), sd.copy()
    z2[t + 1:] += rng.normal(size=z2[t + 1:].shape)
    sd2[t + 1:] *= 3
    out2 = smooth(z2, sd2, FPS, online=True)
    np.testing.assert_array_equal(out[:t + 1], out2[:t + 1])
    assert not np.allclose(out[t + 1:], out2[t + 1:])
    assert not np.allclose(smooth(z, sd, FPS)[:t + 1], smooth(z2, sd2, FPS)[:t + 1])  # offline looks ahead
    step = OnlineSmoother(FPS)
    frames = np.stack([step.update(z[i], sd[i]) for i in range(f)])
    np.testing.assert_allclose(frames, out, atol=1e-12)
    # With q -> 0, the filter at frame t is the line fitted to frames 0..t, evaluated at t.
    online = smooth(z, sd, FPS, process_noise=TINY_Q, online=True)
    tt = np.arange(t + 1)
    fit = np.polyval(np.polyfit(tt, z[:t + 1, 0, 0], 1, w=1 / sd[:t + 1, 0]), t)
    assert online[t, 0, 0] == pytest.approx(fit, abs=1e-6)


def test_unmeasured_joints_and_the_floor():
    f = 20
    z = line(f, 3)
    z[:, 1] = np.nan  # never seen
    z[:5, 2] = np.nan  # seen from frame 5
    sd = np.full((f, 3), 0.01)
    off, on = smooth(z, sd, FPS), smooth(z, sd, FPS, online=True)
    assert np.isnan(off[:, 1]).all() and np.isnan(on[:, 1]).all()
    assert np.isnan(on[:5, 2]).all() and np.isfinite(on[5:, 2]).all()
    np.testing.assert_allclose(off[:, 2], line(f, 3)[:, 2], atol=1e-5)  # extrapolated back
    noisy = z + np.random.default_rng(5).normal(size=z.shape) * 0.01
    np.testing.assert_array_equal(smooth(noisy, np.zeros((f, 3)), FPS), smooth(noisy, np.full((f, 3), MIN_SPREAD), FPS))
    # A NaN spread also marks a missing measurement.
    sd_nan = sd.copy()
    sd_nan[7, 0] = np.nan
    z_nan = noisy.copy()
    z_nan[7, 0] = np.nan
    np.testing.assert_array_equal(smooth(noisy, sd_nan, FPS), smooth(z_nan, sd, FPS))


def test_constant_spread():
    sd = np.array([[0.0, 0.02], [0.04, np.nan], [0.02, 0.02]])
    np.testing.assert_allclose(constant_spread(sd), [[0.02, 0.02], [0.02, np.nan], [0.02, 0.02]])
    np.testing.assert_allclose(constant_spread(sd, per_joint=True), [[0.02, 0.02], [0.02, np.nan], [0.02, 0.02]])
    with pytest.raises(ValueError, match="spread must have shape"):
        constant_spread(np.zeros(3))


def test_single_frame_and_shapes():
    z = line(1, 17)
    np.testing.assert_allclose(smooth(z, np.full((1, 17), 0.01), FPS), z, atol=1e-6)
    assert smooth(np.zeros((5, 2, 3)), np.ones((5, 2)), 25).shape == (5, 2, 3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(fps=0), "fps"), (dict(fps=-25), "fps"), (dict(fps=np.nan), "fps"),
    (dict(process_noise=0), "process_noise"), (dict(min_spread=-1), "min_spread"),
    (dict(positions=np.zeros((5, 17, 2))), "positions must have shape"),
    (dict(positions=np.zeros((0, 17, 3)), spread=np.zeros((0, 17))), "positions must have shape"),
    (dict(spread=np.zeros((5, 16))), "spread must have shape"),
    (dict(spread=-np.ones((5, 17))), "negative"),
    (dict(positions=np.full((5, 17, 3), np.inf)), "infinite"),
    (dict(positions=[["a"]]), "numeric"),
])
def test_bad_input_raises(kwargs, match):
    args = dict(positions=np.zeros((5, 17, 3)), spread=np.ones((5, 17)), fps=50.0) | kwargs
    with pytest.raises(ValueError, match=match):
        smooth(**args)


def test_online_velocity_measurements_are_the_batch_filters():
    # OnlineSmoother.update with velocities, frame by frame, is smooth(online=True) with them;
    # the velocities change the result (a joint measured moving at 1 m/s drifts off its
    # positions' mean).
    f = 40
    rng = np.random.default_rng(8)
    z = line(f) + rng.normal(size=(f, 17, 3)) * 0.02
    sd = np.full((f, 17), 0.02)
    vel = np.full((f, 17, 3), np.nan)
    vel[10:30, 0] = [1.0, 0.0, 0.0]
    vsd = np.where(np.isnan(vel[..., 0]), np.nan, 0.05)
    step = OnlineSmoother(FPS)
    frames = np.stack([step.update(z[i], sd[i], vel[i], vsd[i]) for i in range(f)])
    np.testing.assert_allclose(frames, smooth(z, sd, FPS, online=True, velocity=vel, velocity_std=vsd), atol=1e-12)
    assert not np.allclose(frames[29, 0], smooth(z, sd, FPS, online=True)[29, 0])
    s = OnlineSmoother(FPS)
    with pytest.raises(ValueError, match="together"):
        s.update(z[0], sd[0], vel[0])
    with pytest.raises(ValueError, match="holds zeros"):
        s.update(z[0], sd[0], np.zeros((17, 3)), np.zeros(17))


def test_online_smoother_checks():
    with pytest.raises(ValueError, match="fps"):
        OnlineSmoother(0)
    s = OnlineSmoother(FPS)
    s.update(np.zeros((17, 3)), np.ones(17))
    with pytest.raises(ValueError, match="joints"):
        s.update(np.zeros((16, 3)), np.ones(16))
    with pytest.raises(ValueError, match="spread must have shape"):
        s.update(np.zeros((17, 3)), np.ones(16))
