import dataclasses
import hashlib
import json
import pickle
import re

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from snappose3d.camera import project
from snappose3d.cli import main
from snappose3d.data.readers.generic import load_generic_npz
from snappose3d.data.rows import Rows
from snappose3d.data.readers.h36ma import FrameRef, read_framelist, resolve_subactions, select
from snappose3d.data.readers.mpi3dhp import load_3dhp_npz, read_annot_mat
from snappose3d.evaluation.core import confidence_curve, score
from snappose3d.evaluation.sweeps import sweep_hypotheses
from snappose3d.models.checkpoint import save_weights
from snappose3d.models.config import Config, ModelConfig, TrainConfig
from snappose3d.models.lifter import Lifter

from conftest import SHARED, need

TINY = ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100,
                   prediction_type="sample")
THREE_DHP = SHARED / "3dhp"


def test_score_hand_case():
    gt = np.zeros((2, 17, 3))
    hyps = np.zeros((2, 3, 17, 3))
    hyps[0, :, :, 0] = np.array([10.0, 20.0, 60.0])[:, None]  # frame 0: x errors 10, 20, 60 at every joint
    hyps[1, :, :, 0] = np.array([5.0, 5.0, 5.0])[:, None]
    res = score(hyps, gt, np.array(["a", "b"]), metrics=("mpjpe", "pck"))
    assert res["mpjpe"]["average"]["a"] == pytest.approx(30.0)
    assert res["mpjpe"]["median"]["a"] == pytest.approx(20.0)
    assert res["mpjpe"]["best_pose"]["a"] == pytest.approx(10.0)
    assert res["mpjpe"]["median"]["b"] == pytest.approx(5.0)
    assert res["mpjpe"]["median"]["mean_over_groups"] == pytest.approx((20.0 + 5.0) / 2)
    assert res["pck"]["median"]["a"] == pytest.approx(1.0)


def test_confidence_curve_known_order():
    gt = np.zeros((4, 17, 3))
    hyps = np.zeros((4, 2, 17, 3))
    for i, (spread, err) in enumerate([(1, 10), (2, 20), (3, 30), (4, 40)]):
        hyps[i, 0, :, 0] = err - spread  # median err, spread grows with the error
        hyps[i, 1, :, 0] = err + spread
    c = confidence_curve(hyps, gt, fractions=np.array([0.25, 0.5, 1.0]))
    assert c["spearman"] == pytest.approx(1.0)
    np.testing.assert_allclose(c["mpjpe_mm"], [10.0, 15.0, 25.0])
    assert c["mpjpe_at_90"] == pytest.approx(np.mean([10, 20, 30, 40][:4]))  # round(0.9 * 4) = 4


def test_h_sweep_scores_the_first_h_hypotheses_of_one_draw():
    # Worked out from the lifter's own hypotheses, outside the sweep: the pose oracle at H is
    # the mean over frames of the lowest per-hypothesis MPJPE among the first H, and the
    # average at H = 1 is that one hypothesis' MPJPE.
    torch.manual_seed(0)
    lifter = Lifter(Config("t", TINY)).eval()
    x = np.random.default_rng(0).normal(scale=0.3, size=(6, 17, 2)).astype(np.float32)
    gt = np.random.default_rng(1).normal(scale=200, size=(6, 17, 3))
    s = sweep_hypotheses(lifter, x, gt, hs=(1, 2, 5, 10), steps=2)
    hyps = lifter.sample_numpy(x, 10, 2, seed=0) * 1000  # the sweep's draw: the same seed
    per = np.linalg.norm(hyps - gt[:, None], axis=-1).mean(-1)  # (frames, H) MPJPE of each hypothesis
    for k, h in enumerate((1, 2, 5, 10)):
        assert s["best_pose"][k] == pytest.approx(per[:, :h].min(1).mean(), rel=1e-6)
        assert s["average"][k] == pytest.approx(np.linalg.norm(hyps[:, :h].mean(1) - gt, axis=-1).mean(), rel=1e-6)
    assert s["average"][0] == pytest.approx(per[:, 0].mean(), rel=1e-6)


def test_framelist_subaction_rule():
    names = {("S11", "phoning", 1): "Phoning 2", ("S11", "phoning", 2): "Phoning 3",
             ("S11", "greeting", 1): "Greeting 2", ("S11", "greeting", 2): "Greeting"}
    refs = [FrameRef("S11", n, a, "54138969", 0) for n, a in
            [("Phoning", "phoning"), ("Phoning 1", "phoning"), ("Greeting", "greeting"), ("Greeting 1", "greeting")]]
    sub = resolve_subactions(refs, names)
    assert sub[("S11", "Greeting")] == 2  # official name
    assert sub[("S11", "Greeting 1")] == 1  # the subaction no official name claims
    assert sub[("S11", "Phoning")] == 1 and sub[("S11", "Phoning 1")] == 2  # by number order


