import json

import re

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from safetensors.torch import load_file, save_file

from snappose3d.checks import InputError
from snappose3d import SnapPose3D
from snappose3d.cli import main
from snappose3d.inference import SHIPPED_MODELS
from snappose3d.inference.api import DEFAULT_WEIGHTS
from snappose3d.models.checkpoint import load_lifter, save_weights
from snappose3d.models.config import Config, ModelConfig
from snappose3d.models.lifter import Lifter

from synthetic import ASSET

TINY = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100)


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.safetensors"
    save_weights(Lifter(Config("tiny", TINY)), path)
    return path


@pytest.fixture(scope="module")
def sample():
    with np.load(ASSET) as z:
        return {k: z[k] for k in z.files}


def test_lift_shapes_and_units(tiny_ckpt, sample):
    model = SnapPose3D.load(tiny_ckpt)
    out = model.lift(sample["keypoints_2d"], image_size=(1000, 1000), hypotheses=6, steps=3, seed=0)
    assert out.pose_3d.shape == (4, 17, 3)
    assert out.hypotheses.shape == (4, 6, 17, 3)
    assert out.joint_std.shape == (4, 17)
    assert out.confidence.shape == (4,)
    np.testing.assert_allclose(out.pose_3d, np.median(out.hypotheses, axis=1))
    np.testing.assert_allclose(out.confidence, out.hypotheses.var(axis=1).mean(axis=(1, 2)))
    one = model.lift(sample["keypoints_2d"][:1], image_size=(1000, 1000), hypotheses=6, steps=3, seed=0)
    assert one.pose_3d.shape == (1, 17, 3)


def test_same_seed_same_hypotheses(tiny_ckpt, sample):
    model = SnapPose3D.load(tiny_ckpt)
    a = model.lift(sample["keypoints_2d"], (1000, 1000), hypotheses=5, steps=3, seed=4)
    b = model.lift(sample["keypoints_2d"], (1000, 1000), hypotheses=5, steps=3, seed=4)
    c = model.lift(sample["keypoints_2d"], (1000, 1000), hypotheses=5, steps=3, seed=5)
    np.testing.assert_array_equal(a.hypotheses, b.hypotheses)
    assert not np.allclose(a.hypotheses, c.hypotheses)


def test_coco_layout_converted(tiny_ckpt):
    model = SnapPose3D.load(tiny_ckpt)
    coco = np.random.default_rng(0).uniform(200, 800, size=(2, 17, 2))
    out = model.lift(coco, (1000, 1000), hypotheses=3, steps=2, layout="coco")
    assert out.pose_3d.shape == (2, 17, 3)


@pytest.mark.parametrize("kp, size, kwargs, message", [
    (np.full((1, 17, 2), np.nan), (1000, 1000), {}, "NaN or infinite"),
    (np.full((1, 17, 2), np.inf), (1000, 1000), {}, "NaN or infinite"),
    (np.zeros((1, 16, 2)), (1000, 1000), {}, r"shape \(N, 17, 2\)"),
    (np.zeros((17, 2)), (1000, 1000), {}, r"shape \(N, 17, 2\)"),
    (np.zeros((1, 17, 2)), (1000, 1000), {"layout": "openpose"}, "unknown layout"),
    (np.zeros((1, 15, 2)), (1000, 1000), {"layout": "humaneva"}, "lacks joints.*neck_nose"),
    (np.zeros((1, 17, 2)), (0, 1000), {}, "positive"),
    (np.full((1, 17, 2), 5000.0), (1000, 1000), {}, "far outside"),
    (np.zeros((1, 17, 2)), (1000,), {}, "width, height"),
    (np.zeros((1, 17, 2)), (1000, 1000), {"aggregation": "best_pose"}, "aggregation"),
    (np.zeros((1, 17, 2)), (1000, 1000), {"aggregation": "reprojection"}, "intrinsics"),
    (np.zeros((1, 17, 2)), (1000, 1000), {"hypotheses": 0}, ">= 1"),
])
def test_bad_input_raises_value_error(tiny_ckpt, kp, size, kwargs, message):
    model = SnapPose3D.load(tiny_ckpt)
    with pytest.raises(ValueError, match=message):
        model.lift(kp, image_size=size, **kwargs)


