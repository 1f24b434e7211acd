"""The synthetic renderer: ray-sphere z-buffer, the H36M-Toolbox records, the images, resuming."""
import pickle
import re

import cv2
import numpy as np
import pytest

from snappose3d.camera import load_h36m_cameras
from snappose3d.data.readers.h36m import CAMERA_IDS
from snappose3d.data.synthesis.render import cast_rays, draw_look, render_dataset, render_frame
from snappose3d.skeleton import bone_lengths

STRIDE = 2000
CAM = CAMERA_IDS[1]
KEYS = {"image", "joints_2d", "joints_3d", "joints_3d_camera", "joints_vis", "subject", "action", "subaction",
        "camera_id", "image_id", "video_id", "source", "camera", "center", "scale", "box", "width", "height"}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, h36m_dir, cache_dir):
    out = tmp_path_factory.mktemp("render")
    annot = render_dataset(h36m_dir, out, ["S1"], "train", STRIDE, cache_dir=cache_dir, cameras=[CAM], progress=False)
    with annot.open("rb") as fh:
        return out, annot, pickle.load(fh)


def test_near_sphere_occludes_far_one():
    far, near = ([0.0, 0.0, 10.0], 2.0), ([0.6, 0.0, 5.0], 0.5)
    rays = np.array([[0.0, 0.0, 1.0], [0.12, 0.0, 1.0], [0.0, 1.0, 1.0]])  # far only; through near's centre; none
    for order in ((far, near), (near, far)):
        centres, radii = np.array([o[0] for o in order]), np.array([o[1] for o in order])
        t, idx = cast_rays(rays, centres, radii)
        i_far, i_near = (0, 1) if order[0] is far else (1, 0)
        assert idx.tolist() == [i_far, i_near, -1]
        assert t[0] == pytest.approx(8.0)  # 10 - 2 along the axis
        # Through the centre: the hit lies r before it, at distance |c| - r along the ray.
        assert t[1] * np.linalg.norm(rays[1]) == pytest.approx(np.sqrt(0.6 ** 2 + 25) - 0.5)
        assert np.isinf(t[2])


def test_records_follow_the_toolbox_layout(rendered, h36m_dir):
    out, _, recs = rendered
    cam = load_h36m_cameras(h36m_dir / "cameras.pkl")[("S1", CAM)]
    assert len(recs) > 30
    assert recs[0]["image"] == "s_01_act_02_subact_01_ca_02/s_01_act_02_subact_01_ca_02_000001.jpg"
    for r in recs:
        assert set(r) == KEYS
        m = re.fullmatch(r"(s_01_act_(\d\d)_subact_(\d\d)_ca_02)/\1_(\d{6})\.jpg", r["image"])
        assert m and int(m[2]) == r["action"] and int(m[3]) == r["subaction"] and int(m[4]) == r["image_id"] + 1
        assert (out / "images" / r["image"]).is_file()
        assert r["subject"] == 1 and r["camera_id"] == 1 and 2 <= r["action"] <= 16 and r["source"] == "synthetic"
        assert r["image_id"] % STRIDE == 0 and (r["width"], r["height"]) == (250, 250)  # round(1000 / 4), round(1002 / 4)
        for key, shape in (("joints_2d", (17, 2)), ("joints_3d", (17, 3)), ("joints_3d_camera", (17, 3)),
                           ("joints_vis", (17, 3)), ("center", (2,)), ("scale", (2,)), ("box", (4,))):
            assert r[key].shape == shape, key
        assert r["joints_2d"].dtype == np.float64 and (r["joints_vis"] == 1).all()
        c = r["camera"]
        np.testing.assert_allclose(c["R"], cam.R.T)
        np.testing.assert_allclose(c["T"], cam.T.reshape(3, 1) * 1000)
        assert c["k"].shape == (3, 1) and c["p"].shape == (2, 1)
        assert (c["fx"], c["fy"], c["cx"], c["cy"]) == pytest.approx((*(cam.f / 4), *(cam.c / 4)))
        # Camera frame from the record's own R, T (world mm); thighs about 443 mm: millimetres.
        xc = (c["R"] @ (r["joints_3d"].T - c["T"])).T
        np.testing.assert_allclose(r["joints_3d_camera"], xc, atol=1e-6)
        assert bone_lengths(r["joints_3d"])[1] == pytest.approx(443, abs=5)
        # The synthetic camera is the pinhole part of the real one: no distortion.
        assert not c["k"].any() and not c["p"].any()
        xy = xc[:, :2] / xc[:, 2:]
        f, cc = np.array([c["fx"], c["fy"]]), np.array([c["cx"], c["cy"]])
        np.testing.assert_allclose(xy * f + cc, r["joints_2d"], atol=1e-6)
        lo, hi = r["joints_2d"].min(0), r["joints_2d"].max(0)
        np.testing.assert_allclose(r["center"], (lo + hi) / 2)
        np.testing.assert_allclose(r["scale"] * 200, (hi - lo) * 1.25)
        np.testing.assert_allclose(r["box"], np.r_[(lo + hi) / 2 - (hi - lo) * 0.625, (lo + hi) / 2 + (hi - lo) * 0.625])
    vids = [r["video_id"] for r in recs]
    assert vids[0] == 0 and all(b - a in (0, 1) for a, b in zip(vids, vids[1:]))
    img = cv2.imread(str(out / "images" / recs[0]["image"]))
    assert img.shape == (250, 250, 3)


