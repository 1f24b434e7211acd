"""The image branch: HRNet loading, crops, flips, deformable context, image datasets, training."""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from snappose3d.data.crops import crop_person, flip_crop, grid_coords, normalize_image, pose_box, to_crop
from snappose3d.models.backbone import HRNetBackbone, load_official_hrnet
from snappose3d.models.config import Config, ModelConfig, TrainConfig, load_config
from snappose3d.models.context import DeformableLevel, sample_at
from snappose3d.models.lifter import Lifter
from snappose3d.skeleton import FLIP_PERM, convert, flip_joints

sys.path.insert(0, str(Path(__file__).parent))
from conftest import SHARED, need  # noqa: E402
from image_data import write_toolbox  # noqa: E402

H36M_FRAMES = SHARED / "h36m" / "real_frames"
DHP_FRAMES = SHARED / "3dhp" / "real_frames"


def _need(path: Path) -> None:
    need(path, "real frames")


def _real(frames_dir: Path, npz: str):
    _need(frames_dir / npz)
    with np.load(frames_dir / npz) as z:
        names = [Path(str(n)).name for n in z["imgname"]]
        images = [cv2.cvtColor(cv2.imread(str(frames_dir / n)), cv2.COLOR_BGR2RGB) for n in names]
        return images, z["part"][..., :2].astype(np.float64), z["center"], z["scale"]


def tiny_image_config(context: str = "both", **train) -> Config:
    model = ModelConfig(dim=8, p2c_layers=1, p2c_heads=2, j2j_layers=1, j2j_heads=2, context=context,
                        backbone="hrnet_w18_small", backbone_frozen=False,
                        image_size=(64, 64), dce_heads=2, dce_points=2, prediction_type="sample")
    tc = dict(data="images", epochs=1, batch_size=4, workers=0, val_frames=4, val_hypotheses=2, val_steps=2,
              threads=1)
    tc.update(train)
    return Config("tiny_image", model, TrainConfig(**tc))


# ---- HRNet: the official layout ----

def official_w32_shapes() -> dict[str, tuple[int, ...]]:
    """The tensors of the official pose_hrnet_w32_256x192.pth, written out from the structure
    of the official pose_hrnet.py (Sun et al. 2019), independently of timm: stem, 4
    bottlenecks, transitions, stages of (1, 4, 3) modules with 4 basic blocks a branch,
    fuse layers (the last module fusing into stride 4 only), the 17-heatmap head."""
    shapes: dict[str, tuple[int, ...]] = {}

    def conv(name, cout, cin, k):
        shapes[f"{name}.weight"] = (cout, cin, k, k)

    def bn(name, c):
        for t in ("weight", "bias", "running_mean", "running_var"):
            shapes[f"{name}.{t}"] = (c,)
        shapes[f"{name}.num_batches_tracked"] = ()

    conv("conv1", 64, 3, 3), bn("bn1", 64), conv("conv2", 64, 64, 3), bn("bn2", 64)
    for i in range(4):
        cin = 64 if i == 0 else 256
        conv(f"layer1.{i}.conv1", 64, cin, 1), bn(f"layer1.{i}.bn1", 64)
        conv(f"layer1.{i}.conv2", 64, 64, 3), bn(f"layer1.{i}.bn2", 64)
        conv(f"layer1.{i}.conv3", 256, 64, 1), bn(f"layer1.{i}.bn3", 256)
    conv("layer1.0.downsample.0", 256, 64, 1), bn("layer1.0.downsample.1", 256)
    conv("transition1.0.0", 32, 256, 3), bn("transition1.0.1", 32)
    conv("transition1.1.0.0", 64, 256, 3), bn("transition1.1.0.1", 64)
    widths = (32, 64, 128, 256)
    for stage, modules, branches in ((2, 1, 2), (3, 4, 3), (4, 3, 4)):
        if stage > 2:
            t = f"transition{stage - 1}.{branches - 1}.0"
            conv(f"{t}.0", widths[branches - 1], widths[branches - 2], 3), bn(f"{t}.1", widths[branches - 1])
        for m in range(modules):
            pre = f"stage{stage}.{m}"
            for b in range(branches):
                for k in range(4):
                    c = widths[b]
                    conv(f"{pre}.branches.{b}.{k}.conv1", c, c, 3), bn(f"{pre}.branches.{b}.{k}.bn1", c)
                    conv(f"{pre}.branches.{b}.{k}.conv2", c, c, 3), bn(f"{pre}.branches.{b}.{k}.bn2", c)
            last_of_net = stage == 4 and m == modules - 1
            for i in range(1 if last_of_net else branches):
                for j in range(branches):
                    f = f"{pre}.fuse_layers.{i}.{j}"
                    if j > i:
                        conv(f"{f}.0", widths[i], widths[j], 1), bn(f"{f}.1", widths[i])
                    for k in range(i - j):  # j < i: i - j stride-2 3x3 convs
                        cout = widths[i] if k == i - j - 1 else widths[j]
                        conv(f"{f}.{k}.0", cout, widths[j], 3), bn(f"{f}.{k}.1", cout)
    shapes["final_layer.weight"], shapes["final_layer.bias"] = (17, 32, 1, 1), (17,)
    return shapes


