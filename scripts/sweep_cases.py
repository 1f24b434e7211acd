"""Every entry point, flag and combination, tried as a careful and as a careless user would.

    python scripts/sweep_cases.py --out docs/results/sweep

Inputs are built in a temporary folder from the bundled photo
(``snappose3d/assets/pose2sim_cam03_frame0.jpg``, two people): the photo; a 6-frame video of it
shifted 4 px a frame; a folder of images (two photos, a corrupt .jpg, a text file); keypoint
files of the video (npz and COCO JSON, from one BlazePose run: the right length, shorter,
longer, a person whose scores are all 0, 13 joints); calibrations (good, a 3 x 3 matrix, the
transposed matrix, several cameras, another image size, impossible focal lengths). Cases run
the CLI in-process (click's CliRunner) or call the API, and each says what it expects: ``ok``
or ``refused`` (with a phrase the error must hold). The outcome is judged, not assumed:

* ok: exit 0; every JSON valid against ``predict.schema.json``, with one frame record per
  input frame (and, from a keypoint file, its people); the MP4 / PNG, the viewer and the
  motion files there exactly when asked; no ``.partial`` or temporary file left; the
  warnings the case expects in stderr and the JSON.
* refused: a one-line ``Error:`` (exit 1 or 2), no traceback, and every file the output
  folder held before the run byte for byte as it was (each refusal runs on an empty folder
  and on one holding a finished run).

Anything else is a failure: ``traceback``, ``silently wrong`` (exit 0 but a check above fails,
or a refusal expected), ``data lost`` (a file of an earlier run changed or gone). The table
(case, expected, outcome, detail) goes to ``<out>/results.md`` and ``results.json``; the
exit status is 1 when any case fails.
"""
from __future__ import annotations

import argparse
import itertools
import json
import shutil
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import jsonschema
import numpy as np
from click.testing import CliRunner

from snappose3d.checks import InputError
from snappose3d.cli import main
from snappose3d.files import LOCK_NAME
from snappose3d.inference.api import SnapPose3D
from snappose3d.inference.predict import SCHEMA_PATH

ROOT = Path(__file__).resolve().parents[1]
PHOTO = ROOT / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
FRAMES = 6  # the video's
FAST = ["-H", "2", "-K", "1"]  # sampling options of most cases: the flags are what is swept


@dataclass
class Case:
    name: str
    expect: str  # "ok" or "refused"
    run: Callable[[Path], object]  # out folder -> a click Result, or an API outcome
    phrase: str = ""  # refused: the error holds it
    frames: int | None = None  # ok: frame records each JSON holds
    people: list[int] | None = None  # ok: people in each frame (from a keypoint file)
    files: dict[str, int] = field(default_factory=dict)  # ok: suffix -> count written
    warns: tuple[str, ...] = ()  # ok: phrases stderr must hold
    api: bool = False
    predict_json: bool = True  # ok: its JSON is predict's (schema, frames, warnings)


