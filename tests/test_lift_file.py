"""snappose3d lift: a keypoint array lifted in chunks into .npy files, refused rows NaN and said."""
import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from snappose3d.cli import main
from snappose3d.inference.api import SnapPose3D

SAMPLE = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "demo_h36m.npz"


def _rows(n: int = 50) -> tuple[np.ndarray, tuple[float, float]]:
    sample = np.load(SAMPLE)
    k = np.resize(sample["keypoints_2d"][:1], (n, 17, 2)) + np.arange(n)[:, None, None] * 0.5  # each row its own
    return k, tuple(float(v) for v in sample["image_size"][0])


def test_lift_chunks_match_lift_per_chunk_and_report_progress():
    model = SnapPose3D.load()
    k, size = _rows(40)
    seen = []
    chunks = list(model.lift_chunks(k, size, chunk_size=16, hypotheses=3, steps=1, seed=7,
                                    progress=lambda done, total: seen.append((done, total))))
    assert [r for r, _, _ in chunks] == [slice(0, 16), slice(16, 32), slice(32, 40)]
    assert seen == [(16, 40), (32, 40), (40, 40)]
    for i, (rows, res, refused) in enumerate(chunks):  # chunk i samples with seed 7 + i
        assert refused == {}
        np.testing.assert_array_equal(res.pose_3d, model.lift(k[rows], size, hypotheses=3, steps=1, seed=7 + i).pose_3d)


def test_cli_lift_writes_the_arrays_with_refused_rows_nan_and_said(tmp_path):
    k, size = _rows(50)
    scores = np.ones((50, 17, 1))
    k[21, 4] = np.nan  # a visible joint without a position: row 21 is refused
    np.save(tmp_path / "kp.npy", np.concatenate([k, scores], -1))
    res = CliRunner().invoke(main, ["lift", str(tmp_path / "kp.npy"), "--image-size", f"{size[0]:g},{size[1]:g}",
                                    "--out", str(tmp_path / "o"), "-H", "2", "-K", "1", "--chunk", "16",
                                    "--hypotheses-out"])
    assert res.exit_code == 0, res.output
    assert "1 row(s) not lifted" in res.output and "50 row(s) lifted" in res.output
    out = tmp_path / "o"
    pose, hyps = np.load(out / "pose_3d.npy"), np.load(out / "hypotheses.npy")
    assert pose.shape == (50, 17, 3) and hyps.shape == (50, 2, 17, 3) and pose.dtype == np.float32
    assert np.load(out / "confidence.npy").shape == (50,) and np.load(out / "root_camera.npy").shape == (50, 3)
    nan_rows = np.flatnonzero(np.isnan(pose).any(axis=(1, 2)))
    assert nan_rows.tolist() == [21]
    doc = json.loads((out / "lift.json").read_text())
    assert doc["rows"] == 50 and doc["refused"] == 1 and "NaN" in doc["refused_rows"]["21"]
    # The other rows of row 21's chunk (16-31, seed 0 + 1) are what lift gives them one by one.
    model = SnapPose3D.load()
    np.testing.assert_allclose(pose[22], model.lift(k[22:23], size, hypotheses=2, steps=1, seed=1).pose_3d[0],
                               atol=1e-6)
    np.testing.assert_allclose(pose[:16], model.lift(k[:16], size, hypotheses=2, steps=1, seed=0).pose_3d, atol=1e-6)
    assert not [p.name for p in out.iterdir() if ".tmp" in p.name]
