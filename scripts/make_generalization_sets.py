"""Write the held-out sets of the generalization table as generic npz files (``snappose3d
evaluate --dataset npz``): nothing in them is ever trained on.

(a) ``bandai_heldout.npz``: every 4th frame of the Bandai clips of the held-out contents
    (``bandai.HELD_OUT_CONTENTS``: bow, byebye, dance-short, kick), each retargeted onto a
    new body and seen by a new virtual camera (seeded apart from training), with
    detector-like 2D (the fitted noise at its nominal level: offsets, jitter, gross errors
    and swaps; the joints it flags are hidden, ``visible``);
    Only views with every joint in the image. The clips take the definition mapping fitted
    on the training clips, as in training.
(b) ``real_frames.npz``: the four real Human3.6M frames (S1, S5, S7, S8) and the four real
    MPI-INF-3DHP frames (S4, S8, TS1, TS2) of shared/data, with their true 2D, their 3D and
    their cameras' intrinsics; one ``seq`` per frame, so that every frame is reported.

Usage: python scripts/make_generalization_sets.py --data ../shared/data --out runs/sets
"""
import argparse
import dataclasses
import pickle
from pathlib import Path

import numpy as np

from snappose3d.data.readers.bandai import load_bandai, split_clips, to_h36m
from snappose3d.data.bodies import BodyModel, retarget
from snappose3d.data.readers.h36m import TRAIN_SUBJECTS, H36MMocap, training_poses
from snappose3d.data.synthesis.views import CameraModel, sample_views
from snappose3d.models.config import load_config
from snappose3d.training.trainer import is_validation
from snappose3d.skeleton import convert

SEED = 20261215  # apart from every training seed


def bandai_heldout(data: Path, out: Path, stride: int = 4) -> None:
    synth = load_config("general").synthesis
    mocap = H36MMocap(data / "h36m", subjects=TRAIN_SUBJECTS)
    # The same mapping as training's (trainer.mixed_stream): fitted on the training clips.
    reference = training_poses(mocap, TRAIN_SUBJECTS, exclude=lambda seq: is_validation(seq.subject, seq.name))[::10]
    train_clips, held = split_clips(load_bandai(data / "bandai_motion_1"))
    poses, seq = [], []
    for clip in held:
        p = to_h36m([clip], reference, fit_clips=train_clips)[::stride]
        poses.append(p)
        seq += [clip.content] * len(p)
    world = np.concatenate(poses)
    seq = np.asarray(seq)
    rng = np.random.default_rng(SEED)
    world = retarget(world, BodyModel().sample(rng, len(world)))
    nominal = dataclasses.replace(synth.noise, clean_fraction=0.0, level=(1.0, 1.0), offset_strength=(1.0, 1.0))
    k2d = np.empty((len(world), 17, 2))
    keep = np.zeros(len(world), bool)
    # The npz's keys, each filled from its field of the drawn views.
    source = {"p3d": "pose_3d", "wh": "image_size", "f": "f", "c": "c"}
    fields = {k: np.empty((len(world),) + s) for k, s in (("p3d", (17, 3)), ("wh", (2,)), ("f", (2,)), ("c", (2,)))}
    todo = np.arange(len(world))
    for _ in range(20):  # redraw the camera until every joint is in the image
        v = sample_views(rng, world[todo], CameraModel(**dataclasses.asdict(synth.cameras)))
        ok = v.visible.all(1)
        rows = todo[ok]
        k2d[rows] = v.keypoints_2d[ok]
        for k in fields:
            fields[k][rows] = getattr(v, source[k])[ok]
        keep[rows] = True
        todo = todo[~ok]
        if len(todo) == 0:
            break
    # Joints the noise model flags (half of its gross errors, as a low score would) are hidden.
    noisy, flagged = nominal.apply(rng, k2d[keep], np.ones((keep.sum(), 17), bool))
    np.savez(out / "bandai_heldout.npz", k2d=noisy, visible=flagged, p3d=fields["p3d"][keep] * 1000,
             wh=fields["wh"][keep], f=fields["f"][keep], c=fields["c"][keep], seq=seq[keep])
    print(f"(a) {keep.sum()} frames of {len(held)} held-out clips -> {out / 'bandai_heldout.npz'}")


def frame_size(image: Path, cam: dict) -> tuple[float, float]:
    """(width, height) of the frame from its file, which is what its pixels mean; a calibration
    file that says otherwise (3DHP's cameras_train.pkl gives h = 204 for 2048-pixel frames)
    is reported and overruled."""
    from PIL import Image

    with Image.open(image) as im:
        size = tuple(float(v) for v in im.size)
    if size != (float(cam["w"]), float(cam["h"])):
        print(f"  {image.name}: the image is {size[0]:g} x {size[1]:g} px, its camera file says "
              f"{float(cam['w']):g} x {float(cam['h']):g}: using the image's")
    return size


