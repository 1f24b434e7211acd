"""The motion files opened for real (issue #25, item 5): the BVH imported by Blender's own
importer (bpy, headless) upright with the feet on the floor, the TRC loaded by OpenSim as a
marker table with the right markers, frames, rate and units (scripts/check_exports.py).

bpy is Blender as a Python module: a 374 MB wheel, about 820 MB installed, for Python 3.11
only and pinned to numpy < 2, which this project's environment (numpy 2) cannot share; so it
is not in the [test] extra, and its tests run where SNAPPOSE3D_BLENDER_PYTHON names a Python
that has it (a virtual environment of its own: ``python3.11 -m venv V && V/bin/pip install
bpy``), or this Python has it. opensim (72 MB wheel, about 280 MB installed) is in the [test]
extra; its tests skip without it."""
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from snappose3d.cli import main
from snappose3d.motion import write_bvh, write_trc
from snappose3d.skeleton import JOINT_NAMES

from test_floor import STANDING

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "check_exports.py"
SAMPLE = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
FPS, FRAMES = 30.0, 12
NO_BPY = ("bpy (Blender as a module) is not installed: pip install bpy in a Python 3.11 virtual environment of its "
          "own (374 MB wheel, ~820 MB installed, numpy < 2: too heavy for the [test] extra and at odds with this "
          "environment's numpy 2) and set SNAPPOSE3D_BLENDER_PYTHON to its python")


def _script():
    spec = importlib.util.spec_from_file_location("check_exports", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _blender_python() -> str:
    python = os.environ.get("SNAPPOSE3D_BLENDER_PYTHON")
    if python:
        return python
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    pytest.skip(NO_BPY)


def _blender(*paths: Path, render: Path | None = None) -> dict:
    cmd = [_blender_python(), str(SCRIPT), "blender", *map(str, paths)] + ([] if render is None else
                                                                          ["--render", str(render)])
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _walk() -> np.ndarray:
    """(FRAMES, 17, 3) world frame (z up, feet on z = 0): STANDING walking 1.2 m/s along +y,
    4 m in front of the camera's foot point, its arms swinging."""
    world = np.repeat((STANDING + [0.3, 4.0, 0.0])[None], FRAMES, 0)
    world[:, :, 1] += 1.2 * np.arange(FRAMES)[:, None] / FPS
    swing = 0.1 * np.sin(np.arange(FRAMES) / 3)
    for wrist in (13, 16):
        world[:, wrist, 1] += swing * (1 if wrist == 13 else -1)
    return world


def test_the_script_measures_snappose3d_joints():
    s = _script()
    assert {s.HEAD, s.PELVIS, *s.ANKLES} <= set(JOINT_NAMES)


def test_a_world_frame_bvh_in_blender_stands_on_its_floor(tmp_path):
    world = _walk()
    path = tmp_path / "walk.bvh"
    write_bvh(path, world, FPS, root=world[:, 0], frame="world")
    got = _blender(path, render=tmp_path / "frame.png")["files"][0]
    assert got["bones"] == 17 and got["frames"] == FRAMES and got["scene_fps"] == pytest.approx(FPS)
    assert got["frames_upright"] == FRAMES  # the head above the pelvis above the ankles along Blender's +Z
    # The feet on Blender's z = 0, the head 1.7 m up and the pelvis 0.95 m (the hand-built pose).
    assert abs(got["lowest_ankle_z"]["min"]) < 0.01 and abs(got["lowest_ankle_z"]["max"]) < 0.01
    assert got["head_z"]["median"] == pytest.approx(1.7, abs=0.01)
    assert got["pelvis_z"]["median"] == pytest.approx(0.95, abs=0.01)
    assert (tmp_path / "frame.png").stat().st_size > 1000


def _rolled_photo(video: Path, shift: int) -> Path:
    """A 6-frame, 25 fps video of the bundled photo moved ``shift`` px a frame to the right."""
    import cv2

    img = cv2.imread(str(SAMPLE))
    out = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (img.shape[1], img.shape[0]))
    for i in range(6):
        out.write(np.roll(img, shift * i, axis=1))
    out.release()
    return video


