"""Outputs land whole or not at all, and one run at a time writes into a folder; the pictures
and the viewer show each person by their track, and the smoothed poses where smoothed.

The fault-injection tests kill ``snappose3d predict`` (a short video) and a tiny ``train``
with SIGKILL, SIGINT and SIGTERM at seeded random moments and at chosen renames, then check
that every output is either the earlier complete file, byte for byte, or a new complete one.
To keep them quick the runs are forked from two "zygote" processes that have imported
torch, OpenCV and the CLI once (a fresh interpreter costs seconds of imports a run); each
run is the CLI's own ``main`` (or ``train``) in a child of its own, which the test signals
by pid.
"""
import csv
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from conftest import TINY_MODEL_TOML
from snappose3d.cli import main
from snappose3d.figures import FLOOR_M, NOT_LIFTED_MARK, PANEL_SIDE, PICTURE_MAX_SIDE, _panel_poses, render_people
from snappose3d.files import LOCK_NAME, AtomicFile, FolderBusy, FolderLock, write_atomic
from snappose3d.inference.api import SnapPose3D
from snappose3d.inference.detection.detect import KeypointFile, Person
from snappose3d.inference.media import Media
from snappose3d.inference.predict import predict
from snappose3d.inference.outputs.sinks import world_rotation
from snappose3d.models.checkpoint import load_lifter, load_training_state
from snappose3d.training.run_folder import LOG_FIELDS

TESTS = Path(__file__).resolve().parent
SAMPLE = TESTS.parent / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
DEMO = TESTS.parent / "snappose3d" / "assets" / "demo_h36m.npz"
FRAMES = 8
TINY_TOML = """name = "tiny"
""" + TINY_MODEL_TOML + """[train]
epochs = {epochs}
batch_size = 32
val_frames = 16
val_hypotheses = 2
val_steps = 2
threads = 1
"""


def _temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


# --- the helpers themselves -------------------------------------------------------------