class Inputs:
    """The sweep's input files, in ``root``."""

    def __init__(self, root: Path):
        self.root = root
        root.mkdir(parents=True, exist_ok=True)
        img = cv2.imread(str(PHOTO))
        self.h, self.w = img.shape[:2]
        self.photo = root / "photo.jpg"
        shutil.copy(PHOTO, self.photo)
        self.video = root / "walk.mp4"
        writer = cv2.VideoWriter(str(self.video), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (self.w, self.h))
        for i in range(FRAMES):
            writer.write(np.roll(img, 4 * i, axis=1))
        writer.release()
        self.folder = root / "images"
        self.folder.mkdir()
        shutil.copy(PHOTO, self.folder / "a.jpg")
        cv2.imwrite(str(self.folder / "b.png"), img[:, ::-1])
        (self.folder / "broken.jpg").write_bytes(b"\xff\xd8\xff not a jpeg")
        (self.folder / "notes.txt").write_text("not an image")
        self.videos = root / "videos"  # a batch: two videos
        self.videos.mkdir()
        shutil.copy(self.video, self.videos / "walk.mp4")
        shutil.copy(self.video, self.videos / "walk_again.mp4")
        (root / "videos.txt").write_text("videos/walk.mp4\nvideos/walk_again.mp4\n")
        (root / "nothing.txt").write_text("hello\n")
        self.good_folder = root / "good_images"
        self.good_folder.mkdir()
        shutil.copy(PHOTO, self.good_folder / "a.jpg")
        cv2.imwrite(str(self.good_folder / "b.png"), img[:, ::-1])
        self.empty_folder = root / "no_images"
        self.empty_folder.mkdir()
        (root / "empty.mp4").write_bytes(b"")
        (root / "text.jpg").write_text("hello")
        self._keypoints()
        self._calibrations()
        self._checkpoints()

    def _keypoints(self) -> None:
        from snappose3d.inference.detection.detect import BlazePoseDetector
        from snappose3d.inference.media import Media

        with BlazePoseDetector() as det:
            found = [det(f.image, f.index, f.name) for f in Media(self.video)]
        self.kp_people = [len(p) for p in found]
        p = max(self.kp_people)
        kp = np.full((FRAMES, p, 17, 3), np.nan)
        for i, people in enumerate(found):
            for k, person in enumerate(people):
                kp[i, k, :, :2], kp[i, k, :, 2] = person.keypoints, person.scores
        self.kp = self.root / "kp.npz"
        np.savez(self.kp, keypoints=kp, layout="h36m")
        np.savez(self.root / "kp_short.npz", keypoints=kp[:4], layout="h36m")
        np.savez(self.root / "kp_long.npz", keypoints=np.concatenate([kp, kp[:3]]), layout="h36m")
        zero = kp.copy()
        zero[:, 0, :, 2] = 0.0
        np.savez(self.root / "kp_zero.npz", keypoints=zero, layout="h36m")
        np.savez(self.root / "kp_13.npz", keypoints=np.zeros((FRAMES, 13, 3)))
        np.savez(self.root / "kp_normalised.npz", keypoints=np.concatenate(
            [kp[..., :2] / [self.w, self.h], kp[..., 2:]], -1), layout="h36m")
        # COCO results of the photo: the video's first frame, in COCO's 17-joint order.
        from snappose3d.skeleton import LAYOUTS
        coco = LAYOUTS["coco"]
        anns = []
        for person in found[0]:
            k = np.zeros((17, 3))
            for j, src in enumerate(coco.sources):  # H36M joint j is COCO joint src[0] alone
                if len(src) == 1:  # (the COCO joints averaged into an H36M one stay unlabelled)
                    k[src[0]] = [*person.keypoints[j], 2]
            anns.append({"image_id": 0, "keypoints": k.ravel().tolist(), "score": 1.0})
        (self.root / "kp_coco.json").write_text(json.dumps(anns))
        dataset = {"images": [{"id": 7, "file_name": "a.jpg"}, {"id": 8, "file_name": "b.png"}],
                   "annotations": [dict(a, image_id=7) for a in anns]}  # b.png: described, no one in it
        (self.root / "kp_coco_dataset.json").write_text(json.dumps(dataset))
        (self.root / "kp_broken.json").write_text("{not json")
        (self.root / "kp.csv").write_text("x,y\n")

    def _calibrations(self) -> None:
        f, cx, cy = 1.2 * self.w, self.w / 2, self.h / 2
        matrix = [[f, 0, cx], [0, f, cy], [0, 0, 1]]
        files = {"cam.json": {"fx": f, "fy": f, "cx": cx, "cy": cy},
                 "matrix.json": {"matrix": matrix},
                 "transposed.json": {"matrix": np.transpose(matrix).tolist()},
                 "tiny_f.json": {"fx": 1e-9, "fy": 1e-9, "cx": cx, "cy": cy},
                 "huge_f.json": {"fx": 1e12, "fy": 1e12, "cx": cx, "cy": cy},
                 "bool_f.json": {"fx": True, "fy": True, "cx": cx, "cy": cy},
                 "other_size.json": {"fx": f, "fy": f, "cx": cx, "cy": cy, "size": [self.w * 2, self.h * 2]}}
        for name, doc in files.items():
            (self.root / name).write_text(json.dumps(doc))
        (self.root / "two.toml").write_text(
            "".join(f'[{n}]\nmatrix = {json.dumps(matrix)}\nsize = [{self.w}, {self.h}]\n' for n in ("cam_a", "cam_b")))
        (self.root / "junk.toml").write_text("[[[")

    def _checkpoints(self) -> None:
        (self.root / "junk.safetensors").write_text("junk")
        (self.root / "junk.onnx").write_bytes(b"\x00" * 64)


def _cli(*args: str) -> Callable[[Path], object]:
    def run(out: Path):
        return CliRunner().invoke(main, ["predict", *args, "--out", str(out)])
    return run


def _files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file() and p.name != LOCK_NAME} \
        if out.is_dir() else {}


