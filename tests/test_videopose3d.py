"""VideoPose3D's npz layout: the converter from the bundled mocap (scripts/videopose3d_from_mocap.py)
and the loader (snappose3d.data.readers.videopose3d.load_videopose3d).

The tests on the converted mocap skip without shared/data/h36m; the synthetic ones build tiny
files here and always run. Expected values are worked out in the tests: the 17-of-32 joint
indices, the camera convention X_cam = R.T (X_world - T) and Human3.6M's distortion are
written out below, not taken from the package.
"""
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import TINY_MODEL_TOML
from snappose3d.camera import Camera
from snappose3d.data.readers.videopose3d import load_videopose3d

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "videopose3d_from_mocap.py"
CAMS = ("54138969", "55011271", "58860488", "60457274")
JOINTS17 = [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27]
STRIDE = 25
SUBJECTS = ("S9", "S11")
# Mocap files the shared data lacks for these subjects (data README): S9 discussion_1/2, smoking_1/2.
SEQUENCES = {"S9": 30 - 4, "S11": 30 - 1 - 1}  # S11: sittingdown_1 missing, 'Directions' left out
METADATA = {"layout_name": "h36m", "num_joints": 17,
            "keypoints_symmetry": [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]]}


def h36m_distort(xc: np.ndarray, cam: dict) -> np.ndarray:
    """Camera-frame metres (..., 3) -> px, by Human3.6M's own model (its ProjectPointRadial):
    radial 1 + k1 r^2 + k2 r^4 + k3 r^6, tan = p1 y + p2 x, x' = x (radial + tan) + p2 r^2,
    y' = y (radial + tan) + p1 r^2. This, not the textbook Brown form (2 p1 x y + p2 (r^2 + 2 x^2)),
    gives the real frames' 2D of shared/data/h36m/real_frames from their 3D to 0.00 px."""
    k, p = np.ravel(cam["k"]), np.ravel(cam["p"])
    x, y = xc[..., 0] / xc[..., 2], xc[..., 1] / xc[..., 2]
    r2 = x * x + y * y
    radial = 1 + k[0] * r2 + k[1] * r2 ** 2 + k[2] * r2 ** 3
    tan = p[0] * y + p[1] * x
    xd, yd = x * (radial + tan) + p[1] * r2, y * (radial + tan) + p[0] * r2
    f, c = np.ravel(cam["f"]), np.ravel(cam["c"])
    return np.stack([f[0] * xd + c[0], f[1] * yd + c[1]], -1)


def brown_textbook(xc: np.ndarray, cam: dict) -> np.ndarray:
    k, p = np.ravel(cam["k"]), np.ravel(cam["p"])
    x, y = xc[..., 0] / xc[..., 2], xc[..., 1] / xc[..., 2]
    r2 = x * x + y * y
    radial = 1 + k[0] * r2 + k[1] * r2 ** 2 + k[2] * r2 ** 3
    xd = x * radial + 2 * p[0] * x * y + p[1] * (r2 + 2 * x * x)
    yd = y * radial + p[0] * (r2 + 2 * y * y) + 2 * p[1] * x * y
    f, c = np.ravel(cam["f"]), np.ravel(cam["c"])
    return np.stack([f[0] * xd + c[0], f[1] * yd + c[1]], -1)


def to_camera(world: np.ndarray, cam: dict) -> np.ndarray:
    """X_cam = R.T (X_world - T), R's columns the camera axes in world coordinates."""
    return np.einsum("ji,...j->...i", np.asarray(cam["R"], float), world - np.ravel(cam["T"]))


def read(path: Path) -> dict:
    with np.load(path, allow_pickle=True) as z:
        return {k: z[k] for k in z.files}


# ---------------------------------------------------------------- the converted mocap (real data)