def real_frames(data: Path, out: Path) -> None:
    k2d, p3d, wh, f, c, seq = [], [], [], [], [], []
    with open(data / "h36m" / "cameras.pkl", "rb") as fh:
        h36m_cams = pickle.load(fh)
    with np.load(data / "h36m" / "real_frames" / "test_h36m_body3d.npz") as z:
        for name, part, s in zip(z["imgname"], z["part"], z["S"]):
            stem = Path(str(name)).stem  # S1_Directions_1.54138969_000001
            subject, camera = stem.split("_")[0], stem.split(".")[1].split("_")[0]
            cam = h36m_cams[(subject, camera)]
            k2d.append(part[:, :2]), p3d.append(s[:, :3] * 1000)
            wh.append(frame_size(data / "h36m" / "real_frames" / f"{stem}.jpg", cam))
            f.append(np.ravel(cam["f"])), c.append(np.ravel(cam["c"])), seq.append(f"h36m {stem}")
    for split in ("train", "test"):
        with open(data / "3dhp" / "real_frames" / f"cameras_{split}.pkl", "rb") as fh:
            cams = pickle.load(fh)
        with np.load(data / "3dhp" / "real_frames" / f"test_3dhp_{split}.npz") as z:
            for name, part, s in zip(z["imgname"], z["part"], z["S"]):
                stem = Path(str(name)).stem  # S4_Seq2_Cam0_001033 or TS1_002001
                cam = cams["_".join(stem.split("_")[:-1])]
                k2d.append(convert(part[:, :2], "3dhp")), p3d.append(convert(s[:, :3], "3dhp") * 1000)
                wh.append(frame_size(data / "3dhp" / "real_frames" / f"{stem}.jpg", cam))
                f.append(np.ravel(cam["f"])), c.append(np.ravel(cam["c"]))
                seq.append(f"3dhp {stem}")
    np.savez(out / "real_frames.npz", k2d=np.asarray(k2d, float), p3d=np.asarray(p3d, float),
             wh=np.asarray(wh, float), f=np.asarray(f, float), c=np.asarray(c, float), seq=np.asarray(seq))
    print(f"(b) {len(seq)} real frames -> {out / 'real_frames.npz'}")


def real_frames_mediapipe(data: Path, out: Path) -> None:
    """(b') The same real frames with MediaPipe's 2D as the input (hidden below a score of 0.5)
    and MediaPipe's world landmarks as a baseline; 3D scored on the 14 joints both define alike."""
    from snappose3d.data.readers.pose2sim import MAX_HIDDEN, MIN_SCORE, SHARED_JOINTS
    from snappose3d.inference.detection.mediapipe_reference import MediaPipeLandmarks
    from snappose3d.data.readers.images import read_image
    from snappose3d.skeleton import convert_scores

    ref = dict(np.load(out / "real_frames.npz"))
    detector = MediaPipeLandmarks(max_people=2)
    folders = {"h36m": data / "h36m" / "real_frames", "3dhp": data / "3dhp" / "real_frames"}
    keep, k2d, vis, base = [], [], [], []
    for i, name in enumerate(ref["seq"]):
        source, stem = str(name).split(" ")
        people = detector(read_image(folders[source] / f"{stem}.jpg"))
        if not people:
            print(f"  MediaPipe finds no one in {name}: left out")
            continue
        pelvis = ref["k2d"][i, 0]  # the person nearest the true pelvis
        person = min(people, key=lambda p: np.linalg.norm(p.image[23:25].mean(0) - pelvis))
        w, h = ref["wh"][i]
        inside = (person.image >= 0).all(-1) & (person.image[:, 0] < w) & (person.image[:, 1] < h)
        seen = convert_scores(np.where(inside, person.visibility, 0.0), "mediapipe") >= MIN_SCORE
        if (~seen).sum() > MAX_HIDDEN:
            print(f"  MediaPipe scores {(~seen).sum()} of 17 joints below {MIN_SCORE} in {name}: left out")
            continue
        keep.append(i), k2d.append(convert(person.image, "mediapipe")), vis.append(seen)
        base.append(convert(person.world, "mediapipe") * 1000)
    detector.close()
    p3d = np.asarray(ref["p3d"], dtype=np.float64)[keep]
    shared = np.zeros(17, bool)
    shared[list(SHARED_JOINTS)] = True
    p3d[:, ~shared] = np.nan
    np.savez(out / "real_frames_mediapipe.npz", k2d=np.asarray(k2d), visible=np.asarray(vis), p3d=p3d,
             baseline_3d=np.asarray(base), wh=ref["wh"][keep], f=ref["f"][keep], c=ref["c"][keep],
             seq=ref["seq"][keep])
    print(f"(b') {len(keep)} real frames with MediaPipe 2D -> {out / 'real_frames_mediapipe.npz'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data"))
    ap.add_argument("--out", type=Path, default=Path("runs/sets"))
    opts = ap.parse_args()
    opts.out.mkdir(parents=True, exist_ok=True)
    bandai_heldout(opts.data, opts.out)
    real_frames(opts.data, opts.out)
    real_frames_mediapipe(opts.data, opts.out)


if __name__ == "__main__":
    main()
