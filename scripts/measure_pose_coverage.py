"""Pose coverage: how far each test pose lies from its nearest training pose (issue 23, item 2).

Usage: python scripts/measure_pose_coverage.py --data ../shared/data --out docs/results/coverage \
    [--pose2sim /root/snappose3d_runs/pose2sim/reference.npz] [--no-model] [--stream general,general_coverage]

Training pool, as the ``mixed`` stream of ``snappose3d train --config general`` reads it
(``trainer.mixed_stream``): every placed Human3.6M frame of S1, S5, S6, S7, S8 except S8's
validation sequences (``trainer.is_validation``), and every frame of the Bandai training
clips (the held-out contents left out, ``bandai.split_clips``) mapped by ``bandai.to_h36m``
with the Human3.6M pool's every 10th frame as its reference, as the trainer does. Of these
the pool keeps every ``--pool-stride``-th frame of each sequence and clip (default 5: 10 fps
of Human3.6M, 6 fps of Bandai) and, since training mirrors half its samples (``train.flip``),
the mirror image of each (``skeleton.flip_joints``). Bone lengths are the sources' own (one
skeleton for all of Human3.6M, one rig for Bandai); the training stream draws new bodies
on top, which is why the distance is also given with the bones equalised (below).

Test poses: (a) the Bandai held-out set of ``make_generalization_sets.py`` (every 4th frame
of the held-out contents, each on its own drawn body, camera frame), rebuilt here from its
seed; (b) its 8 real Human3.6M and MPI-INF-3DHP frames; (c) the Pose2Sim triangulated
MediaPipe landmarks (``scripts/pose2sim_reference.py``; skipped with a message when the
file is absent), every person-frame with all 17 converted joints, scored on the 14 joints
both skeletons define alike (``pose2sim.SHARED_JOINTS``), and apart the subset whose limbs
are within ``LIMB_RATIO`` of their person's median length (the others are broken
triangulations rather than poses; this subset stands for Pose2Sim in the least-covered
list); (d) Human3.6M S9/S11, every
``--h36m-stride``-th mocap frame (default 10). The letters are docs/generalization.md's.
And two reference slices of the pool itself, each against the pool without it (the
distance of a pose training does cover, in a new take): Human3.6M ``--reference-subject``
(default S7, every 4th pool frame) and every 5th Bandai training clip.

Distance: for a test pose, the smallest P-MPJPE (mm, ``metrics.procrustes_align``: the
similarity, scale included, that best fits a training pose onto the test pose, reflections
excluded) over the training pool, in the test pose's millimetres, on all 17 joints (14 for
Pose2Sim). So global position, facing and body size are removed; limb proportions are not:
"bones equalised" gives the same distance with both poses first rebuilt with one set of
bone lengths (the Human3.6M skeleton's, ``bodies.retarget``: each bone keeps its
direction), which leaves only the joint angles; it is scaled back to the test pose's own size
(the sum of its bone lengths), so that both read in the same millimetres.

Search (an approximation, checked): every pose is put in a canonical form (root-centred,
turned and scaled onto a fixed template pose, the Procrustes mean of the pool, by the
similarity that fits it best, then centred and scaled to unit norm), a KD-tree
(``scipy.spatial.cKDTree``) on the flattened canonical poses gives each test pose its
``--candidates`` (default 50) nearest training poses, and the exact P-MPJPE against those
candidates is the distance. It can only overestimate the true nearest distance: a random
sample of test poses (``--check`` of each set) is also searched exhaustively, over the whole pool, and
the JSON and Markdown give how often the two agree and by how much they differ. (A
canonical form turned about the vertical only, the hips facing one way, agreed less often in
a trial while this script was written: on 60 S9/S11 poses against the pool without its
mirror images, 68 % at 50 candidates against 95 % for the template.)

With ``--stream`` (configs, comma-separated), each config's own stream is measured too: as
many poses as the pool holds before its mirror images, drawn as that config's training draws
them (``PoseStream.poses``: its pools' weights, rarity weights and pose coverage, before
bodies and cameras), with their mirror images; the distance as is, per set. ``general``'s
stream is the pool's frames drawn at random instead of every ``--pool-stride``-th, so the
widened configs compare with it at the same size.

With the shipped model (``--model``, default the ``general`` checkpoint; ``--no-model``
skips it) the script also lifts (a), (b) and (d) at every ``--model-stride``-th frame (100:
the rows of docs/generalization.md) with the true 2D or (a)'s detector-like 2D, median of
H = 20 hypotheses at K = 2 as the table does, and gives the Spearman correlation between a
pose's coverage distance and the model's P-MPJPE on it, and the model's error by quartile
of the distance. Writes ``OUT/coverage.json`` (with ``provenance``) and ``OUT/coverage.md``.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from snappose3d import provenance
from snappose3d.data.readers.bandai import load_bandai, split_clips, to_h36m
from snappose3d.data.bodies import retarget, torso_frames
from snappose3d.data.readers.h36m import TEST_SUBJECTS, TRAIN_SUBJECTS, H36MMocap, training_poses
from snappose3d.files import write_atomic
from snappose3d.metrics import p_mpjpe, procrustes_align
from snappose3d.skeleton import BONES, JOINT_NAMES, NUM_JOINTS, bone_lengths, convert, flip_joints
from snappose3d.training.trainer import is_validation

sys.path.insert(0, str(Path(__file__).resolve().parent))
import make_generalization_sets as gensets  # noqa: E402  (the held-out sets, from their own script)

ALL_JOINTS = tuple(range(NUM_JOINTS))
THRESHOLDS_MM = (50.0, 100.0)
CHUNK = 20_000  # poses a Procrustes call takes at once
# Thighs, shins, upper arms and forearms, as positions in skeleton.BONES.
LIMB_BONES = [BONES.index(b) for b in ((1, 2), (2, 3), (4, 5), (5, 6), (11, 12), (12, 13), (14, 15), (15, 16))]
LIMB_RATIO = 1.4


@dataclass
class PoseSet:
    """Test poses (N, 17, 3) mm, each with an id and a group (action, content, frame)."""

    key: str
    title: str
    poses: np.ndarray
    ids: list[str]
    groups: np.ndarray
    joints: tuple[int, ...] = ALL_JOINTS
    note: str = ""
    extra: dict = field(default_factory=dict)


@dataclass
class Pool:
    """The training pool: poses (M, 17, 3) mm with an id, the source ("h36m", "bandai"), the
    unit (subject or clip) and whether the pose is a mirror image."""

    poses: np.ndarray
    ids: np.ndarray
    source: np.ndarray
    unit: np.ndarray
    mirrored: np.ndarray
    counts: dict

    def subset(self, keep: np.ndarray) -> "Pool":
        return Pool(self.poses[keep], self.ids[keep], self.source[keep], self.unit[keep], self.mirrored[keep],
                    self.counts)


def training_pool(data: Path, stride: int) -> tuple[Pool, np.ndarray, list, list]:
    """The pool (module docstring), the Human3.6M pool's every 10th frame (the reference of
    ``to_h36m``, as the trainer takes it), and the Bandai training and held-out clips."""
    mocap = H36MMocap(data / "h36m", subjects=TRAIN_SUBJECTS)

    def exclude(seq):
        return is_validation(seq.subject, seq.name)

    h36m = training_poses(mocap, TRAIN_SUBJECTS, exclude=exclude)  # trainer.mixed_stream's "h36m" pool
    seqs = [s for s in mocap.sequences if s.subject in set(TRAIN_SUBJECTS) and not exclude(s)]  # its order
    assert sum(len(s.world) for s in seqs) == len(h36m)
    train_clips, held = split_clips(load_bandai(data / "bandai_motion_1"))
    reference = h36m[::10]
    bandai = to_h36m(train_clips, reference=reference).astype(np.float32)  # trainer.mixed_stream's "bandai" pool
    assert sum(len(c.joints) for c in train_clips) == len(bandai)
    poses, ids, source, unit = [], [], [], []
    for name, pool, parts in (("h36m", h36m, [(s.subject, f"{s.subject} {s.name}", len(s.world)) for s in seqs]),
                              ("bandai", bandai, [(c.name, c.name, len(c.joints)) for c in train_clips])):
        start = 0
        for u, label, n in parts:
            frames = np.arange(0, n, stride)
            poses.append(pool[start + frames])
            ids += [f"{name} {label} frame {f}" for f in frames]
            source += [name] * len(frames)
            unit += [u] * len(frames)
            start += n
    poses = np.concatenate(poses).astype(np.float64) * 1000
    n = len(poses)
    counts = {"h36m_frames": len(h36m), "bandai_frames": len(bandai), "bandai_training_clips": len(train_clips),
              "h36m_sequences": len(seqs), "kept_h36m": int(np.sum(np.asarray(source) == "h36m")),
              "kept_bandai": int(np.sum(np.asarray(source) == "bandai")), "with_mirrors": 2 * n}
    ids = np.asarray(ids)
    pool = Pool(np.concatenate([poses, flip_joints(poses)]), np.concatenate([ids, np.char.add(ids, " (mirrored)")]),
                np.tile(np.asarray(source), 2), np.tile(np.asarray(unit), 2), np.repeat([False, True], n), counts)
    return pool, reference, train_clips, held


def stream_poses(config_name: str, data: Path, n: int, seed: int) -> np.ndarray:
    """(n, 17, 3) mm: poses as ``config_name``'s training stream draws them (``PoseStream.poses``)."""
    from snappose3d.models.config import load_config
    from snappose3d.training.trainer import mixed_stream

    stream = mixed_stream(load_config(config_name), data / "h36m", data / "bandai_motion_1")
    return stream.poses(np.random.default_rng(seed), n) * 1000


