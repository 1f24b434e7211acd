"""Hidden joints: the visibility mask in the API and the model, joint dropout, fine-tuning."""
import numpy as np
import pytest
import torch
from hypothesis import given, settings, strategies as st

from snappose3d.checks import InputError
from snappose3d import SnapPose3D
from snappose3d.models.checkpoint import save_weights
from snappose3d.models.config import Config, ModelConfig, TrainConfig
from snappose3d.models.lifter import Lifter
from snappose3d.skeleton import JOINT_NAMES
from snappose3d.training.trainer import hide_joints, learning_rate, load_initial_weights

TINY = dict(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100)
MASKED = Config("masked", ModelConfig(visibility=True, **TINY), TrainConfig(hide_fraction=0.5, hide_max_joints=3))


@pytest.fixture(scope="module")
def masked(tmp_path_factory):
    torch.manual_seed(0)
    lifter = Lifter(MASKED)
    with torch.no_grad():
        lifter.denoiser.mask_token.normal_()  # a trained token is not zero; make it count here
    path = tmp_path_factory.mktemp("ckpt") / "masked.safetensors"
    save_weights(lifter, path)
    return SnapPose3D.load(path)


@pytest.fixture(scope="module")
def unmasked(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "plain.safetensors"
    save_weights(Lifter(Config("plain", ModelConfig(**TINY))), path)
    return SnapPose3D.load(path)


def _pose(n=2, seed=0):
    return np.random.default_rng(seed).uniform(300, 700, size=(n, 17, 2))


def test_all_visible_mask_equals_no_mask(masked):
    k = _pose()
    a = masked.lift(k, (1000, 1000), hypotheses=4, steps=3, seed=1)
    b = masked.lift(k, (1000, 1000), hypotheses=4, steps=3, seed=1, visible=np.ones((2, 17), bool))
    np.testing.assert_array_equal(a.hypotheses, b.hypotheses)
    assert a.visible.all()


def test_hidden_coordinates_are_ignored_and_may_be_nan(masked):
    k = _pose()
    vis = np.ones((2, 17), bool)
    vis[0, [3, 13]] = False  # r_ankle, l_wrist of frame 0
    a = masked.lift(k, (1000, 1000), hypotheses=4, steps=3, seed=1, visible=vis)
    moved = k.copy()
    moved[0, [3, 13]] = np.nan
    b = masked.lift(moved, (1000, 1000), hypotheses=4, steps=3, seed=1, visible=vis)
    np.testing.assert_array_equal(a.hypotheses, b.hypotheses)
    full = masked.lift(k, (1000, 1000), hypotheses=4, steps=3, seed=1)
    assert not np.allclose(full.hypotheses[0], a.hypotheses[0])  # hiding changes frame 0 ...
    np.testing.assert_allclose(full.hypotheses[1], a.hypotheses[1], atol=1e-6)  # ... and only frame 0
    np.testing.assert_array_equal(a.visible, vis)


def test_scores_are_thresholded(masked):
    k = _pose(1)
    scores = np.full((1, 17), 0.9)
    scores[0, 5] = 0.3
    a = masked.lift(k, (1000, 1000), hypotheses=3, steps=2, visible=scores)
    b = masked.lift(k, (1000, 1000), hypotheses=3, steps=2, visible=scores >= 0.5)
    np.testing.assert_array_equal(a.hypotheses, b.hypotheses)
    assert [JOINT_NAMES[j] for j in np.flatnonzero(~a.visible[0])] == ["l_knee"]


def test_derived_joint_hidden_with_its_source(masked):
    coco = _pose(1)
    vis = np.ones((1, 17), bool)
    vis[0, 11] = False  # COCO left hip
    coco[0, 11] = np.nan
    out = masked.lift(coco, (1000, 1000), hypotheses=3, steps=2, layout="coco", visible=vis)
    # pelvis (mid hips), l_hip and spine (mean of hips and shoulders) all lose a source.
    assert sorted(JOINT_NAMES[j] for j in np.flatnonzero(~out.visible[0])) == ["l_hip", "pelvis", "spine"]


@pytest.mark.parametrize("case, message", [
    ("nan_visible", "NaN or infinite values at a visible joint"),
    ("too_many", "too few visible joints"),
    ("bad_shape", "visible must have shape"),
    ("nan_mask", "visible holds NaN"),
])
def test_mask_errors(masked, case, message):
    k = _pose(1)
    vis = np.ones((1, 17), bool)
    if case == "nan_visible":
        k[0, 4] = np.nan
    elif case == "too_many":
        vis[0, :4] = False  # the model takes at most 3
    elif case == "bad_shape":
        vis = np.ones((1, 16), bool)
    else:
        vis = np.full((1, 17), np.nan)
    with pytest.raises(ValueError, match=message):
        masked.lift(k, (1000, 1000), hypotheses=2, steps=2, visible=vis)


def test_model_without_mask_channel_refuses_hidden_joints(unmasked):
    vis = np.ones((1, 17), bool)
    vis[0, 2] = False
    with pytest.raises(ValueError, match="trained without a visibility mask"):
        unmasked.lift(_pose(1), (1000, 1000), hypotheses=2, steps=2, visible=vis)
    assert unmasked.lift(_pose(1), (1000, 1000), hypotheses=2, steps=2, visible=np.ones((1, 17))).pose_3d.shape == (1, 17, 3)


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_any_mask_lifts_or_raises_an_input_error(masked, data):
    n = data.draw(st.integers(1, 3))
    vis = np.array(data.draw(st.lists(st.lists(st.booleans(), min_size=17, max_size=17), min_size=n, max_size=n)))
    k = _pose(n)
    k[~vis] = data.draw(st.sampled_from([np.nan, np.inf, -1e9, 500.0]))
    try:
        out = masked.lift(k, (1000, 1000), hypotheses=2, steps=1, visible=vis)
    except InputError as exc:  # a refusal, never an internal error
        assert (~vis).sum(1).max() > 3 and "hidden" in str(exc), exc  # the only refusal here: too many hidden
        return
    assert np.isfinite(out.hypotheses).all()
    np.testing.assert_array_equal(out.visible, vis)


def test_reprojection_ignores_hidden_joints(masked):
    """A hidden joint's coordinates (NaN or anything) change nothing; it takes the median."""
    k = _pose(1)
    vis = np.ones((1, 17), bool)
    vis[0, 6] = False
    intr = ((1000.0, 1000.0), (500.0, 500.0))
    a = masked.lift(k, (1000, 1000), hypotheses=6, steps=2, aggregation="reprojection", intrinsics=intr, visible=vis)
    moved = k.copy()
    moved[0, 6] = np.nan
    b = masked.lift(moved, (1000, 1000), hypotheses=6, steps=2, aggregation="reprojection", intrinsics=intr, visible=vis)
    np.testing.assert_array_equal(a.pose_3d, b.pose_3d)
    np.testing.assert_allclose(a.pose_3d[0, 6], np.median(a.hypotheses[0, :, 6], axis=0))
    assert np.isfinite(a.pose_3d).all()


def test_joint_dropout_hides_the_asked_numbers():
    vis = hide_joints(np.random.default_rng(0), 20000, 17, 0.5, 4)
    hidden = (~vis).sum(1)
    assert abs((hidden > 0).mean() - 0.5) < 0.02
    counts = np.bincount(hidden, minlength=5)
    assert hidden.max() == 4
    for k in range(1, 5):  # uniform over 1..4 among the rows that hide
        assert abs(counts[k] / (hidden > 0).sum() - 0.25) < 0.03
    per_joint = (~vis).mean(0)  # every joint equally likely
    assert per_joint.max() - per_joint.min() < 0.02


def test_fine_tune_init_loads_and_names_new_tensors(tmp_path):
    torch.manual_seed(0)
    plain = Lifter(Config("plain", ModelConfig(**TINY)))
    save_weights(plain, tmp_path / "plain.safetensors")
    masked = Lifter(MASKED)
    assert load_initial_weights(masked, tmp_path / "plain.safetensors") == ["denoiser.mask_token"]
    torch.testing.assert_close(masked.denoiser.head.weight, plain.denoiser.head.weight)
    wider = Lifter(Config("wider", ModelConfig(visibility=True, **dict(TINY, dim=16))))
    with pytest.raises(ValueError, match="dim 8 vs 16"):
        load_initial_weights(wider, tmp_path / "plain.safetensors")
    other_target = Lifter(Config("x0", ModelConfig(visibility=True, prediction_type="sample", **TINY)))
    with pytest.raises(ValueError, match="prediction_type"):
        load_initial_weights(other_target, tmp_path / "plain.safetensors")


def test_warmup_then_decay():
    tc = TrainConfig(lr=1e-3, lr_decay=0.5, warmup_iterations=10)
    assert learning_rate(tc, 0, 0) == pytest.approx(1e-4)
    assert learning_rate(tc, 0, 9) == pytest.approx(1e-3)
    assert learning_rate(tc, 2, 50) == pytest.approx(2.5e-4)
    assert learning_rate(TrainConfig(lr=1e-3), 0, 0) == pytest.approx(1e-3)


def test_config_rejects_inconsistent_dropout():
    with pytest.raises(ValueError, match="visibility"):
        Config("x", ModelConfig(**TINY), TrainConfig(hide_fraction=0.5, hide_max_joints=2))
    with pytest.raises(ValueError, match="both"):
        TrainConfig(hide_fraction=0.5, hide_max_joints=0)
