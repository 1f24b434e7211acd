"""A batch's inputs and output folder at fsspec URLs: fsspec's memory:// filesystem for the
logic (listing, list files, globs, the upload that lands only whole files, the JSON last, the
rerun's skip read from the remote folder, a worker's whole job in this process), and a real
S3 API (moto's server on 127.0.0.1, through s3fs) for a round trip through ``predict``. gs://
takes the same generic fsspec path and cannot be served here without the internet."""
import json
import re
import secrets
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

fsspec = pytest.importorskip("fsspec", reason="needs fsspec: pip install 'snappose3d[cluster]'")

from snappose3d.checks import InputError  # noqa: E402
from snappose3d.cli import main  # noqa: E402
from snappose3d.inference import batch  # noqa: E402
from snappose3d.inference.api import SnapPose3D  # noqa: E402
from snappose3d.inference.media import MediaError  # noqa: E402
from snappose3d.inference.predict import options, options_header  # noqa: E402
from snappose3d.inference.urls import STAGE_PREFIX, Url, staged  # noqa: E402

from test_batch import FAST, inputs  # noqa: E402,F401 - the module's videos


@pytest.fixture
def memory():
    """A fresh memory:// root, removed afterwards (the memory filesystem is the process's)."""
    root = f"memory://t{secrets.token_hex(4)}"
    yield root
    fs = fsspec.filesystem("memory")
    if fs.exists(Url(root).path):
        fs.rm(Url(root).path, recursive=True)


def _put(url: str, data: bytes = b"x") -> Url:
    u = Url(url)
    u.fs.pipe_file(u.path, data)
    return u


def test_urls_expand_as_local_paths_do(memory, tmp_path):
    walk, run, photo = (_put(f"{memory}/clips/{n}") for n in ("walk.mp4", "run.mp4", "photo.jpg"))
    _put(f"{memory}/clips/notes.md")
    _put(f"{memory}/clips/sub/deeper.mp4")  # a subfolder's files are not the folder's
    assert str(walk) == f"memory:///{memory[len('memory://'):]}/clips/walk.mp4"  # fsspec's spelling, recorded
    assert batch.expand([f"{memory}/clips/"]) == [photo, run, walk]
    assert batch.expand([f"{memory}/clips/*.mp4"]) == [run, walk]
    # A list at a URL: a relative line is the list's folder's; a line may be a URL of its own.
    _put(f"{memory}/lists/in.txt", f"# two\n../clips/walk.mp4\n{run}\n".encode())
    assert batch.expand([f"{memory}/lists/in.txt"]) == [walk, run]
    listing = tmp_path / "in.txt"
    listing.write_text(f"{walk}\n")
    assert batch.expand([listing]) == [walk]
    with pytest.raises(InputError, match="no file matches"):
        batch.expand([f"{memory}/clips/*.avi"])
    local = tmp_path / "walk.mp4"
    local.write_bytes(b"x")
    with pytest.raises(InputError, match="would both write walk.json"):
        batch.expand([walk, local])


def test_a_protocol_without_its_library_or_fsspec_names_what_to_install(monkeypatch, tmp_path):
    from fsspec.registry import known_implementations

    monkeypatch.setitem(known_implementations, "nosuchfs",
                        {"class": "nosuchfs_lib.NoSuchFileSystem", "err": "Install nosuchfs_lib"})
    with pytest.raises(InputError, match=r"nosuchfs:// protocol needs the package nosuchfs_lib: pip install nosuchfs_lib"):
        Url("nosuchfs://bucket/clips")
    with pytest.raises(InputError, match="Protocol not known"):
        Url("notaprotocol://bucket/clips")
    res = CliRunner().invoke(main, ["predict", "nosuchfs://bucket/clips", "--out", str(tmp_path / "o")])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 1 and len(lines) == 1 and "pip install nosuchfs_lib" in lines[0], res.output
    monkeypatch.setitem(sys.modules, "fsspec.core", None)  # as if fsspec were not installed
    with pytest.raises(InputError, match=r"pip install 'snappose3d\[cluster\]'"):
        Url("s3://bucket/clips")