# ---------------------------------------------------------------- the search

def make_template(poses: np.ndarray, iterations: int = 3) -> np.ndarray:
    """A Procrustes mean of ``poses`` (17, 3), unit norm: the mean in the torso frame, then
    the mean of the poses aligned onto it, a few times."""
    q = poses - poses[:, :1]
    template = np.matmul(q, torso_frames(q)).mean(0)
    for _ in range(iterations):
        template = template - template.mean(0)
        template /= np.linalg.norm(template)
        template = np.concatenate([procrustes_align(q[i:i + CHUNK], np.broadcast_to(template, q[i:i + CHUNK].shape))
                                   for i in range(0, len(q), CHUNK)]).mean(0)
    template = template - template.mean(0)
    return template / np.linalg.norm(template)


def canonical(poses: np.ndarray, template: np.ndarray, joints: tuple[int, ...]) -> np.ndarray:
    """(N, 17, 3) -> (N, 3 len(joints)): root-centred, fitted onto ``template`` by the best
    similarity, centred and scaled to unit norm, flattened."""
    out = []
    for i in range(0, len(poses), CHUNK):
        p = poses[i:i + CHUNK, list(joints)]
        p = p - poses[i:i + CHUNK, :1]
        a = procrustes_align(p, np.broadcast_to(template[list(joints)], p.shape))
        a = a - a.mean(1, keepdims=True)
        out.append((a / np.linalg.norm(a.reshape(len(a), -1), axis=1)[:, None, None]).reshape(len(a), -1))
    return np.concatenate(out)


