"""``snappose3d evaluate``: load a dataset's rows, sample, score, write results and figures.

Writes into the output folder: ``results.json`` (everything), ``results.md`` (the tables),
and, with sweeps, ``sweep_hypotheses.png``, ``sweep_steps.png``; always
``confidence.png``, ``qualitative.png`` and ``ddim_steps.png``.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from .. import aggregation as agg, checks
from .. import figures
from ..camera import rotate_rows
from ..data.readers.h36m import ACTIONS, TEST_SUBJECTS, H36MMocap, rows_inputs
from ..data.rows import Rows
if TYPE_CHECKING:
    from ..data.readers.images import ImageFrames
from ..files import AtomicFile, make_folder, write_atomic
from ..figures import save_panels
from ..metrics import MEAN_OVER_FRAMES, MEAN_OVER_GROUPS
from ..models.lifter import Lifter
from ..skeleton import impute_from_ancestors
from .core import confidence_curve, sample_all, score
from .sweeps import sweep_hidden, sweep_hypotheses, sweep_steps

DATASETS = ("h36m", "h36ma", "3dhp", "npz", "images", "pose2sim", "pose2sim_limbs")
METRICS = {"h36m": ("mpjpe", "p_mpjpe"), "h36ma": ("mpjpe", "p_mpjpe"), "images": ("mpjpe", "p_mpjpe"),
           "3dhp": ("pck", "auc", "mpjpe", "p_mpjpe"), "npz": ("mpjpe", "p_mpjpe", "pck", "auc"),
           "pose2sim": ("p_mpjpe", "mpjpe"), "pose2sim_limbs": ("p_mpjpe", "mpjpe")}
# The overall mean each dataset's literature reports (metrics.per_group): Human3.6M tables
# average the 15 actions; H36MA (Wehrbein et al., Holmquist and Wandt) and MPI-INF-3DHP
# average over frames, as does a dataset of one's own. Both means are always written.
HEADLINE_MEAN = {"h36m": MEAN_OVER_GROUPS, "images": MEAN_OVER_GROUPS, "h36ma": MEAN_OVER_FRAMES,
                 "3dhp": MEAN_OVER_FRAMES, "npz": MEAN_OVER_FRAMES, "pose2sim": MEAN_OVER_FRAMES,
                 "pose2sim_limbs": MEAN_OVER_FRAMES}
TITLES = {"mpjpe": "MPJPE (mm), Protocol 1", "p_mpjpe": "P-MPJPE (mm), Protocol 2",
          "pck": "PCK at 150 mm (%)", "auc": "AUC 0-150 mm (%)"}
ROW_NAMES = {"average": "A", "median": "M", "random": "R", "best_pose": "B", "best_joint": "B-joint",
             "reprojection": "Reprojection", "twin": "Deterministic twin", "baseline_3d": "MediaPipe world landmarks"}


def image_rows(data: str | Path, split: str, layout: str, stride: int = 1) -> tuple[Rows, ImageFrames]:
    """An image dataset's rows (every ``stride``-th of split ``split``; ``group`` the action)
    and the :class:`~snappose3d.data.readers.images.ImageFrames` of the same rows, which an image
    model samples from."""
    from ..data.readers.images import ImageFrames

    frames = ImageFrames(data, split, layout, images=False)
    frames = frames.subset(np.arange(0, len(frames), stride))
    return frames.to_rows(), frames


def load_rows(dataset: str, data: str | Path, stride: int = 1, cache_dir=None, split: str = "test",
              layout: str = "h36m", keypoints: str | Path | None = None,
              cameras: str | Path | None = None) -> tuple[Rows, dict, ImageFrames | None]:
    """The checked :class:`Rows` of a dataset (every ``stride``-th), a report of what was
    loaded and, for ``images``, the :class:`~snappose3d.data.readers.images.ImageFrames` of the same
    rows (None for the other datasets), which an image model samples from. ``keypoints``
    (with ``dataset`` "h36m") reads Human3.6M from VideoPose3D's files instead of the mocap
    folder: ``data`` is then ``data_3d_h36m.npz``, ``keypoints`` a
    ``data_2d_h36m_<name>.npz`` (a detector's 2D or the ground truth's) and ``cameras`` the
    ``cameras.pkl`` (default: beside ``data``); the test subjects S9 and S11, every frame."""
    data = Path(data)
    frames = None
    if keypoints is not None and dataset != "h36m":
        raise ValueError(f"VideoPose3D files (--keypoints) hold Human3.6M: use them with --dataset h36m, not {dataset}")
    if keypoints is not None:
        from ..data.readers.videopose3d import camera_file, load_videopose3d
        cameras = camera_file(data, cameras)
        rows = load_videopose3d(data, keypoints, cameras, subjects=TEST_SUBJECTS)[::stride]
        report = {"stride": stride, "format": "videopose3d", "input_2d": f"{Path(keypoints).name} (every frame of "
                  f"{', '.join(TEST_SUBJECTS)}, all 4 cameras)", "cameras": str(cameras)}
    elif dataset == "images":
        rows, frames = image_rows(data, split, layout, stride)
        report = {"split": split, "layout": layout, "stride": stride, "input_2d": "ground truth 2D of the records"}
    elif dataset in ("h36m", "h36ma"):
        mocap = H36MMocap(data, subjects=TEST_SUBJECTS, cache_dir=cache_dir, progress=True)
        if dataset == "h36m":
            rows, report = mocap.views(TEST_SUBJECTS, stride=stride), {"stride": stride}
        else:
            from ..data.readers.h36ma import read_framelist, select
            rows, report = select(mocap, read_framelist(data / "h36ma_framelist.txt"))
            if rows is None:
                raise ValueError(f"{data}: the mocap holds none of the H36MA frames")
            rows = rows[::stride]
            report["stride"] = stride
        report["input_2d"] = "ground truth: the placed mocap through the real cameras, with distortion"
    elif dataset == "3dhp":
        from ..data.readers.mpi3dhp import load_3dhp_npz, load_3dhp_test
        rows = load_3dhp_npz(data) if data.suffix == ".npz" else load_3dhp_test(data)
        valid = rows.extra["valid"]
        report = {"frames_total": len(rows), "valid_frames": int(valid.sum()),
                  "stride": stride, "input_2d": "ground truth 2D (annot2 / data_2d)",
                  "target": "data_3d of the npz" if data.suffix == ".npz" else "univ_annot3"}
        rows = rows[valid][::stride]
    elif dataset in ("pose2sim", "pose2sim_limbs"):
        from ..data.readers.pose2sim import reference_rows, scored_on
        rows = reference_rows(data)[::stride]
        target = "14 joints both skeletons define alike (spine, thorax and head left out)"
        if dataset == "pose2sim_limbs":  # the reference's hips are MediaPipe's: scored without them
            rows = scored_on(rows)
            target = "the 10 limb joints (knees, ankles, shoulders, elbows, wrists): its hips are MediaPipe's"
        report = {"stride": stride, "input_2d": "MediaPipe Pose (full) in each of the 4 views",
                  "target": "MediaPipe's own landmarks triangulated from the 4 calibrated views (pseudo ground truth), "
                            + target}
    elif dataset == "npz":
        from ..data.readers.generic import load_generic_npz
        rows = load_generic_npz(data)[::stride]
        report = {"stride": stride}
    else:
        raise ValueError(f"unknown dataset {dataset!r}; known: {', '.join(DATASETS)}")
    if len(rows) == 0:
        raise ValueError(f"{data}: no frames to evaluate")
    rows.check(f"{dataset} {data}")  # the checks lift makes, for scoring alike
    report["frames"] = len(rows)
    return rows, report, frames


def check_hidden(config, hidden: tuple[int, ...]) -> None:
    """Refuse ``--hidden-joints`` counts the model cannot lift (before any data is read)."""
    if not hidden:
        return
    if not config.model.visibility:
        raise ValueError("--hidden-joints needs a model trained with a visibility mask (model.visibility)")
    most = max(hidden)
    if most > config.train.hide_max_joints:
        raise ValueError(f"--hidden-joints {most}: this model was trained with at most {config.train.hide_max_joints} "
                         "joints hidden, and lifting refuses more")


def evaluate(lifter: Lifter, rows: Rows, dataset: str, *, hypotheses: int = 20, steps: int = 20, seed: int = 0,
             twin: Lifter | None = None, sweeps: bool = False, sweep_frames: int = 200,
             out: Path | None = None, hidden: tuple[int, ...] = (), hidden_baseline: Lifter | None = None,
             frames=None, test_flip: bool = False) -> dict:
    """Score ``lifter`` (and ``twin``) on ``rows``; with ``out`` also draw the figures.
    ``hidden``: also score with that many random joints hidden (needs a visibility model),
    beside ``hidden_baseline`` fed naively imputed joints. An image model samples
    ``frames`` (the :class:`ImageFrames` of the same rows); sweeps and hidden joints are
    for pose-only models, and the twin is pose-only. ``test_flip``: the model's and the
    twin's scores with half the hypotheses from the mirrored 2D (the twin: the mean of its
    two poses; :mod:`snappose3d.models.flip_test`); pose-only models, and not the sweeps."""
    checks.poses_in_metres("the dataset's 3D poses", rows.pose_3d)
    check_hidden(lifter.config, hidden)
    visible = rows.visible
    if hidden and visible is not None:
        raise ValueError("--hidden-joints draws its own hidden joints: use a dataset without a visibility mask")
    x, rot = rows_inputs(rows, lifter.config.model.input_norm)  # rot: the lifter's frame -> the camera's
    gt = rows.pose_3d.astype(np.float64) * 1000
    metrics = METRICS[dataset]
    image_model = lifter.config.model.uses_image
    if image_model and (frames is None or sweeps or hidden):
        raise ValueError("an image model is evaluated on an image dataset (--dataset images), without sweeps "
                         "or hidden joints")
    if twin is not None and twin.config.model.uses_image:
        raise ValueError("the twin row takes a pose-only twin; this one has the image branch")
    if test_flip and (image_model or sweeps or hidden):
        raise ValueError("--test-flip scores pose-only models, without sweeps or hidden joints")
    t0 = time.perf_counter()
    if image_model:
        from ..models.frames import sample_frames
        hyps = sample_frames(lifter, frames.for_model(lifter.config.model), hypotheses, steps, seed,
                             desc="sampling") * 1000
    else:
        hyps = rotate_rows(sample_all(lifter, x, hypotheses, steps, seed, visible=visible, test_flip=test_flip),
                           rot) * 1000
    seconds = time.perf_counter() - t0
    res = score(hyps, gt, rows.group, metrics, seed=seed, uv=rows.keypoints_2d.astype(np.float64),
                f=rows.f, c=rows.c, visible=visible, k=rows.k, p=rows.p)
    if twin is not None:
        twin_rows, twin_vis = rows, visible
        if visible is not None and not twin.config.model.visibility:  # a twin without a mask: naive imputation
            twin_rows = rows.replace(keypoints_2d=impute_from_ancestors(rows.keypoints_2d, visible), visible=None)
            twin_vis = None
        x_twin, rot_twin = rows_inputs(twin_rows, twin.config.model.input_norm)
        pose = sample_all(twin, x_twin, 1, 1, seed, batch_size=1024, desc="twin", visible=twin_vis,
                          test_flip=test_flip)[:, 0]
        pose = rotate_rows(pose, rot_twin) * 1000
        twin_res = score(pose[:, None], gt, rows.group, metrics, rows=("average",))
        for m in metrics:
            res[m]["twin"] = twin_res[m]["average"]  # the twin's one pose, as the "average" row
    if "baseline_3d" in rows.extra:  # another method's 3D of the same rows (Pose2Sim: MediaPipe's world landmarks)
        base = score(rows.extra["baseline_3d"][:, None] * 1000, gt, rows.group, metrics, rows=("average",))
        for m in metrics:
            res[m]["baseline_3d"] = base[m]["average"]
    results = {"dataset": dataset, "headline_mean": HEADLINE_MEAN[dataset], "hypotheses": hypotheses, "steps": steps,
               "seed": seed, "test_flip": test_flip, "frames": int(len(x)), "seconds_sampling": seconds,
               "seconds_per_frame": seconds / len(x), "scores": res, "confidence": confidence_curve(hyps, gt)}
    sub = np.random.default_rng(seed).choice(len(x), size=min(sweep_frames, len(x)), replace=False)
    gt_model = rotate_rows(gt, np.swapaxes(rot, 1, 2))  # the H and K sweeps score the lifter in its own frame
    if sweeps:
        vis_sub = None if visible is None else visible[sub]
        results["sweep_hypotheses"] = sweep_hypotheses(lifter, x[sub], gt_model[sub], steps=steps, seed=seed,
                                                       visible=vis_sub)
        results["sweep_steps"] = sweep_steps(lifter, x[sub], gt_model[sub], hypotheses=hypotheses, seed=seed,
                                             visible=vis_sub)
    if hidden:
        results["sweep_hidden"] = sweep_hidden(lifter, rows, gt, (0, *hidden), hypotheses, steps, seed, hyps,
                                               hidden_baseline)
    if out is not None:
        _figures(lifter, results, rows, x, hyps / 1000, gt / 1000, hypotheses, steps, seed, Path(out), frames, rot)
    return results


def _figures(lifter, results, rows, x, hyps, gt, hypotheses, steps, seed, out: Path, frames=None, rot=None) -> None:
    make_folder(out)  # each figure is drawn to a temporary name and renamed when complete (AtomicFile)
    with AtomicFile(out / "confidence.png") as tmp:
        figures.plot_confidence(results["confidence"], tmp)
    if "sweep_hypotheses" in results:
        with AtomicFile(out / "sweep_hypotheses.png") as tmp:
            figures.plot_h_sweep(results["sweep_hypotheses"], tmp)
        with AtomicFile(out / "sweep_steps.png") as tmp:
            figures.plot_k_sweep(results["sweep_steps"], tmp)
    order = np.argsort(agg.confidence(hyps))
    picks = [order[0], order[len(order) // 2], order[-1]]  # most, median and least confident
    labels = [f"{lab} confident: {rows.group[i]} frame {rows.frame[i]}"
              for lab, i in zip(("most", "median", "least"), picks)]
    with AtomicFile(out / "qualitative.png") as tmp:
        save_panels(tmp, rows.keypoints_2d[picks], rows.image_size[picks], np.median(hyps[picks], axis=1), hyps[picks],
                    gt[picks], labels)
    inputs = {}
    if frames is not None and lifter.config.model.uses_image:
        from ..models.frames import frame_inputs
        item = frames.for_model(lifter.config.model)[int(picks[1])]
        inputs = {k: v[None] for k, v in frame_inputs(item).items()}
    p = int(picks[1])
    if rows.visible is not None:
        inputs["visible"] = torch.from_numpy(np.asarray(rows.visible[p:p + 1], bool))
    _, traj = lifter.sample(torch.from_numpy(x[p:p + 1]), hypotheses, steps,
                            torch.Generator().manual_seed(seed), return_trajectory=True, **inputs)
    traj = traj[:, 0].numpy() @ (np.eye(3) if rot is None else rot[p])  # back to the camera frame
    with AtomicFile(out / "ddim_steps.png") as tmp:
        figures.plot_ddim_steps(traj, gt[p], tmp)


def markdown(results: dict, report: dict) -> str:
    """Tables laid out like the paper's: one row per aggregation, groups as columns."""
    lines = [f"Dataset `{results['dataset']}`: {results['frames']} frames, H = {results['hypotheses']}, "
             f"K = {results['steps']}, seed {results['seed']}; "
             f"{results['seconds_per_frame'] * 1000:.1f} ms per frame.", ""]
    head = results["headline_mean"]
    other = MEAN_OVER_GROUPS if head == MEAN_OVER_FRAMES else MEAN_OVER_FRAMES
    unit = "actions" if results["dataset"] in ("h36m", "h36ma", "images") else "sequences"
    names = {MEAN_OVER_FRAMES: "all frames", MEAN_OVER_GROUPS: f"mean of {unit}"}
    for metric, table in results["scores"].items():
        present = [g for g in next(iter(table.values())) if g not in (MEAN_OVER_GROUPS, MEAN_OVER_FRAMES)]
        # Human3.6M tables keep the literature's action order; other datasets their own.
        groups = [g for g in ACTIONS if g in present] if results["dataset"] in ("h36m", "h36ma") else present
        scale = 100.0 if metric in ("pck", "auc") else 1.0
        lines += [f"**{TITLES[metric]}**", "",
                  "| | " + " | ".join(groups) + f" | **{names[head]}** | {names[other]} |",
                  "|---|" + "---:|" * (len(groups) + 2)]
        for row, vals in table.items():
            cells = [f"{vals.get(g, float('nan')) * scale:.1f}" for g in groups]
            lines.append(f"| {ROW_NAMES.get(row, row)} | " + " | ".join(cells)
                         + f" | **{vals[head] * scale:.1f}** | {vals[other] * scale:.1f} |")
        lines.append("")
    c = results["confidence"]
    lines += [f"Confidence: Spearman rank correlation with the error {c['spearman']:.2f}; MPJPE (M) of the "
              f"90 % most confident frames {c['mpjpe_at_90']:.1f} mm against {c['mpjpe_at_100']:.1f} mm for all.", ""]
    if "sweep_hypotheses" in results:
        s = results["sweep_hypotheses"]
        lines += ["**MPJPE (mm) against H** (K = %d)" % s["steps"], "", "| H | " + " | ".join(map(str, s["H"])) + " |",
                  "|---|" + "---:|" * len(s["H"])]
        for key, name in (("average", "A"), ("median", "M"), ("best_pose", "B")):
            lines.append(f"| {name} | " + " | ".join(f"{v:.1f}" for v in s[key]) + " |")
        k = results["sweep_steps"]
        lines += ["", "**MPJPE (mm, M) and time against K** (H = %d)" % k["hypotheses"], "",
                  "| K | " + " | ".join(map(str, k["K"])) + " |", "|---|" + "---:|" * len(k["K"]),
                  "| MPJPE | " + " | ".join(f"{v:.1f}" for v in k["median"]) + " |",
                  "| ms/frame | " + " | ".join(f"{v * 1000:.1f}" for v in k["seconds_per_frame"]) + " |", ""]
    if "sweep_hidden" in results:
        s = results["sweep_hidden"]
        lines += [f"**Hidden joints** (k random joints of every frame hidden; M, H = {s['hypotheses']}, "
                  f"K = {s['steps']}; mm)", "", "| hidden joints | " + " | ".join(map(str, s["hidden"])) + " |",
                  "|---|" + "---:|" * len(s["hidden"])]
        for key, name in (("mpjpe", "MPJPE, all joints"), ("p_mpjpe", "P-MPJPE"),
                          ("mpjpe_hidden_joints", "MPJPE of the hidden joints"),
                          ("mpjpe_visible_joints", "MPJPE of the visible joints"),
                          ("spread_hidden_joints", "spread of the hypotheses, hidden joints"),
                          ("spread_visible_joints", "spread of the hypotheses, visible joints"),
                          ("baseline_mpjpe", "baseline: no mask, hidden joints at their nearest visible ancestor")):
            if not s[key]:
                continue
            lines.append(f"| {name} | " + " | ".join("-" if v != v else f"{v:.1f}" for v in s[key]) + " |")
        lines.append("")
    if report:
        lines += ["Data: " + "; ".join(f"{k} {v}" for k, v in report.items()), ""]
    return "\n".join(lines)


def write(results: dict, report: dict, out: str | Path, provenance: dict | None = None) -> None:
    """``results.json`` (with ``provenance``, :func:`snappose3d.provenance.record`) and
    ``results.md``, each renamed into place when complete (write_atomic)."""
    out = make_folder(out)
    doc = {"provenance": provenance, "report": report, **results} if provenance else {"report": report, **results}
    write_atomic(out / "results.json", json.dumps(doc, indent=2, default=str))
    write_atomic(out / "results.md", markdown(results, report))