def judge(case: Case, out: Path, schema: dict) -> tuple[str, str]:
    """(outcome, detail): outcome "ok", "refused", "traceback", "silently wrong" or "data lost"."""
    before = _files(out)
    try:
        res = case.run(out)
    except Exception as exc:  # an API case's own exception, or a bug
        if case.api and isinstance(exc, InputError):
            res = exc
        else:
            return "traceback", f"{type(exc).__name__}: {exc}"[:200]
    if case.api:
        refused = isinstance(res, InputError)
        text = str(res) if refused else ""
        if refused != (case.expect == "refused"):
            return "silently wrong", f"expected {case.expect}, got {'refusal: ' + text if refused else 'a result'}"
        if refused and case.phrase not in text:
            return "silently wrong", f"refusal without {case.phrase!r}: {text[:150]}"
        if not refused:
            bad = res(case) if callable(res) else ""
            if bad:
                return "silently wrong", bad
        return ("refused" if refused else "ok"), text[:150]
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        return "traceback", "".join(traceback.format_exception(res.exception))[-300:]
    output = res.output
    if "Traceback" in output:
        return "traceback", output[-300:]
    after = _files(out)
    if res.exit_code != 0:
        line = output.strip().splitlines()[-1] if output.strip() else ""
        lost = [n for n, b in before.items() if after.get(n) != b]
        if lost:
            return "data lost", f"{', '.join(lost)} changed by a refused run"
        if case.expect != "refused":
            return "silently wrong", f"expected ok: {line[:150]}"
        if not line.startswith("Error:") or case.phrase not in line:
            return "silently wrong", f"refusal without {case.phrase!r}: {line[:150]}"
        return "refused", line[:150]
    if case.expect == "refused":
        return "silently wrong", "exit 0 where a refusal was expected"
    problems = _check_outputs(case, out, after, output, schema)
    return ("silently wrong", "; ".join(problems)[:200]) if problems else ("ok", output.strip().splitlines()[-1][:150])


def _check_outputs(case: Case, out: Path, after: dict[str, bytes], output: str, schema: dict) -> list[str]:
    problems = []
    docs = [json.loads(after[n]) for n in after if n.endswith(".json")]
    if not docs:
        return ["no JSON written"]
    if not case.predict_json:
        docs = []
    for doc in docs:
        try:
            jsonschema.validate(doc, schema)
        except jsonschema.ValidationError as exc:
            problems.append(f"schema: {exc.message[:80]}")
    if case.frames is not None and sum(len(d["frames"]) for d in docs) != case.frames:
        problems.append(f"{sum(len(d['frames']) for d in docs)} frame records, expected {case.frames}")
    if case.people is not None:
        got = [len(f["people"]) for d in docs for f in d["frames"]]
        if got != case.people[:len(got)]:
            problems.append(f"people per frame {got}, expected {case.people}")
    for suffix, n in case.files.items():
        got = sum(name.endswith(suffix) for name in after)
        if got != n:
            problems.append(f"{got} {suffix} files, expected {n}")
    left = [p.name for p in out.iterdir() if p.name.endswith(".partial") or ".tmp" in p.name]
    if left:
        problems.append(f"left behind: {', '.join(left)}")
    warnings = " ".join(w for d in docs for w in d["warnings"])
    for phrase in case.warns:
        if phrase not in output or phrase not in warnings:
            problems.append(f"warning {phrase!r} missing from stderr or the JSON")
    return problems


def _lift_ok(n: int, shape_h: int) -> Callable:
    def check(res) -> Callable[[Case], str]:
        def verdict(case: Case) -> str:
            if res.pose_3d.shape != (n, 17, 3) or res.hypotheses.shape[:2] != (n, shape_h):
                return f"shapes {res.pose_3d.shape} {res.hypotheses.shape}"
            lifted = np.isfinite(res.pose_3d).all(axis=(1, 2))
            return "" if lifted.all() else "non-finite pose"
        return verdict
    return check