def test_reprojection_aggregation_runs(tiny_ckpt, sample):
    model = SnapPose3D.load(tiny_ckpt)
    f, c = sample["intrinsics"][0, :2], sample["intrinsics"][0, 2:]
    out = model.lift(sample["keypoints_2d"][:1], (1000, 1002), hypotheses=4, steps=2, aggregation="reprojection",
                     intrinsics=(f, c))
    # Every joint of the result comes from one of the hypotheses.
    diff = np.abs(out.hypotheses[0] - out.pose_3d[0][None]).max(-1)  # (H, J)
    assert (diff.min(0) == 0).all()


def test_checkpoint_round_trip_and_errors(tiny_ckpt, tmp_path, sample):
    lifter = load_lifter(tiny_ckpt)
    x = torch.zeros(1, 17, 2)
    again = load_lifter(tiny_ckpt)
    assert torch.equal(lifter.sample(x, 2, 2, torch.Generator().manual_seed(0)),
                       again.sample(x, 2, 2, torch.Generator().manual_seed(0)))
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="not a readable safetensors"):
        load_lifter(corrupt)
    state = load_file(str(tiny_ckpt))
    from safetensors import safe_open
    with safe_open(str(tiny_ckpt), "pt") as fh:
        meta = fh.metadata()
    state["denoiser.head.weight"] = torch.zeros(3, 99)
    mismatched = tmp_path / "mismatched.safetensors"
    save_file(state, str(mismatched), metadata=meta)
    with pytest.raises(ValueError, match="denoiser.head.weight"):
        load_lifter(mismatched)
    foreign = tmp_path / "foreign.safetensors"
    save_file({"w": torch.zeros(2)}, str(foreign))
    with pytest.raises(ValueError, match="not a snappose3d checkpoint"):
        load_lifter(foreign)
    with pytest.raises(FileNotFoundError):
        load_lifter(tmp_path / "absent.safetensors")


