"""``snappose3d.motion``: BVH, TRC and CSV written from real and synthetic tracks, read back with
readers of this file (independent of the writers), compared with the input to 1 mm."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from snappose3d.cli import main
from snappose3d.data.readers.bvh import forward_kinematics, read_bvh
from snappose3d.motion import write_bvh, write_csv, write_trc
from snappose3d.skeleton import JOINT_NAMES, PARENTS

ASSETS = Path(__file__).resolve().parents[1] / "snappose3d" / "assets"
SAMPLE = ASSETS / "pose2sim_cam03_frame0.jpg"
J = {n: i for i, n in enumerate(JOINT_NAMES)}
LEAVES = {"head", "l_wrist", "r_wrist", "l_ankle", "r_ankle"}
TOL_M = 1e-3  # the 1 mm the files must keep
CAM_TO_WORLD = np.diag([1.0, -1.0, -1.0])  # the documented world frame: (x, -y, -z) of the camera
FPS = 25.0
TRC_KEYS = ["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
            "OrigDataStartFrame", "OrigNumFrames"]


# ----------------------------------------------------------------------- readers
def parse_bvh(text: str) -> dict:
    """A small BVH parser: names, parents, offsets, channels, End Sites, frame values."""
    lines = [line for line in text.splitlines() if not line.lstrip().startswith("#")]  # the units comment
    tok = "\n".join(lines).split()
    assert tok[0] == "HIERARCHY"
    names, parents, offsets, channels, ends, stack = [], [], {}, {}, {}, []
    i = 1
    while True:
        t = tok[i]
        if t in ("ROOT", "JOINT"):
            assert (t == "ROOT") == (not names)
            names.append(tok[i + 1])
            parents.append(stack[-1] if stack else -1)
            assert tok[i + 2] == "{"
            stack.append(len(names) - 1)
            i += 3
        elif t == "End":
            assert tok[i + 1:i + 4] == ["Site", "{", "OFFSET"] and tok[i + 7] == "}"
            ends[stack[-1]] = np.array(tok[i + 4:i + 7], float)
            i += 8
        elif t == "OFFSET":
            offsets[stack[-1]] = np.array(tok[i + 1:i + 4], float)
            i += 4
        elif t == "CHANNELS":
            n = int(tok[i + 1])
            channels[stack[-1]] = tok[i + 2:i + 2 + n]
            i += 2 + n
        elif t == "}":
            stack.pop()
            i += 1
            if not stack:
                break
        else:
            raise AssertionError(f"unexpected token {t!r}")
    assert tok[i:i + 2] == ["MOTION", "Frames:"] and tok[i + 3:i + 5] == ["Frame", "Time:"]
    n_frames, frame_time = int(tok[i + 2]), float(tok[i + 5])
    n_chan = sum(len(c) for c in channels.values())
    values = np.array(tok[i + 6:], float)
    assert values.size == n_frames * n_chan
    return {"names": names, "parents": parents, "offsets": np.array([offsets[j] for j in range(len(names))]),
            "channels": [channels[j] for j in range(len(names))], "ends": ends,
            "values": values.reshape(n_frames, n_chan), "frame_time": frame_time}


def _axis_rotation(axis: str, deg: np.ndarray) -> np.ndarray:
    a = np.radians(deg)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    m = {"X": [[o, z, z], [z, c, -s], [z, s, c]],
         "Y": [[c, z, s], [z, o, z], [-s, z, c]],
         "Z": [[c, -s, z], [s, c, z], [z, z, o]]}[axis]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


def bvh_fk(b: dict) -> np.ndarray:
    """World joint positions (F, J, 3): x_parent = t + R x_local, R = product of the rotation
    channels in the listed order, a position channel replacing the OFFSET component."""
    f = len(b["values"])
    pos = np.zeros((f, len(b["names"]), 3))
    rot = np.zeros((f, len(b["names"]), 3, 3))
    col = 0
    for j, p in enumerate(b["parents"]):
        t = np.tile(b["offsets"][j], (f, 1))
        r = np.tile(np.eye(3), (f, 1, 1))
        for ch in b["channels"][j]:
            v = b["values"][:, col]
            col += 1
            if ch.endswith("position"):
                t[:, "XYZ".index(ch[0])] = v
            else:
                r = r @ _axis_rotation(ch[0], v)
        if p < 0:
            pos[:, j], rot[:, j] = t, r
        else:
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", rot[:, p], t)
            rot[:, j] = rot[:, p] @ r
    return pos


def bvh_to_camera(path: Path) -> tuple[dict, np.ndarray]:
    b = parse_bvh(path.read_text())
    assert b["names"] == list(JOINT_NAMES)
    return b, bvh_fk(b) @ CAM_TO_WORLD  # CAM_TO_WORLD is its own inverse


def read_trc(path: Path) -> dict:
    """Reads a TRC with OpenSim 4's TRCFileAdapter rules: header keys and X1..Zn labels checked,
    a data row split on tabs keeping empty fields (an empty field after the last tab is
    dropped), exactly 2 + 3 * NumMarkers fields a row, an empty X/Y/Z triple = missing (NaN)."""
    lines = path.read_text().split("\n")
    assert lines[0].split()[:2] == ["PathFileType", "4"]
    keys = [k for k in lines[1].split("\t") if k]
    assert keys == TRC_KEYS
    meta = dict(zip(keys, [v for v in lines[2].split("\t") if v]))
    labels = [k for k in lines[3].split("\t") if k]
    m = int(meta["NumMarkers"])
    assert len(labels) == m + 2 and labels[:2] == ["Frame#", "Time"]
    xyz = [k for k in lines[4].split("\t") if k]
    assert xyz == [f"{a}{i}" for i in range(1, m + 1) for a in "XYZ"]
    frames, times, data = [], [], []
    for line in lines[5:]:
        if not line:
            continue
        row = line.split("\t")
        if row[-1] == "":
            row.pop()
        assert len(row) == 2 + 3 * m, f"{len(row)} fields"
        frames.append(int(row[0]))
        times.append(float(row[1]))
        pts = []
        for k in range(m):
            trip = row[2 + 3 * k:5 + 3 * k]
            assert all(trip) or not any(trip), "a marker half missing"
            pts.append([float(v) for v in trip] if all(trip) else [np.nan] * 3)
        data.append(pts)
    assert len(data) == int(meta["NumFrames"])
    return {"meta": meta, "line1": lines[0], "names": labels[2:], "frames": np.array(frames),
            "times": np.array(times), "points": np.array(data)}


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    header = path.read_text().split("\n", 1)[0].split(",")
    return header, np.atleast_2d(np.genfromtxt(path, delimiter=",", skip_header=1))


# ----------------------------------------------------------------------- inputs
@pytest.fixture(scope="module")
def predicted_people(tmp_path_factory) -> list[np.ndarray]:
    """The pose_3d of the two people ``snappose3d predict`` finds in the bundled photo."""
    out = tmp_path_factory.mktemp("pred")
    res = CliRunner().invoke(main, ["predict", str(SAMPLE), "--out", str(out), "--no-pictures"])
    assert res.exit_code == 0, res.output
    data = json.loads((out / f"{SAMPLE.stem}.json").read_text())
    people = [np.array(p["pose_3d"], float) for p in data["frames"][0]["people"]]
    assert len(people) == 2
    return people


@pytest.fixture(scope="module")
def demo_poses() -> np.ndarray:
    with np.load(ASSETS / "demo_h36m.npz") as z:
        return z["pose_3d"].astype(np.float64)


def _descendants(j: int) -> list[int]:
    out = [c for c, p in enumerate(PARENTS) if p == j]
    for c in list(out):
        out += _descendants(c)
    return out


def _rotation(axis, deg: float) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    a = math.radians(deg)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * kx @ kx


def _turn(pose: np.ndarray, joint: int, axis, deg: float) -> np.ndarray:
    """Rotate everything below ``joint`` about it: bone lengths (and the pelvis and thorax
    triangles) stay as they are."""
    out = pose.copy()
    d = _descendants(joint)
    out[d] = pose[joint] + (pose[d] - pose[joint]) @ _rotation(axis, deg).T
    return out


def synthetic_motion(pose: np.ndarray, n: int = 50) -> np.ndarray:
    """(n, 17, 3): the pose walks through bends of legs, spine, arms and head while the whole
    body turns a full circle about the vertical and tilts; the last frame folds the left
    forearm back onto the upper arm (a half turn of the elbow)."""
    pose = pose - pose[0]
    frames = []
    for f in range(n):
        s = math.sin(2 * math.pi * f / n)
        hips = pose[J["l_hip"]] - pose[J["r_hip"]]
        p = pose.copy()
        p = _turn(p, J["r_hip"], hips, 50 * s)
        p = _turn(p, J["r_knee"], hips, -60 * max(s, 0) - 5)
        p = _turn(p, J["l_hip"], hips, -40 * s)
        p = _turn(p, J["l_knee"], hips, -60 * max(-s, 0) - 5)
        p = _turn(p, J["spine"], hips + [0, 0, 0.1], 25 * s)
        p = _turn(p, J["neck_nose"], [0.3, 1, 0.2], 40 * s)
        p = _turn(p, J["l_shoulder"], [0, 0.2, 1], 170 * (f / n))  # up to almost overhead
        p = _turn(p, J["l_elbow"], [1, 0, 0.4], 90 * s)
        p = _turn(p, J["r_shoulder"], [1, 0.3, 0], -120 * s)
        p = _turn(p, J["r_elbow"], [0.2, 1, 0], 100 * abs(s))
        p = p @ _rotation([0.1, 1, 0.05], 360 * f / n).T  # turns about the (camera) vertical
        frames.append(p)
    last = frames[-1].copy()
    sh, el, wr = last[J["l_shoulder"]], last[J["l_elbow"]], last[J["l_wrist"]]
    last[J["l_wrist"]] = el + (sh - el) / np.linalg.norm(sh - el) * np.linalg.norm(wr - el)
    frames[-1] = last
    return np.array(frames)


def _root_path(n: int) -> np.ndarray:
    t = np.arange(n) / FPS
    return np.stack([0.8 * np.sin(t), 0.2 + 0.03 * np.sin(8 * t), 4.0 + 0.5 * t], axis=1)


def _placed(positions: np.ndarray, root=None) -> np.ndarray:
    rel = positions - positions[:, :1]
    return rel if root is None else rel + root[:, None]


def _bone_lengths(p: np.ndarray) -> np.ndarray:
    return np.stack([np.linalg.norm(p[..., j, :] - p[..., q, :], axis=-1)
                     for j, q in enumerate(PARENTS) if q >= 0], axis=-1)


# ----------------------------------------------------------------------- BVH
def test_bvh_of_the_predicted_people_reads_back_to_1mm(predicted_people, tmp_path):
    for k, pose in enumerate(predicted_people):
        positions = pose[None]
        path = tmp_path / f"person{k}.bvh"
        write_bvh(path, positions, FPS)
        b, back = bvh_to_camera(path)
        err = np.linalg.norm(back - positions, axis=-1).max()
        assert err <= TOL_M, f"person {k}: {err * 1e3:.4f} mm"
        # the hierarchy: H36M names and parents, 6 root channels, 3 ZXY rotations elsewhere
        assert b["parents"] == list(PARENTS)
        assert b["channels"][0] == ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]
        assert all(c == ["Zrotation", "Xrotation", "Yrotation"] for c in b["channels"][1:])
        assert {b["names"][j] for j in b["ends"]} == LEAVES
        assert b["frame_time"] == pytest.approx(1 / FPS)
        # the world frame is y up: head over pelvis over the ankles
        world = bvh_fk(b)[0]
        assert world[J["head"], 1] > world[J["pelvis"], 1] > max(world[J["l_ankle"], 1], world[J["r_ankle"], 1])
        # the project's own BVH reader (Blender's conventions) agrees
        m = read_bvh(path)
        pos, _ = forward_kinematics(m)
        ours = [list(m.names).index(n) for n in JOINT_NAMES]
        assert np.abs(pos[:, ours] @ CAM_TO_WORLD - positions).max() <= TOL_M


@pytest.mark.parametrize("with_root", [False, True])
def test_bvh_of_a_50_frame_motion_reads_back_to_1mm(demo_poses, tmp_path, with_root):
    worst = 0.0
    for k, pose in enumerate(demo_poses):
        motion = synthetic_motion(pose)
        root = _root_path(len(motion)) if with_root else None
        path = tmp_path / f"demo{k}.bvh"
        write_bvh(path, motion, FPS, root=root)
        b, back = bvh_to_camera(path)
        expected = _placed(motion, root)
        worst = max(worst, np.linalg.norm(back - expected, axis=-1).max())
        if not with_root:
            assert np.abs(b["values"][:, :3]).max() == 0.0  # the pelvis stays at the origin
    assert worst <= TOL_M, f"{worst * 1e3:.4f} mm"


def test_bvh_bones_are_the_median_lengths(demo_poses, tmp_path):
    rng = np.random.default_rng(0)
    motion = synthetic_motion(demo_poses[0], 30)
    # stretch each bone of each frame by up to 10 %, moving everything below it along
    for f in range(len(motion)):
        for j, p in enumerate(PARENTS):
            if p >= 0:
                d = motion[f, j] - motion[f, p]
                motion[f, [j] + _descendants(j)] += rng.uniform(-0.1, 0.1) * d
    path = tmp_path / "stretchy.bvh"
    write_bvh(path, motion, FPS)
    b, back = bvh_to_camera(path)
    median = np.median(_bone_lengths(motion), axis=0)
    offsets = np.linalg.norm(b["offsets"][1:], axis=-1)
    np.testing.assert_allclose(offsets, median, atol=1e-6)
    # a rigid skeleton: every frame has the median lengths
    np.testing.assert_allclose(_bone_lengths(back), np.broadcast_to(median, (len(back), 16)), atol=1e-5)
    # End Sites continue their bone, a quarter of its length
    for j, e in b["ends"].items():
        np.testing.assert_allclose(e, 0.25 * b["offsets"][j], atol=1e-6)


def test_bvh_frames_without_a_pose_hold_the_last_pose(demo_poses, tmp_path):
    motion = synthetic_motion(demo_poses[1], 30)
    root = _root_path(len(motion))
    missing = [0, 1, 10, 29]
    positions = motion.copy()
    positions[missing] = np.nan
    positions[11, J["l_wrist"], 2] = np.nan  # one joint missing: the frame has no pose
    path = tmp_path / "gaps.bvh"
    write_bvh(path, positions, FPS, root=root)
    b, back = bvh_to_camera(path)
    assert len(back) == len(motion)
    expected = _placed(motion, root)
    has_pose = [f for f in range(len(motion)) if f not in missing + [11]]
    assert np.linalg.norm(back[has_pose] - expected[has_pose], axis=-1).max() <= TOL_M
    np.testing.assert_array_equal(b["values"][10], b["values"][9])
    np.testing.assert_array_equal(b["values"][11], b["values"][9])
    np.testing.assert_array_equal(b["values"][29], b["values"][28])
    # before the first pose: the rest pose (all rotations 0) at the first pose's root
    assert np.abs(b["values"][:2, 3:]).max() == 0.0
    np.testing.assert_allclose(back[0, 0], root[2], atol=1e-6)
    rest = bvh_fk(b)[0] - bvh_fk(b)[0, 0]  # world, y up: an upright T-pose facing +z
    assert rest[J["head"], 1] > rest[J["thorax"], 1] > 0 > rest[J["l_knee"], 1] > rest[J["l_ankle"], 1]
    assert rest[J["l_wrist"], 0] > rest[J["l_elbow"], 0] > 0 > rest[J["r_elbow"], 0] > rest[J["r_wrist"], 0]
    np.testing.assert_allclose(rest[[J["l_elbow"], J["l_wrist"]], 1], rest[J["l_shoulder"], 1], atol=1e-6)


def test_bvh_without_any_pose_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="no frame with a complete pose"):
        write_bvh(tmp_path / "x.bvh", np.full((3, 17, 3), np.nan), FPS)
    assert not (tmp_path / "x.bvh").exists()


def test_bvh_parses_with_the_pypi_bvh_package(demo_poses, tmp_path):
    bvh = pytest.importorskip("bvh")
    path = tmp_path / "demo.bvh"
    write_bvh(path, synthetic_motion(demo_poses[2], 10), FPS, root=_root_path(10))
    ours = parse_bvh(path.read_text())
    theirs = bvh.Bvh(path.read_text())
    assert theirs.get_joints_names() == list(JOINT_NAMES)
    assert theirs.nframes == 10 and theirs.frame_time == pytest.approx(1 / FPS)
    for j, name in enumerate(JOINT_NAMES):
        np.testing.assert_array_equal(theirs.joint_offset(name), ours["offsets"][j])
        assert theirs.joint_channels(name) == ours["channels"][j]
        np.testing.assert_array_equal(np.array(theirs.frames_joint_channels(name, ours["channels"][j]), float),
                                      ours["values"][:, 3 * j + 3 * (j > 0):3 * j + 3 * (j > 0) + len(ours["channels"][j])])


# ----------------------------------------------------------------------- TRC and CSV
def test_trc_reads_back_to_1mm_as_opensim_reads_it(predicted_people, demo_poses, tmp_path):
    tracks = [(pose[None], None) for pose in predicted_people]
    motion = synthetic_motion(demo_poses[3])
    tracks.append((motion, _root_path(len(motion))))
    for k, (positions, root) in enumerate(tracks):
        path = tmp_path / f"track{k}.trc"
        write_trc(path, positions, FPS, root=root)
        t = read_trc(path)
        assert t["names"] == list(JOINT_NAMES)
        assert t["meta"]["Units"] == "m" and float(t["meta"]["DataRate"]) == FPS
        assert t["line1"].split("\t")[3] == path.name and "y up" in t["line1"]
        np.testing.assert_array_equal(t["frames"], np.arange(1, len(positions) + 1))
        np.testing.assert_allclose(t["times"], np.arange(len(positions)) / FPS, atol=1e-6)
        back = t["points"] @ CAM_TO_WORLD
        err = np.linalg.norm(back - _placed(positions, root), axis=-1).max()
        assert err <= TOL_M, f"track {k}: {err * 1e3:.4f} mm"
        if k == 0:  # y up
            assert t["points"][0, J["head"], 1] > t["points"][0, J["pelvis"], 1] > t["points"][0, J["r_ankle"], 1]


def test_csv_reads_back_to_1mm_in_the_camera_frame(predicted_people, demo_poses, tmp_path):
    motion = synthetic_motion(demo_poses[0])
    tracks = [(pose[None], None) for pose in predicted_people] + [(motion, _root_path(len(motion)))]
    for k, (positions, root) in enumerate(tracks):
        path = tmp_path / f"track{k}.csv"
        write_csv(path, positions, FPS, root=root)
        header, data = read_csv(path)
        assert header == ["frame", "time_s"] + [f"{n}_{a}" for n in JOINT_NAMES for a in "xyz"]
        np.testing.assert_array_equal(data[:, 0], np.arange(len(positions)))
        np.testing.assert_allclose(data[:, 1], np.arange(len(positions)) / FPS, atol=1e-6)
        back = data[:, 2:].reshape(-1, 17, 3)
        err = np.linalg.norm(back - _placed(positions, root), axis=-1).max()
        assert err <= TOL_M, f"track {k}: {err * 1e3:.4f} mm"
    # the JSON's root-relative pose_3d comes out as it went in
    np.testing.assert_allclose(read_csv(tmp_path / "track0.csv")[1][0, 2:].reshape(17, 3),
                               predicted_people[0], atol=1e-6)


@pytest.mark.parametrize("write, read", [(write_trc, "trc"), (write_csv, "csv")])
def test_trc_and_csv_leave_missing_joints_empty(demo_poses, tmp_path, write, read):
    motion = synthetic_motion(demo_poses[2], 12)
    positions = motion.copy()
    positions[[0, 5]] = np.nan
    positions[7, J["r_wrist"]] = np.nan
    path = tmp_path / f"gaps.{read}"
    write(path, positions, FPS)
    if read == "trc":
        back = read_trc(path)["points"] @ CAM_TO_WORLD
        row = path.read_text().split("\n")[5 + 7].split("\t")
        assert row[2 + 3 * J["r_wrist"]:5 + 3 * J["r_wrist"]] == ["", "", ""]
    else:
        back = read_csv(path)[1][:, 2:].reshape(-1, 17, 3)
    expected = _placed(positions)
    assert back.shape == expected.shape
    np.testing.assert_array_equal(np.isnan(back), np.isnan(expected))
    assert np.isnan(back[[0, 5]]).all() and np.isnan(back[7, J["r_wrist"]]).all()
    assert np.isfinite(np.delete(back[7], J["r_wrist"], axis=0)).all()
    ok = np.isfinite(expected)
    assert np.abs(back[ok] - expected[ok]).max() <= TOL_M


# ----------------------------------------------------------------------- bad input
GOOD = np.zeros((4, 17, 3))
BAD = [
    (dict(positions=np.zeros((4, 16, 3))), r"positions must have shape \(F, 17, 3\).*\(4, 16, 3\)"),
    (dict(positions=np.zeros((17, 3))), r"positions must have shape"),
    (dict(positions=np.zeros((4, 17, 2))), r"positions must have shape"),
    (dict(positions=np.zeros((0, 17, 3))), r"positions must have shape.*F >= 1"),
    (dict(positions=[["a"] * 3] * 17), r"positions must be"),
    (dict(positions=np.full((4, 17, 3), np.inf)), r"positions holds infinite"),
    (dict(fps=0), r"fps must be a positive number.*0"),
    (dict(fps=-30.0), r"fps must be a positive number"),
    (dict(fps=float("nan")), r"fps must be a positive number"),
    (dict(fps="fast"), r"fps must be a positive number"),
    (dict(root=np.zeros((3, 3))), r"root must have shape \(4, 3\).*\(3, 3\)"),
    (dict(root=np.zeros((4, 17, 3))), r"root must have shape"),
    (dict(root=np.full((4, 3), -np.inf)), r"root holds infinite"),
]


@pytest.mark.parametrize("write", [write_bvh, write_trc, write_csv])
@pytest.mark.parametrize("bad, message", BAD)
def test_bad_input_is_a_value_error_naming_the_problem(tmp_path, write, bad, message):
    args = dict(positions=GOOD, fps=FPS, root=None) | bad
    path = tmp_path / "out.file"
    with pytest.raises(ValueError, match=message):
        write(path, args["positions"], args["fps"], root=args["root"])
    assert not path.exists()