def test_a_predicted_video_bvh_in_blender_and_its_trc_in_opensim(tmp_path):
    # Six frames of the bundled photo moved 2 px a frame, lifted, placed in the world frame of
    # its floor (found from the two people's feet) and exported. At 25 fps the woman (about
    # 215 px tall) then moves 0.23 heights/s, well under floor.MAX_CONTACT_SPEED (0.5): her feet are
    # candidate contacts (at 4 px a frame, 0.47, a pixel of jitter decides it).
    video = _rolled_photo(tmp_path / "walk.mp4", 2)
    res = CliRunner().invoke(main, ["predict", str(video), "--out", str(tmp_path / "o"), "--no-pictures",
                                    "--no-viewer", "-H", "4", "--export", "bvh,trc", "--export-min-frames", "6"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "o" / "walk.json").read_text())
    assert doc["world"] is not None and doc["exported"]["frame"] == "world"
    if importlib.util.find_spec("opensim") is not None:
        for t in (0, 1):
            got = _script().opensim([tmp_path / "o" / f"walk_track{t}.trc"])["files"][0]
            assert got["labels"] == list(JOINT_NAMES) and got["frames"] == 6 and got["rate"] == 25.0
            assert got["units"] == "m" and got["frames_upright"] == 6
            assert abs(got["lowest_ankle_y"]["median"]) < 0.05  # OpenSim's y up: the floor at y = 0
    try:
        python = _blender_python()
    except pytest.skip.Exception:
        python = None
    if python is None:
        pytest.skip(NO_BPY)
    for f in _blender(*sorted((tmp_path / "o").glob("walk_track*.bvh")))["files"]:
        assert f["frames"] == 6 and f["scene_fps"] == pytest.approx(25.0) and f["frames_upright"] == 6
        # The BVH keeps the person's median bone lengths: its ankles sit within a few cm of the
        # floor the world frame put at z = 0.
        assert abs(f["lowest_ankle_z"]["median"]) < 0.05, f


def test_a_person_too_fast_for_a_contact_still_stands_on_the_floor(tmp_path):
    # The bundled photo moved 6 px a frame: the woman (about 215 px tall) moves 0.7 heights/s
    # at 25 fps, over floor.MAX_CONTACT_SPEED, so her feet give the floor no contact; the man
    # (about 380 px), at 0.39, gives it his. She is sized by her lower ankle's median height
    # instead (floor.size_from_ankles): at her lifted size her ankles sit 24 to 30 cm under
    # the floor the man's feet fix.
    video = _rolled_photo(tmp_path / "slide.mp4", 6)
    res = CliRunner().invoke(main, ["predict", str(video), "--out", str(tmp_path / "o"), "--no-pictures",
                                    "--no-viewer", "-H", "4"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "o" / "slide.json").read_text())
    people = [p for f in doc["frames"] for p in f["people"] if p["pose_3d_world"] is not None]
    assert len(people) == 12 and {p["track"] for p in people} == {0, 1}
    for p in people:
        ankles = np.array(p["pose_3d_world"])[[JOINT_NAMES.index("r_ankle"), JOINT_NAMES.index("l_ankle")], 2]
        assert abs(ankles.min()) < 0.08, (p["track"], ankles)
        assert p["root_floor"]["sized_by_floor"]


def test_a_trc_in_opensim_is_a_marker_table_of_the_right_size_rate_and_units(tmp_path):
    pytest.importorskip("opensim", reason="opensim is not installed (pip install opensim, in the [test] extra: "
                                          "a 72 MB wheel, about 280 MB installed)")
    world = _walk()
    path = tmp_path / "walk.trc"
    write_trc(path, world, FPS, root=world[:, 0], frame="world", first_frame=5)
    got = _script().opensim([path])["files"][0]
    assert got["markers"] == 17 and got["labels"] == list(JOINT_NAMES)
    assert got["frames"] == FRAMES and got["rate"] == FPS and got["units"] == "m"
    assert got["time"] == [pytest.approx(5 / FPS, abs=1e-6), pytest.approx((5 + FRAMES - 1) / FPS, abs=1e-6)]
    # OpenSim's y is the world's z: the feet on y = 0, the head 1.7 m up.
    assert got["lowest_ankle_y"]["min"] == pytest.approx(0, abs=1e-6) and got["head_y"]["median"] == pytest.approx(1.7)
    assert got["frames_upright"] == FRAMES