def test_cli_demo_writes_json_and_png(tiny_ckpt, tmp_path):
    res = CliRunner().invoke(main, ["demo", "--out", str(tmp_path), "--checkpoint", str(tiny_ckpt), "-H", "3", "-K", "2"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "demo.json").read_text())
    assert len(doc["joint_names"]) == 17 and len(doc["frames"]) == 4
    assert np.asarray(doc["frames"][0]["hypotheses"]).shape == (3, 17, 3)
    # The person record predict writes, with its units: the root and the pose placed at it too.
    from snappose3d.inference.api import RECORD_UNITS
    assert set(RECORD_UNITS) <= set(doc["frames"][0]) and set(RECORD_UNITS) <= set(doc["units"])
    f0 = doc["frames"][0]
    np.testing.assert_allclose(np.asarray(f0["pose_3d_camera"]), np.asarray(f0["pose_3d"]) + f0["root_camera"],
                               atol=1.5e-4)  # each rounded to 0.1 mm
    assert (tmp_path / "demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_lift_result_row_becomes_a_json_record_in_its_units_with_nan_as_null():
    from snappose3d.inference.api import RECORD_UNITS, LiftResult

    pose = np.zeros((2, 17, 3))
    pose[1, 3] = [0.123456, -0.5, np.nan]  # row 1: a joint with no depth
    res = LiftResult(pose_3d=pose, hypotheses=np.zeros((2, 2, 17, 3)), joint_std=np.full((2, 17), 0.01),
                     confidence=np.array([1e-4, 2.5e-4]), visible=np.ones((2, 17), bool),
                     root_camera=np.array([[0, 0, 3.0], [0.2, 0.1, 4.0]]), root_camera_std=np.zeros((2, 3)))
    rec = res.record(1)
    assert set(rec) == set(RECORD_UNITS)
    assert rec["pose_3d"][3] == [0.1235, -0.5, None] and rec["confidence"] == 2.5e-4
    assert rec["pose_3d_camera"][3] == [0.3235, -0.4, None] and rec["pose_3d_camera"][0] == [0.2, 0.1, 4.0]
    assert rec["root_camera"] == [0.2, 0.1, 4.0] and rec["joint_std"] == [0.01] * 17
    json.dumps(rec, allow_nan=False)  # valid JSON: no NaN left


def test_cli_bad_checkpoint_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.safetensors"
    bad.write_text("junk")
    res = CliRunner().invoke(main, ["demo", "--out", str(tmp_path), "--checkpoint", str(bad)])
    assert res.exit_code != 0
    assert "Error:" in res.output and "Traceback" not in res.output


@pytest.mark.parametrize("name", SHIPPED_MODELS)
def test_shipped_model_lifts_the_bundled_sample(sample, name):
    from snappose3d.inference.api import shipped_weights

    if not shipped_weights(name).is_file():
        pytest.skip(f"no shipped model {name!r} in this checkout")
    model = SnapPose3D.load(name)
    out = model.lift(sample["keypoints_2d"][:1], tuple(sample["image_size"][0]), hypotheses=20, steps=20, seed=0)
    err = np.linalg.norm(out.pose_3d - sample["pose_3d"][:1], axis=-1).mean() * 1000
    assert err < 100.0  # a trained model: an untrained one is off by hundreds of mm


@pytest.mark.skipif(not DEFAULT_WEIGHTS.is_file(), reason="no shipped model in this checkout")
def test_a_shipped_model_loads_by_its_name(sample, tmp_path):
    from snappose3d.inference.api import DEFAULT_ONNX, shipped_weights

    assert shipped_weights("general") == DEFAULT_WEIGHTS and shipped_weights("general", twin=True).is_file()
    kp, size = sample["keypoints_2d"][:2], tuple(sample["image_size"][0])
    by_name = SnapPose3D.load("general").lift(kp, size, hypotheses=4, steps=2, seed=3).pose_3d
    by_path = SnapPose3D.load(DEFAULT_ONNX if DEFAULT_ONNX.is_file() else DEFAULT_WEIGHTS).lift(
        kp, size, hypotheses=4, steps=2, seed=3).pose_3d
    np.testing.assert_array_equal(by_name, by_path)
    with pytest.raises(InputError, match="the shipped models are general"):
        SnapPose3D.load("genral")
    res = CliRunner().invoke(main, ["demo", "--out", str(tmp_path / "o"), "--model", "genral"])
    assert res.exit_code != 0 and "genral" in res.output


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None, derandomize=True)
@given(n=st.integers(0, 3), k=st.integers(1, 34), c=st.integers(1, 3),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-100, 1100)),
       w=st.floats(-10, 3000), layout=st.sampled_from(["h36m", "coco", "mediapipe", "humaneva", "3dhp", "bogus"]))
def test_lift_rejects_or_returns_never_crashes(tiny_ckpt_path, n, k, c, value, w, layout):
    """Any shape or value either lifts with the documented shapes or raises a ValueError that
    names what is wrong (the argument, the layout, or the joint at fault)."""
    model = _cached_model(tiny_ckpt_path)
    kp = np.full((n, k, c), value)
    try:
        out = model.lift(kp, image_size=(w, 1000), hypotheses=2, steps=1, layout=layout)
    except InputError as exc:  # a refusal, never an internal error
        names = ("keypoints_2d", "image_size", "layout", "keypoint", "joint", "frame", "lacks joints")
        assert any(name in str(exc) for name in names), str(exc)
        return
    assert out.pose_3d.shape == (n, 17, 3) and out.hypotheses.shape == (n, 2, 17, 3)
    assert np.isfinite(out.pose_3d).all()


@pytest.mark.parametrize("layout, joints", [("h36m", 17), ("mediapipe", 33)])
def test_an_empty_batch_lifts_to_empty_arrays(tiny_ckpt_path, layout, joints):
    out = _cached_model(tiny_ckpt_path).lift(np.zeros((0, joints, 2)), (640, 480), hypotheses=3, steps=1,
                                             layout=layout)
    assert out.pose_3d.shape == (0, 17, 3) and out.hypotheses.shape == (0, 3, 17, 3)
    assert out.joint_std.shape == (0, 17) and out.confidence.shape == (0,) and out.visible.shape == (0, 17)
    assert out.root_camera.shape == (0, 3) and out.root_camera_std.shape == (0, 3)
    assert out.pose_3d_camera.shape == (0, 17, 3)