def test_h36ma_coverage(h36m_dir, test_mocap):
    refs = read_framelist(h36m_dir / "h36ma_framelist.txt")
    assert len(refs) == 8740
    rows, report = select(test_mocap, refs)
    assert report["covered"] == len(rows) and report["covered"] + report["missing_frames"] == 8740
    lengths = {(s.subject, s.name): len(s.world) for s in test_mocap.sequences}
    assert all(f < lengths[(sub, seq)] for f, sub, seq in zip(rows.frame, rows.extra["subject"], rows.extra["seq"]))
    # Missing exactly where shared/data/README.md says a file is absent (S9 discussion_1/2,
    # smoking_1/2; S11 sittingdown_1, whose official name is "SittingDown").
    assert set(report["missing_sequences"]) == {"S9 Discussion", "S9 Discussion 1", "S9 Smoking", "S9 Smoking 1",
                                                 "S11 SittingDown"}


def test_3dhp_format_example():
    import h5py
    path = need(THREE_DHP / "annot_data_format_example.mat", "3DHP format example")
    rows = read_annot_mat(path, "TS5")
    with h5py.File(path, "r") as f:
        valid = np.asarray(f["valid_frame"]).ravel().astype(bool)
        a2 = np.asarray(f["annot2"])[:, 0]
        u3 = np.asarray(f["univ_annot3"])[:, 0]
    np.testing.assert_array_equal(rows.extra["valid"], valid)
    np.testing.assert_allclose(rows.keypoints_2d[:, 0], a2[:, 14], rtol=1e-6)  # 3DHP pelvis -> H36M joint 0
    np.testing.assert_allclose(rows.keypoints_2d[:, 10], a2[:, 0], rtol=1e-6)  # head_top -> head
    np.testing.assert_allclose(rows.pose_3d[:, 16], (u3[:, 4] - u3[:, 14]) / 1000, rtol=1e-5, atol=1e-7)
    assert (rows.image_size == [1920, 1080]).all()


def test_3dhp_real_frames_joint_order():
    npz = need(THREE_DHP / "real_frames" / "test_3dhp_test.npz", "3DHP real frames")
    z = np.load(npz)
    cams = pickle.load(open(THREE_DHP / "real_frames" / "cameras_test.pkl", "rb"))
    for i, name in enumerate(z["imgname"]):
        cam = cams[str(name).split("_")[0]]
        err = np.linalg.norm(project(z["S"][i, :, :3], cam["f"].ravel(), cam["c"].ravel()) - z["part"][i, :, :2], axis=-1)
        # The npz's hips (8, 11) and spine (15) are recomputed (unrounded values), not the
        # annotated ones: they land within 3 px; every other joint within 0.5 px.
        assert np.delete(err, [8, 11, 15]).max() < 0.5
        assert err[[8, 11, 15]].max() < 3.0


def test_3dhp_npz_layouts(tmp_path):
    rng = np.random.default_rng(0)
    test = {"TS1": {"data_2d": rng.uniform(0, 2048, (5, 17, 2)), "data_3d": rng.normal(size=(5, 17, 3)) * 300,
                    "valid": np.array([1, 0, 1, 1, 0])}}
    np.savez(tmp_path / "data_test_3dhp.npz", data=test)
    rows = load_3dhp_npz(tmp_path / "data_test_3dhp.npz")
    assert rows.extra["valid"].sum() == 3 and rows.keypoints_2d.shape == (5, 17, 2)
    np.testing.assert_allclose(rows.pose_3d[:, 1], (test["TS1"]["data_3d"][:, 8] - test["TS1"]["data_3d"][:, 14]) / 1000,
                               rtol=1e-5, atol=1e-7)
    train = {("S1", "Seq1"): [{0: {"data_2d": rng.uniform(0, 2048, (4, 17, 2)), "data_3d": rng.normal(size=(4, 17, 3))}}]}
    np.savez(tmp_path / "data_train_3dhp.npz", data=train)
    rows = load_3dhp_npz(tmp_path / "data_train_3dhp.npz")
    assert list(set(rows.group)) == ["S1 Seq1 cam0"] and rows.extra["valid"].all()


