"""Bad and unusual input at every entry point: a clean error naming the problem, or a correct
result; never a traceback, a hang or a silently wrong result."""
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snappose3d.checks import InputError
from snappose3d import SnapPose3D, aggregation, checks
from snappose3d.cli import main
from snappose3d.evaluation.runner import load_rows
from snappose3d.inference.detection.detect import KeypointFile
from snappose3d.inference.media import Media, MediaError

ROOT = Path(__file__).resolve().parents[1]
PHOTO = ROOT / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
DEMO = np.load(ROOT / "snappose3d" / "assets" / "demo_h36m.npz")
K2D, WH = DEMO["keypoints_2d"].astype(float), (1000, 1002)
P3D = DEMO["pose_3d"].astype(float)


@pytest.fixture(scope="module")
def model():
    return SnapPose3D.load()


@pytest.mark.parametrize("value, ok", [(3, 3), (2.0, 2), (None, None), (1.5, None), (0, None), (True, None),
                                       ("3", None), (-1, None)])
def test_count(value, ok):
    if ok is None:
        with pytest.raises(ValueError, match=r"hypotheses must be an integer >= 1, got"):
            checks.count("hypotheses", value)
    else:
        assert checks.count("hypotheses", value) == ok


@pytest.mark.parametrize("option, value", [("hypotheses", None), ("seed", None), ("seed", -2), ("layout", ["coco"]),
                                           ("batch_size", 1.5), ("batch_size", -1), ("steps", 0),
                                           ("aggregation", ["median"])])
def test_api_options_are_checked(model, option, value):
    name = "layout" if option == "layout" else option
    with pytest.raises(ValueError, match=name):
        model.lift(K2D, WH, **{option: value})


def test_normalised_keypoints_are_refused(model):
    with pytest.raises(ValueError, match="normalised"):
        model.lift(K2D / np.array(WH), WH)
    # The same keypoints in pixels lift.
    assert model.lift(K2D, WH, hypotheses=2).pose_3d.shape == (4, 17, 3)


def test_bad_intrinsics_for_reprojection_are_refused():
    rng = np.random.default_rng(0)
    h = rng.normal(size=(2, 4, 17, 3))
    h[..., 2] += 5.0
    for f in ([0.0, 1000.0], [np.nan, 1000.0]):
        with pytest.raises(ValueError, match="focal length f must be"):
            aggregation.aggregate(h, "reprojection", uv=np.zeros((2, 17, 2)), f=f, c=[500.0, 500.0])


def test_lift_memory_is_bounded_for_many_hypotheses():
    # 4 frames x 5000 hypotheses are 20,000 rows: sent to ONNX Runtime at once, the process
    # rose about 540 MB above the loaded model (measured with max_rows unbounded); chunked by
    # diffusion.ddim.MAX_ROWS, about 160 MB (the outputs and aggregation's copies included).
    code = """
import numpy as np, resource
from snappose3d import SnapPose3D
m = SnapPose3D.load(threads=1)
k = np.load(%r)["keypoints_2d"]
m.lift(k[:1], (1000, 1002), hypotheses=2, steps=1)
def rss():
    return int(next(l for l in open('/proc/self/status') if l.startswith('VmRSS')).split()[1]) // 1024
before = rss()
out = m.lift(k, (1000, 1002), hypotheses=5000, steps=1)
peak = int(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1]) // 1024
print(out.hypotheses.shape, peak - before)
""" % str(ROOT / "snappose3d" / "assets" / "demo_h36m.npz")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    shape, rise = res.stdout.strip().rsplit(" ", 1)
    assert shape == "(4, 5000, 17, 3)"
    assert int(rise) < 300, rise


def _npz(tmp_path: Path, **arrays) -> Path:
    base = {"k2d": K2D, "p3d": P3D * 1000, "wh": np.array(WH)}
    base.update(arrays)
    path = tmp_path / "rows.npz"
    np.savez(path, **{k: v for k, v in base.items() if v is not None})
    return path


