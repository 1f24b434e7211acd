"""The end of a video reads its finished JSON back one frame at a time, never parsed whole:
smoothing, its rewrite, the viewer and the motion exports hold one frame and each track's
arrays, whatever the video's length (issue #26: memory bounded by what is drawn)."""
import json
import tracemalloc

import numpy as np
import pytest

from snappose3d.figures import PICTURE_MAX_SIDE, shrink
from snappose3d.inference.media import Frame
from snappose3d.inference.predict import _Outputs, options
from snappose3d.inference.outputs.sinks import Beside, VideoDocument, tracks, write_motion
from snappose3d.inference.outputs.viewer import frame_jpeg, write_viewer
from snappose3d.skeleton import JOINT_NAMES
from snappose3d.smoothing import smooth

HEADER = {"format": "snappose3d.predict/1", "source": "clip.mp4", "kind": "video", "fps": 25.0,
          "joint_names": list(JOINT_NAMES)}
TAIL = {"truncated": False, "warnings": ["a note"]}


def _frames(n: int) -> list[dict]:
    return [{"index": i, "people": [{"track": 0, "value": i / 10, "text": "a\nb"}]} for i in range(n)]


def test_a_finished_video_document_parses_its_frames_one_at_a_time(tmp_path):
    document = VideoDocument(tmp_path / "v.json", HEADER)
    frames = _frames(4)  # a newline inside a string: still one frame a line (JSON escapes it)
    partial = tmp_path / "v.json.partial"
    assert json.loads(partial.read_text()) == dict(HEADER, frames=[])
    for i, f in enumerate(frames):  # a valid document after every frame
        document.add(f)
        assert json.loads(partial.read_text()) == dict(HEADER, frames=frames[:i + 1])
    doc = document.finish(TAIL)
    assert json.loads(partial.read_text()) == dict(HEADER, frames=frames, **TAIL)
    assert {k: v for k, v in doc.items() if k != "frames"} == dict(HEADER, **TAIL) and len(doc["frames"]) == 4
    # The last frame damaged in the file: the frames before it still come, one at a time; a
    # document parsed whole would fail at once, or hold all four.
    text, last = partial.read_bytes(), json.dumps(frames[-1]).encode()
    partial.write_bytes(text.replace(last, b"X" * len(last)))
    passing = iter(doc["frames"])
    assert [next(passing) for _ in range(3)] == frames[:3]
    with pytest.raises(json.JSONDecodeError):
        next(passing)
    document.close()


def test_replaced_frames_are_streamed_into_a_new_file_that_lands_whole(tmp_path):
    document = VideoDocument(tmp_path / "v.json", HEADER)
    frames = _frames(3)
    for f in frames:
        document.add(f)
    doc = document.finish(TAIL)
    assert list(doc["frames"]) == frames == list(doc["frames"])  # each pass reads the file again
    partial = tmp_path / "v.json.partial"
    before = partial.read_bytes()

    def failing():
        yield frames[0]
        raise OSError("disk full")
    with pytest.raises(OSError, match="disk full"):
        document.replace(failing())
    assert partial.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["v.json.partial"]
    smoothed = document.replace(dict(f, smoothed=i) for i, f in enumerate(doc["frames"]))
    want = [dict(f, smoothed=i) for i, f in enumerate(frames)]
    assert json.loads(partial.read_text()) == dict(HEADER, frames=want, **TAIL)
    document.commit()
    assert list(smoothed["frames"]) == want  # read through the file under its new name
    assert json.loads((tmp_path / "v.json").read_text()) == dict(HEADER, frames=want, **TAIL)
    document.close()


FPS, N, H = 25.0, 120, 20