def _official_checkpoint(seed: int = 0) -> dict:
    """Random tensors in the official layout, wrapped as the official file is, under
    DataParallel's prefix."""
    g = torch.Generator().manual_seed(seed)
    sd = {k: (torch.randint(0, 100, (), generator=g) if k.endswith("num_batches_tracked")
              else torch.rand(shape, generator=g) + 0.5) for k, shape in official_w32_shapes().items()}
    return {"state_dict": {f"module.{k}": v for k, v in sd.items()}}


def test_hrnet_w32_has_the_official_layout():
    b = HRNetBackbone("hrnet_w32")
    ours = {k: tuple(v.shape) for k, v in b.net.state_dict().items()}
    official = {k: v for k, v in official_w32_shapes().items() if not k.startswith("final_layer")}
    assert ours == official
    # The HRNet paper gives 28.5M parameters for pose HRNet-W32 256x192, its head included.
    n = sum(np.prod(s) for k, s in official_w32_shapes().items() if "running" not in k and "num_batches" not in k)
    assert abs(n - 28.5e6) < 0.05e6
    assert b.channels == (32, 64, 128, 256)
    with torch.no_grad():
        maps = b(torch.zeros(1, 3, 256, 192))
    assert [tuple(m.shape) for m in maps] == [(1, 32, 64, 48), (1, 64, 32, 24), (1, 128, 16, 12), (1, 256, 8, 6)]


def test_official_state_dict_round_trip(tmp_path):
    path = tmp_path / "pose_hrnet_w32_256x192.pth"
    ckpt = _official_checkpoint()
    torch.save(ckpt, path)
    dst = HRNetBackbone("hrnet_w32")
    load_official_hrnet(dst, path)
    theirs = {k[len("module."):]: v for k, v in ckpt["state_dict"].items()}
    for k, v in dst.net.state_dict().items():
        assert torch.equal(v, theirs[k]), k
    # Same weights, same features: a second load into a fresh backbone gives identical outputs.
    again = HRNetBackbone("hrnet_w32")
    load_official_hrnet(again, path)
    x = torch.randn(1, 3, 64, 64)
    with torch.no_grad():
        for a, b in zip(dst.eval()(x), again.eval()(x)):
            assert torch.equal(a, b)
    # timm's full model, loaded non-strictly, lacks exactly the last module's extra fuse layers.
    import timm

    full = timm.create_model("hrnet_w32", features_only=True, feature_location="")
    sd = {k[len("module."):]: v for k, v in torch.load(path, weights_only=True)["state_dict"].items()}
    missing, unexpected = full.load_state_dict({k: v for k, v in sd.items() if not k.startswith("final_layer")},
                                               strict=False)
    assert missing and all(k.split(".")[:3] == ["stage4", "2", "fuse_layers"] and k.split(".")[3] != "0"
                           for k in missing)
    assert unexpected == []


