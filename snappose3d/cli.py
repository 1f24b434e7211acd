"""The ``snappose3d`` command line."""
from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

import click

from .inference import (DEFAULT_BATCH_FRAMES, DEFAULT_EXPORT_MIN_FRAMES, DEFAULT_HYPOTHESES, DEFAULT_MAX_PEOPLE,
                        DEFAULT_MODEL, DEFAULT_STEPS, SHIPPED_MODELS)
from .skeleton import NUM_JOINTS, VISIBLE_THRESHOLD


def _sampling_options(command):
    """-H, -K, --seed and --test-flip with the inference defaults, shared by demo, lift and predict."""
    for option in reversed([
        click.option("--hypotheses", "-H", type=click.IntRange(min=1), default=DEFAULT_HYPOTHESES, show_default=True),
        click.option("--steps", "-K", type=click.IntRange(min=1), default=DEFAULT_STEPS, show_default=True,
                     help="DDIM steps (the paper uses 20; 2 is as accurate for the shipped model and 10x faster)."),
        click.option("--seed", type=int, default=0, show_default=True),
        click.option("--test-flip/--no-test-flip", default=True, show_default=True,
                     help="Half the hypotheses from the mirror image of the 2D, mirrored back (a little more "
                          "accurate, and their spread a better confidence)."),
    ]):
        command = option(command)
    return command


def _model_option(command):
    """--model: a shipped model by name, for the commands that run one (a --checkpoint overrides it)."""
    return click.option("--model", type=click.Choice(SHIPPED_MODELS), default=DEFAULT_MODEL, show_default=True,
                        help="The shipped model (the README says which to choose); --checkpoint runs a file "
                             "instead.")(command)


def _command_line() -> list[str]:
    """The running command as argv with every option's value, defaults included: what a
    results file records as the command that made it."""
    ctx = click.get_current_context()
    argv = ["snappose3d", ctx.info_name]
    for param in ctx.command.params:
        value = ctx.params.get(param.name)
        if isinstance(param, click.Argument):
            argv += [str(v) for v in value] if isinstance(value, (list, tuple)) else [str(value)]
            continue
        name = max(param.opts, key=len)  # the long form
        if getattr(param, "multiple", False):
            for v in value or ():
                argv += [name, str(v)]
        elif getattr(param, "is_flag", False):
            if param.secondary_opts:
                argv.append(name if value else max(param.secondary_opts, key=len))
            elif value:
                argv.append(name)
        elif value is not None and value != "":
            argv += [name, str(value)]
    return argv


DATA_FORMATS = ("folder", "videopose3d")


def _data_format_options(command):
    """--data-format, --keypoints and --cameras, shared by train and evaluate."""
    for option in reversed([
        click.option("--data-format", type=click.Choice(DATA_FORMATS), default="folder", show_default=True,
                     help="folder: --data as described there; videopose3d (Human3.6M only): --data is "
                          "VideoPose3D's data_3d_h36m.npz and --keypoints its data_2d_h36m_<name>.npz."),
        click.option("--keypoints", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
                     help="videopose3d: the 2D file, e.g. data_2d_h36m_cpn_ft_h36m_dbb.npz or data_2d_h36m_gt.npz."),
        click.option("--cameras", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
                     help="videopose3d: Human3.6M's cameras.pkl (default: beside --data)."),
    ]):
        command = option(command)
    return command


def _videopose3d_files(data_format: str, keypoints: Path | None, cameras: Path | None) -> None:
    """--keypoints and --cameras belong to --data-format videopose3d, which needs --keypoints."""
    if data_format == "videopose3d" and keypoints is None:
        raise click.BadParameter("--data-format videopose3d needs --keypoints data_2d_h36m_<name>.npz",
                                 param_hint="--keypoints")
    if data_format != "videopose3d" and (keypoints is not None or cameras is not None):
        raise click.BadParameter("--keypoints and --cameras are for --data-format videopose3d",
                                 param_hint="--data-format")


def _terminated(signum, frame) -> None:
    # SIGTERM unwinds like Ctrl-C: temporaries are removed and a video's .partial JSON is kept.
    raise SystemExit(128 + signum)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="snappose3d")