def test_generic_npz_cli_scores_with_missing_joints(tmp_path):
    torch.manual_seed(0)
    ckpt = tmp_path / "tiny.safetensors"
    save_weights(Lifter(Config("tiny", TINY)), ckpt)
    rng = np.random.default_rng(0)
    p3d = rng.normal(scale=200, size=(6, 17, 3)) + [0, 0, 4000]
    p3d[:, 9] = np.nan  # a dataset without this joint
    k2d = rng.uniform(300, 700, size=(6, 17, 2))
    np.savez(tmp_path / "mine.npz", k2d=k2d, p3d=p3d, wh=np.array([1000, 1000]), seq=np.array(["a"] * 3 + ["b"] * 3))
    rows = load_generic_npz(tmp_path / "mine.npz")
    assert np.isnan(rows.pose_3d[:, 9]).all() and (rows.pose_3d[:, 0] == 0).all()
    out = tmp_path / "ev"
    res = CliRunner().invoke(main, ["evaluate", "--checkpoint", str(ckpt), "--dataset", "npz", "--data",
                                    str(tmp_path / "mine.npz"), "--out", str(out), "-H", "3", "-K", "2", "--sweeps",
                                    "--sweep-frames", "3"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "results.json").read_text())
    for metric in ("mpjpe", "p_mpjpe", "pck", "auc"):
        assert np.isfinite(doc["scores"][metric]["median"]["mean_over_frames"])
        assert set(doc["scores"][metric]["median"]) == {"a", "b", "mean_over_groups", "mean_over_frames"}
    assert doc["headline_mean"] == "mean_over_frames"
    prov = doc["provenance"]
    assert prov["command"].startswith("snappose3d evaluate --model general --checkpoint ")
    assert "--dataset npz" in prov["command"] and "--hypotheses 3 --steps 2" in prov["command"]
    assert "--sweeps --sweep-frames 3" in prov["command"] and "--twin" not in prov["command"]
    assert prov["models"]["model"]["sha256"] == hashlib.sha256(ckpt.read_bytes()).hexdigest()
    assert prov["models"]["model"]["config"]["model"]["dim"] == 8
    assert prov["data"] == [{"path": str(tmp_path / "mine.npz"), "bytes": (tmp_path / "mine.npz").stat().st_size,
                             "sha256": hashlib.sha256((tmp_path / "mine.npz").read_bytes()).hexdigest()}]
    assert prov["packages"]["numpy"] == np.__version__ and prov["date"].startswith("20")
    for fig in ("confidence.png", "qualitative.png", "ddim_steps.png", "sweep_hypotheses.png", "sweep_steps.png"):
        assert (out / fig).is_file(), fig
    assert "| M |" in (out / "results.md").read_text()
    assert doc["test_flip"] is False and "--no-test-flip" in prov["command"]
    flipped = CliRunner().invoke(main, ["evaluate", "--checkpoint", str(ckpt), "--dataset", "npz", "--data",
                                        str(tmp_path / "mine.npz"), "--out", str(tmp_path / "ev_flip"), "-H", "3",
                                        "-K", "2", "--test-flip"])
    assert flipped.exit_code == 0, flipped.output
    assert json.loads((tmp_path / "ev_flip" / "results.json").read_text())["test_flip"] is True


def test_evaluate_refuses_3d_in_another_unit_and_more_hidden_joints_than_the_model_takes(tmp_path):
    from snappose3d.evaluation.runner import evaluate

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    k2d = rng.uniform(300, 700, size=(6, 17, 2))
    p3d = rng.normal(scale=0.2, size=(6, 17, 3))  # metres: bones of about 0.5 m
    rows = Rows(k2d, p3d, np.tile([1000.0, 1000.0], (6, 1)), np.array(["a"] * 6), np.arange(6))
    lifter = Lifter(Config("tiny", TINY))
    for scale, unit in ((1000, "(millimetres?)"), (1e-3, "must be metres")):
        with pytest.raises(ValueError, match=re.escape(unit)):
            evaluate(lifter, rows.replace(pose_3d=p3d * scale), "npz", hypotheses=2, steps=1)
    masked = Lifter(Config("masked", dataclasses.replace(TINY, visibility=True),
                           TrainConfig(hide_fraction=0.5, hide_max_joints=3)))
    with pytest.raises(ValueError, match="--hidden-joints 4: this model was trained with at most 3"):
        evaluate(masked, rows, "npz", hypotheses=2, steps=1, hidden=(1, 4))


def test_generic_npz_errors(tmp_path):
    np.savez(tmp_path / "bad.npz", k2d=np.zeros((2, 17, 2)), wh=np.array([10, 10]))
    with pytest.raises(ValueError, match="lacks the array 'p3d'"):
        load_generic_npz(tmp_path / "bad.npz")