def p_mpjpe_onto(candidates: np.ndarray, target: np.ndarray) -> np.ndarray:
    """P-MPJPE of (..., J, 3) ``candidates`` fitted onto ``target`` (broadcast), in target's unit."""
    return p_mpjpe(candidates, np.broadcast_to(target, candidates.shape))


class Nearest:
    """Nearest pool pose by P-MPJPE on ``joints``, among the ``k`` nearest in the canonical space."""

    def __init__(self, pool: np.ndarray, template: np.ndarray, joints: tuple[int, ...], k: int):
        self.pool, self.template, self.joints, self.k = pool, template, tuple(joints), k
        self.tree = cKDTree(canonical(pool, template, self.joints))

    def __call__(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 17, 3) mm -> distance (N,) mm and the pool index of the nearest pose (N,)."""
        _, idx = self.tree.query(canonical(poses, self.template, self.joints), k=self.k)
        idx = idx.reshape(len(poses), -1)
        j = list(self.joints)
        dist, best = np.empty(len(poses)), np.empty(len(poses), int)
        step = max(1, CHUNK // self.k)
        for i in range(0, len(poses), step):
            cand = self.pool[idx[i:i + step]][:, :, j]  # (n, k, J, 3)
            err = p_mpjpe_onto(cand, poses[i:i + step, None][:, :, j])
            pick = np.argmin(err, 1)
            dist[i:i + step] = err[np.arange(len(pick)), pick]
            best[i:i + step] = idx[i:i + step][np.arange(len(pick)), pick]
        return dist, best

    def exhaustive(self, pose: np.ndarray) -> float:
        """The exact nearest distance of one pose, over the whole pool."""
        j = list(self.joints)
        return float(min(np.nanmin(p_mpjpe_onto(self.pool[i:i + CHUNK][:, j], pose[None, j]))
                         for i in range(0, len(self.pool), CHUNK)))


# ---------------------------------------------------------------- the test sets

def bandai_heldout_set(data: Path, sets: Path, reference: np.ndarray, train_clips, held, bones: np.ndarray) -> PoseSet:
    """(a), the npz of ``make_generalization_sets.bandai_heldout`` (its rows follow the
    held-out clips' every 4th frame in order when every row found a camera: checked, each
    row against its source frame with the bones equalised)."""
    gensets.bandai_heldout(data, sets)
    with np.load(sets / "bandai_heldout.npz") as z:
        p3d, seq = z["p3d"].astype(np.float64), z["seq"].astype(str)
    stride = 4
    ids, source = [], []
    for clip in held:
        frames = np.arange(0, len(clip.joints), stride)
        ids += [f"{clip.name} frame {f}" for f in frames]
        source.append(to_h36m([clip], reference, fit_clips=train_clips)[::stride])
    source = np.concatenate(source) * 1000
    if len(source) != len(p3d):
        raise SystemExit(f"(a) has {len(p3d)} rows, the held-out clips {len(source)} frames: some views were "
                         "dropped, so the rows can no longer be named by clip and frame")
    gap = p_mpjpe_onto(retarget(source, bones), retarget(p3d, bones))
    if np.nanmax(gap) > 1.0:
        raise SystemExit(f"(a): a row differs from its source frame by {np.nanmax(gap):.2f} mm (bones equalised)")
    return PoseSet("bandai_heldout", "(a) Bandai held-out", p3d, ids, seq,
                   note=f"{len(p3d)} rows of {len(held)} clips, each on its own body (rebuilt from its seed, npz "
                        f"sha256 {provenance.sha256(sets / 'bandai_heldout.npz')[:12]}); rows match their source "
                        f"frames within {np.nanmax(gap):.3f} mm (bones equalised)",
                   extra={"sha256": provenance.sha256(sets / "bandai_heldout.npz")})


def real_frames_set(data: Path, sets: Path) -> PoseSet:
    """(b), the npz of ``make_generalization_sets.real_frames``."""
    gensets.real_frames(data, sets)
    with np.load(sets / "real_frames.npz") as z:
        p3d, seq = z["p3d"].astype(np.float64), z["seq"].astype(str)
    return PoseSet("real_frames", "(b) real frames", p3d, list(seq), seq,
                   note=f"4 Human3.6M and 4 MPI-INF-3DHP frames (npz sha256 "
                        f"{provenance.sha256(sets / 'real_frames.npz')[:12]}), their subjects' own bones; 3DHP's "
                        "head is the top of the skull. The Human3.6M four are of training subjects (S1, S5, S7, S8): "
                        "the mocap of their sequences is in the pool where the mocap folder has it",
                   extra={"sha256": provenance.sha256(sets / "real_frames.npz")})


def pose2sim_sets(path: Path) -> list[PoseSet]:
    """(c), every person-frame of the triangulated reference with all 17 converted joints; and
    the same without the person-frames where a limb is off its person's median length by more
    than ``LIMB_RATIO`` (a broken triangulation rather than a pose)."""
    from snappose3d.data.readers.pose2sim import SHARED_JOINTS, load_reference

    if not path.is_file():
        print(f"(c) Pose2Sim: {path} not found (scripts/pose2sim_reference.py writes it): skipped")
        return []
    ref = load_reference(path)
    world = convert(ref["world_3d"], "mediapipe") * 1000  # (F, P, 17, 3)
    found = np.isfinite(world).all((-1, -2))
    with np.errstate(invalid="ignore"):
        limbs = bone_lengths(world)[..., LIMB_BONES]  # (F, P, 8)
    ratio = limbs / np.nanmedian(np.where(found[..., None], limbs, np.nan), axis=0, keepdims=True)
    plausible = found & ((ratio >= 1 / LIMB_RATIO) & (ratio <= LIMB_RATIO)).all(-1)
    out = []
    for key, title, ok, note in (
            ("pose2sim", "(c) Pose2Sim", found,
             f"{int(found.sum())} of {found.size} person-frames (2 people, {found.shape[0]} frames) have all 17 "
             "joints; scored on the 14 joints both skeletons define alike (spine, thorax and head left out)"),
            ("pose2sim_plausible", "(c) Pose2Sim, plausible limbs", plausible,
             f"the {int(plausible.sum())} of those whose thighs, shins, upper arms and forearms are all within "
             f"1/{LIMB_RATIO:g} to {LIMB_RATIO:g} times their person's median length (the others are most likely "
             "broken triangulations: a shin or forearm of a metre, say)")):
        f, p = np.nonzero(ok)
        out.append(PoseSet(key, title, world[f, p], [f"frame {a} person {b}" for a, b in zip(ref["frames"][f], p)],
                           np.asarray([f"person {b}" for b in p]), joints=tuple(SHARED_JOINTS), note=note))
    return out


def h36m_test_set(data: Path, stride: int) -> PoseSet:
    """(d), every ``stride``-th frame of each S9/S11 sequence, root-relative world poses."""
    mocap = H36MMocap(data / "h36m", subjects=TEST_SUBJECTS)
    poses, ids, groups, keys = [], [], [], []
    for s in mocap.sequences:
        frames = np.arange(0, len(s.world), stride)
        poses.append(s.world[frames] - s.world[frames, :1])
        ids += [f"{s.subject} {s.name} frame {f}" for f in frames]
        groups += [s.action] * len(frames)
        keys += [(s.subject, s.name, int(f)) for f in frames]
    return PoseSet("h36m_s9_s11", "(d) Human3.6M S9/S11", np.concatenate(poses).astype(np.float64) * 1000, ids,
                   np.asarray(groups), note=f"every {stride}th mocap frame (one skeleton, S1's bones)",
                   extra={"keys": keys})


# ---------------------------------------------------------------- the model (optional)

def model_errors(model: Path, sets: Path, data: Path, stride: int) -> dict:
    """Per-row P-MPJPE (mm) of the shipped model on (a), (b) and (d), as generalization_table.py
    lifts them: median of H = 20 hypotheses at K = 2, seed 0."""
    import torch

    from snappose3d.aggregation import median
    from snappose3d.evaluation.runner import load_rows
    from snappose3d.evaluation.sweeps import lift_rows
    from snappose3d.models.checkpoint import load_lifter

    torch.set_num_threads(1)
    lifter = load_lifter(model)
    out = {"config": lifter.config.to_dict()}
    for key, dataset, path, s in (("bandai_heldout", "npz", sets / "bandai_heldout.npz", 1),
                                  ("real_frames", "npz", sets / "real_frames.npz", 1),
                                  ("h36m_s9_s11", "h36m", data / "h36m", stride)):
        t0 = time.perf_counter()
        rows, _, _ = load_rows(dataset, path, s)
        hyps = lift_rows(lifter, rows, 20, 2, 0, desc=key) * 1000
        err = p_mpjpe_onto(median(hyps), rows.pose_3d.astype(np.float64) * 1000)
        groups = np.asarray(rows.group).astype(str)
        mean_over_groups = float(np.mean([err[groups == g].mean() for g in np.unique(groups)]))
        keys = None
        if dataset == "h36m":
            keys = list(zip(rows.extra["subject"].astype(str), rows.extra["seq"].astype(str),
                            np.asarray(rows.frame).astype(int)))
        out[key] = {"p_mpjpe": err, "keys": keys, "mean_over_groups": mean_over_groups,
                    "seconds": time.perf_counter() - t0}
        print(f"model on {key}: {len(err)} rows, P-MPJPE {mean_over_groups:.1f} mm (mean over groups), "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
    return out


def published_figures(table: Path) -> dict:
    """docs/generalization.md's figures for ``general`` (P-MPJPE M, mean over groups) and the
    sha256 of the set files behind them, from the table's JSON (empty where it is absent)."""
    if not table.is_file():
        return {}
    t = json.loads(table.read_text())
    files = {Path(d["path"]).stem: d.get("sha256") for d in t.get("provenance", {}).get("data", [])}
    sets = t.get("sets", {})
    out = {"bandai_heldout": {"sha256": files.get("bandai_heldout")}, "real_frames": {"sha256": files.get("real_frames")}}
    for ours, theirs in (("bandai_heldout", "a"), ("h36m_s9_s11", "d")):
        v = sets.get(theirs, {}).get("general", {}).get("p_mpjpe_M")
        out.setdefault(ours, {})["p_mpjpe"] = None if v is None else float(v)
    return out