def test_official_loading_names_what_is_wrong(tmp_path):
    b = HRNetBackbone("hrnet_w32")
    sd = _official_checkpoint()["state_dict"]
    sd.pop("module.stage3.0.branches.0.0.conv1.weight")
    torch.save(sd, tmp_path / "bad.pth")
    with pytest.raises(ValueError, match="missing .*stage3.0.branches.0.0.conv1.weight"):
        load_official_hrnet(b, tmp_path / "bad.pth")
    small = HRNetBackbone("hrnet_w18_small")
    torch.save(_official_checkpoint(), tmp_path / "w32.pth")
    with pytest.raises(ValueError, match="shape mismatch"):
        load_official_hrnet(small, tmp_path / "w32.pth")


def test_frozen_backbone_stays_frozen():
    cfg = dataclasses.replace(tiny_image_config().model, backbone_frozen=True)
    lifter = Lifter(Config("t", cfg, TrainConfig(data="images")))
    lifter.train()
    bb = lifter.image_context.backbone
    assert not bb.training and all(not p.requires_grad for p in bb.parameters())
    assert lifter.image_context.dce.training


# ---- crops and flips on the real frames ----

@pytest.mark.parametrize("frames_dir,npz", [(H36M_FRAMES, "test_h36m_body3d.npz"), (DHP_FRAMES, "test_3dhp_train.npz"),
                                            (DHP_FRAMES, "test_3dhp_test.npz")])
def test_crop_lands_on_the_person(frames_dir, npz):
    images, parts, centres, scales = _real(frames_dir, npz)
    for img, joints, centre, scale in zip(images, parts, centres, scales):
        crop, affine = crop_person(img, joints, (256, 192))
        assert crop.shape == (256, 192, 3) and crop.dtype == np.uint8
        cj = to_crop(joints, affine)
        assert (cj >= 0).all() and (cj[:, 0] <= 191).all() and (cj[:, 1] <= 255).all()
        # The joints' box fills 1 / 1.25 of the crop along its tighter side.
        span = (cj.max(0) - cj.min(0)) / np.array([192, 256])
        assert span.max() == pytest.approx(0.8, abs=0.01)
        # The dataset's own person box (centre, scale x 200 px) agrees with ours.
        ours_centre, ours_size = pose_box(joints, (256, 192))
        assert np.linalg.norm(ours_centre - centre) < 0.15 * scale * 200
        # Crop pixels are the image's, bilinearly, at the inverse map of each crop pixel.
        inv = cv2.invertAffineTransform(affine)
        for u, v in np.round(cj).astype(int)[::3]:
            x, y = inv @ np.array([u, v, 1.0])
            ref = cv2.getRectSubPix(img, (1, 1), (float(x), float(y)))[0, 0].astype(int)
            assert np.abs(crop[v, u].astype(int) - ref).max() <= 2


def test_flipped_crop_is_the_crop_of_the_mirrored_image():
    images, parts, _, _ = _real(H36M_FRAMES, "test_h36m_body3d.npz")
    for img, joints in zip(images, parts):
        crop, affine = crop_person(img, joints, (256, 192))
        fcrop, fjoints = flip_crop(crop, to_crop(joints, affine))
        mirror = np.ascontiguousarray(img[:, ::-1])
        mjoints = joints[list(FLIP_PERM)].copy()
        mjoints[:, 0] = img.shape[1] - 1 - mjoints[:, 0]
        mcrop, maffine = crop_person(mirror, mjoints, (256, 192))
        np.testing.assert_allclose(fjoints, to_crop(mjoints, maffine), atol=1e-6)
        assert np.abs(fcrop.astype(int) - mcrop.astype(int)).mean() < 1.0
        # The left wrist of the flipped crop sits where the right wrist was, mirrored.
        assert fjoints[13, 0] == pytest.approx(191 - to_crop(joints, affine)[16, 0])


def test_normalize_image_is_imagenet():
    crop = np.full((2, 2, 3), 255, np.uint8)
    x = normalize_image(crop)
    assert x.shape == (3, 2, 2)
    np.testing.assert_allclose(x[:, 0, 0], (1 - np.array([0.485, 0.456, 0.406])) / np.array([0.229, 0.224, 0.225]),
                               rtol=1e-6)