@click.pass_context
def main(ctx: click.Context) -> None:
    """snappose3d: single-frame 3D human pose estimation by diffusion (SnapPose3D)."""
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminated)
        ctx.call_on_close(lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL))


@main.command()
@click.option("--config", "config_name", required=True,
              help="A shipped config by name, one of snappose3d/configs/*.toml (general, general_twin, paper, cpu, ...; "
                   "an unknown name lists them all), or a TOML file.")
@click.option("--data", type=click.Path(path_type=Path), required=True,
              help="train.data = mocap or mixed: the Human3.6M folder (mocap_expmap/, cameras.pkl, metadata.xml, "
                   "expmap_skeleton.json); images: an image dataset in the H36M-Toolbox layout (images/, annot/); "
                   "with --data-format videopose3d: data_3d_h36m.npz.")
@_data_format_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Run folder.")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its state.pt (an error if it has none).")
@click.option("--overwrite", is_flag=True,
              help="Replace the run already in --out (its state, log and checkpoints); without it, or --resume, "
                   "a folder that holds a run is an error.")
@click.option("--cache-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Where the placed mocap is cached (default $SNAPPOSE3D_CACHE or ~/.cache/snappose3d).")
@click.option("--max-iterations", type=click.IntRange(min=1), default=None,
              help="Stop after this many iterations, optimiser updates (smoke runs).")