def api_cases(inp: Inputs, model: SnapPose3D) -> list[Case]:
    k = np.load(inp.kp)["keypoints"][0, :1, :, :2]  # (1, 17, 2) px, one person of frame 0
    size = (inp.w, inp.h)
    f = (1.2 * inp.w, 1.2 * inp.w)
    c = (inp.w / 2, inp.h / 2)
    m = [[f[0], 0, c[0]], [0, f[1], c[1]], [0, 0, 1]]

    def lift(n_h: int = 2, **kw) -> Callable[[Path], object]:
        def run(out: Path):
            kw2 = {"hypotheses": n_h, "steps": 1, **kw}
            kp = kw2.pop("keypoints", k)
            wh = kw2.pop("image_size", size)
            res = model.lift(kp, wh, **kw2)
            return _lift_ok(len(np.asarray(kp)), n_h)(res)
        return run

    hidden = np.ones((1, 17), bool)
    hidden[0, [3, 6]] = False
    many_hidden = np.zeros((1, 17), bool)
    nan_k = k.copy()
    nan_k[0, 5] = np.nan
    cases = [
        ("one pose", "ok", lift(), ""), ("20 hypotheses, 20 steps", "ok", lift(20, steps=20), ""),
        ("a batch of 5", "ok", lift(keypoints=np.repeat(k, 5, 0)), ""),
        ("COCO layout", "ok", lift(keypoints=k[:, :17], layout="coco"), ""),
        ("intrinsics as pairs", "ok", lift(intrinsics=(f, c)), ""),
        ("intrinsics as a dict", "ok", lift(intrinsics={"fx": f[0], "fy": f[1], "cx": c[0], "cy": c[1]}), ""),
        ("intrinsics as a 3x3", "ok", lift(intrinsics=m), ""),
        ("reprojection with intrinsics", "ok", lift(aggregation="reprojection", intrinsics=(f, c)), ""),
        ("average", "ok", lift(aggregation="average"), ""), ("random", "ok", lift(aggregation="random"), ""),
        ("scores as visibility", "ok", lift(visible=np.full((1, 17), 0.9)), ""),
        ("images for a pose-only model", "ok", lift(images=np.zeros((inp.h, inp.w, 3), np.uint8)), ""),
        ("an empty batch", "ok", lambda out: (lambda r: lambda case: "" if r.pose_3d.shape == (0, 17, 3) else "shape")(
            model.lift(np.zeros((0, 17, 2)), size, hypotheses=2, steps=1)), ""),
        ("hypotheses 0", "refused", lift(0), "hypotheses"),
        ("steps 0", "refused", lift(steps=0), "steps"),
        ("seed -1", "refused", lift(seed=-1), "seed"),
        ("seed 1.5", "refused", lift(seed=1.5), "seed"),
        ("batch_size 0", "refused", lift(batch_size=0), "batch_size"),
        ("aggregation best_pose", "refused", lift(aggregation="best_pose"), "aggregation"),
        ("reprojection without intrinsics", "refused", lift(aggregation="reprojection"), "needs intrinsics"),
        ("unknown layout", "refused", lift(layout="openpose"), "unknown layout"),
        ("wrong shape", "refused", lift(keypoints=k[:, :, :1]), "shape"),
        ("NaN at a visible joint", "refused", lift(keypoints=nan_k), "NaN"),
        ("normalised coordinates", "refused", lift(keypoints=k / [inp.w, inp.h]), "pixels"),
        ("keypoints far outside the image", "refused", lift(keypoints=k + 5 * inp.w), "outside"),
        ("image size 0", "refused", lift(image_size=(0, inp.h)), "image_size"),
        ("image size negative", "refused", lift(image_size=(inp.w, -1)), "image_size"),
        ("image size NaN", "refused", lift(image_size=(np.nan, inp.h)), "image_size"),
        ("hidden joints on a model that needs all", "refused" if model.max_hidden_joints == 0 else "ok",
         lift(visible=hidden), "needs all 17" if model.max_hidden_joints == 0 else ""),
        ("every joint hidden", "refused", lift(visible=many_hidden), "hidden"),
        ("visible of the wrong shape", "refused", lift(visible=np.ones((2, 17))), "visible"),
        ("visible with NaN", "refused", lift(visible=np.full((1, 17), np.nan)), "visible"),
        ("a transposed intrinsic matrix", "refused", lift(intrinsics=np.transpose(m).tolist()), "[0, 0, 1]"),
        ("focal 1e-9 px", "refused", lift(intrinsics=((1e-9, 1e-9), c)), "field of view"),
        ("focal 1e12 px", "refused", lift(intrinsics=((1e12, 1e12), c)), "field of view"),
        ("booleans as focal lengths", "refused", lift(intrinsics=((True, True), c)), "boolean"),
        ("intrinsics of three numbers", "refused", lift(intrinsics=(1.0, 2.0, 3.0)), "intrinsics"),
        ("a dict missing cy", "refused", lift(intrinsics={"fx": 1.0, "fy": 1.0, "cx": 1.0}), "cy"),
        ("keypoints as strings", "refused", lift(keypoints=np.full((1, 17, 2), "a")), "numeric"),
        ("image size as a list", "ok", lift(image_size=[inp.w, inp.h]), ""),
        ("image size as an array", "ok", lift(image_size=np.array([inp.w, inp.h])), ""),
        ("intrinsics as numpy arrays", "ok", lift(intrinsics=(np.array(f), np.array(c))), ""),
        ("50 hypotheses", "ok", lift(50), ""),
        ("1,000 poses", "ok", lift(keypoints=np.repeat(k, 1000, 0)), ""),
        ("a 3x4 matrix", "refused", lift(intrinsics=[[1.0, 0, 1, 0], [0, 1, 1, 0], [0, 0, 1, 0]]), "intrinsics"),
    ]
    return [Case(f"api: {name}", expect, run, phrase, api=True) for name, expect, run, phrase in cases]