# ---- deformable context extraction ----

def test_grid_coords_sample_the_pixel_they_name():
    h, w = 8, 6
    yy, xx = np.mgrid[:h, :w]
    maps = torch.tensor(2 * xx + 3 * yy, dtype=torch.float32)[None, None]
    pts = np.array([[0, 0], [5, 7], [2.5, 3.25], [1, 6]])
    got = sample_at(maps, torch.tensor(grid_coords(pts, (h, w)), dtype=torch.float32)[None])[0, :, 0]
    np.testing.assert_allclose(got.numpy(), 2 * pts[:, 0] + 3 * pts[:, 1], atol=1e-5)


def test_deformable_level_is_local_and_learns_offsets():
    torch.manual_seed(0)
    lvl = DeformableLevel(in_channels=5, num_joints=3, dim=8, heads=2, points=2)
    feats = torch.randn(1, 5, 16, 12)
    joints = torch.tensor([[[-0.5, -0.5], [0.0, 0.1], [0.5, 0.4]]])
    out = lvl(feats, joints)
    assert out.shape == (1, 3, 8)
    moved = joints.clone()
    moved[0, 1] = torch.tensor([0.3, -0.6])
    out2 = lvl(feats, moved)
    assert torch.equal(out[0, 0], out2[0, 0]) and torch.equal(out[0, 2], out2[0, 2])
    assert not torch.allclose(out[0, 1], out2[0, 1])
    out.square().sum().backward()
    assert lvl.offsets.weight.grad.abs().sum() > 0 and lvl.weights.weight.grad.abs().sum() > 0


# ---- the ablation switches ----

@pytest.mark.parametrize("context,channels", [("pose", 1), ("image", 4), ("both", 5)])
def test_context_switches(context, channels):
    lifter = Lifter(tiny_image_config(context)).eval()
    b = 2
    x = torch.rand(b, 17, 2) * 2 - 1
    images, joints = torch.randn(b, 3, 64, 64), torch.rand(b, 17, 2) * 1.6 - 0.8
    ctx = lifter.encode(x, images=images, crop_joints=joints)
    assert ctx.shape == (b, channels, 17, 8)
    assert hasattr(lifter.denoiser, "pose2d_proj") == (context != "image")
    assert (lifter.image_context is None) == (context == "pose")
    if context == "image":  # context only: the 2D pose channel is not there, so it does not matter
        torch.testing.assert_close(lifter.encode(x * 0.5, images=images, crop_joints=joints), ctx)
    if context != "pose":
        with pytest.raises(ValueError, match="needs images"):
            lifter.encode(x)
    out = lifter.sample(x, 3, 2, torch.Generator().manual_seed(0), images=images, crop_joints=joints)
    assert out.shape == (b, 3, 17, 3)
    # The same 2D and noise with another image: an image model's hypotheses change, a
    # pose-only model's do not (it never reads the image).
    other = lifter.sample(x, 3, 2, torch.Generator().manual_seed(0), images=torch.randn(b, 3, 64, 64),
                          crop_joints=joints)
    assert (other - out).abs().max() > 1e-5 if context != "pose" else torch.equal(other, out)


def test_config_checks():
    with pytest.raises(ValueError, match="context_channels"):
        ModelConfig(context="both", context_channels=1)
    with pytest.raises(ValueError, match="multiples of 32"):
        ModelConfig(image_size=(100, 96))
    with pytest.raises(ValueError, match="train.data = 'images'"):
        Config("x", ModelConfig(context="image", context_channels=4), TrainConfig())
    for name in ("synthetic_pose", "synthetic_image", "synthetic_both", "paper_image"):
        cfg = load_config(name)
        assert cfg.train.data == "images"
    a, b = load_config("synthetic_pose"), load_config("synthetic_both")
    differ = {k for k, v in dataclasses.asdict(a.model).items() if dataclasses.asdict(b.model)[k] != v}
    assert differ == {"context", "context_channels"} and a.train == b.train


# ---- image datasets: the real frames end to end ----