def _tracks() -> dict[str, np.ndarray]:
    """Two people's values over N frames (to JSON's 4 decimals); the second not lifted every 5th frame."""
    rng = np.random.default_rng(0)
    lifted = np.ones((2, N), bool)
    lifted[1, ::5] = False
    return {"pose": np.round(rng.normal(0, 0.3, (2, N, 17, 3)), 4),
            "std": np.round(rng.uniform(0.01, 0.05, (2, N, 17)), 4),
            "root": np.round(rng.normal(0, 0.1, (2, N, 3)) + [0, 0, 4], 4),
            "root_std": np.round(rng.uniform(0.01, 0.05, (2, N, 3)), 4), "lifted": lifted,
            "hypotheses": np.round(rng.normal(0, 0.3, (H, 17, 3)), 4)}


def _record(values: dict, t: int, i: int) -> dict:
    rec = {"track": t, "box": [10.0, 10.0, 20.0, 30.0], "keypoints_2d": np.full((17, 2), 15.0).tolist(),
           "keypoint_scores": [0.9] * 17, "visible": [True] * 17, "pose_3d": None, "hypotheses": None,
           "joint_std": None, "confidence": None, "root_camera": None, "root_camera_std": None,
           "pose_3d_camera": None, "note": "not lifted"}
    if values["lifted"][t, i]:
        pose, root = values["pose"][t, i], values["root"][t, i]
        rec.update(pose_3d=pose.tolist(), hypotheses=(values["hypotheses"] + pose).round(4).tolist(),
                   joint_std=values["std"][t, i].tolist(), confidence=0.001, root_camera=root.tolist(),
                   root_camera_std=values["root_std"][t, i].tolist(), pose_3d_camera=(pose + root).round(4).tolist(),
                   note=None)
    return rec


def test_the_end_of_a_long_video_holds_far_less_than_its_parsed_json(tmp_path, monkeypatch):
    values = _tracks()
    opts = options(hypotheses=H, smooth="offline", export=("csv",), pictures=False, progress=False)
    beside = Beside(4)
    outputs = _Outputs(tmp_path, "clip", HEADER, opts, FPS, beside)
    image = np.zeros((24, 32, 3), np.uint8)
    records = [{"index": i, "name": f"clip:{i}", "time_s": i / FPS, "image_size": [32, 24],
                "people": [_record(values, t, i) for t in (0, 1)], "people_dropped": 0} for i in range(N)]
    for i, record in enumerate(records):
        outputs.add(Frame(i, f"clip:{i}", i / FPS, image), record)
    beside.finish()
    parsing = []  # the length of every text json parses during the end (json.load goes through loads)
    loads = json.loads
    monkeypatch.setattr(json, "loads", lambda text, **kw: parsing.append(len(text)) or loads(text, **kw))
    tracemalloc.start()
    tracemalloc.reset_peak()
    written = outputs.finish(TAIL, progress=False)
    _, end_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    monkeypatch.undo()
    assert [p.name for p in written] == ["clip.json", "clip.html", "clip_track0.csv", "clip_track1.csv"]
    text = (tmp_path / "clip.json").read_text()
    # Never the document whole: each text parsed is one frame's line of the file.
    assert parsing and max(parsing) <= max(len(line) for line in text.splitlines()[1:-1])
    tracemalloc.start()
    doc = json.loads(text)
    parsed, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # Smoothing, its rewrite, the viewer and the exports: one frame and each track's arrays at a time.
    assert end_peak < parsed / 5, (end_peak, parsed)
    # What lands is what the whole parsed document gave before: the frames as they came, plus
    # the smoothed fields; the viewer and the exports as made from the parsed document.
    # Random poses over a 2D of no size: no floor, said; the motion files in the camera frame,
    # the second track trimmed to the frames it covers (not lifted in frame 0).
    assert doc["world"] is None and doc["warnings"][0] == TAIL["warnings"][0]
    assert doc["warnings"][1].startswith("no world frame: the floor could not be found (")
    assert doc["warnings"][2:] == ["motion files in the camera frame: there is no world frame"]
    assert doc["exported"] == {"frame": "camera", "min_frames": 10, "skipped": [],
                               "tracks": [{"track": 0, "first_frame": 0, "frames": N},
                                          {"track": 1, "first_frame": 1, "frames": N - 1}]}
    assert {k: v for k, v in doc.items() if k not in ("frames", "world", "exported", "warnings")} == dict(HEADER, truncated=False)
    world_keys = ("pose_3d_world", "pose_3d_world_std", "root_world", "root_world_std", "root_floor")
    assert all(p[k] is None for f in doc["frames"] for p in f["people"] for k in world_keys)
    assert [dict(f, people=[{k: v for k, v in p.items() if not k.endswith("_smoothed") and k not in world_keys}
                            for p in f["people"]]) for f in doc["frames"]] == json.loads(json.dumps(records))
    whole = tmp_path / "whole"
    whole.mkdir()
    jpeg = frame_jpeg(shrink(image, PICTURE_MAX_SIDE))
    assert (write_viewer(doc, [jpeg] * N, whole / "clip.html").read_bytes()
            == (tmp_path / "clip.html").read_bytes())
    spans = {e["track"]: (e["first_frame"], e["first_frame"] + e["frames"]) for e in doc["exported"]["tracks"]}
    for path in write_motion(tracks(doc, smoothed=True), FPS, whole, "clip", ("csv",), spans=spans):
        assert path.read_bytes() == (tmp_path / path.name).read_bytes()
    for t in (0, 1):  # each track smoothed over the video, its gaps missing measurements
        seen = values["lifted"][t]
        pose = smooth(np.where(seen[:, None, None], values["pose"][t], np.nan),
                      np.where(seen[:, None], values["std"][t], np.nan), FPS)
        spread = np.sqrt((np.where(seen[:, None], values["root_std"][t], np.nan) ** 2).mean(-1, keepdims=True))
        root = smooth(np.where(seen[:, None], values["root"][t], np.nan)[:, None], spread, FPS)[:, 0]
        for i, frame in enumerate(doc["frames"]):
            p = frame["people"][t]
            assert ("pose_3d_smoothed" in p) == seen[i]
            if seen[i]:
                np.testing.assert_allclose(p["pose_3d_smoothed"], np.round(pose[i], 4), rtol=0, atol=1e-9)
                np.testing.assert_allclose(p["root_camera_smoothed"], np.round(root[i], 4), rtol=0, atol=1e-9)