def test_hidden_joint_sweep_scores_hidden_and_visible_joints():
    """With an oracle lifter that returns the ground truth for visible joints and a pose
    10 mm off for hidden ones, the sweep's numbers follow by hand; the input of every k is
    normalised on that k's visible joints alone."""
    from types import SimpleNamespace

    from snappose3d.camera import normalize_inputs
    from snappose3d.evaluation.sweeps import sweep_hidden

    rng = np.random.default_rng(0)
    gt = rng.normal(size=(50, 17, 3)) * 100
    k2d = rng.uniform(100, 900, size=(50, 17, 2))
    seen = []

    class Oracle:
        config = SimpleNamespace(model=SimpleNamespace(input_norm="person"))

        def sample_numpy(self, x, hypotheses, steps, seed, batch_size=64, progress=None, visible=None):
            seen.append((x, visible))
            out = np.repeat(gt[:, None] / 1000, hypotheses, axis=1)
            if visible is not None:
                out[~np.repeat(visible[:, None], hypotheses, axis=1)] += [0.010, 0, 0]
            return out

    rows = Rows(k2d, gt / 1000, np.full((50, 2), 1000.0), np.full(50, "a"), np.arange(50))
    res = sweep_hidden(Oracle(), rows, gt, (0, 1, 3), hypotheses=2, steps=1)
    np.testing.assert_allclose(res["mpjpe"], [0.0, 10 / 17, 30 / 17], atol=1e-9)
    np.testing.assert_allclose(res["mpjpe_hidden_joints"][1:], [10.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(res["mpjpe_visible_joints"], [0.0, 0.0, 0.0], atol=1e-9)
    assert np.isnan(res["mpjpe_hidden_joints"][0])
    x3, vis3 = seen[-1]
    assert (~vis3).sum(1).tolist() == [3] * 50
    np.testing.assert_allclose(x3, normalize_inputs(k2d, rows.image_size, "person", vis3), atol=1e-6)
    np.testing.assert_allclose(res["spread_visible_joints"], 0.0, atol=1e-9)  # identical hypotheses


def test_evaluate_with_the_test_flip_scores_the_flipped_hypotheses():
    # evaluate(test_flip=True) scores what models.flip_test draws (the twin: the mean of its two
    # poses), records the choice, and refuses the sweeps it does not cover.
    from snappose3d.aggregation import median
    from snappose3d.data.readers.h36m import rows_inputs
    from snappose3d.evaluation.runner import evaluate
    from snappose3d.metrics import MEAN_OVER_FRAMES, mpjpe
    from snappose3d.models.flip_test import sample_with_flip
    from snappose3d.camera import rotate_rows

    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    k2d = rng.uniform(300, 700, size=(6, 17, 2))
    p3d = rng.normal(scale=0.2, size=(6, 17, 3))
    rows = Rows(k2d, p3d, np.tile([1000.0, 1000.0], (6, 1)), np.array(["a"] * 6), np.arange(6))
    lifter, twin = Lifter(Config("tiny", TINY)), Lifter(Config("twin", TINY))
    res = evaluate(lifter, rows, "npz", hypotheses=4, steps=1, seed=3, twin=twin, test_flip=True)
    x, rot = rows_inputs(rows, TINY.input_norm)

    def sampler(model, steps):
        return lambda xs, h, s, vis, mirrored: model.sample_numpy(xs, h, steps, s, 64)

    hyps = rotate_rows(sample_with_flip(sampler(lifter, 1), x, 4, 3), rot) * 1000
    twin_pose = rotate_rows(sample_with_flip(sampler(twin, 1), x, 1, 3)[:, 0], rot) * 1000
    assert res["test_flip"] is True
    assert res["scores"]["mpjpe"]["median"][MEAN_OVER_FRAMES] == pytest.approx(mpjpe(median(hyps), p3d * 1000).mean())
    assert res["scores"]["mpjpe"]["twin"][MEAN_OVER_FRAMES] == pytest.approx(mpjpe(twin_pose, p3d * 1000).mean())
    plain = evaluate(lifter, rows, "npz", hypotheses=4, steps=1, seed=3)
    assert plain["test_flip"] is False and plain["scores"]["mpjpe"]["median"] != res["scores"]["mpjpe"]["median"]
    with pytest.raises(ValueError, match="test-flip"):
        evaluate(lifter, rows, "npz", hypotheses=4, steps=1, sweeps=True, test_flip=True)


def test_evaluate_offers_every_dataset_the_runner_loads():
    # The command line lists its datasets without importing the runner (torch); the two lists agree.
    from snappose3d.evaluation.runner import DATASETS, HEADLINE_MEAN, METRICS

    choices = next(p for p in main.commands["evaluate"].params if p.name == "dataset").type.choices
    assert list(choices) == list(DATASETS)
    assert set(METRICS) == set(HEADLINE_MEAN) == set(DATASETS)