def test_h36m_real_frames_through_the_branch(tmp_path):
    _need(H36M_FRAMES / "test_h36m_body3d.npz")
    from snappose3d.data.readers.images import ImageFrames, load_records
    from snappose3d.models.frames import sample_frames
    from snappose3d.training.trainer import lifter_arrays

    root = write_toolbox(H36M_FRAMES, "test_h36m_body3d.npz", tmp_path / "tb")
    rec = load_records(root, "test")
    with np.load(H36M_FRAMES / "test_h36m_body3d.npz") as z:
        S = z["S"][..., :3]
    np.testing.assert_allclose(rec["p3d"], S - S[:, :1], atol=1e-9)
    frames = ImageFrames(root, "test", crop_size=(256, 192))
    item = frames[0]
    assert item["images"].shape == (3, 256, 192) and item["crop_joints"].shape == (17, 2)
    # The image sizes come from the files' headers (1000 wide; 1002 high but S8's 1000); the 2D is
    # normalised by them: x / w * 2 - 1, y / w * 2 - h / w.
    np.testing.assert_array_equal(frames.sizes(np.arange(4)), [[1000, 1002]] * 3 + [[1000, 1000]])
    rows = frames.to_rows()
    pose_2d, pose_3d = lifter_arrays(rows, "screen")  # what the trainer trains on
    assert pose_2d.shape == (4, 17, 2) and pose_3d.shape == (4, 17, 3)
    part, h = rec["k2d"], np.array([1002, 1002, 1002, 1000])[:, None]
    np.testing.assert_allclose(pose_2d[..., 0], part[..., 0] / 1000 * 2 - 1, atol=1e-6)
    np.testing.assert_allclose(pose_2d[..., 1], part[..., 1] / 1000 * 2 - h / 1000, atol=1e-6)
    torch.testing.assert_close(item["pose_2d"], torch.from_numpy(pose_2d[0]))  # the image model's item alike
    assert float(item["crop_joints"].abs().max()) == pytest.approx(0.8, abs=0.01)
    lifter = Lifter(load_config("paper_image")).eval()
    hyps = sample_frames(lifter, frames, hypotheses=2, steps=2)
    assert hyps.shape == (4, 2, 17, 3) and np.isfinite(hyps).all()
    np.testing.assert_allclose(hyps[:, :, 0], 0.0, atol=1e-6)


def test_dataset_flip_mirrors_image_2d_and_3d(tmp_path):
    _need(H36M_FRAMES / "test_h36m_body3d.npz")
    from snappose3d.data.readers.images import ImageFrames

    root = write_toolbox(H36M_FRAMES, "test_h36m_body3d.npz", tmp_path / "tb")
    plain = ImageFrames(root, "test", crop_size=(256, 192))
    flipping = ImageFrames(root, "test", crop_size=(256, 192), flip=True, seed=3)
    flipped = 0
    for epoch in range(3):
        flipping.set_epoch(epoch)
        for i in range(len(plain)):
            a, b = plain[i], flipping[i]
            if torch.equal(a["images"], b["images"]):
                continue
            flipped += 1
            torch.testing.assert_close(b["images"], a["images"].flip(-1))
            torch.testing.assert_close(b["pose_3d"], torch.from_numpy(flip_joints(a["pose_3d"].numpy())))
            torch.testing.assert_close(b["pose_2d"], torch.from_numpy(flip_joints(a["pose_2d"].numpy())))
            cj = a["crop_joints"].numpy()[list(FLIP_PERM)]
            # grid coordinates mirror about 0: x -> -x (pixel centres w - 1 - x)
            torch.testing.assert_close(b["crop_joints"], torch.from_numpy(np.stack([-cj[:, 0], cj[:, 1]], -1)))
    assert 0 < flipped < 12
    flipping.set_epoch(0)
    again = ImageFrames(root, "test", crop_size=(256, 192), flip=True, seed=3)
    torch.testing.assert_close(again[2]["images"], flipping[2]["images"])