def test_atomic_file_replaces_whole_or_not_at_all(tmp_path):
    target = tmp_path / "a.json"
    write_atomic(target, "old")
    assert target.read_text() == "old"
    for exc in (RuntimeError("disk full"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with AtomicFile(target) as tmp:
                assert tmp.parent == tmp_path and tmp.suffix == ".json" and tmp.name.startswith(".a.json.tmp")
                tmp.write_text("half of the new")
                raise exc
        assert target.read_text() == "old"  # untouched
        assert _temporaries(tmp_path) == []  # and the temporary is gone
    write_atomic(target, b"\x00new")
    assert target.read_bytes() == b"\x00new"
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    # A writer that needs a path (torch.save here) and makes nothing: the commit fails, nothing is left.
    with AtomicFile(tmp_path / "s.pt") as tmp:
        torch.save({"x": 1}, tmp)
    assert torch.load(tmp_path / "s.pt") == {"x": 1}
    with pytest.raises(FileNotFoundError):
        with AtomicFile(tmp_path / "never.bin"):
            pass
    assert not (tmp_path / "never.bin").exists() and _temporaries(tmp_path) == []


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


HOLDER = """
import sys, time
from snappose3d.files import FolderLock
with FolderLock(sys.argv[1]):
    print("locked", flush=True)
    sys.stdin.readline()
"""


def test_folder_lock_is_exclusive_and_names_the_holder(tmp_path):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(FolderBusy) as info:
            with FolderLock(out):
                pass
        assert str(info.value) == (f"{out} is in use by another snappose3d run (pid {holder.pid}); wait for it to "
                                   "end or choose another output folder")
        holder.kill()  # a killed holder never leaves the folder locked
        holder.wait()
    finally:
        holder.kill()
        holder.wait()
    # A dead process's temporaries are removed by the next holder; the holder's own are not.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = out / f".v.mp4.tmp{dead.stdout.strip()}-0123abcd.mp4"
    stale.write_bytes(b"half")
    mine = out / f".w.json.tmp{os.getpid()}-0123abcd.json"
    mine.write_bytes(b"writing")
    with FolderLock(out):
        with FolderLock(out):  # re-entrant within a process
            pass
        assert not stale.exists() and mine.exists()
    assert (out / LOCK_NAME).read_text() == ""  # released


@pytest.mark.parametrize("command", ["evaluate", "predict", "train", "demo", "export"])
def test_an_output_path_under_a_file_is_a_clean_error(tmp_path, command):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("a file, not a folder")
    out = blocker / "sub"
    args = {"evaluate": ["evaluate", "--dataset", "npz", "--data", str(blocker), "--out", str(out)],
            "predict": ["predict", str(SAMPLE), "--out", str(out)],
            "train": ["train", "--config", "cpu", "--data", str(tmp_path), "--out", str(out)],
            "demo": ["demo", "--out", str(out)],
            "export": ["export", "--onnx", str(out / "m.onnx")]}[command]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 1, res.output
    assert isinstance(res.exception, SystemExit)  # a message, not a traceback
    assert res.output.strip().splitlines()[-1] == f"Error: cannot use {out} as an output folder: {blocker} is a file"
    assert blocker.read_text() == "a file, not a folder"


# --- runs forked from zygotes -------------------------------------------------------------

ZYGOTE = r'''
import json, os, signal, sys, time, traceback
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import cv2, matplotlib.pyplot, onnxruntime, torch  # noqa: F401  (imported once, before the forks)
import snappose3d.cli
import snappose3d.figures  # noqa: F401
from snappose3d.inference import api, media, predict  # noqa: F401
from snappose3d.inference.detection import detect  # noqa: F401
from snappose3d.models.config import load_config
from snappose3d.training.trainer import train
from synthetic import synthetic_rows


def prepare(job):
    name, n = job.get("kill_before_replace") or (None, 0)
    if name:  # SIGKILL itself just before the n-th rename onto a file of that name
        count, original = [0], os.replace
        def replace(src, dst, *a, **k):
            if Path(dst).name == name:
                count[0] += 1
                if count[0] == n:
                    os.kill(os.getpid(), signal.SIGKILL)
            return original(src, dst, *a, **k)
        os.replace = replace
    hold = job.get("hold_until")
    if hold:  # wait at each frame until that file exists
        call = detect.KeypointFile.__call__
        def held(self, *a, **k):
            while not os.path.exists(hold):
                time.sleep(0.01)
            return call(self, *a, **k)
        detect.KeypointFile.__call__ = held


def run(job):
    prepare(job)
    if job["kind"] == "cli":
        try:
            snappose3d.cli.main.main(job["args"], prog_name="snappose3d")
        except SystemExit as exc:
            return exc.code if isinstance(exc.code, int) else 1
        return 0
    train(load_config(job["config"]), None, job["out"], rows=synthetic_rows(job["rows"]), resume=job["resume"])
    return 0


def serve(jobs, results):
    results.write(json.dumps({"server": os.getpid()}) + "\n")
    results.flush()
    for line in jobs:
        job = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                fd = os.open(job["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                code = run(job)
            except KeyboardInterrupt:
                code = 130
            except BaseException:
                traceback.print_exc()
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code)
        results.write(json.dumps({"pid": pid}) + "\n")
        results.flush()
        _, status = os.waitpid(pid, 0)
        results.write(json.dumps({"code": os.waitstatus_to_exitcode(status)}) + "\n")
        results.flush()


# Two servers, each with its own pair of pipes, share the imports above: fork once, now.
fds = [int(v) for v in sys.argv[2:]]
mine = fds[:2] if os.fork() else fds[2:]
serve(os.fdopen(mine[0], "r"), os.fdopen(mine[1], "w"))
'''


class Zygote:
    """One server of the zygote process: it forks one child per job, one job at a time."""

    def __init__(self, jobs, results):
        self.jobs, self.results = jobs, results
        self.pid = json.loads(self.results.readline())["server"]

    def run(self, job: dict, sig: int | None = None, delay: float | None = None) -> tuple[int, float]:
        """Run ``job``; with ``sig``, send it ``delay`` s after the fork. Returns the exit code
        (-N for signal N, as subprocess does) and the seconds it ran."""
        self.jobs.write(json.dumps(job) + "\n")
        self.jobs.flush()
        pid = json.loads(self.results.readline())["pid"]
        t0 = time.perf_counter()
        if sig is not None:
            time.sleep(delay)
            try:
                os.kill(pid, sig)
            except ProcessLookupError:  # it had finished
                pass
        code = json.loads(self.results.readline())["code"]
        return code, time.perf_counter() - t0


@pytest.fixture(scope="module")
def zygotes():
    """Two job servers (two cores: two runs at a time) forked from one process that imported
    everything once."""
    pipes = [os.pipe() for _ in range(4)]  # jobs 0, results 0, jobs 1, results 1
    theirs = [pipes[0][0], pipes[1][1], pipes[2][0], pipes[3][1]]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", ZYGOTE, str(TESTS), *map(str, theirs)], pass_fds=theirs, env=env)
    for fd in theirs:
        os.close(fd)
    servers = [Zygote(os.fdopen(pipes[0][1], "w"), os.fdopen(pipes[1][0], "r")),
               Zygote(os.fdopen(pipes[2][1], "w"), os.fdopen(pipes[3][0], "r"))]
    yield servers
    for z in servers:
        z.jobs.close()
        z.results.close()
        if z.pid != proc.pid:
            os.kill(z.pid, signal.SIGKILL)  # idle; their interpreters' shutdown would only cost time
    proc.kill()
    proc.wait(timeout=30)


def _run_all(zygotes, jobs: list[tuple]) -> list[tuple[int, float]]:
    """Run (job, sig, delay) tuples two at a time; results in order."""
    free: queue.Queue = queue.Queue()
    for z in zygotes:
        free.put(z)

    def one(item):
        z = free.get()
        try:
            return z.run(*item)
        finally:
            free.put(z)

    with ThreadPoolExecutor(len(zygotes)) as ex:
        return list(ex.map(one, jobs))


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """An 8-frame video of the bundled photo (shifted 4 px a frame) and two people's 2D
    keypoints for every frame (the demo poses, scaled into the frame) as an npz."""
    root = tmp_path_factory.mktemp("clip")
    frame = cv2.imread(str(SAMPLE))
    h, w = frame.shape[:2]
    writer = cv2.VideoWriter(str(root / "clip.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (w, h))
    for i in range(FRAMES):
        writer.write(np.roll(frame, 4 * i, axis=1))
    writer.release()
    k2d = np.load(DEMO)["keypoints_2d"][:2] * 0.5  # (2, 17, 2): x 125..370, y 125..320 px
    people = np.stack([k2d[0] + [-100, 250], k2d[1] + [150, 300]])
    kp = np.concatenate([np.broadcast_to(people, (FRAMES, 2, 17, 2)), np.ones((FRAMES, 2, 17, 1))], -1)
    np.savez(root / "kp.npz", keypoints=kp, layout="h36m")
    return root


def _predict_job(clip: Path, out: Path, seed: int, hypotheses: int, **extra) -> dict:
    args = ["predict", str(clip / "clip.mp4"), "--out", str(out), "--keypoints", str(clip / "kp.npz"),
            "-H", str(hypotheses), "-K", "2", "--seed", str(seed)]
    return {"kind": "cli", "args": args, "log": str(out.parent / f"{out.name}.log"), **extra}


def _video_frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def _new_predict_outputs(out: Path, seed: int, hypotheses: int) -> tuple[bool, bool]:
    """Whether clip.json and clip.mp4 are complete outputs of the run with this seed and H."""
    doc = json.loads((out / "clip.json").read_text())
    json_ok = (doc["seed"], doc["hypotheses"], len(doc["frames"])) == (seed, hypotheses, FRAMES)
    return json_ok, _video_frames(out / "clip.mp4") == FRAMES


def test_killed_video_predict_leaves_old_or_new_complete_outputs(zygotes, clip, tmp_path):
    old = tmp_path / "old"
    code, seconds = zygotes[0].run(_predict_job(clip, old, seed=0, hypotheses=2))
    assert code == 0, (old.parent / "old.log").read_text()
    assert _new_predict_outputs(old, 0, 2) == (True, True)
    before = {n: (old / n).read_bytes() for n in ("clip.json", "clip.mp4")}

    rng = np.random.default_rng(7)
    plan = [(signal.SIGKILL, rng.uniform(0.1, seconds)), (signal.SIGKILL, rng.uniform(0.1, seconds)),
            (signal.SIGINT, rng.uniform(0.1, seconds)), (signal.SIGINT, rng.uniform(0.1, seconds)),
            (signal.SIGTERM, rng.uniform(0.1, seconds)),
            ("clip.mp4", None)]  # SIGKILL just before the mp4 is renamed into place: the JSON is already
    jobs = []
    for n, (sig, delay) in enumerate(plan):
        out = tmp_path / f"run{n}"
        shutil.copytree(old, out)
        if isinstance(sig, str):
            jobs.append((_predict_job(clip, out, 1, 3, kill_before_replace=[sig, 1]), None, None))
        else:
            jobs.append((_predict_job(clip, out, 1, 3), sig, delay))
    results = _run_all(zygotes, jobs)

    interrupted = 0
    for n, ((sig, delay), (code, _)) in enumerate(zip(plan, results)):
        out = tmp_path / f"run{n}"
        why = f"run {n}: {sig} at {delay} s, exit {code}"
        assert code in {0, -signal.SIGKILL, 1, 128 + signal.SIGTERM}, why  # 1: Ctrl-C ("Aborted!")
        interrupted += code != 0
        new = _new_predict_outputs(out, 1, 3) if code == 0 else None
        for i, name in enumerate(("clip.json", "clip.mp4")):
            data = (out / name).read_bytes()
            if data != before[name]:  # not the old file: then the whole new one
                assert (new or _new_predict_outputs(out, 1, 3))[i], (why, name)
        if sig in (signal.SIGINT, signal.SIGTERM):
            assert _temporaries(out) == [], why  # an interrupted run cleans up after itself
        if code != 0 and isinstance(sig, str):
            assert (out / "clip.mp4").read_bytes() == before["clip.mp4"]
            assert _new_predict_outputs(out, 1, 3)[0]
            assert _temporaries(out)  # the killed mp4 write, under its temporary name
    assert interrupted >= 4  # the kills landed while the runs worked

    # The next run into a killed folder removes what the dead one left (here without pictures: quick).
    out = tmp_path / "run5"
    job = _predict_job(clip, out, 2, 2)
    code, _ = zygotes[0].run({**job, "args": job["args"] + ["--no-pictures"]})
    assert code == 0, (tmp_path / "run5.log").read_text()
    assert json.loads((out / "clip.json").read_text())["seed"] == 2
    assert (out / "clip.mp4").read_bytes() == before["clip.mp4"]
    assert _temporaries(out) == [] and not (out / "clip.json.partial").exists()


def test_two_predicts_into_one_folder(zygotes, clip, tmp_path, monkeypatch):
    out, go = tmp_path / "out", tmp_path / "go"
    first: dict = {}
    job = _predict_job(clip, out, 0, 2, hold_until=str(go))
    thread = threading.Thread(target=lambda: first.update(result=zygotes[0].run(job)))
    thread.start()
    try:
        partial = out / "clip.json.partial"
        deadline = time.monotonic() + 60
        while not partial.exists():  # the first run holds the folder and has begun its JSON
            assert time.monotonic() < deadline and thread.is_alive(), (tmp_path / "out.log").read_text()
            time.sleep(0.02)
        holder = (out / LOCK_NAME).read_text().strip()
        loads: list = []  # the second run must refuse before it loads a model, let alone writes
        monkeypatch.setattr(SnapPose3D, "load", classmethod(lambda cls, *a, **k: loads.append(a)))
        res = CliRunner().invoke(main, _predict_job(clip, out, 1, 3)["args"])
    finally:
        go.touch()
        thread.join(120)
    assert res.exit_code == 1, res.output
    assert res.output.strip().splitlines()[-1] == (
        f"Error: {out} is in use by another snappose3d run (pid {holder}); wait for it to end or choose another "
        "output folder")
    assert loads == []
    assert first["result"][0] == 0, (tmp_path / "out.log").read_text()
    assert _new_predict_outputs(out, 0, 2) == (True, True)  # the first run's output, whole
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME, "clip.html", "clip.json", "clip.mp4"]


def _check_run_folder(out: Path, before: dict[str, bytes], why: str) -> None:
    """Each file is the old one byte for byte, or a whole new one; the log holds every epoch
    the state has, once, and at most one more (written just before a state that was cut)."""
    for name, data in before.items():
        if (out / name).read_bytes() == data:
            continue
        if name == "config.json":
            json.loads((out / name).read_text())
        elif name.endswith(".safetensors"):
            load_lifter(out / name)
        elif name == "state.pt":
            assert {"model", "optimizer", "epoch", "iteration", "best"} <= set(load_training_state(out / name)), why
    with (out / "log.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == LOG_FIELDS, why
    assert all(len(r) == len(LOG_FIELDS) for r in rows[1:]), why
    epochs = [int(r[0]) for r in rows[1:]]
    assert epochs == list(range(1, len(epochs) + 1)), (why, epochs)
    done = load_training_state(out / "state.pt")["epoch"] + 1
    assert done <= len(epochs) <= done + 1, (why, done, epochs)


def test_killed_training_leaves_old_or_new_complete_files(zygotes, tmp_path):
    for epochs in (2, 6):
        (tmp_path / f"e{epochs}.toml").write_text(TINY_TOML.format(epochs=epochs))

    def job(out: Path, epochs: int, resume: bool, **extra) -> dict:
        return {"kind": "train", "config": str(tmp_path / f"e{epochs}.toml"), "out": str(out), "rows": 600,
                "resume": resume, "log": str(out.parent / f"{out.name}.log"), **extra}

    old = tmp_path / "old"
    code, seconds = zygotes[0].run(job(old, 2, False))
    assert code == 0, (tmp_path / "old.log").read_text()
    names = ("config.json", "log.csv", "last.safetensors", "best.safetensors", "state.pt")
    before = {n: (old / n).read_bytes() for n in names}

    rng = np.random.default_rng(11)
    span = 2.5 * seconds  # resuming from epoch 2 to 6 takes about twice as long as epochs 1-2
    plan = [(signal.SIGKILL, rng.uniform(0.05, span)), (signal.SIGKILL, rng.uniform(0.05, span)),
            (signal.SIGINT, rng.uniform(0.05, span)), (signal.SIGINT, rng.uniform(0.05, span)),
            (["state.pt", 2], None),  # epoch 4 logged, its state not yet saved
            (["log.csv", 3], None)]  # epoch 4's checkpoints saved, its log row and state not yet
    jobs = []
    for n, (sig, delay) in enumerate(plan):
        out = tmp_path / f"run{n}"
        shutil.copytree(old, out)
        if isinstance(sig, list):
            jobs.append((job(out, 6, True, kill_before_replace=sig), None, None))
        else:
            jobs.append((job(out, 6, True), sig, delay))
    results = _run_all(zygotes, jobs)
    interrupted = 0
    for n, ((sig, delay), (code, _)) in enumerate(zip(plan, results)):
        out = tmp_path / f"run{n}"
        why = f"run {n}: {sig} at {delay} s, exit {code}"
        assert code in {0, -signal.SIGKILL, 130}, (why, (tmp_path / f"run{n}.log").read_text()[-2000:])
        interrupted += code != 0
        _check_run_folder(out, before, why)
        if sig == signal.SIGINT:
            assert _temporaries(out) == [], why
    assert interrupted >= 4

    # Resumed, every killed run ends as the uninterrupted one: the same weights, each epoch logged once.
    resumed = (0, 4, 5)  # one random SIGKILL and the two chosen points
    finals = [(job(tmp_path / f"run{n}", 6, True), None, None) for n in resumed]
    finals.append((job(tmp_path / "straight", 6, False), None, None))
    for (j, _, _), (code, _) in zip(finals, _run_all(zygotes, finals)):
        assert code == 0, Path(j["log"]).read_text()[-2000:]
    reference = load_lifter(tmp_path / "straight" / "last.safetensors").state_dict()
    for n in resumed:
        out = tmp_path / f"run{n}"
        assert [r["epoch"] for r in csv.DictReader((out / "log.csv").open())] == [str(e) for e in range(1, 7)]
        got = load_lifter(out / "last.safetensors").state_dict()
        for k, v in reference.items():
            torch.testing.assert_close(got[k], v, rtol=1e-5, atol=1e-6)
        assert _temporaries(out) == []


# --- what the pictures and the viewer show -------------------------------------------------

def _demo_person(which: int, track: int, scale: float = 0.3, shift=(0.0, 0.0)) -> Person:
    """One of the bundled Human3.6M 2D poses, scaled and moved, as a detector's person."""
    k2d = np.load(DEMO)["keypoints_2d"][which] * scale + shift
    return Person(k2d, np.ones(17), (*k2d.min(0), *k2d.max(0)), track)


class _Fixed:
    """A detector that finds the same people in every frame."""

    dropped = 0

    def __init__(self, people: list[Person]):
        self.people = people

    def __call__(self, image, index, name):
        return list(self.people)

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def model():
    return SnapPose3D.load()


def _record_texts(monkeypatch) -> list[str]:
    texts: list[str] = []
    original = cv2.putText

    def put_text(img, text, *args, **kwargs):
        texts.append(text)
        return original(img, text, *args, **kwargs)
    monkeypatch.setattr(cv2, "putText", put_text)
    return texts


def test_pictures_number_people_by_their_track(tmp_path, model, monkeypatch):
    # Tracks 7 and 3, listed in that order: numbered 1, 2 by place they would read "1", "2".
    woman, man = _demo_person(0, 7, shift=(0, 100)), _demo_person(3, 3, shift=(200, 100))
    image = np.full((480, 640, 3), 120, np.uint8)
    cv2.imwrite(str(tmp_path / "two.png"), image)
    texts = _record_texts(monkeypatch)
    predict(Media(tmp_path / "two.png"), tmp_path / "out", model, _Fixed([woman, man]), hypotheses=4, viewer=False)
    labels = [t for t in texts if not t.startswith("3D")]  # the panel's caption aside
    assert sorted(labels) == ["3", "3", "7", "7"]  # each on the frame and in the 3D panel
    assert cv2.imread(str(tmp_path / "out" / "two.png")).shape == image.shape  # drawn at the input's size

    # A person found but not lifted keeps their number, marked, on the frame; the 3D has only the other.
    doc = json.loads((tmp_path / "out" / "two.json").read_text())
    people = doc["frames"][0]["people"]
    people[1].update(pose_3d=None, hypotheses=None, note="not lifted: a test")
    texts.clear()
    render_people(image, people)
    assert sorted(t for t in texts if not t.startswith("3D")) == ["3 " + NOT_LIFTED_MARK, "7", "7"]
    assert any("1 of 2 lifted" in t for t in texts)


def test_the_panel_stands_people_upright_on_the_world_floor(tmp_path, model, monkeypatch):
    # A camera pitched down by 30 degrees: an upright person is tilted in its frame. Where the
    # record has the world fields the panel draws the world pose: root-relative along the floor,
    # height above it less FLOOR_M, axes (right, up, forward); the hypotheses' spread turned
    # into the world by the rotation, at the person's floor scale.
    a = np.radians(30)
    rotation = np.array([[1, 0, 0], [0, -np.sin(a), np.cos(a)], [0, -np.cos(a), -np.sin(a)]])  # camera -> world
    rng = np.random.default_rng(0)
    upright = rng.normal(0, 0.2, (17, 3)) + [0, 0, 0.9]  # world, z up, around the pelvis height
    root = np.array([0.5, 4.0, 0.9])
    pose_camera = (upright - [0, 0, 0.9]) @ rotation  # root-relative, camera frame (rotation^T applied)
    hyps = pose_camera + rng.normal(0, 0.05, (3, 17, 3))
    person = {"pose_3d": pose_camera.tolist(), "hypotheses": hyps.tolist(),
              "pose_3d_world": (upright + root - [0, 0, 0.9]).tolist(), "root_world": root.tolist(),
              "root_floor": {"scale": 1.1}}
    pose, spread = _panel_poses(person, False, rotation)
    expected = (upright - [0, 0, FLOOR_M])[:, [0, 2, 1]]
    np.testing.assert_allclose(pose, expected, atol=1e-12)
    np.testing.assert_allclose(spread - pose, (1.1 * (hyps - pose_camera) @ rotation.T)[..., [0, 2, 1]], atol=1e-12)
    # Without the world frame, the camera's orientation: (x, -y, z) of the camera pose.
    camera_pose, _ = _panel_poses(person, False, None)
    np.testing.assert_allclose(camera_pose, pose_camera * [1, -1, 1])
    # A photo through predict: the PNG says which it drew.
    image = np.full((480, 640, 3), 120, np.uint8)
    cv2.imwrite(str(tmp_path / "one.png"), image)
    texts = _record_texts(monkeypatch)
    predict(Media(tmp_path / "one.png"), tmp_path / "out", model, _Fixed([_demo_person(0, 1, shift=(0, 100))]),
            hypotheses=4, viewer=False)
    doc = json.loads((tmp_path / "out" / "one.json").read_text())
    caption = next(t for t in texts if t.startswith("3D"))
    assert doc["world"] is not None and "on the floor" in caption


@pytest.mark.parametrize("size", [(1920, 1080), (1088, 1920), (640, 480), (300, 200)])
def test_pictures_keep_the_input_aspect_ratio(size):
    w, h = size
    rgb = render_people(np.zeros((h, w, 3), np.uint8), [])
    scale = min(1.0, PICTURE_MAX_SIDE / max(w, h))
    assert rgb.shape == (round(h * scale), round(w * scale), 3)


def _write_video(path: Path, frames: list[np.ndarray], fps: float = 10) -> None:
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for f in frames:
        writer.write(f)
    writer.release()


def _read_video(path: Path) -> list[np.ndarray]:
    cap, frames = cv2.VideoCapture(str(path)), []
    while (got := cap.read())[0]:
        frames.append(cv2.cvtColor(got[1], cv2.COLOR_BGR2RGB))
    cap.release()
    return frames


@pytest.fixture(scope="module")
def jitter(tmp_path_factory):
    """Eight frames (400 x 300, a gradient) of one person whose 2D jumps between two of the
    demo's poses each frame, as a keypoint file: their lifted 3D jumps, their smoothed 3D does not."""
    root = tmp_path_factory.mktemp("jitter")
    ramp = np.linspace(40, 200, 400, dtype=np.uint8)
    _write_video(root / "jitter.mp4", [np.dstack([np.tile(ramp, (300, 1))] * 3)] * 8)
    k2d = np.load(DEMO)["keypoints_2d"][[0, 3]] * 0.3 + [100, 40]
    kp = np.concatenate([k2d[np.arange(8) % 2][:, None], np.ones((8, 1, 17, 1))], -1)
    np.savez(root / "kp.npz", keypoints=kp, layout="h36m")
    return root


DIFFERENT, MIN_DIFFERENT = 60, 50  # a pixel's channel moved this much, in this many pixels


@pytest.mark.parametrize("mode", ["offline", "online"])
def test_smoothed_video_draws_the_smoothed_poses(jitter, tmp_path, model, mode):
    out = tmp_path / "out"
    predict(Media(jitter / "jitter.mp4"), out, model, KeypointFile(jitter / "kp.npz"), hypotheses=4, smooth=mode,
            viewer=False, progress=False)
    doc = json.loads((out / "jitter.json").read_text())
    drawn, frames = _read_video(out / "jitter.mp4"), _read_video(jitter / "jitter.mp4")
    assert len(drawn) == len(frames) == len(doc["frames"]) == 8 and drawn[0].shape == frames[0].shape
    side = round(PANEL_SIDE * min(frames[0].shape[:2]))  # the 3D panel, top right

    def panel(rgb: np.ndarray) -> np.ndarray:
        return rgb[:side, -side:].astype(float)
    moved = 0
    # Smoothed offline the MP4 is drawn at the end, upright on the floor where one was found.
    rotation = world_rotation(doc) if mode == "offline" else None
    for got, image, frame in zip(drawn, frames, doc["frames"]):
        smoothed, lifted = (panel(render_people(image, frame["people"], smoothed=s, world_rotation=rotation))
                            for s in (True, False))
        differ = np.abs(smoothed - lifted).max(axis=-1) > DIFFERENT  # where the two drawings disagree
        if differ.sum() < MIN_DIFFERENT:
            continue
        moved += 1
        # There the MP4 (lossy) is much nearer the smoothed drawing than the lifted one.
        near_smoothed, near_lifted = (np.abs(panel(got) - d)[differ].mean() for d in (smoothed, lifted))
        assert near_smoothed < 0.5 * near_lifted, (frame["index"], near_smoothed, near_lifted)
    assert moved >= 4  # smoothing moved the jumping poses visibly in most frames


def _count_opens(monkeypatch) -> list[str]:
    opened: list[str] = []
    original = cv2.VideoCapture

    def capture(*args, **kwargs):
        opened.append(str(args[0]))
        return original(*args, **kwargs)
    monkeypatch.setattr(cv2, "VideoCapture", capture)
    return opened


def test_the_video_is_decoded_once_for_the_mp4_and_the_viewer_smoothed_or_not(jitter, tmp_path, model, monkeypatch):
    media = Media(jitter / "jitter.mp4")
    opened = _count_opens(monkeypatch)
    predict(media, tmp_path / "a", model, KeypointFile(jitter / "kp.npz"), hypotheses=4, progress=False)
    assert len(opened) == 1  # the frame loop's; the viewer's frames were encoded in it
    page = (tmp_path / "a" / "jitter.html").read_text()
    assert page.count("data:image/jpeg;base64,") == 8
    # Smoothed offline, the MP4 is drawn after the smoothing, on the pictures the loop spooled
    # (an anonymous file: nothing of it is left in the folder).
    opened.clear()
    predict(Media(jitter / "jitter.mp4"), tmp_path / "b", model, KeypointFile(jitter / "kp.npz"), hypotheses=4,
            smooth="offline", progress=False)
    decodes = len(opened) - 1  # less the Media's first look at the file, made before the run
    assert decodes == 1 and len(_read_video(tmp_path / "b" / "jitter.mp4")) == 8
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [LOCK_NAME, "jitter.html", "jitter.json", "jitter.mp4"]
    for folder, kwargs in (("c", dict(smooth="offline", pictures=False)), ("d", dict(pictures=False, viewer=False))):
        opened.clear()
        predict(Media(jitter / "jitter.mp4"), tmp_path / folder, model, KeypointFile(jitter / "kp.npz"), hypotheses=4,
                progress=False, **kwargs)
        assert len(opened) == 2  # the look and the loop
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == [LOCK_NAME, "jitter.json"]


def test_every_phase_shows_its_progress(jitter, tmp_path, model, capsys):
    kwargs = dict(hypotheses=4, smooth="offline", export=("csv",))
    predict(Media(jitter / "jitter.mp4"), tmp_path / "a", model, KeypointFile(jitter / "kp.npz"), **kwargs)
    shown = capsys.readouterr().err
    for phase in ("jitter:", "jitter: JSON", "jitter: smoothing", "jitter: viewer", "jitter: export",
                  "jitter: MP4, smoothed", "jitter: MP4"):
        assert phase in shown, (phase, shown)
    predict(Media(jitter / "jitter.mp4"), tmp_path / "b", model, KeypointFile(jitter / "kp.npz"), progress=False,
            **kwargs)
    assert capsys.readouterr().err == ""


def test_beside_runs_calls_in_order_waits_beyond_ahead_frames_and_raises_a_calls_error():
    import threading

    from snappose3d.inference.outputs.sinks import Beside

    gate, done = threading.Event(), []
    beside = Beside(ahead=2)
    beside.add(gate.wait)  # frame 0 holds the thread until the gate opens
    beside.add(done.append, 0)
    beside.next_frame()
    beside.add(done.append, 1)
    beside.next_frame()  # two frames wait: allowed, nothing has run
    assert done == []
    beside.add(done.append, 2)
    opener = threading.Thread(target=gate.set)
    opener.start()
    beside.next_frame()  # a third frame: returns only once frame 0's calls are done
    assert done[0] == 0
    beside.finish()
    opener.join()
    assert done == [0, 1, 2]

    def fail():
        raise OSError("disk full")
    beside.add(fail)
    with pytest.raises(OSError, match="disk full"):
        beside.finish()
    beside.abandon()