def test_person_covers_the_joints_and_nothing_far_away(rendered):
    _, _, recs = rendered
    look = draw_look(np.random.default_rng(3))
    for r in recs[::7]:
        c, xc = r["camera"], r["joints_3d_camera"] / 1000
        args = (xc, c["fx"], c["fy"], c["cx"], c["cy"], r["width"], r["height"], look)
        img = render_frame(*args, np.random.default_rng(5)).astype(int)
        bg = render_frame(*args, np.random.default_rng(5), body=False).astype(int)
        uv = np.rint(xc[:, :2] / xc[:, 2:] * [c["fx"], c["fy"]] + [c["cx"], c["cy"]]).astype(int)
        changed = np.abs(img[uv[:, 1], uv[:, 0]] - bg[uv[:, 1], uv[:, 0]]).sum(1) > 6
        assert changed.sum() >= 14, changed
        # Far from the person (outside the joints' box grown to 2.5x, + 8 px) nothing changed.
        yy, xx = np.mgrid[0:r["height"], 0:r["width"]]
        half = r["scale"] * 200 + 8
        far = (np.abs(xx - r["center"][0]) > half[0]) | (np.abs(yy - r["center"][1]) > half[1])
        assert far.mean() > 0.5 and (img[far] == bg[far]).all()
        assert (img[~far] != bg[~far]).any(-1).mean() > 0.05


def test_rerun_keeps_images_and_same_seed_same_images(rendered, h36m_dir, tmp_path, cache_dir):
    out, annot, recs = rendered
    paths = [out / "images" / r["image"] for r in recs]
    before = [p.stat().st_mtime_ns for p in paths]
    data = paths[3].read_bytes()
    paths[3].unlink()
    render_dataset(h36m_dir, out, ["S1"], "train", STRIDE, cache_dir=cache_dir, cameras=[CAM], progress=False)
    after = [p.stat().st_mtime_ns for p in paths]
    assert [a == b for a, b in zip(before, after)] == [i != 3 for i in range(len(paths))]
    assert paths[3].read_bytes() == data  # re-rendered identically
    with annot.open("rb") as fh:
        again = pickle.load(fh)
    assert pickle.dumps(again) == pickle.dumps(recs)
    # A fresh folder with the same seed: identical files; another seed: other images, same records.
    render_dataset(h36m_dir, tmp_path / "a", ["S1"], "train", STRIDE * 4, cache_dir=cache_dir, cameras=[CAM], progress=False)
    other = render_dataset(h36m_dir, tmp_path / "b", ["S1"], "train", STRIDE * 4, seed=1, cache_dir=cache_dir,
                           cameras=[CAM], progress=False)
    names = [r["image"] for r in pickle.loads(other.read_bytes())]
    with pytest.raises(ValueError, match="rendered with"):
        render_dataset(h36m_dir, tmp_path / "b", ["S1"], "train", STRIDE * 4, seed=2, cache_dir=cache_dir,
                       cameras=[CAM], progress=False)
    assert names and all(n in {r["image"] for r in recs} for n in names)
    assert all((tmp_path / "a" / "images" / n).read_bytes() == (out / "images" / n).read_bytes() for n in names)
    assert all((tmp_path / "b" / "images" / n).read_bytes() != (out / "images" / n).read_bytes() for n in names)