@pytest.mark.parametrize("arrays, message", [
    ({"wh": np.array([0, 1000])}, "wh must be positive finite pixels"),
    ({"k2d": K2D / 1000}, "normalised"),
    ({"k2d": K2D + 5000}, "far outside"),
    ({"seq": np.array(["a", "b"])}, "seq has 2 rows, k2d 4"),
    ({"k2d": np.concatenate([K2D, np.ones((4, 17, 1))], -1)}, r"k2d must have shape \(N, 17, 2\)"),
    ({"f": np.array([0.0, 1000.0]), "c": np.array([500.0, 500.0])}, "focal length f must be positive"),
])
def test_evaluate_npz_makes_the_checks_lift_makes(tmp_path, arrays, message):
    path = _npz(tmp_path, **arrays)
    with pytest.raises(ValueError, match=message):
        load_rows("npz", path)


def test_evaluate_cli_reports_bad_rows_as_an_error(tmp_path):
    path = _npz(tmp_path, wh=np.array([0, 1000]))
    res = CliRunner().invoke(main, ["evaluate", "--dataset", "npz", "--data", str(path), "--out", str(tmp_path / "o"),
                                    "-H", "2", "-K", "1"])
    assert res.exit_code == 1 and "Error:" in res.output and "wh must be positive" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


@pytest.mark.parametrize("image_id", [None, [0], -1, 1.5, "0"])
def test_coco_results_with_a_bad_image_id(tmp_path, image_id):
    path = tmp_path / "kp.json"
    path.write_text(json.dumps([{"image_id": image_id, "keypoints": [10.0, 20.0, 1.0] * 17}]))
    with pytest.raises(ValueError, match="annotation 0"):
        KeypointFile(path)


def test_predict_keypoint_file_in_normalised_units_is_not_lifted(tmp_path):
    kp = tmp_path / "kp.npz"
    np.savez(kp, keypoints=(K2D[:1] / 1000.0)[:, None], layout="h36m")
    res = CliRunner().invoke(main, ["predict", str(PHOTO), "--out", str(tmp_path / "o"), "--keypoints", str(kp),
                                    "--no-pictures", "-H", "2"])
    assert res.exit_code == 0, res.output
    (person,) = json.loads((tmp_path / "o" / f"{PHOTO.stem}.json").read_text())["frames"][0]["people"]
    assert person["pose_3d"] is None and "normalised" in person["note"]


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "f.jpg"
    os.mkfifo(fifo)
    result = {}

    def open_it():
        try:
            Media(fifo)
        except MediaError as exc:
            result["error"] = str(exc)
    thread = threading.Thread(target=open_it, daemon=True)
    thread.start()
    thread.join(10)
    assert not thread.is_alive(), "Media() blocked on a FIFO"
    assert "not a regular file" in result["error"]


def test_folder_skips_what_is_not_a_regular_file(tmp_path):
    (tmp_path / "a.jpg").write_bytes(PHOTO.read_bytes())
    (tmp_path / "b.jpg").mkdir()
    media = Media(tmp_path)
    assert [f.name for f in media] == ["a.jpg"]
    assert media.skipped == [("b.jpg", "not a regular file")]


def test_truncated_image_is_reported(tmp_path):
    data = PHOTO.read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[:len(data) * 6 // 10])
    media = Media(cut)
    (frame,) = list(media)
    assert frame.truncated and media.truncated[0][0] == "cut.jpg"
    whole = Media(PHOTO)
    assert not next(iter(whole)).truncated and whole.truncated == []


# ------------------------------------------------------------------ fuzz, one per entry point
# Derandomised: the same examples every run, so that CI is repeatable (run with
# --hypothesis-seed=N and a larger max_examples to search further).
FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture])
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.integers(-10 ** 6, 10 ** 6))
OPTION_NAMES = ("keypoints_2d", "image_size", "hypotheses", "steps", "seed", "batch_size", "visible", "layout",
                "aggregation", "intrinsics", "joint", "frame", "image", "keypoint")


@FUZZ
@given(scale=st.sampled_from([1e-3, 1.0, 1e4]), shift=numbers, wh=st.tuples(numbers, numbers),
       hyp=st.one_of(st.none(), st.integers(-2, 4), st.floats(0, 3)), drop=st.integers(0, 17),
       layout=st.sampled_from(["h36m", "coco", "nope", 3]))