def test_only_a_finished_job_is_uploaded_whole_the_json_last(memory, monkeypatch):
    source, out = _put(f"{memory}/in/walk.mp4", b"video bytes"), Url(f"{memory}/out")

    def job(path: Path, folder: Path) -> None:
        assert path.read_bytes() == b"video bytes" and folder != out
        (folder / "walk.mp4").write_bytes(b"mp4")
        (folder / "walk.json").write_text("{}")

    # A job that fails uploads nothing; a refusal names the URL, never the local copy.
    with pytest.raises(InputError, match=f"^{re.escape(str(source))}: refused$"):
        with staged(source, out) as (path, folder):
            job(path, folder)
            raise InputError(f"{path}: refused")
    assert batch._names(out) == set()
    # An upload cut short (here at the JSON, the last) leaves no file under its name but whole ones.
    put = out.fs.put_file

    def cut_at_the_json(lpath, rpath, **kwargs):
        if ".walk.json." in rpath:
            raise OSError("connection lost")
        return put(lpath, rpath, **kwargs)
    monkeypatch.setattr(out.fs, "put_file", cut_at_the_json)
    with pytest.raises(OSError, match="connection lost"):
        with staged(source, out) as (path, folder):
            job(path, folder)
    assert batch._names(out) == {"walk.mp4"}
    monkeypatch.undo()
    # A worker killed mid-input leaves its local copy: the next one on the machine removes it.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    left = Path(tempfile.gettempdir()) / f"{STAGE_PREFIX}{dead.stdout.strip()}-x"
    left.mkdir()
    with staged(source, out) as (path, folder):
        job(path, folder)
    assert batch._names(out) == {"walk.json", "walk.mp4"} and not left.exists()
    # A worker killed mid-upload leaves its temporary: the batch's end removes it.
    _put(f"{memory}/out/.run.mp4.upload-0123abcd")
    out.remove_stale_temporaries()
    assert batch._names(out) == {"walk.json", "walk.mp4"}


def test_a_rerun_reads_what_is_complete_from_the_remote_folder(memory):
    source, out = Url(f"{memory}/in/walk.mp4"), Url(f"{memory}/out")
    opts = options(hypotheses=2, steps=1, viewer=False)
    identity = SnapPose3D.load().identity
    doc = {**options_header(opts, source, "video", identity), "frames": [], "warnings": []}
    _put(f"{memory}/out/walk.json", json.dumps(doc).encode())
    assert not batch.complete(source, out, opts, identity, batch._names(out))  # its MP4 is missing
    _put(f"{memory}/out/walk.mp4")
    assert batch.complete(source, out, opts, identity, batch._names(out))
    assert not batch.complete(source, out, options(hypotheses=3, steps=1, viewer=False), identity, batch._names(out))
    assert not batch.complete(Url(f"{memory}/elsewhere/walk.mp4"), out, opts, identity, batch._names(out))  # its source
    other = {**identity, "model": identity["model"] + "_d32"}  # made by another model: done again
    assert not batch.complete(source, out, opts, other, batch._names(out))


def test_a_prediction_round_trip_through_memory_urls(memory, inputs, tmp_path, monkeypatch):  # noqa: F811
    """A worker's whole job, in this process (the memory filesystem is the process's own: no
    pool): the image copied in, predicted, its files uploaded; the same as predicted from the
    local file, and complete when read back from the URL folder; a missing URL said as such."""
    model, detector = batch.default_runtime(None, 20, 1)
    monkeypatch.setattr(batch, "_worker", {"model": model, "detector": detector})  # what _init_worker makes
    source, out = _put(f"{memory}/in/photo.jpg", (inputs / "photo.jpg").read_bytes()), Url(f"{memory}/out")
    opts = options(hypotheses=2, steps=1, viewer=False, progress=False)
    frames, people = batch._one(source, out, opts, None)
    assert frames == 1 and people >= 1 and batch._names(out) == {"photo.json", "photo.png"}
    local = tmp_path / "local"
    local.mkdir()
    assert batch._one(inputs / "photo.jpg", local, opts, None) == (frames, people)
    doc, local_doc = json.loads((out / "photo.json").read_text()), json.loads((local / "photo.json").read_text())
    assert doc["source"] == str(source) and local_doc["source"] == str(inputs / "photo.jpg")
    assert doc["frames"] == local_doc["frames"] and doc["frames"][0]["people"][0]["pose_3d"] is not None
    assert out.fs.cat_file((out / "photo.png").path) == (local / "photo.png").read_bytes()
    assert batch.complete(source, out, opts, model.identity, batch._names(out))
    missing = source.parent / "missing.jpg"
    with pytest.raises(MediaError, match=f"^input not found: {re.escape(str(missing))}$"):
        batch._one(missing, out, opts, None)
    assert batch._names(out) == {"photo.json", "photo.png"}