def test_intrinsics_in_every_form_give_the_same_roots_and_impossible_ones_are_refused(tiny_ckpt_path, sample):
    model = _cached_model(tiny_ckpt_path)
    k2d, size = sample["keypoints_2d"][:2], (1000, 1002)
    roots = [model.lift(k2d, size, hypotheses=2, steps=1, intrinsics=intr).root_camera for intr in (
        ((1145.0, 1143.0), (512.0, 515.0)), {"fx": 1145.0, "fy": 1143.0, "cx": 512.0, "cy": 515.0},
        np.array([[1145.0, 0, 512.0], [0, 1143.0, 515.0], [0, 0, 1]]))]
    np.testing.assert_array_equal(roots[0], roots[1])
    np.testing.assert_array_equal(roots[0], roots[2])
    for intr, message in [(((True, True), (512, 515)), "booleans"),
                          (((1e-9, 1e-9), (512, 515)), "180 degree field of view"),
                          (((1e12, 1e12), (512, 515)), "field of view"),
                          (np.array([[1145.0, 0, 0], [0, 1143.0, 0], [512.0, 515.0, 1]]), "transposed"),
                          ({"fx": 1145.0, "fy": 1143.0, "cx": 512.0}, "cy missing"),
                          ([1145.0, 1143.0, 512.0, 515.0], "((fx, fy), (cx, cy))")]:
        with pytest.raises(ValueError, match=re.escape(message)):
            model.lift(k2d, size, hypotheses=2, steps=1, intrinsics=intr)


_MODELS: dict = {}


def _cached_model(path):
    if path not in _MODELS:
        _MODELS[path] = SnapPose3D.load(path)
    return _MODELS[path]


@pytest.fixture(scope="module")
def tiny_ckpt_path(tiny_ckpt):
    return str(tiny_ckpt)


@pytest.mark.skipif(not DEFAULT_WEIGHTS.is_file(), reason="no shipped model in this checkout")
def test_shipped_model_is_flip_equivariant(sample):
    """Trained with mirrored copies, the model lifts a mirrored 2D pose to the mirrored 3D pose."""
    from snappose3d.skeleton import flip_joints

    model = SnapPose3D.load()
    w, h = 1000, 1000
    k2d = sample["keypoints_2d"].astype(np.float64)
    mirrored = flip_joints(k2d - [w / 2, 0]) + [w / 2, 0]  # x -> w - x, left <-> right
    a = model.lift(k2d, (w, h), hypotheses=20, steps=20, seed=0).pose_3d
    b = model.lift(mirrored, (w, h), hypotheses=20, steps=20, seed=0).pose_3d
    gap = np.linalg.norm(flip_joints(b) - a, axis=-1).mean() * 1000
    scale = np.linalg.norm(a, axis=-1).mean() * 1000
    assert gap < 40.0 and gap < 0.15 * scale


def test_cli_demo_same_seed_same_json(tiny_ckpt, tmp_path):
    """Determinism through the CLI: two runs with one seed write identical JSON."""
    docs = []
    for run in ("a", "b"):
        res = CliRunner().invoke(main, ["demo", "--out", str(tmp_path / run), "--checkpoint", str(tiny_ckpt),
                                        "-H", "3", "-K", "2", "--seed", "5"])
        assert res.exit_code == 0, res.output
        docs.append(json.loads((tmp_path / run / "demo.json").read_text()))
    assert docs[0] == docs[1]


