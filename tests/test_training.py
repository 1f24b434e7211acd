import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from safetensors.torch import load_file

from snappose3d.cli import main
from snappose3d.models.checkpoint import load_lifter
from snappose3d.models.config import Config, ModelConfig, TrainConfig
from snappose3d.training.trainer import train

from synthetic import synthetic_rows

TINY = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100)


def _cfg(epochs: int) -> Config:
    return Config("t", TINY, TrainConfig(epochs=epochs, batch_size=32, val_frames=16, val_hypotheses=2,
                                         val_steps=2, threads=1))


def test_run_folder_checkpoints_and_log(tmp_path):
    rows = synthetic_rows(200)
    train(_cfg(2), None, tmp_path, rows=rows)
    for name in ("config.json", "log.csv", "last.safetensors", "best.safetensors", "state.pt"):
        assert (tmp_path / name).is_file(), name
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert float(rows[-1]["val_mpjpe_mm"]) > 0
    assert load_lifter(tmp_path / "best.safetensors").config.model == TINY


def test_resume_continues_to_the_same_weights(tmp_path):
    rows = synthetic_rows(200)
    train(_cfg(3), None, tmp_path / "straight", rows=rows)
    train(_cfg(1), None, tmp_path / "split", rows=rows)  # stops after epoch 1 ...
    train(_cfg(3), None, tmp_path / "split", rows=rows, resume=True)  # ... and goes on
    a = load_file(str(tmp_path / "straight" / "last.safetensors"))
    b = load_file(str(tmp_path / "split" / "last.safetensors"))
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-6)
    rows = list(csv.DictReader((tmp_path / "split" / "log.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2", "3"]


def test_ddp_two_cpu_processes_gloo(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    worker = Path(__file__).resolve().parent / "ddp_worker.py"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29531",
           str(worker), str(tmp_path)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    r0 = load_file(str(tmp_path / "rank0.safetensors"))
    r1 = load_file(str(tmp_path / "rank1.safetensors"))
    saved = load_lifter(tmp_path / "last.safetensors").state_dict()
    for k in r0:
        torch.testing.assert_close(r0[k], r1[k])  # gradients were averaged across ranks
        assert torch.equal(r0[k], saved[k])  # rank 0 wrote the checkpoint
    assert len(list(csv.DictReader((tmp_path / "log.csv").open()))) == 1  # one writer


def _torchrun(out: Path, *args: str) -> None:
    """The ddp worker in 2 CPU processes, launched the way docs/training.md says (--standalone)."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    worker = Path(__file__).resolve().parent / "ddp_worker.py"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(worker), str(out), "--max-iterations", "0", *args]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]


def test_ddp_resume_under_torchrun_matches_uninterrupted(tmp_path):
    straight, split = tmp_path / "straight", tmp_path / "split"
    _torchrun(straight, "--epochs", "2")
    _torchrun(split, "--epochs", "1")
    _torchrun(split, "--epochs", "2", "--resume")
    a = load_file(str(straight / "last.safetensors"))
    b = load_file(str(split / "last.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    for run in (straight, split):
        assert [r["epoch"] for r in csv.DictReader((run / "log.csv").open())] == ["1", "2"]
        assert (run / "writes_rank1.txt").read_text() == ""  # rank 0 alone writes the run folder
        assert "state.pt" in (run / "writes_rank0.txt").read_text().split()
        r1 = load_file(str(run / "rank1.safetensors"))
        assert all(torch.equal(r1[k], a[k]) for k in a)  # every rank ends on the same weights


def test_cli_train_errors_are_one_line(tmp_path):
    res = CliRunner().invoke(main, ["train", "--config", "nonexistent", "--data", str(tmp_path), "--out", str(tmp_path / "r")])
    assert res.exit_code != 0 and "config not found" in res.output
    res = CliRunner().invoke(main, ["train", "--config", "cpu", "--data", str(tmp_path), "--out", str(tmp_path / "r")])
    assert res.exit_code != 0 and "mocap folder not found" in res.output


def test_rows_that_teach_nothing_are_refused_before_any_weight_is_written(tmp_path):
    rows = synthetic_rows(200)
    millimetres = rows.replace(pose_3d=rows.pose_3d * 1000)
    nan = rows.pose_3d.copy()
    nan[5, 3] = float("nan")
    cases = [(millimetres, "must be metres"), (rows.replace(pose_3d=nan), "1 training rows have NaN"),
             (synthetic_rows(30), "make no batch of 32")]  # 30 rows, some held out for validation
    for n, (bad, message) in enumerate(cases):
        with pytest.raises(ValueError, match=message):
            train(_cfg(1), None, tmp_path / str(n), rows=bad)
        assert not list((tmp_path / str(n)).glob("*.safetensors"))


def test_a_loss_that_turns_nan_stops_the_run_and_keeps_the_last_epoch(tmp_path, monkeypatch):
    from snappose3d.training import trainer

    rows = synthetic_rows(200)
    train(_cfg(1), None, tmp_path, rows=rows)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    real, calls = trainer.train_step, [0]

    def diverging(*args):
        calls[0] += 1
        loss = real(*args)
        return loss * float("nan") if calls[0] == 3 else loss

    monkeypatch.setattr(trainer, "train_step", diverging)
    with pytest.raises(ValueError, match="the loss became nan at epoch 2, iteration 8"):
        train(_cfg(2), None, tmp_path, rows=rows, resume=True)
    kept = ("last.safetensors", "best.safetensors", "state.pt", "log.csv")  # config.json takes the new epochs
    assert {n: (tmp_path / n).read_bytes() for n in kept} == {n: before[n] for n in kept}


KILL_WORKER = """
import os, signal, sys
sys.path.insert(0, {tests!r})
import torch
from snappose3d.models.config import Config, ModelConfig, TrainConfig
from snappose3d.training.trainer import train
from synthetic import synthetic_rows
cfg = Config("t", ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100),
             TrainConfig(epochs=6, batch_size=32, val_frames=16, val_hypotheses=2, val_steps=2, threads=1))
if len(sys.argv) > 2 and sys.argv[2] == "--kill-at-step":
    # SIGKILL itself in the middle of epoch 3 (46 steps an epoch), wherever that falls.
    kill_at, original, count = int(sys.argv[3]), torch.optim.Adam.step, [0]
    def step(self, *a, **k):
        count[0] += 1
        if count[0] == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return original(self, *a, **k)
    torch.optim.Adam.step = step
train(cfg, None, sys.argv[1], rows=synthetic_rows(1500), resume=sys.argv[2:] == ["--resume"])
"""


def test_sigkill_then_resume_matches_uninterrupted(tmp_path):
    import signal

    script = tmp_path / "worker.py"
    script.write_text(KILL_WORKER.format(tests=str(Path(__file__).resolve().parent)))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    subprocess.run([sys.executable, str(script), str(tmp_path / "straight")], env=env, check=True, timeout=600)
    run = tmp_path / "killed"
    killed = subprocess.run([sys.executable, str(script), str(run), "--kill-at-step", "115"], env=env, timeout=600)
    assert killed.returncode == -signal.SIGKILL
    log = run / "log.csv"
    assert len(log.read_text().splitlines()) - 1 == 2  # epochs 1 and 2 finished, 3 was cut
    subprocess.run([sys.executable, str(script), str(run), "--resume"], env=env, check=True, timeout=600)
    a = load_file(str(tmp_path / "straight" / "last.safetensors"))
    b = load_file(str(run / "last.safetensors"))
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-6)
    assert [r["epoch"] for r in csv.DictReader(log.open())] == [str(e) for e in range(1, 7)]
    assert not list(run.glob(".*.tmp*"))  # no half-written checkpoint left behind


SAVE_KILL_WORKER = """
import os, signal, sys
import torch
import safetensors.torch as st
from snappose3d.models.checkpoint import save_weights
from snappose3d.models.config import Config, ModelConfig
from snappose3d.models.lifter import Lifter
cfg = Config("t", ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100))
torch.manual_seed(0)
save_weights(Lifter(cfg), sys.argv[1])  # the checkpoint that must survive
original = st.save_file
def dying_save(tensors, filename, metadata=None):
    original(tensors, filename, metadata=metadata)
    with open(filename, "r+b") as fh:  # half written, then the process is killed
        fh.truncate(os.path.getsize(filename) // 2)
    os.kill(os.getpid(), signal.SIGKILL)
import snappose3d.models.checkpoint as ck
ck.save_file = dying_save
torch.manual_seed(1)
save_weights(Lifter(cfg), sys.argv[1])
"""


def test_kill_during_a_save_leaves_the_previous_checkpoint(tmp_path):
    import signal

    from snappose3d.models.checkpoint import load_lifter

    script = tmp_path / "worker.py"
    script.write_text(SAVE_KILL_WORKER)
    path = tmp_path / "last.safetensors"
    res = subprocess.run([sys.executable, str(script), str(path)], timeout=300)
    assert res.returncode == -signal.SIGKILL
    lifter = load_lifter(path)  # loads: neither truncated nor half-replaced
    torch.manual_seed(0)
    from snappose3d.models.config import Config, ModelConfig
    from snappose3d.models.lifter import Lifter
    first = Lifter(Config("t", ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1,
                                           train_timesteps=100)))
    for k, v in first.state_dict().items():
        assert torch.equal(lifter.state_dict()[k], v)
    assert list(tmp_path.glob(".last.safetensors.tmp*"))  # the broken write went to a temporary file


def test_mixed_stream_training_resumes_to_the_same_weights(tmp_path):
    """train.data = "mixed": batches drawn from a pose stream (new bodies, cameras, noise per
    sample), joints outside the image hidden; a resumed run repeats the uninterrupted one."""
    import numpy as np

    from snappose3d.data.synthesis.stream import PoseStream, SynthesisConfig

    rows = synthetic_rows(200)
    world = np.asarray(rows.pose_3d)[:, :, [0, 2, 1]] * np.array([1.0, 1.0, -1.0])  # camera y down -> world z up
    model = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100,
                        visibility=True, input_norm="crop", prediction_type="sample")

    def cfg(epochs):
        return Config("m", model, TrainConfig(epochs=epochs, batch_size=32, samples_per_epoch=96, val_frames=16,
                                              val_hypotheses=2, val_steps=2, threads=1, data="mixed",
                                              hide_fraction=0.3, hide_max_joints=4))

    def stream():
        return PoseStream({"h36m": world}, SynthesisConfig(pools={"h36m": 1.0}), max_hidden=4)

    train(cfg(2), None, tmp_path / "straight", rows=rows, stream=stream())
    train(cfg(1), None, tmp_path / "split", rows=rows, stream=stream())
    train(cfg(2), None, tmp_path / "split", rows=rows, stream=stream(), resume=True)
    a = load_file(str(tmp_path / "straight" / "last.safetensors"))
    b = load_file(str(tmp_path / "split" / "last.safetensors"))
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-6)
    rows = list(csv.DictReader((tmp_path / "straight" / "log.csv").open()))
    assert [int(r["iteration"]) for r in rows] == [3, 6]  # 96 samples an epoch, batch 32
    assert load_lifter(tmp_path / "straight" / "last.safetensors").config.model.input_norm == "crop"


def test_h36m_toolbox_files_validate_on_s8_second_subactions_of_the_train_split(tmp_path):
    # H36M-Toolbox's own files hold S1, S5, S6, S7, S8 in h36m_train.pkl and the test subjects
    # in h36m_validation.pkl: with val_split = train_split the run holds out the train split's
    # S8 subaction-2 records, as it does for the mocap, and never reads the test subjects.
    import pickle

    from snappose3d.training.trainer import lifter_arrays, split_validation, training_rows, validation_arrays

    rows = synthetic_rows(8)
    by_hand = [("S1", 1), ("S1", 2), ("S8", 1), ("S8", 2), ("S8", 2), ("S5", 2), ("S8", 1), ("S8", 2)]
    records = [{"image": f"{i}.jpg", "joints_2d": rows.keypoints_2d[i], "joints_3d_camera": rows.pose_3d[i] * 1000 + [0, 0, 5000],
                "width": 1000, "height": 1000, "subject": int(s[1:]), "subaction": sub, "action": 2}
               for i, (s, sub) in enumerate(by_hand)]
    (tmp_path / "annot").mkdir()
    (tmp_path / "annot" / "h36m_train.pkl").write_bytes(pickle.dumps(records))
    cfg = Config("toolbox", ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1),
                 TrainConfig(data="images", val_split="train", val_frames=10))
    got, frames = training_rows(cfg, tmp_path)
    assert frames == [] and got.extra["validation"].tolist() == [False, False, False, True, True, False, False, True]
    train, val = split_validation(got, 10, seed=0)
    assert val.tolist() == [3, 4, 7] and train.tolist() == [0, 1, 2, 5, 6]
    # validation_arrays gives the arrays of those held-out records, the ones the run validates on.
    held = lifter_arrays(got[np.array([3, 4, 7])], cfg.model.input_norm)
    for a, b in zip(validation_arrays(cfg, tmp_path), held):
        np.testing.assert_array_equal(a, b)
    for r in records:
        r.pop("subject")
    (tmp_path / "annot" / "h36m_train.pkl").write_bytes(pickle.dumps(records))
    with pytest.raises(ValueError, match="has none"):
        training_rows(cfg, tmp_path)