@pytest.mark.parametrize("npz", ["test_3dhp_train.npz", "test_3dhp_test.npz"])
def test_3dhp_records_convert_to_h36m_order(tmp_path, npz):
    _need(DHP_FRAMES / npz)
    from snappose3d.data.readers.images import ImageFrames, load_records

    root = write_toolbox(DHP_FRAMES, npz, tmp_path / "tb")
    rec = load_records(root, "test", layout="3dhp")
    with np.load(DHP_FRAMES / npz) as z:
        part = z["part"][..., :2]
    # 3DHP's pelvis is its joint 14, the head top its joint 0 (shared/data/README.md).
    np.testing.assert_allclose(rec["k2d"][:, 0], part[:, 14])
    np.testing.assert_allclose(rec["k2d"][:, 10], part[:, 0])
    np.testing.assert_allclose(rec["k2d"], convert(part, "3dhp"))
    frames = ImageFrames(root, "test", layout="3dhp", crop_size=(256, 192))
    assert frames[1]["images"].shape == (3, 256, 192)
    from snappose3d.models.frames import sample_frames

    hyps = sample_frames(Lifter(load_config("paper_image")).eval(), frames, hypotheses=2, steps=1)
    assert hyps.shape == (2, 2, 17, 3) and np.isfinite(hyps).all()
    with pytest.raises(ValueError, match="expected 33 joints"):
        load_records(root, "test", layout="mediapipe")


def test_bad_image_datasets_fail_clearly(tmp_path):
    from snappose3d.data.readers.images import ImageFrames, load_records

    with pytest.raises(FileNotFoundError, match="annotation file not found"):
        load_records(tmp_path, "train")
    (tmp_path / "annot").mkdir()
    import pickle

    with (tmp_path / "annot" / "h36m_train.pkl").open("wb") as fh:
        pickle.dump([{"image": "a.jpg", "joints_2d": np.zeros((17, 2))}], fh)
    with pytest.raises(ValueError, match="record 0 lacks"):
        load_records(tmp_path, "train")
    with (tmp_path / "annot" / "h36m_train.pkl").open("wb") as fh:
        pickle.dump([{"image": "missing.jpg", "joints_2d": np.zeros((17, 2)), "joints_3d_camera": np.ones((17, 3))}], fh)
    frames = ImageFrames(tmp_path, "train")  # sizes and pixels are read when first needed
    with pytest.raises(FileNotFoundError, match="missing.jpg"):
        frames.to_rows()
    with pytest.raises(FileNotFoundError, match="missing.jpg"):
        frames[0]
    for bad, match in ((np.full((17, 2), np.nan), "NaN"), (np.zeros(17), "malformed|expected 17")):
        with (tmp_path / "annot" / "h36m_train.pkl").open("wb") as fh:
            pickle.dump([{"image": "a.jpg", "joints_2d": bad, "joints_3d_camera": np.ones((17, 3))}], fh)
        with pytest.raises(ValueError, match=match):
            load_records(tmp_path, "train")


def test_training_with_images(tmp_path):
    _need(H36M_FRAMES / "test_h36m_body3d.npz")
    from snappose3d.models.checkpoint import load_lifter
    from snappose3d.training.trainer import train

    root = write_toolbox(H36M_FRAMES, "test_h36m_body3d.npz", tmp_path / "tb", copies=3)
    cfg = tiny_image_config("both", workers=1, epochs=2)
    before = Lifter(cfg).state_dict()
    torch.manual_seed(cfg.train.seed)
    train(cfg, root, tmp_path / "run")
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert len(log) == 3 and all(float(row.split(",")[3]) > 0 for row in log[1:])
    trained = load_lifter(tmp_path / "run" / "last.safetensors")
    assert trained.config.model.context == "both"
    params = dict(trained.named_parameters())  # weights only: batch-norm statistics move without gradients
    changed = [k for k, v in params.items() if not torch.equal(v, before[k])]
    assert any(k.startswith("image_context.backbone") for k in changed)
    assert any(k.startswith("image_context.dce") for k in changed)


# ---- the API with an image model ----