@pytest.fixture(scope="module")
def s3():
    """A bucket on moto's S3 server on 127.0.0.1, reached through s3fs (the workers, spawned,
    read the endpoint and the test credentials from the environment)."""
    pytest.importorskip("s3fs", reason="needs s3fs: pip install 'snappose3d[cluster]'")
    server_mod = pytest.importorskip("moto.server", reason="needs moto's server: pip install 'moto[server]'")
    server = server_mod.ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    with pytest.MonkeyPatch.context() as env:
        for name, value in {"AWS_ENDPOINT_URL": f"http://{host}:{port}", "AWS_ACCESS_KEY_ID": "testing",
                            "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1"}.items():
            env.setenv(name, value)
        fs = fsspec.filesystem("s3", skip_instance_cache=True)
        fs.mkdir("snappose3d-test")
        yield fs
    server.stop()


def _s3_frames(fs, key: str) -> dict:
    return json.loads(fs.cat_file(key))


def test_predict_from_and_into_s3_and_a_rerun_skips_the_done(s3, inputs, tmp_path):  # noqa: F811
    for p in sorted(inputs.iterdir()):
        s3.put_file(str(p), f"snappose3d-test/in/{p.name}")
    bucket = "s3://snappose3d-test"
    res = CliRunner().invoke(main, ["predict", f"{bucket}/in", "--out", f"{bucket}/out", "--workers", "1", *FAST])
    assert res.exit_code == 1, res.output
    assert "4 input(s): 3 done" in res.output and "1 failed" in res.output
    assert f"failed {bucket}/in/broken.mp4: " in res.output and "cannot read this file" in res.output
    assert "snappose3d-stage" not in res.output  # the message names the URL, not the worker's copy
    s3.invalidate_cache()
    assert sorted(p.rsplit("/", 1)[1] for p in s3.ls("snappose3d-test/out")) == [
        "photo.json", "photo.png", "run.json", "run.mp4", "walk.json", "walk.mp4"]  # no temporary left
    doc = _s3_frames(s3, "snappose3d-test/out/walk.json")
    assert doc["source"] == f"{bucket}/in/walk.mp4" and [f["index"] for f in doc["frames"]] == [0, 1, 2]
    # The same poses as a local run, and as a URL input predicted into a local folder.
    plain, mixed = tmp_path / "plain", tmp_path / "mixed"
    assert CliRunner().invoke(main, ["predict", str(inputs / "walk.mp4"), "--out", str(plain), *FAST]).exit_code == 0
    res = CliRunner().invoke(main, ["predict", f"{bucket}/in/walk.mp4", "--out", str(mixed), "--workers", "1", *FAST])
    assert res.exit_code == 0 and "1 done" in res.output, res.output
    for other in (json.loads((plain / "walk.json").read_text()), json.loads((mixed / "walk.json").read_text())):
        for fa, fb in zip(doc["frames"], other["frames"], strict=True):
            for pa, pb in zip(fa["people"], fb["people"], strict=True):
                assert pa["keypoints_2d"] == pb["keypoints_2d"]
                np.testing.assert_allclose(np.asarray(pa["pose_3d"], float), np.asarray(pb["pose_3d"], float),
                                           atol=2e-4)
    assert (mixed / "walk.mp4").is_file()
    # A rerun skips the three complete inputs (read from the bucket) and retries the broken one.
    before = s3.cat_file("snappose3d-test/out/walk.json")
    res = CliRunner().invoke(main, ["predict", f"{bucket}/in", "--out", f"{bucket}/out", "--workers", "1", *FAST])
    assert "0 done" in res.output and "3 skipped" in res.output and "1 failed" in res.output, res.output
    assert s3.cat_file("snappose3d-test/out/walk.json") == before
    s3.rm_file("snappose3d-test/out/run.mp4")  # a missing output makes its input due again
    res = CliRunner().invoke(main, ["predict", f"{bucket}/in/walk.mp4", f"{bucket}/in/run.mp4", "--out",
                                    f"{bucket}/out", "--workers", "1", *FAST])
    assert res.exit_code == 0 and "1 done" in res.output and "1 skipped" in res.output, res.output
    s3.invalidate_cache()
    assert s3.isfile("snappose3d-test/out/run.mp4")