def correlate(coverage: np.ndarray, error: np.ndarray) -> dict:
    from scipy.stats import spearmanr

    q = np.quantile(coverage, [0.25, 0.5, 0.75])
    bins = np.digitize(coverage, q)
    return {"rows": int(len(error)), "spearman": float(spearmanr(coverage, error).statistic),
            "quartile_edges_mm": [float(v) for v in q],
            "model_p_mpjpe_by_quartile": [float(error[bins == b].mean()) for b in range(4)]}


# ---------------------------------------------------------------- summaries

def summary(d: np.ndarray) -> dict:
    out = {"count": int(len(d)), "median": float(np.median(d)), "p75": float(np.percentile(d, 75)),
           "p90": float(np.percentile(d, 90)), "max": float(np.max(d))}
    for t in THRESHOLDS_MM:
        out[f"over_{t:g}"] = float(np.mean(d > t))
    return out


def fmt_pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def markdown(result: dict) -> str:
    sets, prov, st = result["sets"], result["provenance"], result["settings"]
    pool = result["pool"]
    lines = ["# Pose coverage: how far each test pose lies from its nearest training pose", "",
             "Produced by (from the repository root):", "", "```bash", prov["command"], "```", "",
             f"in {result['seconds']:.0f} s on {st['machine']}, {prov['date']}, revision "
             f"{(prov.get('source') or {}).get('commit', '?')[:7]} "
             f"({(prov.get('source') or {}).get('modified_files', '?')} files modified). Figures: `coverage.json`.", "",
             "**What the distance is.** For each test pose, the P-MPJPE (mm) to the training pose nearest to it: the "
             "training pose is fitted onto the test pose by the best similarity (translation, rotation, scale; no "
             "reflection) and the mean joint distance is taken, in the test pose's millimetres. Where the body is, "
             "which way it faces and how tall it is do not count; the limbs' proportions do. *Bones equalised*: the "
             "same with both poses rebuilt with one set of bone lengths (Human3.6M's skeleton, each bone keeping its "
             "direction), so that only the joint angles count, scaled back to the test pose's size. It is the "
             "error a model would make that returned the "
             "nearest training pose exactly: a large distance says the pose is far from anything training shows, a "
             "small one says it is close to something, not that the model gets it right. It measures "
             "the 3D poses only: not the cameras, the 2D or the bodies of the stream.", "",
             f"**Training pool** (as `snappose3d train --config general` reads it, `trainer.mixed_stream`): "
             f"Human3.6M S1, S5, S6, S7, S8 without S8's validation sequences ({pool['h36m_frames']:,} frames, "
             f"{pool['h36m_sequences']} sequences) and the {pool['bandai_training_clips']} Bandai training clips "
             f"({pool['bandai_frames']:,} frames); every {st['pool_stride']}th frame of each sequence and clip "
             f"({pool['kept_h36m']:,} + {pool['kept_bandai']:,}) and their mirror images (training flips half its "
             f"samples): {pool['with_mirrors']:,} poses, the sources' own bones.", "",
             "## Per set", "",
             "Each cell: the poses as they are / with the bones equalised. mm. The sets' letters are "
             "docs/generalization.md's.", "",
             "| set | poses | median | 75th pct | 90th pct | beyond 50 mm | beyond 100 mm |",
             "|---|---:|---:|---:|---:|---:|---:|"]

    def row(title, s):
        a, e = s["as_is"], s["bones_equalised"]
        return (f"| {title} | {a['count']:,} | {a['median']:.1f} / {e['median']:.1f} | {a['p75']:.1f} / "
                f"{e['p75']:.1f} | {a['p90']:.1f} / {e['p90']:.1f} | {fmt_pct(a['over_50'])} / "
                f"{fmt_pct(e['over_50'])} | {fmt_pct(a['over_100'])} / {fmt_pct(e['over_100'])} |")

    for s in sets.values():
        lines.append(row(s["title"], s))
    for s in result["reference"].values():
        lines.append(row(f"*reference*: {s['title']}", s))
    lines += ["", "What each set holds:", ""]
    for s in list(sets.values()) + list(result["reference"].values()):
        lines.append(f"- {s['title']}: {s['note']}")
    for msg in result.get("skipped", []):
        lines.append(f"- {msg}")
    lines += ["", "Where the nearest training pose comes from (as is): share from Human3.6M / Bandai, and mirrored.", "",
              "| set | Human3.6M | Bandai | mirrored |", "|---|---:|---:|---:|"]
    for s in list(sets.values()) + list(result["reference"].values()):
        n = s["nearest_source"]
        lines.append(f"| {s['title']} | {fmt_pct(n['h36m'])} | {fmt_pct(n['bandai'])} | {fmt_pct(n['mirrored'])} |")
    for key, label in (("bandai_heldout", "Bandai content"), ("h36m_s9_s11", "Human3.6M action (S9/S11)")):
        if key not in sets:
            continue
        lines += ["", f"## Per {label}", "", "| | poses | median | 75th pct | 90th pct | beyond 50 mm | beyond 100 mm |",
                  "|---|---:|---:|---:|---:|---:|---:|"]
        for g, s in sets[key]["per_group"].items():
            lines.append(row(g, s))
    if "real_frames" in sets:
        lines += ["", "## The real frames, each", "", "| frame | distance | bones equalised | nearest training pose |"
                  + (" model P-MPJPE |" if "model_p_mpjpe" in sets["real_frames"] else ""),
                  "|---|---:|---:|---|" + ("---:|" if "model_p_mpjpe" in sets["real_frames"] else "")]
        for i, p in enumerate(sets["real_frames"]["poses"]):
            m = sets["real_frames"].get("model_p_mpjpe")
            lines.append(f"| {p['id']} | {p['distance']:.1f} | {p['distance_equalised']:.1f} | {p['nearest']} |"
                         + (f" {m[i]:.1f} |" if m else ""))
    lines += ["", "## The 10 least-covered test poses", "", "| set | pose | distance | bones equalised | nearest training pose |",
              "|---|---|---:|---:|---|"]
    for p in result["least_covered"]:
        lines.append(f"| {p['set']} | {p['id']} | {p['distance']:.1f} | {p['distance_equalised']:.1f} | {p['nearest']} |")
    lines += ["", "(Over every set but the unfiltered Pose2Sim, whose plausible-limbs subset stands for it; per set, "
              "the 10 least covered are in `coverage.json`, `least_covered` of each set.)"]
    if "model" in result:
        m = result["model"]
        lines += ["", "## Coverage against the shipped model's error", "",
                  f"`{m['path']}`, lifted as in docs/generalization.md (median of H = 20 hypotheses, K = 2, seed 0); "
                  f"(a) with its detector-like 2D, (d) every {st['model_stride']}th frame of the 4 cameras with the "
                  "true 2D, one row per camera (the 4 rows of a frame share its distance). Spearman between a row's "
                  "distance and the model's P-MPJPE on it, and the model's mean P-MPJPE in each quartile of the "
                  "distance (lowest first).", "",
                  "| set | rows | model P-MPJPE (mean over groups; generalization.md) | Spearman: as is / bones "
                  "equalised | model P-MPJPE by quartile of the distance (as is), mm | quartile edges, mm |",
                  "|---|---:|---:|---:|---|---|"]
        for key, c in m["sets"].items():
            a, e = c["as_is"], c["bones_equalised"]
            published = "-" if c["published"] is None else f"{c['published']:.1f}"
            lines.append(f"| {sets[key]['title']} | {a['rows']:,} | {c['mean_over_groups']:.1f} ({published}) | "
                         f"{a['spearman']:.2f} / {e['spearman']:.2f} | "
                         + " / ".join(f"{v:.1f}" for v in a["model_p_mpjpe_by_quartile"]) + " | "
                         + " / ".join(f"{v:.1f}" for v in a["quartile_edges_mm"]) + " |")
        lines += ["", m["note"]]
    if result.get("streams"):
        names = list(result["streams"])
        lines += ["", "## The training streams", "",
                  f"Each config's stream: {pool['with_mirrors']:,} poses (the pool's count) drawn as its training draws "
                  "them, with rare poses weighted and changed by its `[synthesis.coverage]`, before bodies and cameras; "
                  "the distance as is. Each cell: median mm / beyond 100 mm.", "",
                  "| set | the pool | " + " | ".join(f"`{n}`" for n in names) + " |",
                  "|---|---:|" + "---:|" * len(names)]
        for key, s in sets.items():
            cells = [f"{s['as_is']['median']:.1f} / {fmt_pct(s['as_is']['over_100'])}"]
            cells += [f"{result['streams'][n][key]['median']:.1f} / {fmt_pct(result['streams'][n][key]['over_100'])}"
                      for n in names]
            lines.append(f"| {s['title']} | " + " | ".join(cells) + " |")
    c = result["approximation_check"]
    lines += ["", "## The search and how far it can be off", "",
              f"Each pose is root-centred, fitted onto a template (the Procrustes mean of the pool) by the best "
              f"similarity, centred and scaled to unit norm; a KD-tree on these vectors (flattened) gives "
              f"{st['candidates']} candidates, and the exact P-MPJPE against them is the distance, so it can only "
              f"be too large. Checked on {c['poses']} test poses drawn at random, up to {st['check']} of each set "
              f"(as is), each searched over the whole pool too: the {st['candidates']} candidates held the true nearest pose for "
              f"{fmt_pct(c['agree'])} of them; the largest overestimate was {c['max_over_mm']:.2f} mm, the mean "
              f"{c['mean_over_mm']:.3f} mm.", "",
              "## Limitations", ""]
    lines += [f"- {note}" for note in result["limitations"]]
    lines += ["", "## Data", ""]
    for d in prov["data"]:
        lines.append(f"- `{d['path']}`" + (f" ({d['files']} files)" if "files" in d else "")
                     + (" (absent)" if d.get("missing") else ""))
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- main

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/coverage"))
    ap.add_argument("--pose2sim", type=Path, default=Path("/root/snappose3d_runs/pose2sim/reference.npz"))
    ap.add_argument("--pool-stride", type=int, default=5, help="every n-th frame of each training sequence and clip")
    ap.add_argument("--h36m-stride", type=int, default=10, help="every n-th frame of each S9/S11 sequence")
    ap.add_argument("--candidates", type=int, default=50, help="KD-tree candidates scored exactly per test pose")
    ap.add_argument("--check", type=int, default=10, help="test poses of each set also searched exhaustively")
    ap.add_argument("--reference-subject", default="S7", choices=TRAIN_SUBJECTS)
    ap.add_argument("--model", type=Path, default=Path("snappose3d/weights/snappose3d_general.safetensors"))
    ap.add_argument("--no-model", dest="use_model", action="store_false", help="skip the model's errors")
    ap.add_argument("--model-stride", type=int, default=100, help="every n-th S9/S11 frame the model lifts")
    ap.add_argument("--stream", default="", help="configs whose training streams are measured too, comma-separated")
    ap.add_argument("--seed", type=int, default=0, help="of the streams' draws")
    ap.add_argument("--generalization", type=Path, default=Path("docs/results/generalization/table.json"),
                    help="the published table, to compare the model's means and the sets' files with")
    args = ap.parse_args()
    if args.use_model and args.model_stride % args.h36m_stride:
        ap.error("--model-stride must be a multiple of --h36m-stride (the lifted frames must have a distance)")
    t_start = time.perf_counter()

    pool, reference, train_clips, held = training_pool(args.data, args.pool_stride)
    print(f"pool: {len(pool.poses):,} poses ({pool.counts}) {time.perf_counter() - t_start:.0f} s", flush=True)
    bones = np.median(bone_lengths(pool.poses[pool.source == "h36m"]), 0)  # the one Human3.6M skeleton, mm
    template = make_template(pool.poses[::10])
    equal_pool = retarget(pool.poses, bones)
    searches: dict = {}

    def search(variant: str, joints: tuple[int, ...]) -> Nearest:
        if (variant, joints) not in searches:
            searches[(variant, joints)] = Nearest(equal_pool if variant == "bones_equalised" else pool.poses,
                                                  template, joints, args.candidates)
        return searches[(variant, joints)]

    skipped = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sets = [bandai_heldout_set(args.data, tmp, reference, train_clips, held, bones), real_frames_set(args.data, tmp)]
        p2s = pose2sim_sets(args.pose2sim)
        if not p2s:
            skipped.append(f"(c) Pose2Sim: `{args.pose2sim}` not found, skipped")
        sets += p2s
        sets.append(h36m_test_set(args.data, args.h36m_stride))
        model = model_errors(args.model, tmp, args.data, args.model_stride) if args.use_model else None

    def measure(s: PoseSet, pool: Pool, finder=search) -> dict:
        out = {"title": s.title, "note": s.note, "joints": [JOINT_NAMES[j] for j in s.joints]}
        per = {}
        # The equalised distance is brought back to the test pose's own size (P-MPJPE scales with the target).
        size = bone_lengths(s.poses).sum(-1) / bones.sum()
        for variant, poses in (("as_is", s.poses), ("bones_equalised", retarget(s.poses, bones))):
            t0 = time.perf_counter()
            dist, idx = finder(variant, s.joints)(poses)
            if variant == "bones_equalised":
                dist = dist * size
            per[variant] = (dist, idx)
            out[variant] = summary(dist)
            print(f"{s.title} ({variant}): {len(dist)} poses, median {np.median(dist):.1f} mm, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
        dist, idx = per["as_is"]
        deq = per["bones_equalised"][0]
        out["nearest_source"] = {"h36m": float(np.mean(pool.source[idx] == "h36m")),
                                 "bandai": float(np.mean(pool.source[idx] == "bandai")),
                                 "mirrored": float(np.mean(pool.mirrored[idx]))}
        groups = np.asarray(s.groups).astype(str)
        if len(np.unique(groups)) < len(groups):
            out["per_group"] = {g: {"as_is": summary(dist[groups == g]), "bones_equalised": summary(deq[groups == g])}
                                for g in sorted(np.unique(groups))}
        order = np.argsort(-dist)
        out["least_covered"] = [{"id": s.ids[i], "distance": float(dist[i]), "distance_equalised": float(deq[i]),
                                 "nearest": str(pool.ids[idx[i]])} for i in order[:10]]
        if len(dist) <= 20:
            out["poses"] = [{"id": s.ids[i], "distance": float(dist[i]), "distance_equalised": float(deq[i]),
                             "nearest": str(pool.ids[idx[i]])} for i in range(len(dist))]
        out["_dist"], out["_deq"], out["_idx"] = dist, deq, idx
        return out

    results = {s.key: measure(s, pool) for s in sets}

    # Reference slices: poses training does cover, each against the pool without it.
    reference_sets = {}
    plain = ~pool.mirrored
    b_clips = [c.name for i, c in enumerate(train_clips) if i % 5 == 0]
    for key, title, held_mask, take in (
            ("h36m_subject", f"Human3.6M {args.reference_subject} against the pool without it",
             (pool.source == "h36m") & (pool.unit == args.reference_subject), 4),
            ("bandai_clips", f"every 5th Bandai training clip ({len(b_clips)}) against the pool without them",
             (pool.source == "bandai") & np.isin(pool.unit, b_clips), 1)):
        rest = pool.subset(~held_mask)
        chosen = np.flatnonzero(held_mask & plain)[::take]
        rest_eq = retarget(rest.poses, bones)
        finders = {"as_is": Nearest(rest.poses, template, ALL_JOINTS, args.candidates),
                   "bones_equalised": Nearest(rest_eq, template, ALL_JOINTS, args.candidates)}
        s = PoseSet(key, title, pool.poses[chosen], list(pool.ids[chosen]), pool.unit[chosen],
                    note=f"{len(chosen):,} pool poses" + (f" (every {take}th)" if take > 1 else "")
                         + f" against the other {len(rest.poses):,}")
        reference_sets[key] = measure(s, rest, lambda variant, joints, f=finders: f[variant])

    streams = {}
    for name in filter(None, args.stream.split(",")):
        poses = stream_poses(name, args.data, int((~pool.mirrored).sum()), args.seed)
        finder = Nearest(np.concatenate([poses, flip_joints(poses)]), template, ALL_JOINTS, args.candidates)
        joint_finders = {}
        streams[name] = {}
        for st in sets:
            if st.joints != ALL_JOINTS:
                joint_finders.setdefault(st.joints, Nearest(finder.pool, template, st.joints, args.candidates))
            dist, _ = (finder if st.joints == ALL_JOINTS else joint_finders[st.joints])(st.poses)
            streams[name][st.key] = summary(dist)
            print(f"stream {name}, {st.title}: median {np.median(dist):.1f} mm", flush=True)

    # How far the KD-tree's candidates can be off: exhaustive search on a random sample of each set.
    rng = np.random.default_rng(0)
    sample = [(s, int(i)) for s in sets if s.key != "pose2sim_plausible"  # a subset of "pose2sim"
              for i in rng.choice(len(s.poses), size=min(args.check, len(s.poses)), replace=False)]
    t0 = time.perf_counter()
    over = np.array([results[s.key]["_dist"][i] - search("as_is", s.joints).exhaustive(s.poses[i]) for s, i in sample])
    check = {"poses": len(sample), "agree": float(np.mean(over < 0.01)) if len(over) else float("nan"),
             "max_over_mm": float(over.max()) if len(over) else float("nan"),
             "mean_over_mm": float(over.mean()) if len(over) else float("nan"),
             "by_set": {k: int(sum(1 for s, _ in sample if s.key == k)) for k in results},
             "seconds": time.perf_counter() - t0}
    print(f"check: {check}", flush=True)

    # The plausible Pose2Sim subset stands for Pose2Sim here, so that broken triangulations do not fill the list.
    everything = [(results[s.key], i) for s in sets if s.key != "pose2sim" or "pose2sim_plausible" not in results
                  for i in range(len(s.poses))]
    worst = sorted(everything, key=lambda r: -r[0]["_dist"][r[1]])[:10]
    least = []
    for r, i in worst:
        s = next(x for x in sets if results[x.key] is r)
        least.append({"set": r["title"], "id": s.ids[i], "distance": float(r["_dist"][i]),
                      "distance_equalised": float(r["_deq"][i]), "nearest": str(pool.ids[r["_idx"][i]])})

    result = {"settings": {"pool_stride": args.pool_stride, "h36m_stride": args.h36m_stride,
                           "candidates": args.candidates, "check": args.check, "reference_subject": args.reference_subject,
                           "bones_mm": [float(v) for v in bones], "model_stride": args.model_stride,
                           "machine": "2 shared CPU cores, one thread (OMP_NUM_THREADS=1)"},
              "pool": pool.counts, "sets": results, "reference": reference_sets, "least_covered": least,
              "approximation_check": check, "skipped": skipped, "streams": streams}
    models = {}
    if model is not None:
        published = published_figures(args.generalization)
        m = {"path": str(args.model), "sets": {}}
        for key in ("bandai_heldout", "h36m_s9_s11"):
            err = model[key]["p_mpjpe"]
            if key == "h36m_s9_s11":
                lookup = {k: i for i, k in enumerate(next(s for s in sets if s.key == key).extra["keys"])}
                rows = np.array([lookup[k] for k in model[key]["keys"]])
            else:
                rows = np.arange(len(err))
            m["sets"][key] = {"as_is": correlate(results[key]["_dist"][rows], err),
                              "bones_equalised": correlate(results[key]["_deq"][rows], err),
                              "mean_over_groups": model[key]["mean_over_groups"],
                              "published": published.get(key, {}).get("p_mpjpe"), "seconds": model[key]["seconds"]}
        results["real_frames"]["model_p_mpjpe"] = [float(v) for v in model["real_frames"]["p_mpjpe"]]
        notes = []
        for key in ("bandai_heldout", "real_frames"):
            ours, theirs = next(s for s in sets if s.key == key).extra["sha256"], published.get(key, {}).get("sha256")
            if theirs:
                notes.append(f"{results[key]['title']}: the npz rebuilt here is "
                             + ("byte for byte the one" if ours == theirs else
                                f"not byte for byte the one (sha256 {ours[:12]} against {theirs[:12]})")
                             + " behind the published table")
        for key, c in m["sets"].items():
            if c["published"] is not None:
                notes.append(f"{results[key]['title']}: the model's mean here differs from the published one by "
                             f"{abs(c['mean_over_groups'] - c['published']):.1e} mm (so the rows agree to rounding)")
        m["note"] = "; ".join(notes) + "." if notes else ""
        result["model"] = m
        models = {"model": (args.model, model["config"])}
    for r in list(results.values()) + list(reference_sets.values()):
        for k in ("_dist", "_deq", "_idx"):
            r.pop(k)
    result["limitations"] = [
        "Proportions: the pool has two skeletons (Human3.6M's one, for every subject, and the Bandai rig), while "
        "training draws a new body for every sample; the distance as is counts a test body's other proportions "
        "as distance ((a), (b) and (c) have other bodies), the bones-equalised one does not.",
        "Joint definitions: 3DHP's head is the top of the skull and its hips and shoulders sit elsewhere; "
        "MediaPipe's (Pose2Sim) differ likewise: part of their distance is definition, not pose. Pose2Sim is "
        "scored on 14 joints, so its millimetres are not quite those of the 17-joint sets.",
        f"The pool keeps every {args.pool_stride}th frame: a test pose between two kept frames is a few mm "
        "farther than from every frame (the reference slices are measured the same way, so compare with them).",
        "3D poses only: how the model does also depends on the 2D (detector noise), the camera and the body, "
        "which this does not measure.",
    ]
    result["seconds"] = time.perf_counter() - t_start
    data = [args.data / "h36m", args.data / "bandai_motion_1", args.data / "h36m" / "real_frames",
            args.data / "3dhp" / "real_frames", args.pose2sim]
    result = {"provenance": provenance.record(models=models, data=data), **result}
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out / "coverage.json", json.dumps(result, indent=1))
    write_atomic(args.out / "coverage.md", markdown(result))
    print(f"wrote {args.out / 'coverage.json'} and {args.out / 'coverage.md'} in {result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