@pytest.mark.parametrize("lifted_at", [None, 0, 5])
def test_a_landed_documents_fields_are_read_a_line_at_a_time(tmp_path, monkeypatch, lifted_at):
    """batch.complete's reading of a landed JSON (sinks.fields): the fields but the frames, and
    whether anyone was lifted, with no parse longer than a frame's line."""
    from snappose3d.inference.outputs import sinks

    frames = [{"index": i, "people": [{"track": 0, "pose_3d": [[0.5] * 3] * 17 if i == lifted_at else None}]}
              for i in range(6)]
    document = VideoDocument(tmp_path / "v.json", HEADER)
    for f in frames:
        document.add(f)
    document.finish(TAIL)
    path = document.commit()
    document.close()
    longest = max(len(json.dumps(f)) for f in frames) + 2
    parsed = []
    real_loads = json.loads
    monkeypatch.setattr(sinks.json, "loads", lambda s, *a, **k: parsed.append(len(s)) or real_loads(s, *a, **k))
    with path.open("rb") as fh:
        got, lifted = sinks.fields(fh)
    assert got == dict(HEADER, **TAIL) and lifted is (lifted_at is not None)
    assert parsed and max(parsed) <= max(longest, len(json.dumps(HEADER)), len(json.dumps(TAIL)))
    # An image's document (one line, written whole) gives the same answer.
    image = tmp_path / "i.json"
    image.write_text(json.dumps(dict(HEADER, kind="image", frames=frames[:1], **TAIL)))
    with image.open("rb") as fh:
        assert sinks.fields(fh) == (dict(HEADER, kind="image", **TAIL), lifted_at == 0)
    # Cut before its frames' close: not a landed document.
    cut = tmp_path / "cut.json"
    text = path.read_bytes()
    cut.write_bytes(text[:text.rfind(b"\n]")])
    with cut.open("rb") as fh, pytest.raises(ValueError, match="frames' close"):
        sinks.fields(fh)