def run_cases(inp: Inputs, model: SnapPose3D) -> list[Case]:
    """Whole runs through the API: the same seed twice, and a video interrupted by Ctrl-C
    in a folder holding an earlier run of it."""
    from snappose3d.inference.detection.detect import KeypointFile
    from snappose3d.inference.media import Media
    from snappose3d.inference.predict import predict

    def twice(batch: int) -> Callable[[Path], object]:
        def run(out: Path):
            docs = []
            for k in range(2):
                predict(Media(inp.video), out / str(k), model, KeypointFile(inp.kp), hypotheses=3, steps=1, seed=5,
                        batch_frames=batch, progress=False)
                docs.append(json.loads((out / str(k) / "walk.json").read_text())["frames"])
            return lambda case: "" if docs[0] == docs[1] else "two runs with one seed differ"
        return run

    class Interrupted:
        dropped = 0

        def __init__(self):
            self.inner = KeypointFile(inp.kp)

        def __call__(self, image, index, name):
            if index == 3:
                raise KeyboardInterrupt
            return self.inner(image, index, name)

    def interrupted(batch: int) -> Callable[[Path], object]:
        def run(out: Path):
            predict(Media(inp.video), out, model, KeypointFile(inp.kp), hypotheses=2, steps=1, progress=False)
            earlier = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
            try:
                predict(Media(inp.video), out, model, Interrupted(), hypotheses=2, steps=1, batch_frames=batch,
                        progress=False)
            except KeyboardInterrupt:
                pass
            else:
                return lambda case: "the interrupt was swallowed"
            changed = [n for n, b in earlier.items() if (out / n).read_bytes() != b]
            partial = json.loads((out / "walk.json.partial").read_text())
            lifted = [f["index"] for f in partial["frames"]]
            expected = list(range(3 // batch * batch))
            return lambda case: (f"{changed} changed by the interrupted run" if changed else
                                 f"the .partial holds frames {lifted}, expected {expected}" if lifted != expected else "")
        return run

    return [Case("api: predict twice with one seed, one frame at a time", "ok", twice(1), api=True),
            Case("api: predict twice with one seed, batches of 3", "ok", twice(3), api=True),
            Case("api: Ctrl-C at frame 3, one frame at a time, over an earlier run", "ok", interrupted(1), api=True),
            Case("api: Ctrl-C at frame 3, batches of 2, over an earlier run", "ok", interrupted(2), api=True)]


def predict_cases(inp: Inputs) -> list[Case]:
    cases: list[Case] = []
    video, kp, photo, folder = str(inp.video), str(inp.kp), str(inp.photo), str(inp.folder)
    tracks = max(inp.kp_people)
    # Every combination of the output flags on the video, from its keypoint file.
    for pictures, viewer, smooth, export, batch in itertools.product(
            (True, False), (True, False), (None, "offline", "online"), ("", "bvh,trc,csv"), ("1", "3")):
        flags = [] if pictures else ["--no-pictures"]
        flags += [] if viewer else ["--no-viewer"]
        flags += ["--smooth", smooth] if smooth else []
        flags += ["--export", export] if export else []
        files = {".json": 1, ".mp4": int(pictures), ".html": int(viewer)}
        if export:
            files.update({".bvh": tracks, ".trc": tracks, ".csv": tracks})
        name = f"video + keypoints, batch {batch}, {' '.join(flags) or 'defaults'}"
        cases.append(Case(name, "ok", _cli(video, "--keypoints", kp, "--batch-frames", batch, *FAST, *flags),
                          frames=FRAMES, people=inp.kp_people, files=files))
    # The detector on the video (every output flag, smoothed or not), the photo and the folder.
    for pictures, viewer, export in itertools.product((True, False), (True, False), ("", "csv")):
        flags = ([] if pictures else ["--no-pictures"]) + ([] if viewer else ["--no-viewer"])
        flags += ["--export", export] if export else []
        label = " ".join(flags) or "defaults"
        files_v = {".json": 1, ".mp4": int(pictures), ".html": int(viewer)}
        for smooth in ([], ["--smooth"], ["--smooth", "online"]):
            cases.append(Case(f"video, detector, {' '.join(flags + smooth) or 'defaults'}", "ok",
                              _cli(video, *FAST, *flags, *smooth), frames=FRAMES, files=files_v))
        files_i = {".json": 1, ".png": int(pictures), ".html": int(viewer)}
        cases.append(Case(f"photo, detector, {label}", "ok", _cli(photo, *FAST, *flags), frames=1, files=files_i))
        # The text file is not an image: not read. The broken JPEG is said, after the others are written.
        cases.append(Case(f"folder (2 images, a broken JPEG, a text file), {label}", "refused",
                          _cli(folder, *FAST, *flags), "1 input file(s) could not be read"))
    good = str(inp.good_folder)
    for pictures, viewer in itertools.product((True, False), (True, False)):
        flags = ([] if pictures else ["--no-pictures"]) + ([] if viewer else ["--no-viewer"])
        cases.append(Case(f"folder of 2 images, {' '.join(flags) or 'defaults'}", "ok", _cli(good, *FAST, *flags),
                          frames=2, files={".json": 2, ".png": 2 * pictures, ".html": 2 * viewer}))
    cases.append(Case("folder + a COCO dataset naming its images", "ok",
                      _cli(good, "--keypoints", str(inp.root / "kp_coco_dataset.json"), *FAST, "--no-viewer"),
                      frames=2, files={".json": 2, ".png": 2}))
    # Many inputs: worker processes, a list file, a glob.
    batch_files = {".json": 2, ".mp4": 2, ".html": 2}
    for name, args in (("a folder of 2 videos, --workers 2", [str(inp.videos), "--workers", "2"]),
                       ("a folder of 2 videos, --workers 1", [str(inp.videos), "--workers", "1"]),
                       ("a list file of 2 videos", [str(inp.root / "videos.txt")]),
                       ("a quoted glob of 2 videos", [str(inp.videos / "*.mp4")]),
                       ("2 videos as 2 SOURCEs, --smooth --export csv", [str(inp.videos / "walk.mp4"),
                                                                        str(inp.videos / "walk_again.mp4"),
                                                                        "--smooth", "--export", "csv"])):
        cases.append(Case(name, "ok", _cli(*args, *FAST), frames=2 * FRAMES, files=batch_files))
    # Sampling options, on the photo's people from the COCO file.
    coco = str(inp.root / "kp_coco.json")
    for h, k, agg in itertools.product(("1", "20"), ("1", "2", "20"), ("median", "average", "random")):
        cases.append(Case(f"photo + COCO keypoints, -H {h} -K {k} --aggregation {agg}", "ok",
                          _cli(photo, "--keypoints", coco, "-H", h, "-K", k, "--aggregation", agg, "--no-viewer"),
                          frames=1, people=[inp.kp_people[0]], files={".json": 1, ".png": 1}))
    cases.append(Case("photo + COCO keypoints, --intrinsics from a file", "ok",
                      _cli(photo, "--keypoints", coco, *FAST, "--intrinsics", str(inp.root / "cam.json")), frames=1,
                      people=[inp.kp_people[0]], files={".json": 1, ".png": 1, ".html": 1}))
    # Seeds, hypotheses and batches on the video.
    for name, flags in (("--seed 3", ["--seed", "3"]), ("-H 1", ["-H", "1"]), ("--batch-frames 6", ["--batch-frames", "6"]),
                        ("--batch-frames 100 (more than its frames)", ["--batch-frames", "100"]),
                        ("--aggregation average --smooth", ["--aggregation", "average", "--smooth"]),
                        ("--aggregation random --smooth online", ["--aggregation", "random", "--smooth", "online"])):
        cases.append(Case(f"video + keypoints, {name}", "ok", _cli(video, "--keypoints", kp, *FAST, *flags),
                          frames=FRAMES, people=inp.kp_people, files={".json": 1, ".mp4": 1, ".html": 1}))
    # Visibility, people limits and intrinsics on the video.
    cal = {"none": [], "numbers": ["--intrinsics", f"{1.2 * inp.w},{1.2 * inp.w},{inp.w / 2},{inp.h / 2}"],
           "file": ["--intrinsics", str(inp.root / "cam.json")], "matrix": ["--intrinsics", str(inp.root / "matrix.json")],
           "a camera of several": ["--intrinsics", f"{inp.root / 'two.toml'}#cam_b"]}
    for vis, (cname, cflags) in itertools.product(("0", "0.5", "1"), cal.items()):
        cases.append(Case(f"video + keypoints, --min-visibility {vis}, intrinsics {cname}", "ok",
                          _cli(video, "--keypoints", kp, *FAST, "--min-visibility", vis, "--no-viewer", *cflags),
                          frames=FRAMES, people=inp.kp_people, files={".json": 1, ".mp4": 1}))
    for n in ("1", "20"):
        dropped = n == "1" and tracks > 1
        cases.append(Case(f"video, detector, --max-people {n}", "ok", _cli(video, *FAST, "--max-people", n, "--no-viewer"),
                          frames=FRAMES, files={".json": 1, ".mp4": 1},
                          warns=("beyond --max-people",) if dropped else ()))
        cases.append(Case(f"photo, detector, --max-people {n}", "ok", _cli(photo, *FAST, "--max-people", n, "--no-viewer"),
                          frames=1, files={".json": 1, ".png": 1}, warns=("beyond --max-people",) if dropped else ()))
    # Keypoint files that do not fit.
    for name, warn in (("kp_short.npz", "have no entry in the keypoint file"),
                       ("kp_long.npz", "match no input frame")):
        for smooth in ([], ["--smooth"], ["--smooth", "online"]):
            cases.append(Case(f"video + {name} {' '.join(smooth)}".strip(), "ok",
                              _cli(video, "--keypoints", str(inp.root / name), *FAST, "--no-viewer", *smooth),
                              frames=FRAMES, files={".json": 1, ".mp4": 1}, warns=(warn,)))
    cases.append(Case("video + a person whose scores are all 0", "ok",
                      _cli(video, "--keypoints", str(inp.root / "kp_zero.npz"), *FAST, "--export", "csv"),
                      frames=FRAMES, people=inp.kp_people, files={".json": 1, ".mp4": 1, ".html": 1}))
    cases.append(Case("video + normalised keypoints (each person refused, with a note)", "ok",
                      _cli(video, "--keypoints", str(inp.root / "kp_normalised.npz"), *FAST),
                      frames=FRAMES, people=inp.kp_people, files={".json": 1, ".mp4": 1, ".html": 1}))
    # Refusals: options, sources, keypoints, calibrations, checkpoints.
    bad = [
        ("-H 0", [photo, "-H", "0"], "hypotheses"), ("-K 0", [photo, "-K", "0"], "steps"),
        ("--seed -1", [photo, "--seed", "-1"], "seed"), ("--batch-frames 0", [video, "--batch-frames", "0"], "batch-frames"),
        ("--min-visibility 2", [photo, "--min-visibility", "2"], "min-visibility"),
        ("--max-people 0", [photo, "--max-people", "0"], "max-people"),
        ("--aggregation best_pose", [photo, "--aggregation", "best_pose"], "aggregation"),
        ("--aggregation reprojection (the API's only)", [photo, "--aggregation", "reprojection"], "is not one of"),
        ("--smooth on a photo", [photo, "--smooth"], "needs a video"),
        ("--smooth online on a folder", [str(inp.good_folder), "--smooth", "online"], "needs a video"),
        ("--smooth sideways", [video, "--smooth", "sideways"], "smooth"),
        ("--export gif", [photo, "--export", "gif"], "unknown export format gif"),
        ("--layout without --keypoints", [photo, "--layout", "coco"], "give --keypoints too"),
        ("a missing source", [str(inp.root / "absent.jpg")], "absent.jpg"),
        ("a folder without images", [str(inp.empty_folder)], "no_images"),
        ("an empty video file", [str(inp.root / "empty.mp4")], "empty.mp4"),
        ("a text file named .jpg", [str(inp.root / "text.jpg")], "text.jpg"),
        ("missing keypoints", [video, "--keypoints", str(inp.root / "absent.npz")], "absent.npz"),
        ("keypoints as .csv", [video, "--keypoints", str(inp.root / "kp.csv")], "COCO-style .json or an .npz"),
        ("broken keypoint JSON", [video, "--keypoints", str(inp.root / "kp_broken.json")], "not valid JSON"),
        ("13 keypoints, no layout", [video, "--keypoints", str(inp.root / "kp_13.npz")], "layout of 13 keypoints"),
        ("keypoints with the wrong --layout", [video, "--keypoints", kp, "--layout", "coco"], "which is right?"),
        ("keypoints with a --layout of other size", [video, "--keypoints", kp, "--layout", "mediapipe"],
         "which is right?"),
        ("intrinsics of three numbers", [photo, "--intrinsics", "1,2,3"], "intrinsics"),
        ("intrinsics of zeros", [photo, "--intrinsics", "0,0,0,0"], "intrinsics"),
        ("intrinsics not numbers", [photo, "--intrinsics", "a,b,c,d"], "intrinsics"),
        ("intrinsics with NaN", [photo, "--intrinsics", "nan,1000,320,240"], "intrinsics"),
        ("negative focal lengths", [photo, "--intrinsics", "-1000,-1000,320,240"], "intrinsics"),
        ("a principal point far outside the image", [photo, "--intrinsics", "1000,1000,-50000,240"], "principal point"),
        ("a transposed matrix file", [photo, "--intrinsics", str(inp.root / "transposed.json")], "[0, 0, 1]"),
        ("focal 1e-9 px", [photo, "--intrinsics", str(inp.root / "tiny_f.json")], "field of view"),
        ("focal 1e12 px", [photo, "--intrinsics", str(inp.root / "huge_f.json")], "field of view"),
        ("booleans as focal lengths", [photo, "--intrinsics", str(inp.root / "bool_f.json")], "boolean"),
        ("a calibration of another size", [photo, "--intrinsics", str(inp.root / "other_size.json")],
         "the calibration is for"),
        ("several cameras, none named", [photo, "--intrinsics", str(inp.root / "two.toml")], "cam_a"),
        ("several cameras, an unknown one", [photo, "--intrinsics", f"{inp.root / 'two.toml'}#cam_z"], "cam_z"),
        ("a broken TOML calibration", [photo, "--intrinsics", str(inp.root / "junk.toml")], "not a readable"),
        ("a junk checkpoint", [photo, "--checkpoint", str(inp.root / "junk.safetensors")], "junk.safetensors"),
        ("a junk ONNX model", [photo, "--checkpoint", str(inp.root / "junk.onnx")], "junk.onnx"),
        ("a missing checkpoint", [photo, "--checkpoint", str(inp.root / "absent.onnx")], "absent.onnx"),
        ("-H abc", [photo, "-H", "abc"], "abc"),
        ("several SOURCEs with --keypoints", [video, photo, "--keypoints", kp], "give one SOURCE with it"),
        ("a .txt that lists no file", [str(inp.root / "nothing.txt")], "none of its 1 entries is a file"),
        ("two inputs of one stem", [video, str(inp.videos / "walk.mp4")], "would both write walk.json"),
        ("--workers -1", [str(inp.videos), "--workers", "-1"], "workers"),
    ]
    for name, args, phrase in bad:
        cases.append(Case(name, "refused", _cli(*args), phrase))
    return cases


def other_cases(inp: Inputs) -> list[Case]:
    def cmd(*args: str) -> Callable[[Path], object]:
        def run(out: Path):
            return CliRunner().invoke(main, [a.replace("{out}", str(out)) for a in args])
        return run
    tiny = str(inp.root / "tiny.toml")
    Path(tiny).write_text('name = "tiny"\n[model]\ndim = 8\np2c_layers = 1\nj2j_layers = 1\np2c_heads = 1\n'
                          'j2j_heads = 1\n[train]\nepochs = 1\n')
    return [
        Case("demo", "ok", cmd("demo", "--out", "{out}", "-H", "3", "-K", "2"), files={".json": 1, ".png": 1},
             predict_json=False),
        Case("demo, a junk checkpoint", "refused", cmd("demo", "--out", "{out}", "--checkpoint",
                                                       str(inp.root / "junk.safetensors")), "junk.safetensors"),
        Case("demo, -H 0", "refused", cmd("demo", "--out", "{out}", "-H", "0"), "hypotheses"),
        Case("train, missing data", "refused", cmd("train", "--config", tiny, "--data", str(inp.root / "absent"),
                                                   "--out", "{out}"), "absent"),
        Case("train, an unknown config", "refused", cmd("train", "--config", "nope", "--data", str(inp.root),
                                                        "--out", "{out}"), "nope"),
        Case("train, --resume without a state", "refused", cmd("train", "--config", tiny, "--data", str(inp.root),
                                                               "--out", "{out}", "--resume"), "state.pt is missing"),
        Case("train, --resume and --overwrite", "refused", cmd("train", "--config", tiny, "--data", str(inp.root),
                                                               "--out", "{out}", "--resume", "--overwrite"), "give one of them"),
        Case("evaluate, an unknown dataset", "refused", cmd("evaluate", "--dataset", "nope", "--data", str(inp.root)),
             "nope"),
        Case("evaluate, missing data", "refused", cmd("evaluate", "--data", str(inp.root / "absent")), "absent"),
        Case("evaluate, --hidden-joints 7", "refused", cmd("evaluate", "--data", str(inp.root), "--hidden-joints", "7",
                                                           "--out", "{out}/eval.json"), "hidden"),
        Case("export, a junk checkpoint", "refused", cmd("export", "--onnx", "{out}/m.onnx", "--checkpoint",
                                                         str(inp.root / "junk.safetensors")), "junk.safetensors"),
    ]


def main_() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/results/sweep"))
    opts = ap.parse_args()
    schema = json.loads(SCHEMA_PATH.read_text())
    rows = []
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="snappose3d-sweep-") as tmp:
        root = Path(tmp)
        inp = Inputs(root / "inputs")
        model = SnapPose3D.load()
        earlier = root / "earlier"  # a finished run: what a refused run into its folder must not touch
        res = CliRunner().invoke(main, ["predict", str(inp.video), "--keypoints", str(inp.kp), *FAST,
                                        "--export", "csv", "--out", str(earlier)])
        assert res.exit_code == 0, res.output
        cases = api_cases(inp, model) + run_cases(inp, model) + predict_cases(inp) + other_cases(inp)
        for n, case in enumerate(cases):
            folders = [root / f"case{n}"]
            if case.expect == "refused" and not case.api:
                shutil.copytree(earlier, root / f"case{n}_earlier")
                folders.append(root / f"case{n}_earlier")
            for out in folders:
                label = case.name + (" (into a finished run)" if out.name.endswith("_earlier") else "")
                outcome, detail = judge(case, out, schema)
                rows.append({"case": label, "expected": case.expect, "outcome": outcome, "detail": detail})
                print(f"{len(rows):4d} {outcome:15s} {label}" + ("" if outcome in ("ok", "refused") else f": {detail}"),
                      flush=True)
                shutil.rmtree(out, ignore_errors=True)
    failed = [r for r in rows if r["outcome"] not in ("ok", "refused")]
    counts = {k: sum(r["outcome"] == k for r in rows) for k in ("ok", "refused", "traceback", "silently wrong",
                                                                  "data lost")}
    opts.out.mkdir(parents=True, exist_ok=True)
    (opts.out / "results.json").write_text(json.dumps({"counts": counts, "cases": rows}, indent=1))
    lines = [f"# {len(rows)} cases: " + ", ".join(f"{v} {k}" for k, v in counts.items()), "",
             f"`python scripts/sweep_cases.py --out {opts.out}` ({time.time() - t0:.0f} s). "
             "Outcomes as the script's docstring defines them.", "",
             "| case | expected | outcome | detail |", "|---|---|---|---|"]
    lines += [f"| {r['case']} | {r['expected']} | {r['outcome']} | {r['detail'].replace('|', '/')} |" for r in rows]
    (opts.out / "results.md").write_text("\n".join(lines) + "\n")
    print(lines[0])
    raise SystemExit(1 if failed else 0)


if __name__ == "__main__":
    main_()
