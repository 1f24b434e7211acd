"""predict's inputs as tasks on a local Ray cluster the test starts on 127.0.0.1: a worker
killed mid-video is replaced, the video retried, and nothing is lost or left half-written;
and 2D keypoint rows lifted by Ray Data's actors (batch.LiftKeypoints) as SnapPose3D.lift does."""
import functools
import json
import os
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="needs Ray: pip install 'snappose3d[cluster]'")

from snappose3d.inference import batch  # noqa: E402
from snappose3d.inference.api import SnapPose3D  # noqa: E402
from snappose3d.inference.predict import options  # noqa: E402

from test_batch import inputs  # noqa: E402,F401 - the module's videos


@pytest.fixture(scope="module")
def cluster():
    tests = str(Path(__file__).resolve().parent)
    path = os.pathsep.join([tests, os.environ.get("PYTHONPATH", "")])
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})
    yield
    ray.shutdown()


def test_a_worker_killed_mid_video_is_retried_and_nothing_is_lost(cluster, inputs, tmp_path):  # noqa: F811
    from ray_runtime import killing_runtime

    marker = tmp_path / "killed_once"
    out = tmp_path / "out"
    opts = options(hypotheses=2, steps=1, viewer=False)
    videos = [inputs / "walk.mp4", inputs / "run.mp4", inputs / "broken.mp4"]
    summary = batch.run_ray(videos, out, opts, functools.partial(killing_runtime, str(marker)),
                            SnapPose3D.load().identity, progress=False)
    assert marker.is_file()  # a worker did die in walk.mp4's frame 2
    assert summary.done == videos[:2] and [p for p, _ in summary.failed] == [videos[2]]
    assert "cannot read this file" in summary.failed[0][1]
    for stem in ("walk", "run"):
        doc = json.loads((out / f"{stem}.json").read_text())
        assert [f["index"] for f in doc["frames"]] == [0, 1, 2] and "warnings" in doc
        assert (out / f"{stem}.mp4").stat().st_size > 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".snappose3d")) == [
        "run.json", "run.mp4", "walk.json", "walk.mp4"]  # the killed attempt's .partial and temporaries gone
    # A rerun on the cluster skips both and retries the broken one alone.
    again = batch.run_ray(videos, out, opts, functools.partial(killing_runtime, str(marker)),
                          SnapPose3D.load().identity, progress=False)
    assert again.skipped == videos[:2] and again.done == [] and len(again.failed) == 1


def test_ray_data_actors_lift_keypoint_rows_as_lift_does(cluster):
    data = pytest.importorskip("ray.data", reason="needs Ray Data: pip install 'snappose3d[cluster]'")
    demo = np.load(Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "demo_h36m.npz")
    k2d = np.resize(demo["keypoints_2d"], (8, 17, 2)) + np.arange(8)[:, None, None] * 0.5  # each row its own
    size = tuple(float(v) for v in demo["image_size"][0])
    ds = data.from_items([{"id": i, "keypoints": k2d[i]} for i in range(8)], override_num_blocks=2)
    rows = ds.map_batches(batch.LiftKeypoints, fn_constructor_kwargs={
        "image_size": size, "hypotheses": 3, "steps": 1, "seed": 4, "hypotheses_out": True},
        concurrency=2, batch_size=4).take_all()
    rows.sort(key=lambda r: r["id"])
    assert [r["id"] for r in rows] == list(range(8)) and all(r["note"] == "" for r in rows)
    model = SnapPose3D.load()
    for start in (0, 4):  # each block of 4 rows is one batch: lifted as one call of lift with the seed
        want = model.lift(k2d[start:start + 4], size, hypotheses=3, steps=1, seed=4)
        for name in ("pose_3d", "hypotheses", "confidence", "root_camera"):
            got = np.stack([r[name] for r in rows[start:start + 4]])
            np.testing.assert_allclose(got, getattr(want, name), atol=1e-4, err_msg=name)