def test_fuzz_api(model, scale, shift, wh, hyp, drop, layout):
    k = K2D[:2] * scale + (shift if np.isfinite(shift) else 0)
    visible = np.ones((2, 17), bool)
    visible[:, :drop] = False
    try:
        out = model.lift(k, wh, hypotheses=hyp, steps=1, visible=visible, layout=layout)
    except InputError as exc:  # a refusal, never an internal error
        assert any(name in str(exc) for name in OPTION_NAMES), str(exc)
        return
    assert np.isfinite(out.pose_3d).all() and out.pose_3d.shape == (2, 17, 3)


@FUZZ
@given(doc=st.recursive(st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=3)),
                        lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                st.dictionaries(st.sampled_from(["images", "annotations", "image_id",
                                                                                 "keypoints", "id", "file_name"]),
                                                                inner, max_size=4)),
                        max_leaves=20))
def test_fuzz_keypoint_json(tmp_path, doc):
    path = tmp_path / "kp.json"
    path.write_text(json.dumps(doc))
    try:
        KeypointFile(path)
    except InputError as exc:  # a refusal, never an internal error
        assert str(path) in str(exc)


@FUZZ
@given(n=st.integers(0, 3), wh=st.tuples(numbers, numbers), k_scale=st.sampled_from([1e-3, 1.0, 100.0]),
       seq_len=st.integers(0, 4), extra=st.sampled_from([None, "f", "visible"]))
def test_fuzz_evaluate_npz(tmp_path, n, wh, k_scale, seq_len, extra):
    arrays = {"k2d": K2D[:n] * k_scale, "p3d": P3D[:n] * 1000, "wh": np.array(wh, float),
              "seq": np.array(["s"] * seq_len)}
    if extra == "f":
        arrays.update(f=np.array([wh[0], 0.0]), c=np.array([1.0, 1.0]))
    elif extra == "visible":
        arrays["visible"] = np.ones((n, 17))
    path = _npz(tmp_path, **arrays)
    try:
        rows, _, _ = load_rows("npz", path)
    except ValueError as exc:
        assert str(path) in str(exc)
        return
    assert len(rows) == n > 0


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=st.integers(0, 2), people=st.integers(1, 2), joints=st.sampled_from([17, 33, 5]),
       last=st.sampled_from([2, 3, 4]), scale=st.sampled_from([1e-3, 1.0, 1e5]), nan=st.booleans())
def test_fuzz_predict_keypoint_npz(tmp_path_factory, frames, people, joints, last, scale, nan):
    tmp = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(frames * 100 + people * 10 + joints)
    kp = rng.uniform(0, 500, (frames, people, joints, last)) * scale
    if nan and kp.size:
        kp.flat[0] = np.nan
    np.savez(tmp / "kp.npz", keypoints=kp)
    res = CliRunner().invoke(main, ["predict", str(PHOTO), "--out", str(tmp / "o"), "--keypoints", str(tmp / "kp.npz"),
                                    "--no-pictures", "-H", "2", "-K", "1"])
    assert res.exit_code in (0, 1), res.output
    if res.exit_code == 1:
        assert res.output.startswith("Error:") and isinstance(res.exception, SystemExit), res.output
        return
    doc = json.loads((tmp / "o" / f"{PHOTO.stem}.json").read_text())
    for person in doc["frames"][0]["people"]:  # lifted, or not lifted with the reason
        assert (person["pose_3d"] is None) == (person["note"] is not None)


def test_training_image_rows_make_the_checks_lift_makes(tmp_path):
    # An H36M-Toolbox-layout dataset whose 2D was saved normalised: refused before training.
    import pickle

    from snappose3d.data.readers.images import ImageFrames

    (tmp_path / "annot").mkdir()
    records = [{"image": f"{i}.jpg", "joints_2d": K2D[i] / 1000.0, "joints_3d_camera": P3D[i] * 1000,
                "width": 1000, "height": 1002} for i in range(4)]
    with (tmp_path / "annot" / "h36m_train.pkl").open("wb") as fh:
        pickle.dump(records, fh)
    with pytest.raises(ValueError, match="normalised"):
        ImageFrames(tmp_path, "train", images=False).to_rows()