def test_api_feeds_an_image_model_the_crop_around_each_person(tmp_path, monkeypatch):
    images, parts, _, _ = _real(H36M_FRAMES, "test_h36m_body3d.npz")
    from snappose3d.inference.api import SnapPose3D
    from snappose3d.models.export import export_onnx
    from snappose3d.models.checkpoint import save_weights

    torch.manual_seed(0)
    save_weights(Lifter(tiny_image_config("both")), tmp_path / "img.safetensors")
    model = SnapPose3D.load(tmp_path / "img.safetensors")
    size = (images[0].shape[1], images[0].shape[0])
    res = model.lift(parts[:1], size, hypotheses=3, steps=2, images=images[0])
    assert res.pose_3d.shape == (1, 17, 3) and np.isfinite(res.hypotheses).all()
    calls = []
    original = model.lifter.sample_numpy
    monkeypatch.setattr(model.lifter, "sample_numpy", lambda *a, **k: calls.append(k) or original(*a, **k))
    model.lift(parts[:2], size, hypotheses=2, steps=1, images=[images[0], images[1]])
    direct, mirrored = calls  # the test flip: the 2D as it is, then its mirror image
    for i in range(2):
        crop, affine = crop_person(images[i], parts[i], (64, 64))
        joints = to_crop(parts[i], affine)
        np.testing.assert_allclose(direct["images"][i], normalize_image(crop), atol=1e-6)
        np.testing.assert_allclose(direct["crop_joints"][i], grid_coords(joints, (64, 64)), atol=1e-6)
        # Mirrored: the crop flipped left to right, each joint at x -> 63 - x and left and right swapped.
        swapped = joints[list(FLIP_PERM)]
        np.testing.assert_allclose(mirrored["images"][i], normalize_image(crop[:, ::-1]), atol=1e-6)
        np.testing.assert_allclose(mirrored["crop_joints"][i],
                                   grid_coords(np.stack([63 - swapped[:, 0], swapped[:, 1]], 1), (64, 64)), atol=1e-6)
    with pytest.raises(ValueError, match="also needs the image"):
        model.lift(parts[:1], size)
    with pytest.raises(ValueError, match="one per row"):
        model.lift(parts[:2], size, images=[images[0]])
    with pytest.raises(ValueError, match="RGB uint8"):
        model.lift(parts[:1], size, images=images[0].astype(np.float32))
    with pytest.raises(ValueError, match="pose-only lifters"):
        export_onnx(model.lifter, tmp_path / "img.onnx")


def test_predict_with_an_image_model(tmp_path):
    import json

    from click.testing import CliRunner

    from snappose3d.cli import main
    from snappose3d.models.checkpoint import save_weights

    sample = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
    torch.manual_seed(0)
    save_weights(Lifter(tiny_image_config("both")), tmp_path / "img.safetensors")
    # One person, all 17 COCO keypoints labelled, inside the 544 x 960 frame.
    u = np.array([[.5, .08], [.53, .06], [.47, .06], [.56, .07], [.44, .07], [.62, .2], [.38, .2], [.68, .35],
                  [.32, .35], [.7, .48], [.3, .48], [.58, .5], [.42, .5], [.58, .72], [.42, .72], [.58, .95], [.42, .95]])
    kp = np.concatenate([np.stack([150 + u[:, 0] * 120, 300 + u[:, 1] * 400], 1), np.full((17, 1), 2.0)], 1)
    coco = {"images": [{"id": 1, "file_name": sample.name}], "annotations": [{"image_id": 1, "keypoints": kp.ravel().tolist()}]}
    (tmp_path / "kp.json").write_text(json.dumps(coco))
    res = CliRunner().invoke(main, ["predict", str(sample), "--out", str(tmp_path / "out"), "--keypoints",
                                    str(tmp_path / "kp.json"), "--checkpoint", str(tmp_path / "img.safetensors"),
                                    "--no-pictures", "-H", "3", "-K", "2"])
    assert res.exit_code == 0, res.output
    (person,) = json.loads((tmp_path / "out" / f"{sample.stem}.json").read_text())["frames"][0]["people"]
    assert person["pose_3d"] is not None and len(person["hypotheses"]) == 3