@click.option("--init", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Fine-tune: start from this checkpoint's weights (new tensors keep their initialisation).")
@click.option("--backbone-weights", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Image models: an official pose-HRNet state dict (e.g. pose_hrnet_w32_256x192.pth) for the backbone.")
@click.option("--bandai", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="train.data = mixed: the Bandai Namco motion folder (default: bandai_motion_1 beside --data).")
@click.option("--device", default="auto", show_default=True,
              help="auto (a GPU if torch sees one, else the CPU), cpu, cuda or cuda:N; under torchrun each process "
                   "takes cuda:LOCAL_RANK.")
def train(config_name: str, data: Path, data_format: str, keypoints: Path | None, cameras: Path | None, out: Path,
          resume: bool, overwrite: bool, cache_dir: Path | None, max_iterations: int | None, init: Path | None,
          backbone_weights: Path | None, bandai: Path | None, device: str) -> None:
    """Train a lifter on Human3.6M's training subjects S1, S5, S6, S7, S8 (the placed mocap,
    or VideoPose3D's files with a detector's 2D) or on an image dataset's train split."""
    from .models.config import load_config
    from .training.trainer import train as run

    _videopose3d_files(data_format, keypoints, cameras)
    if resume and overwrite:
        raise click.ClickException("--resume continues the run in --out, --overwrite replaces it: give one of them")
    try:
        cfg = load_config(config_name)
        run(cfg, data, out, resume=resume, cache_dir=cache_dir, max_iterations=max_iterations, init=init,
            backbone_weights=backbone_weights, bandai=bandai, overwrite=overwrite, device=device,
            keypoints=keypoints, cameras=cameras)
    except (OSError, ValueError) as exc:  # FileNotFoundError, a busy or blocked --out are OSErrors
        raise click.ClickException(str(exc)) from exc


@main.command()
@_model_option
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Diffusion checkpoint (default: the shipped --model).")
@click.option("--twin", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Deterministic twin checkpoint, scored as a row (default: the shipped model's twin, with a "
                   "shipped model).")
@click.option("--dataset", type=click.Choice(["h36m", "h36ma", "3dhp", "npz", "images", "pose2sim", "pose2sim_limbs"]),
              default="h36m", show_default=True)
@click.option("--data", type=click.Path(exists=True, path_type=Path), required=True,
              help="h36m/h36ma: the Human3.6M folder (h36m with --data-format videopose3d: data_3d_h36m.npz); "
                   "3dhp: the folder with TS1..TS6 or a data_*_3dhp.npz; npz: the file; "
                   "images: an image dataset in the H36M-Toolbox layout; pose2sim: the reference npz of "
                   "scripts/pose2sim_reference.py (pose2sim_limbs: the same scored on the limb joints alone, "
                   "its hips being MediaPipe's).")
@_data_format_options
@click.option("--split", default="test", show_default=True, help="images: the annot/h36m_<split>.pkl to score.")
@click.option("--layout", type=click.Choice(["h36m", "3dhp"]), default="h36m", show_default=True,
              help="images: the records' joint order.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for results.json, results.md and the figures.")
@click.option("--hypotheses", "-H", type=click.IntRange(min=1), default=20, show_default=True)
@click.option("--steps", "-K", type=click.IntRange(min=1), default=20, show_default=True)
@click.option("--stride", type=click.IntRange(min=1), default=1, show_default=True, help="Every S-th frame.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--sweeps/--no-sweeps", default=False, show_default=True,
              help="Also sweep H (1..200) and K (1..50) on a random subset of frames.")
@click.option("--sweep-frames", type=click.IntRange(min=1), default=200, show_default=True)
@click.option("--hidden-joints", default="", help="Also score with k random joints hidden, e.g. 1,2,3 (visibility models).")
@click.option("--hidden-baseline", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="With --hidden-joints: also score this model without a mask, hidden joints naively imputed.")
@click.option("--cache-dir", type=click.Path(file_okay=False, path_type=Path), default=None)
@click.option("--device", default="auto", show_default=True,
              help="Where the lifters sample: auto (a GPU if torch sees one, else the CPU), cpu, cuda or cuda:N.")
@click.option("--test-flip/--no-test-flip", default=False, show_default=True,
              help="Half the hypotheses from the mirrored 2D, mirrored back (predict's default; the paper's "
                   "protocol has none).")
def evaluate(model: str, checkpoint: Path | None, twin: Path | None, dataset: str, data: Path, data_format: str,
             keypoints: Path | None, cameras: Path | None, split: str, layout: str, out: Path, hypotheses: int,
             steps: int, stride: int, seed: int, sweeps: bool, sweep_frames: int, hidden_joints: str,
             hidden_baseline: Path | None, cache_dir: Path | None, device: str, test_flip: bool) -> None:
    """Score a lifter: every aggregation, per action or sequence, confidence, figures."""
    from . import provenance
    from .evaluation.runner import check_hidden, evaluate as run, load_rows, markdown, write
    from .files import FolderLock
    from .inference.api import shipped_weights
    from .models.checkpoint import load_lifter
    from .models.device import resolve_device

    _videopose3d_files(data_format, keypoints, cameras)
    try:
        hidden = tuple(int(v) for v in hidden_joints.replace(" ", "").split(",") if v)
    except ValueError as exc:
        raise click.BadParameter(f"a comma-separated list of integers, got {hidden_joints!r}",
                                 param_hint="--hidden-joints") from exc
    if any(not 1 <= k < NUM_JOINTS for k in hidden):
        raise click.BadParameter(f"each count must be between 1 and {NUM_JOINTS - 1}", param_hint="--hidden-joints")
    try:
        dev = resolve_device(device)
        with FolderLock(out):  # one run at a time into --out, taken before the minutes of sampling
            if twin is None and checkpoint is None and shipped_weights(model, twin=True).is_file():
                twin = shipped_weights(model, twin=True)
            checkpoint = checkpoint or shipped_weights(model)
            lifter = load_lifter(checkpoint).to(dev)
            twin_lifter = load_lifter(twin).to(dev) if twin is not None else None
            baseline = load_lifter(hidden_baseline).to(dev) if hidden_baseline is not None else None
            check_hidden(lifter.config, hidden)  # before minutes of reading data
            rows, report, frames = load_rows(dataset, data, stride, cache_dir, split, layout, keypoints=keypoints,
                                             cameras=cameras)
            res = run(lifter, rows, dataset, hypotheses=hypotheses, steps=steps, seed=seed, twin=twin_lifter,
                      sweeps=sweeps, sweep_frames=sweep_frames, out=out, hidden=hidden, hidden_baseline=baseline,
                      frames=frames, test_flip=test_flip)
            models = {role: (path, lf.config.to_dict()) for role, path, lf in
                      (("model", checkpoint, lifter), ("twin", twin, twin_lifter),
                       ("hidden_baseline", hidden_baseline, baseline)) if path is not None}
            files = [data] + [p for p in (keypoints, cameras) if p is not None]
            write(res, report, out, provenance.record(models=models, data=files, argv=_command_line()))
    except (OSError, ValueError) as exc:  # FileNotFoundError, a busy or blocked --out are OSErrors
        raise click.ClickException(str(exc)) from exc
    click.echo(markdown(res, report))
    click.echo(f"wrote {out}/results.json, results.md and figures ({res['frames']} frames, "
               f"{res['seconds_sampling']:.0f} s sampling)")


@main.command("render-synthetic")
@click.option("--data", type=click.Path(exists=True, file_okay=False, path_type=Path), required=True,
              help="The Human3.6M folder (mocap and cameras).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Dataset folder: images/ and annot/h36m_<split>.pkl (H36M-Toolbox layout).")
@click.option("--split", required=True, help="Name of the split, e.g. train, validation, test.")
@click.option("--subjects", required=True, help="Comma-separated subjects, e.g. S1,S5,S6,S7.")
@click.option("--stride", type=click.IntRange(min=1), default=64, show_default=True, help="Every S-th mocap frame.")
@click.option("--scale", type=click.FloatRange(min=0.05, max=1.0), default=0.25, show_default=True,
              help="Image size relative to the real 1000 x 1000 cameras.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--cache-dir", type=click.Path(file_okay=False, path_type=Path), default=None)
def render_synthetic(data: Path, out: Path, split: str, subjects: str, stride: int, scale: float, seed: int,
                     cache_dir: Path | None) -> None:
    """Render Human3.6M mocap through the real cameras as shaded body parts, with annotations."""
    from .data.readers.h36m import TEST_SUBJECTS, TRAIN_SUBJECTS
    from .data.synthesis.render import render_dataset

    names = [v.strip() for v in subjects.split(",") if v.strip()]
    unknown = sorted(set(names) - set(TRAIN_SUBJECTS) - set(TEST_SUBJECTS))
    if not names or unknown:
        raise click.BadParameter(f"Human3.6M subjects such as S1,S9; unknown: {', '.join(unknown) or 'none given'}",
                                 param_hint="--subjects")
    try:
        path = render_dataset(data, out, names, split, stride, scale=scale, seed=seed, cache_dir=cache_dir)
    except (OSError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc
    click.echo(f"wrote {path}")


@main.command()
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("snappose3d_demo"),
              show_default=True, help="Folder for demo.json and demo.png.")
@_model_option
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Checkpoint to use (default: the shipped --model).")
@_sampling_options
def demo(out: Path, model: str, checkpoint: Path | None, hypotheses: int, steps: int, seed: int, test_flip: bool) -> None:
    """Lift the bundled sample (2D of four Human3.6M test frames) and write a JSON and a PNG."""
    import json

    import numpy as np

    from .files import AtomicFile, FolderLock, write_atomic
    from .inference.api import RECORD_UNITS, SnapPose3D
    from .figures import save_panels
    from .metrics import mpjpe

    sample = np.load(Path(__file__).resolve().parent / "assets" / "demo_h36m.npz")
    try:
        with FolderLock(out):
            lifter = SnapPose3D.load(checkpoint or model)
            k2d, sizes, labels = sample["keypoints_2d"], sample["image_size"], [str(s) for s in sample["label"]]
            cams = sample["intrinsics"]  # (4, 4) fx, fy, cx, cy of the real cameras: a crop model uses them
            results = [lifter.lift(k2d[i:i + 1], tuple(sizes[i]), hypotheses=hypotheses, steps=steps, seed=seed,
                                  intrinsics=(cams[i, :2], cams[i, 2:]), test_flip=test_flip)
                       for i in range(len(k2d))]
            pose = np.concatenate([r.pose_3d for r in results])
            hyps = np.concatenate([r.hypotheses for r in results])
            err = mpjpe(pose * 1000, sample["pose_3d"] * 1000)
            frames = [{"label": labels[i], "image_size": sizes[i].tolist(), "keypoints_2d": k2d[i].tolist(),
                       **results[i].record(0), "mpjpe_mm_vs_ground_truth": float(err[i])} for i in range(len(k2d))]
            units = {"keypoints_2d": "px", **RECORD_UNITS, "mpjpe_mm_vs_ground_truth": "mm, against the mocap"}
            doc = {"joint_names": list(results[0].joint_names), "units": units,
                   "hypotheses": hypotheses, "steps": steps, "seed": seed, "test_flip": test_flip, "frames": frames}
            write_atomic(out / "demo.json", json.dumps(doc, indent=1))
            with AtomicFile(out / "demo.png") as tmp:
                save_panels(tmp, k2d, sizes, pose, hyps, sample["pose_3d"], labels)
    except (OSError, ValueError) as exc:  # FileNotFoundError, a busy or blocked --out are OSErrors
        raise click.ClickException(str(exc)) from exc
    for f in frames:
        click.echo(f"{f['label']}: MPJPE {f['mpjpe_mm_vs_ground_truth']:.1f} mm, confidence {f['confidence']:.2e} m^2")
    click.echo(f"wrote {out / 'demo.json'} and {out / 'demo.png'}")


@main.command("lift")
@click.argument("keypoints", type=click.Path(dir_okay=False, exists=True, path_type=Path))
@click.option("--image-size", required=True, metavar="W,H", help="The images' width and height in px.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for pose_3d.npy, joint_std.npy, confidence.npy, root_camera.npy and lift.json.")
@click.option("--layout", default="h36m", show_default=True, help="The keypoints' joint order.")
@_model_option
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Lifter checkpoint (default: the shipped --model).")
@_sampling_options
@click.option("--aggregation", type=click.Choice(["median", "average", "random"]), default="median", show_default=True)
@click.option("--chunk", type=click.IntRange(min=1), default=4096, show_default=True,
              help="Rows lifted at a time: memory is bounded by a chunk.")
@click.option("--hypotheses-out/--no-hypotheses-out", default=False, show_default=True,
              help="Also write hypotheses.npy (N, H, 17, 3): H times the size of pose_3d.")
def lift_command(keypoints: Path, image_size: str, out: Path, layout: str, model: str, checkpoint: Path | None, hypotheses: int,
                 steps: int, seed: int, test_flip: bool, aggregation: str, chunk: int, hypotheses_out: bool) -> None:
    """Lift a large keypoint array (KEYPOINTS: .npy of (N, K, 2 or 3) px, the third value a
    score, read from disk a chunk at a time; or .npz with 'keypoints' and optional 'scores')."""
    from .inference.lift_file import lift_file

    try:
        w, h = (float(v) for v in image_size.split(","))
    except ValueError as exc:
        raise click.BadParameter(f"W,H in px, got {image_size!r}", param_hint="--image-size") from exc
    try:
        summary = lift_file(keypoints, (w, h), out, checkpoint=checkpoint or model, layout=layout, hypotheses=hypotheses,
                            steps=steps, seed=seed, test_flip=test_flip, aggregation=aggregation, chunk_size=chunk,
                            write_hypotheses=hypotheses_out)
    except (OSError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc
    if summary["refused"]:
        click.echo(f"warning: {summary['refused']} row(s) not lifted (NaN; reasons in {out / 'lift.json'})", err=True)
    click.echo(f"{summary['rows']} row(s) lifted into {out}")


@main.command()
@click.option("--onnx", "onnx_path", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Where to write the ONNX model (one denoising step; see the README).")
@_model_option
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Diffusion checkpoint to export (default: the shipped --model).")
def export(onnx_path: Path, model: str, checkpoint: Path | None) -> None:
    """Export a diffusion lifter to ONNX; `SnapPose3D.load(PATH)` and `predict --checkpoint PATH` run it."""
    from .inference.api import shipped_weights
    from .models.export import export_onnx
    from .models.checkpoint import load_lifter

    try:
        path = export_onnx(load_lifter(checkpoint or shipped_weights(model)), onnx_path)
    except (OSError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc
    click.echo(f"wrote {path}")


@main.command()
@click.argument("sources", nargs=-1, required=True, metavar="SOURCE...")
@click.option("--out", type=click.Path(file_okay=False, path_type=str), required=True,
              help="Folder for <name>.json and the pictures (<name>.png per image, <name>.mp4 for a video); "
                   "a folder or SOURCE may be an fsspec URL (s3://, gs://; the cluster extra).")
@click.option("--workers", type=click.IntRange(min=0), default=0, show_default=True,
              help="Several inputs: worker processes (0: one a core); a rerun skips the inputs already done.")
@click.option("--ray", "ray_address", default=None, metavar="auto|HOST:PORT",
              help="Several inputs: one Ray task each on this cluster (pip install 'snappose3d[cluster]'), "
                   "instead of local workers.")
@click.option("--keypoints", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="2D keypoints to use instead of the detector: COCO-style .json or .npz (see the README).")
@click.option("--layout", default=None, help="Keypoint order of --keypoints (default: coco for 17, mediapipe for 33).")
@_model_option
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Lifter checkpoint (default: the shipped --model).")
@_sampling_options
@click.option("--aggregation", type=click.Choice(["median", "average", "random"]), default="median", show_default=True)
@click.option("--max-people", type=click.IntRange(min=1), default=DEFAULT_MAX_PEOPLE, show_default=True,
              help="People looked at per frame; those beyond are counted and said (a warning, the JSON).")
@click.option("--batch-frames", type=click.IntRange(min=1), default=DEFAULT_BATCH_FRAMES, show_default=True,
              help="Video frames lifted together (throughput).")
@click.option("--min-visibility", type=click.FloatRange(0, 1), default=VISIBLE_THRESHOLD, show_default=True,
              help="Joints the detector scores below this are hidden from the lifter (0: every position inside the image).")
@click.option("--pictures/--no-pictures", default=True, show_default=True)
@click.option("--viewer/--no-viewer", default=True, show_default=True, help="Write <name>.html, the 3D viewer.")
@click.option("--intrinsics", default=None, metavar="FX,FY,CX,CY|FILE[#NAME]",
              help="The camera's intrinsics in px, or a JSON/TOML file with fx, fy, cx, cy or a 3 x 3 'matrix' "
                   "(FILE#NAME: its table NAME, e.g. a camera of Pose2Sim's calibration). Without: a 60 degree "
                   "field of view is assumed.")
@click.option("--smooth", type=click.Choice(["offline", "online"]), is_flag=False, flag_value="offline", default=None,
              help="Videos: smooth each person's pose and root over time, driven by the hypotheses' spread "
                   "(--smooth: the whole video; --smooth online: causal, frame by frame).")
@click.option("--export", "export", default="", metavar="bvh,trc,csv",
              help="Also write each person's motion as BVH (Blender), TRC (OpenSim) and/or CSV.")
@click.option("--export-frame", type=click.Choice(["world", "camera"]), default="world", show_default=True,
              help="The motion files' frame: world (the floor at height 0, z up; the camera frame, said, where "
                   "no floor is found) or camera.")
@click.option("--export-min-frames", type=click.IntRange(min=1), default=DEFAULT_EXPORT_MIN_FRAMES, show_default=True,
              help="Videos: a person covering fewer frames is not exported (said in a warning and the JSON).")
def predict(sources: tuple[str, ...], out: str, workers: int, ray_address: str | None, keypoints: Path | None,
            layout: str | None, model: str,
            checkpoint: Path | None, hypotheses: int, steps: int, seed: int, test_flip: bool, aggregation: str,
            max_people: int,
            batch_frames: int, min_visibility: float, pictures: bool, viewer: bool, intrinsics: str | None,
            smooth: str | None, export: str, export_frame: str, export_min_frames: int) -> None:
    """3D poses of the people in SOURCE: an image, a folder of images or a video; or many inputs
    (several SOURCEs, a folder of videos, a glob pattern, a .txt list of paths) on every core."""
    from .files import FolderLock
    from .inference.api import SnapPose3D
    from .inference.detection.detect import BlazePoseDetector, KeypointFile
    from .inference.media import Media
    from .checks import InputError
    from .inference.predict import check_calibration, predict as run

    if layout is not None and keypoints is None:
        raise click.UsageError("--layout names the order of --keypoints; give --keypoints too")
    camera, calibrated = _intrinsics(intrinsics) if intrinsics is not None else (None, None)
    formats = tuple(v for v in export.replace(" ", "").lower().split(",") if v)
    if _many(sources, out):
        if keypoints is not None:
            raise click.UsageError("--keypoints is one input's keypoints: give one SOURCE with it, and local paths")
        _predict_many(sources, out, workers, ray_address, checkpoint or model, max_people, calibrated,
                      dict(hypotheses=hypotheses, steps=steps, seed=seed, test_flip=test_flip, aggregation=aggregation,
                           batch_frames=batch_frames, pictures=pictures, min_visibility=min_visibility,
                           intrinsics=camera, smooth=smooth, export=formats, viewer=viewer,
                           export_frame=export_frame, export_min_frames=export_min_frames))
        return
    source = Path(sources[0])
    try:
        media = Media(source)
        try:
            check_calibration(source, calibrated)
        except InputError as exc:
            raise click.BadParameter(str(exc), param_hint="--intrinsics") from exc
        with FolderLock(out):  # taken first, so that a second run into --out fails at once
            lifter = SnapPose3D.load(checkpoint or model)
            detector = KeypointFile(keypoints, layout) if keypoints else BlazePoseDetector(max_people)
            try:
                summary = run(media, out, lifter, detector, hypotheses=hypotheses, steps=steps, seed=seed,
                              test_flip=test_flip, aggregation=aggregation, batch_frames=batch_frames, pictures=pictures,
                              min_visibility=min_visibility, intrinsics=camera, smooth=smooth, export=formats,
                              viewer=viewer, export_frame=export_frame, export_min_frames=export_min_frames)
            finally:
                detector.close()
    except (OSError, ValueError, RuntimeError) as exc:  # FileNotFoundError is an OSError; LiteRT raises RuntimeError
        raise click.ClickException(str(exc)) from exc
    for note in summary.warnings:
        click.echo(f"warning: {note}", err=True)
    click.echo(f"{summary.frames} frame(s), {summary.people} people found, {summary.lifted} lifted")
    for path in summary.written[:10]:
        click.echo(f"wrote {path}")
    if len(summary.written) > 10:
        click.echo(f"... and {len(summary.written) - 10} more files in {out}")
    if summary.skipped:
        for name, why in summary.skipped:
            click.echo(f"skipped {name}: {why}", err=True)
        raise click.ClickException(f"{len(summary.skipped)} input file(s) could not be read")


def _many(sources: tuple[str, ...], out: str) -> bool:
    """Whether SOURCE... is a batch: several, a list file, a glob pattern, or a folder holding
    videos; or a URL source or --out (a batch's workers copy them in and out)."""
    import glob

    from .inference.batch import LIST_SUFFIXES, VIDEO_SUFFIXES
    from .inference.urls import is_url

    if len(sources) != 1 or is_url(out) or is_url(sources[0]):
        return True
    path = Path(sources[0])
    if path.is_dir():
        return any(p.suffix.lower() in VIDEO_SUFFIXES for p in path.iterdir() if p.is_file())
    return path.suffix.lower() in LIST_SUFFIXES or (not path.exists() and glob.has_magic(sources[0]))


def _predict_many(sources: tuple[str, ...], out: str, workers: int, ray_address: str | None, checkpoint: str | Path,
                  max_people: int, calibrated: tuple[float, float] | None, settings: dict) -> None:
    import functools

    from .inference import batch
    from .inference.api import SnapPose3D
    from .inference.predict import options
    from .inference.urls import location

    try:
        folder = location(out)
        inputs = batch.expand(sources)
        opts = options(**settings)
        identity = SnapPose3D.load(checkpoint).identity  # the same model the workers load, read once here
        make = functools.partial(batch.default_runtime, checkpoint, max_people)
        if ray_address is not None:
            try:
                import ray  # noqa: F401
            except ImportError as exc:
                raise click.UsageError("--ray needs Ray: pip install 'snappose3d[cluster]'") from exc
            summary = batch.run_ray(inputs, folder, opts, make, identity, ray_address, calibrated=calibrated)
        else:
            summary = batch.run(inputs, folder, opts, make, identity, workers, calibrated=calibrated)
    except (OSError, ValueError, RuntimeError) as exc:
        raise click.ClickException(str(exc)) from exc
    click.echo(f"{len(inputs)} input(s): {len(summary.done)} done ({summary.frames} frame(s), {summary.people} people), "
               f"{len(summary.skipped)} skipped (complete, made with the same options), {len(summary.failed)} failed")
    for path, why in summary.failed:
        click.echo(f"failed {path}: {why}", err=True)
    if summary.failed:
        raise click.ClickException(f"{len(summary.failed)} input(s) failed (listed above); a rerun retries them "
                                   "and skips the others")


def _intrinsics(value: str) -> tuple[tuple[tuple[float, float], tuple[float, float]], tuple[float, float] | None]:
    """--intrinsics: "fx,fy,cx,cy" px, or a JSON/TOML file with fx, fy, cx, cy or a 3 x 3 matrix,
    at its top level or in one table (``FILE#TABLE`` picks one of several, e.g. a camera of a
    Pose2Sim calibration); and the (width, height) px the file says it was calibrated for
    (its ``size``, as Pose2Sim writes it), or None."""
    import json

    from . import checks

    if Path(value).is_file():  # a file whose own name holds a "#" is that file
        path, table_name = Path(value), ""
    else:
        name, _, table_name = value.partition("#")
        path = Path(name)
    if path.is_file():
        try:
            if path.suffix.lower() == ".toml":
                from .models.config import tomllib

                doc = tomllib.loads(path.read_text())
            else:
                doc = json.loads(path.read_text())
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise click.BadParameter(f"{path}: not a readable JSON or TOML file ({exc})",
                                     param_hint="--intrinsics") from exc
        tables = {"": doc} if isinstance(doc, dict) else {}
        if isinstance(doc, dict):
            tables.update((k, v) for k, v in doc.items() if isinstance(v, dict))
        cameras = {k: t for k, t in tables.items() if "matrix" in t or all(n in t for n in ("fx", "fy", "cx", "cy"))}
        if table_name:
            if table_name not in cameras:
                raise click.BadParameter(f"{path}: no camera {table_name!r} in it (cameras: "
                                         f"{', '.join(k for k in cameras if k) or 'none'})", param_hint="--intrinsics")
            cameras = {table_name: cameras[table_name]}
        if not cameras:
            raise click.BadParameter(f"{path}: no fx, fy, cx, cy or 'matrix' in it", param_hint="--intrinsics")
        if len(cameras) > 1:  # Pose2Sim's calibration holds every camera: which one filmed this is not ours to guess
            raise click.BadParameter(f"{path} holds {len(cameras)} cameras ({', '.join(cameras)}): pick the one "
                                     f"that filmed this input, as {path}#{next(iter(cameras))}",
                                     param_hint="--intrinsics")
        table = next(iter(cameras.values()))
        camera = table["matrix"] if "matrix" in table else {k: table[k] for k in ("fx", "fy", "cx", "cy")}
        where = f"{path}: "
        try:
            size = None if "size" not in table else tuple(checks.image_sizes(table["size"], 1, "size")[0].tolist())
        except ValueError as exc:
            raise click.BadParameter(f"{path}: {exc}", param_hint="--intrinsics") from exc
    else:
        try:
            fx, fy, cx, cy = (float(v) for v in value.split(","))
        except ValueError as exc:
            raise click.BadParameter(f"four numbers fx,fy,cx,cy (px) or a file, got {value!r}",
                                     param_hint="--intrinsics") from exc
        camera, where, size = ((fx, fy), (cx, cy)), "", None
    try:
        f, c = checks.camera(camera)
    except ValueError as exc:
        raise click.BadParameter(where + str(exc), param_hint="--intrinsics") from exc
    return ((float(f[0]), float(f[1])), (float(c[0]), float(c[1]))), size


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
