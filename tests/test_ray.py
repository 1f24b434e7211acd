"""predict's inputs as tasks on a local Ray cluster the test starts on 127.0.0.1: a worker
killed mid-video is replaced, the video retried, and nothing is lost or left half-written."""
import functools
import json
import os
from pathlib import Path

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
                            SnapPose3D.load().input_norm, progress=False)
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
                          SnapPose3D.load().input_norm, progress=False)
    assert again.skipped == videos[:2] and again.done == [] and len(again.failed) == 1