def test_onnx_config_metadata_must_be_an_object(tmp_path):
    onnx = pytest.importorskip("onnx")
    from snappose3d.inference.api import DEFAULT_ONNX
    from snappose3d.inference.onnx import OnnxLifter
    from snappose3d.models.config import ONNX_CONFIG_KEY

    model = onnx.load(str(DEFAULT_ONNX))
    for entry in model.metadata_props:
        if entry.key == ONNX_CONFIG_KEY:
            entry.value = "[1, 2]"
    path = tmp_path / "bad.onnx"
    onnx.save(model, str(path))
    with pytest.raises(ValueError, match="must be a JSON object, not a list"):
        OnnxLifter(path)


def test_truncated_video_is_reported(tmp_path):
    import cv2

    img = cv2.imread(str(PHOTO))
    path = tmp_path / "clip.avi"  # MJPG in AVI: its header gives the frame count, so a cut is seen
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (img.shape[1], img.shape[0]))
    for i in range(10):
        writer.write(np.roll(img, 3 * i, axis=1))
    writer.release()
    whole = Media(path)
    assert sum(1 for _ in whole) == 10 and whole.truncated == []
    cut = tmp_path / "cut.avi"
    data = path.read_bytes()
    cut.write_bytes(data[:len(data) * 6 // 10])
    media = Media(cut)
    read = sum(1 for _ in media)
    assert 0 < read < 10
    assert media.truncated == [("cut.avi", f"{read} of the 10 frames its container gives could be decoded")]


@FUZZ
@given(section=st.sampled_from(["train", "model"]),
       key=st.sampled_from(["batch_size", "epochs", "lr", "lr_decay", "dim", "dropout", "p2c_layers", "val_every",
                            "hide_fraction", "pose_scale", "train_timesteps", "nonsense"]),
       value=st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=3), st.lists(st.integers(), max_size=2)))
def test_fuzz_train_config(section, key, value):
    from snappose3d.models.config import Config, load_config

    d = load_config("cpu").to_dict()
    d[section][key] = value
    try:
        Config.from_dict(d)
    except ValueError as exc:
        assert key in str(exc), str(exc)


@FUZZ
@given(data=st.binary(max_size=300), suffix=st.sampled_from([".safetensors", ".onnx"]))
def test_fuzz_load(tmp_path, data, suffix):
    path = tmp_path / f"model{suffix}"
    path.write_bytes(data)
    with pytest.raises(ValueError, match=str(path)):
        SnapPose3D.load(path)


def test_a_keypoint_files_own_layout_and_the_layout_given_must_agree(tmp_path):
    from snappose3d.inference.detection.detect import KeypointFile

    path = tmp_path / "kp.npz"
    np.savez(path, keypoints=np.zeros((2, 17, 3)), layout="h36m")
    assert KeypointFile(path).by_index.keys() == KeypointFile(path, "h36m").by_index.keys() == {0, 1}
    with pytest.raises(InputError, match=r"says its keypoints are in layout 'h36m', but layout 'coco' was given"):
        KeypointFile(path, "coco")  # both 17 joints: only the file's word tells them apart


@pytest.mark.parametrize("c, refused", [((0.0, 0.0), False), ((640.0, 480.0), False), ((320.0, 240.0), False),
                                        ((-0.5, 240.0), True), ((320.0, 480.5), True), ((-50000.0, 240.0), True)])
def test_a_principal_point_outside_the_image_is_refused(c, refused):
    from snappose3d.checks import principal_point_in_image

    if not refused:  # the image's corners and its centre are principal points a camera may have
        principal_point_in_image(c, (640, 480))
        return
    with pytest.raises(InputError, match=r"lies outside the 640 x 480 px image"):
        principal_point_in_image(c, (640, 480))


def test_every_principal_point_of_several_is_checked():
    from snappose3d.checks import principal_point_in_image

    with pytest.raises(InputError, match=r"principal point \(700, 240\) px lies outside"):
        principal_point_in_image([[320.0, 240.0], [700.0, 240.0]], (640, 480))  # the second is outside