@pytest.fixture(scope="module")
def converted(h36m_dir, cache_dir, test_mocap, tmp_path_factory):
    """S9 and S11, every 25th frame, gt and noisy 2D, written by the script's command line."""
    out = tmp_path_factory.mktemp("vp3d")
    run = subprocess.run([sys.executable, str(SCRIPT), "--data", str(h36m_dir), "--out", str(out),
                          "--subjects", ",".join(SUBJECTS), "--stride", str(STRIDE), "--detector-noise",
                          "--cache-dir", str(cache_dir)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return out, run.stdout


@pytest.fixture(scope="module")
def raw_cameras(h36m_dir) -> dict:
    with open(h36m_dir / "cameras.pkl", "rb") as fh:
        return pickle.load(fh)


def test_converter_writes_the_layout(converted, test_mocap):
    out, stdout = converted
    assert sorted(p.name for p in out.glob("*.npz")) == ["data_2d_h36m_gt.npz", "data_2d_h36m_noisy.npz",
                                                         "data_3d_h36m.npz"]
    f3, gt, noisy = read(out / "data_3d_h36m.npz"), read(out / "data_2d_h36m_gt.npz"), read(out / "data_2d_h36m_noisy.npz")
    assert list(f3) == ["positions_3d"] and sorted(gt) == sorted(noisy) == ["metadata", "positions_2d"]
    for a in (f3["positions_3d"], gt["positions_2d"], gt["metadata"]):
        assert a.dtype == object and a.shape == ()
    pos3d, pos2d, pos2n = f3["positions_3d"].item(), gt["positions_2d"].item(), noisy["positions_2d"].item()
    assert gt["metadata"].item() == METADATA and noisy["metadata"].item() == METADATA
    assert list(pos3d) == ["S9", "S11"] and list(pos2d) == ["S9", "S11"] and list(pos2n) == ["S9", "S11"]
    names = {s: {q.name: q for q in test_mocap.sequences if q.subject == s} for s in SUBJECTS}
    assert "Directions" not in pos3d["S11"] and "Directions" not in pos2d["S11"]
    assert {"Directions", "Directions 1"} <= set(pos3d["S9"]) and "Directions 1" in pos3d["S11"]
    assert {"Photo 1", "WalkDog", "WalkTogether 1", "Waiting 1", "Eating"} <= set(pos3d["S9"])
    frames = 0
    for s in SUBJECTS:
        assert isinstance(pos3d[s], dict) and isinstance(pos2d[s], dict)
        assert len(pos3d[s]) == SEQUENCES[s]
        assert set(pos3d[s]) == set(pos2d[s]) == set(pos2n[s]) == set(names[s]) - ({"Directions"} if s == "S11" else set())
        for action, world in pos3d[s].items():
            n = -(-len(names[s][action].world) // STRIDE)  # ceil
            assert world.dtype == np.float32 and world.shape == (n, 32, 3), (s, action)
            # The 17 lifting joints are the mocap's placed joints, every STRIDE-th frame.
            np.testing.assert_array_equal(world[:, JOINTS17], names[s][action].world[::STRIDE])
            assert isinstance(pos2d[s][action], list) and len(pos2d[s][action]) == 4
            for k, kn in zip(pos2d[s][action], pos2n[s][action]):
                assert k.dtype == np.float32 and k.shape == (n, 17, 2)
                assert kn.dtype == np.float32 and kn.shape == (n, 17, 3)
                assert ((kn[..., 2] > 0) & (kn[..., 2] < 1)).all()
            frames += n
    assert f"{sum(SEQUENCES.values())} sequences, {frames} frames" in stdout
    assert "data_3d_h36m.npz" in stdout and " MB" in stdout


def test_the_other_15_joints_move_with_the_body(converted):
    """The 32 are one rigid placement of the kinematics: a bone outside the 17 (knee to toe
    base, joints 2 -> 4 of the 32) keeps its length frame to frame."""
    pos3d = read(converted[0] / "data_3d_h36m.npz")["positions_3d"].item()
    w = pos3d["S9"]["Walking 1"].astype(np.float64)
    foot = np.linalg.norm(w[:, 4] - w[:, 3], axis=-1)
    assert foot.mean() > 0.05 and foot.std() < 1e-5


def test_loading_reproduces_mocap_views(converted, h36m_dir, test_mocap):
    out = converted[0]
    got = load_videopose3d(out / "data_3d_h36m.npz", out / "data_2d_h36m_gt.npz", h36m_dir / "cameras.pkl")
    want = test_mocap.views(SUBJECTS, stride=STRIDE)
    want = want[~((want.extra["subject"] == "S11") & (want.extra["seq"] == "Directions"))]
    assert sorted(got.arrays()) == sorted(want.arrays()) and len(got.keypoints_2d) == len(want.keypoints_2d)
    g = np.lexsort((got.frame * STRIDE, got.extra["camera"], got.extra["seq"], got.extra["subject"]))
    w = np.lexsort((want.frame, want.extra["camera"], want.extra["seq"], want.extra["subject"]))
    for key in ("subject", "seq", "camera"):
        np.testing.assert_array_equal(got.extra[key][g], want.extra[key][w])
    np.testing.assert_array_equal(got.group[g], want.group[w])  # the action
    np.testing.assert_array_equal(got.frame[g] * STRIDE, want.frame[w])
    np.testing.assert_allclose(got.keypoints_2d[g], want.keypoints_2d[w], atol=1e-3)
    np.testing.assert_allclose(got.pose_3d[g], want.pose_3d[w], atol=1e-5)
    for key in ("image_size", "f", "c", "k", "p"):
        np.testing.assert_allclose(getattr(got, key)[g], getattr(want, key)[w], atol=1e-5)
    np.testing.assert_allclose(got.extra["root_camera"][g], want.extra["root_camera"][w], atol=1e-5)
    assert got.keypoints_2d.shape[1:] == (17, 2) and got.pose_3d.shape[1:] == (17, 3)
    assert "score" not in got.arrays()  # the gt file has two channels


def test_gt_2d_is_the_projection_through_cameras_pkl(converted, raw_cameras):
    f3, gt = read(converted[0] / "data_3d_h36m.npz"), read(converted[0] / "data_2d_h36m_gt.npz")
    pos3d, pos2d = f3["positions_3d"].item(), gt["positions_2d"].item()
    gap_to_textbook = 0.0
    for s, action in (("S9", "Walking 1"), ("S9", "Photo"), ("S11", "Directions 1"), ("S11", "SittingDown 1")):
        world = pos3d[s][action][:, JOINTS17].astype(np.float64)
        for cid, k2d in zip(CAMS, pos2d[s][action]):
            cam = raw_cameras[(s, cid)]
            xc = to_camera(world, cam)
            assert (xc[..., 2] > 1).all()
            np.testing.assert_allclose(k2d, h36m_distort(xc, cam), atol=1e-3)
            gap_to_textbook = max(gap_to_textbook, np.abs(k2d - brown_textbook(xc, cam)).max())
    assert gap_to_textbook > 0.01  # the check tells the two tangential models apart


def test_scores_from_a_third_channel(converted, h36m_dir):
    out = converted[0]
    rows = load_videopose3d(out / "data_3d_h36m.npz", out / "data_2d_h36m_noisy.npz", h36m_dir / "cameras.pkl",
                            subjects=["S11"])
    raw = read(out / "data_2d_h36m_noisy.npz")["positions_2d"].item()["S11"]
    sel = (rows.extra["seq"] == "Eating") & (rows.extra["camera"] == CAMS[2])
    want = raw["Eating"][2]
    score = rows.extra["score"]
    assert score.dtype == np.float32 and score.shape == (len(rows.keypoints_2d), 17)
    np.testing.assert_array_equal(score[sel], want[..., 2])
    np.testing.assert_array_equal(rows.keypoints_2d[sel], want[..., :2])
    assert set(rows.extra["subject"]) == {"S11"}
    # The noise model's hidden joints score below 0.5 and are rare.
    assert 0 < (score < 0.5).mean() < 0.05


def _rewrite_2d(src: Path, dst: Path, change) -> None:
    d = read(src)
    pos = d["positions_2d"].item()
    pos["S9"]["Walking 1"] = [change(k) for k in pos["S9"]["Walking 1"]]
    np.savez(dst, positions_2d=pos, metadata=d["metadata"].item())


def test_longer_2d_is_cut_and_shorter_is_an_error(converted, h36m_dir, tmp_path):
    out = converted[0]
    n3d = len(read(out / "data_3d_h36m.npz")["positions_3d"].item()["S9"]["Walking 1"])
    longer, shorter = tmp_path / "data_2d_h36m_long.npz", tmp_path / "data_2d_h36m_short.npz"
    _rewrite_2d(out / "data_2d_h36m_gt.npz", longer, lambda k: np.concatenate([k, k[-3:] + 1.0]))
    _rewrite_2d(out / "data_2d_h36m_gt.npz", shorter, lambda k: k[:-1])
    cams = h36m_dir / "cameras.pkl"
    rows = load_videopose3d(out / "data_3d_h36m.npz", longer, cams, subjects=["S9"])
    ref = load_videopose3d(out / "data_3d_h36m.npz", out / "data_2d_h36m_gt.npz", cams, subjects=["S9"])
    sel = rows.extra["seq"] == "Walking 1"
    assert sel.sum() == 4 * n3d and rows.frame[sel].max() == n3d - 1
    np.testing.assert_array_equal(rows.keypoints_2d, ref.keypoints_2d)
    with pytest.raises(ValueError, match=rf"S9/Walking 1 camera {CAMS[0]} has {n3d - 1} frames of 2D, "
                                         rf"fewer than the {n3d} of the 3D"):
        load_videopose3d(out / "data_3d_h36m.npz", shorter, cams, subjects=["S9"])


def test_converter_refuses_unknown_subjects(h36m_dir, cache_dir, tmp_path):
    run = subprocess.run([sys.executable, str(SCRIPT), "--data", str(h36m_dir), "--out", str(tmp_path / "o"),
                          "--subjects", "S9,S2", "--cache-dir", str(cache_dir)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode != 0 and "S2" in run.stderr and "no mocap files" in run.stderr
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- synthetic files (always run)


def look_at(centre: np.ndarray, target: np.ndarray) -> np.ndarray:
    """R (columns: camera x right, y down, z forward, in world coordinates, z up)."""
    fwd = (target - centre) / np.linalg.norm(target - centre)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(fwd, right), fwd], 1)


def fake_cameras(subject: str = "S1") -> dict:
    """Four cameras around the origin, 4 m away, 1.5 m up, in cameras.pkl's raw form."""
    raw = {}
    for i, cid in enumerate(CAMS):
        a = np.pi / 4 + i * np.pi / 2
        t = np.array([4 * np.cos(a), 4 * np.sin(a), 1.5])
        raw[(subject, cid)] = {"R": look_at(t, np.array([0, 0, 1.0])), "T": t[:, None], "f": np.array([[1100.0 + i], [1105.0]]),
                               "c": np.array([[500.0 + i], [510.0]]), "k": np.array([[-0.2], [0.24], [-0.003]]),
                               "p": np.array([[-0.0014], [-0.001]]), "w": 1000, "h": 1002, "name": f"camera{i + 1}",
                               "id": cid}
    return raw


def as_cameras(raw: dict) -> dict:
    return {k: Camera(R=v["R"], T=v["T"].ravel(), f=v["f"].ravel(), c=v["c"].ravel(), k=v["k"].ravel(),
                      p=v["p"].ravel(), width=v["w"], height=v["h"]) for k, v in raw.items()}


@pytest.fixture
def synthetic(tmp_path):
    """Random world poses (1.6 m tall-ish bodies near the origin), their 2D through fake cameras."""
    rng = np.random.default_rng(3)
    raw = fake_cameras()
    pos3d, pos2d = {"S1": {}}, {"S1": {}}
    for action, n in (("Directions 1", 7), ("WalkDog", 5)):
        world = rng.normal(0, 0.25, (n, 32, 3)) + np.array([0, 0, 1.0]) + rng.normal(0, 0.3, (n, 1, 3))
        pos3d["S1"][action] = world.astype(np.float32)
        pos2d["S1"][action] = [h36m_distort(to_camera(world.astype(np.float32)[:, JOINTS17].astype(float), raw[("S1", c)]),
                                            raw[("S1", c)]).astype(np.float32) for c in CAMS]
    p3, p2 = tmp_path / "data_3d_h36m.npz", tmp_path / "data_2d_h36m_gt.npz"
    np.savez_compressed(p3, positions_3d=pos3d)
    np.savez_compressed(p2, positions_2d=pos2d, metadata=METADATA)
    cams = tmp_path / "cameras.pkl"
    cams.write_bytes(pickle.dumps(raw))
    return {"p3": p3, "p2": p2, "cams": cams, "raw": raw, "pos3d": pos3d, "pos2d": pos2d, "dir": tmp_path}


def test_synthetic_geometry(synthetic):
    s = synthetic
    rows = load_videopose3d(s["p3"], s["p2"], s["cams"])  # cameras as a path
    same = load_videopose3d(s["p3"], s["p2"], as_cameras(s["raw"]))  # or as a dict
    assert sorted(rows.arrays()) == sorted(same.arrays())
    for k, v in rows.arrays().items():
        np.testing.assert_array_equal(v, same.arrays()[k])
    assert len(rows.keypoints_2d) == 4 * (7 + 5)
    seq = rows.extra["seq"]
    assert list(seq[:28:7]) == ["Directions 1"] * 4 and set(seq[28:]) == {"WalkDog"}
    assert list(rows.extra["camera"][::7][:4]) == list(CAMS)
    np.testing.assert_array_equal(rows.frame[:7], np.arange(7))
    assert set(rows.group) == {"directions", "walkdog"} and set(rows.extra["subject"]) == {"S1"}
    i = 0
    for action in ("Directions 1", "WalkDog"):
        world = s["pos3d"]["S1"][action][:, JOINTS17].astype(np.float64)
        for cid, k2d in zip(CAMS, s["pos2d"]["S1"][action]):
            cam = s["raw"][("S1", cid)]
            n = len(world)
            xc = to_camera(world, cam)
            np.testing.assert_allclose(rows.pose_3d[i:i + n], xc - xc[:, :1], atol=1e-6)
            np.testing.assert_allclose(rows.extra["root_camera"][i:i + n], xc[:, 0], atol=1e-6)
            np.testing.assert_array_equal(rows.keypoints_2d[i:i + n], k2d)
            np.testing.assert_array_equal(rows.f[i:i + n], np.tile(cam["f"].ravel(), (n, 1)).astype(np.float32))
            np.testing.assert_array_equal(rows.c[i:i + n], np.tile(cam["c"].ravel(), (n, 1)).astype(np.float32))
            np.testing.assert_array_equal(rows.image_size[i:i + n], np.tile([1000, 1002], (n, 1)))
            i += n
    assert rows.keypoints_2d.dtype == rows.pose_3d.dtype == np.float32 and "score" not in rows.arrays()


def test_synthetic_scores_length_and_coco(synthetic):
    s = synthetic
    rng = np.random.default_rng(5)
    with_scores = {"S1": {a: [np.concatenate([np.concatenate([k, k[-2:]]), rng.uniform(0, 1, (len(k) + 2, 17, 1))],
                                             -1).astype(np.float32) for k in v] for a, v in s["pos2d"]["S1"].items()}}
    p2 = s["dir"] / "data_2d_h36m_scored.npz"
    np.savez(p2, positions_2d=with_scores, metadata=METADATA)
    rows = load_videopose3d(s["p3"], p2, s["cams"])
    assert len(rows.keypoints_2d) == 48  # two extra 2D frames per camera, cut
    np.testing.assert_array_equal(rows.extra["score"][:7], with_scores["S1"]["Directions 1"][0][:7, :, 2])
    np.testing.assert_array_equal(rows.keypoints_2d[:7], with_scores["S1"]["Directions 1"][0][:7, :, :2])
    # COCO-17 keypoints (detectron): the Human3.6M pelvis is the mid-hip, neck_nose the nose,
    # head the mid-eyes, thorax the mid-shoulders; a derived joint scores its sources' minimum.
    coco = {"S1": {a: [np.concatenate([rng.uniform(300, 700, (len(k), 17, 2)), rng.uniform(0, 1, (len(k), 17, 1))], -1)
                       for k in v] for a, v in s["pos2d"]["S1"].items()}}
    p2c = s["dir"] / "data_2d_h36m_detectron_pt_coco.npz"
    np.savez(p2c, positions_2d=coco, metadata={"layout_name": "coco", "num_joints": 17,
                                                 "keypoints_symmetry": [[1, 3, 5, 7, 9, 11, 13, 15],
                                                                        [2, 4, 6, 8, 10, 12, 14, 16]]})
    rows = load_videopose3d(s["p3"], p2c, s["cams"])
    c0 = coco["S1"]["Directions 1"][0]
    np.testing.assert_allclose(rows.keypoints_2d[:7, 0], (c0[:, 11, :2] + c0[:, 12, :2]) / 2, atol=1e-4)
    np.testing.assert_allclose(rows.keypoints_2d[:7, 8], (c0[:, 5, :2] + c0[:, 6, :2]) / 2, atol=1e-4)
    np.testing.assert_allclose(rows.keypoints_2d[:7, 9], c0[:, 0, :2], atol=1e-4)
    np.testing.assert_allclose(rows.keypoints_2d[:7, 10], (c0[:, 1, :2] + c0[:, 2, :2]) / 2, atol=1e-4)
    np.testing.assert_allclose(rows.keypoints_2d[:7, 3], c0[:, 16, :2], atol=1e-4)  # r_ankle
    np.testing.assert_allclose(rows.extra["score"][:7, 0], np.minimum(c0[:, 11, 2], c0[:, 12, 2]), atol=1e-6)
    np.testing.assert_allclose(rows.extra["score"][:7, 13], c0[:, 9, 2], atol=1e-6)  # l_wrist


def _save(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


def test_synthetic_errors_name_the_problem(synthetic):
    s = synthetic
    d, p3, p2, cams = s["dir"], s["p3"], s["p2"], s["cams"]
    pos3d, pos2d = s["pos3d"], s["pos2d"]

    def err(match, path_3d=p3, path_2d=p2, cameras=cams, subjects=None, exc=ValueError):
        with pytest.raises(exc, match=match):
            load_videopose3d(path_3d, path_2d, cameras, subjects)

    def with_2d(change, name="x"):
        new = {"S1": {a: list(v) for a, v in pos2d["S1"].items()}}
        change(new["S1"])
        return _save(d / f"data_2d_h36m_{name}.npz", positions_2d=new, metadata=METADATA)

    err(r"VideoPose3D file not found: .*data_2d_h36m_cpn\.npz", path_2d=d / "data_2d_h36m_cpn.npz",
        exc=FileNotFoundError)
    err(r"VideoPose3D file not found: .*nothere_3d\.npz", path_3d=d / "nothere_3d.npz", exc=FileNotFoundError)
    err(r"camera file not found: .*nocams\.pkl", cameras=d / "nocams.pkl", exc=FileNotFoundError)
    err(r"data_3d_bad\.npz: no 'positions_3d' in it \(keys: poses\)",
        path_3d=_save(d / "data_3d_bad.npz", poses=np.zeros(3)))
    err(r"no 'metadata' in it", path_2d=_save(d / "data_2d_h36m_nometa.npz", positions_2d=pos2d))
    err(r"no 'positions_2d' in it", path_2d=_save(d / "data_2d_h36m_nopos.npz", metadata=METADATA))
    err(r"'positions_3d' is not a dictionary", path_3d=_save(d / "data_3d_arr.npz", positions_3d=np.zeros((2, 3))))
    (d / "junk.npz").write_bytes(b"not a zip file at all")
    err(r"junk\.npz: not a readable npz", path_3d=d / "junk.npz")
    err(r"metadata has no 'layout_name'",
        path_2d=_save(d / "data_2d_h36m_nolayout.npz", positions_2d=pos2d, metadata={"num_joints": 17}))
    err(r"unknown layout_name 'openpose25' in metadata; supported: h36m, 3dhp, coco, mediapipe",
        path_2d=_save(d / "data_2d_h36m_op.npz", positions_2d=pos2d, metadata={"layout_name": "openpose25"}))
    err(r"metadata num_joints 25 does not fit layout 'h36m' \(17 joints\)",
        path_2d=_save(d / "data_2d_h36m_nj.npz", positions_2d=pos2d, metadata={"layout_name": "h36m", "num_joints": 25}))
    bad3d = {"S1": {**pos3d["S1"], "WalkDog": pos3d["S1"]["WalkDog"][:, :31]}}
    err(r"data_3d_31\.npz: S1/WalkDog has shape \(5, 31, 3\), expected \(F, 32, 3\) world metres",
        path_3d=_save(d / "data_3d_31.npz", positions_3d=bad3d))
    err(r"S1/WalkDog camera 55011271 has shape \(5, 16, 2\), expected \(F, 17, 2\) or \(F, 17, 3\) for layout 'h36m'",
        path_2d=with_2d(lambda a: a["WalkDog"].__setitem__(1, a["WalkDog"][1][:, :16]), "j16"))
    err(r"S1/WalkDog must be a list of 4 camera arrays, got 3", path_2d=with_2d(lambda a: a["WalkDog"].pop(), "c3"))
    err(r"S1/Directions 1 camera 58860488 has 6 frames of 2D, fewer than the 7 of the 3D",
        path_2d=with_2d(lambda a: a["Directions 1"].__setitem__(2, a["Directions 1"][2][:6]), "short"))
    err(r"S1/WalkDog is in data_3d_h36m\.npz but has no 2D", path_2d=with_2d(lambda a: a.pop("WalkDog"), "noact"))
    err(r"mixed scores", path_2d=with_2d(lambda a: a["WalkDog"].__setitem__(
        0, np.concatenate([a["WalkDog"][0], np.ones((5, 17, 1), np.float32)], -1)), "mixed"))
    err(r"data_3d_h36m\.npz: subjects S9, S11 absent \(it holds S1\)", subjects=["S1", "S9", "S11"])
    cams3 = {k: v for k, v in s["raw"].items() if k[1] != CAMS[3]}
    (d / "cams3.pkl").write_bytes(pickle.dumps(cams3))
    err(r"camera 60457274 of S1 is not in .*cams3\.pkl \(needed by S1/Directions 1\)", cameras=d / "cams3.pkl")
    err(r"camera 60457274 of S1 is not in the cameras given", cameras={k: v for k, v in as_cameras(s["raw"]).items()
                                                                       if k[1] != CAMS[3]})
    odd = {"S1": {"Juggling 1": pos3d["S1"]["WalkDog"]}}
    err(r"S1/Juggling 1: not a Human3.6M action", path_3d=_save(d / "data_3d_odd.npz", positions_3d=odd),
        path_2d=with_2d(lambda a: a.__setitem__("Juggling 1", a["WalkDog"]), "odd"))
    # Pixels that are not pixels: Rows.check, with the file in the message.
    err(r"data_2d_h36m_norm\.npz: the keypoints of frame 0 span only",
        path_2d=with_2d(lambda a: a.__setitem__("Directions 1", [k / 1000.0 for k in a["Directions 1"]]), "norm"))


# ---------------------------------------------------------------- train and evaluate from the files (CLI)

TRAIN_SUBJECTS_BY_HAND = ("S1", "S5", "S6", "S7", "S8")  # the paper's protocol, written out here
TEST_SUBJECTS_BY_HAND = ("S9", "S11")
CLI_STRIDE = 400


@pytest.fixture(scope="module")
def all_subjects(h36m_dir, cache_dir, tmp_path_factory):
    """Every subject, every 400th frame, gt and noisy 2D."""
    out = tmp_path_factory.mktemp("vp3d_all")
    run = subprocess.run([sys.executable, str(SCRIPT), "--data", str(h36m_dir), "--out", str(out),
                          "--stride", str(CLI_STRIDE), "--detector-noise", "--cache-dir", str(cache_dir)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    return out


def _rows_of(path: Path, subjects) -> int:
    pos3d = read(path)["positions_3d"].item()
    return sum(4 * len(world) for s in subjects for world in pos3d[s].values())


def test_train_and_evaluate_from_videopose3d_files(all_subjects, h36m_dir, tmp_path):
    import json

    from click.testing import CliRunner

    from snappose3d.cli import main

    files = ["--data-format", "videopose3d", "--data", str(all_subjects / "data_3d_h36m.npz"),
             "--keypoints", str(all_subjects / "data_2d_h36m_noisy.npz"), "--cameras", str(h36m_dir / "cameras.pkl")]
    toml = tmp_path / "tiny.toml"
    toml.write_text('name = "tiny"\n' + TINY_MODEL_TOML + "[train]\nepochs = 1\nbatch_size = 16\nval_frames = 8\n"
                    "val_hypotheses = 2\nval_steps = 2\nthreads = 1\n")
    run = CliRunner().invoke(main, ["train", "--config", str(toml), *files, "--out", str(tmp_path / "run"),
                                    "--device", "cpu"])
    assert run.exit_code == 0, run.output
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    # One epoch over the training subjects' rows less S8's validation sequences (names not
    # ending " 1"), in whole batches of 16.
    pos3d = read(all_subjects / "data_3d_h36m.npz")["positions_3d"].item()
    held = sum(4 * len(w) for name, w in pos3d["S8"].items() if not name.endswith(" 1"))
    iterations = (_rows_of(all_subjects / "data_3d_h36m.npz", TRAIN_SUBJECTS_BY_HAND) - held) // 16
    assert log[0].startswith("epoch,iteration") and log[1].split(",")[:2] == ["1", str(iterations)]

    run = CliRunner().invoke(main, ["evaluate", "--checkpoint", str(tmp_path / "run" / "last.safetensors"),
                                    "--dataset", "h36m", *files, "--out", str(tmp_path / "eval"), "-H", "2", "-K", "1",
                                    "--device", "cpu"])
    assert run.exit_code == 0, run.output
    doc = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert doc["frames"] == _rows_of(all_subjects / "data_3d_h36m.npz", TEST_SUBJECTS_BY_HAND)  # every test frame
    assert doc["report"]["format"] == "videopose3d" and doc["headline_mean"] == "mean_over_groups"
    assert len([g for g in doc["scores"]["mpjpe"]["median"] if not g.startswith("mean_over")]) == 15  # the actions
    assert [d["path"] for d in doc["provenance"]["data"]] == files[3::2]

    for args, message in ((["--data-format", "videopose3d", "--data", files[3]], "needs --keypoints"),
                          (["--keypoints", files[5], "--data", files[3]], "are for --data-format videopose3d")):
        run = CliRunner().invoke(main, ["evaluate", *args, "--out", str(tmp_path / "bad")])
        assert run.exit_code != 0 and message in run.output, run.output
    run = CliRunner().invoke(main, ["evaluate", "--dataset", "3dhp", *files, "--out", str(tmp_path / "bad")])
    assert run.exit_code == 1 and "use them with --dataset h36m" in run.output, run.output