def test_crop_model_lifts_into_the_real_camera_frame(tmp_path, sample):
    """A "crop" model lifts in a virtual camera turned to the person; lift() hands back its
    hypotheses turned into the real camera's frame, with the given intrinsics or, without
    them, the assumed field of view."""
    from snappose3d.camera import assumed_intrinsics, normalize_inputs, rotate_rows, view_rotation

    torch.manual_seed(0)
    cfg = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100,
                      input_norm="crop", visibility=True)
    path = tmp_path / "crop.safetensors"
    save_weights(Lifter(Config("crop", cfg)), path)
    model = SnapPose3D.load(path)
    k2d = sample["keypoints_2d"][:2].astype(np.float64) + [300.0, -150.0]  # off the image centre
    wh = (1000, 1000)
    f, c = np.array([1100.0, 1090.0]), np.array([510.0, 495.0])
    out = model.lift(k2d, wh, hypotheses=3, steps=2, seed=4, intrinsics=(f, c), test_flip=False)
    x = normalize_inputs(k2d, wh, "crop", f=f, c=c).astype(np.float32)
    q = view_rotation(k2d, wh, "crop", f=f, c=c)
    assert np.degrees(np.arccos(np.clip(q[:, 2, 2], -1, 1))).min() > 10  # really turned
    expect = rotate_rows(load_lifter(path).sample_numpy(x, 3, 2, seed=4), q)
    np.testing.assert_allclose(out.hypotheses, expect, atol=1e-5)
    fa, ca = assumed_intrinsics(np.array(wh, float))
    np.testing.assert_allclose(model.lift(k2d, wh, hypotheses=3, steps=2, seed=4).hypotheses,
                               model.lift(k2d, wh, hypotheses=3, steps=2, seed=4, intrinsics=(fa, ca)).hypotheses)
    with pytest.raises(ValueError, match="intrinsics"):
        model.lift(k2d, wh, hypotheses=3, steps=2, intrinsics=((0.0, 1000.0), (500.0, 500.0)))


def test_test_flip_draws_half_the_hypotheses_from_the_mirror_image(tmp_path, sample):
    """lift(test_flip=True), in the lifter's own frame: the first H - H // 2 hypotheses are
    those of the 2D as it is (seed s), the rest those of the mirrored input (x negated, left and
    right swapped; seed s + 1) mirrored back; one hypothesis is the mean of the two. Off, the
    lifter's own draw."""
    from snappose3d.camera import normalize_inputs, rotate_rows, view_rotation
    from snappose3d.skeleton import FLIP_PERM

    torch.manual_seed(0)
    cfg = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100,
                      input_norm="crop")
    path = tmp_path / "crop.safetensors"
    save_weights(Lifter(Config("crop", cfg)), path)
    model, lifter = SnapPose3D.load(path), load_lifter(path)
    k2d = sample["keypoints_2d"][:2].astype(np.float64) + [300.0, -150.0]
    wh, f, c = (1000, 1000), np.array([1100.0, 1090.0]), np.array([510.0, 495.0])
    x = normalize_inputs(k2d, wh, "crop", f=f, c=c).astype(np.float32)
    q = view_rotation(k2d, wh, "crop", f=f, c=c)

    def by_hand(points):  # x -> -x and left <-> right, written out
        out = np.array(points)[..., list(FLIP_PERM), :]
        out[..., 0] *= -1
        return out

    mirrored = by_hand(x).astype(np.float32)
    for h in (5, 1):
        direct = lifter.sample_numpy(x, h - h // 2, 2, seed=4)
        back = by_hand(lifter.sample_numpy(mirrored, max(h // 2, 1), 2, seed=4 if h == 1 else 5))
        expect = (direct + back) / 2 if h == 1 else np.concatenate([direct, back], axis=1)
        got = model.lift(k2d, wh, hypotheses=h, steps=2, seed=4, intrinsics=(f, c))
        np.testing.assert_allclose(got.hypotheses, rotate_rows(expect, q), atol=1e-5)
    plain = model.lift(k2d, wh, hypotheses=5, steps=2, seed=4, intrinsics=(f, c), test_flip=False)
    np.testing.assert_allclose(plain.hypotheses, rotate_rows(lifter.sample_numpy(x, 5, 2, seed=4), q), atol=1e-5)
    with pytest.raises(ValueError, match="test_flip"):
        model.lift(k2d, wh, test_flip="yes")
