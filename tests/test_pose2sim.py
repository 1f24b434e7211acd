"""Pose2Sim sample: Qualisys calibration, triangulation and the triangulated reference."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from snappose3d.data.readers.pose2sim import (load_qca_calibration, load_reference, parse_qca, project_points,
                                      reprojection_errors, triangulate, triangulate_robust, undistort_points)

from conftest import SAMPLES, need

SAMPLE = SAMPLES / "pose2sim_multiperson"
CALIB = SAMPLE / "calibration" / "Calib.qca.txt"
SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "pose2sim_reference.py"
REFERENCE_FRAMES = 12  # the reference the test builds: the first frames of each view

TINY_QCA = """<?xml version='1.0' encoding='ASCII'?>
<calibration><cameras>
  <camera serial="camA" viewrotation="0">
    <fov_video bottom="99" left="10" right="209" top="0"/>
    <transform r11="1" r12="0" r13="0" r21="0" r22="1" r23="0" r31="0" r32="0" r33="1" x="0" y="0" z="5000"/>
    <intrinsic centerPointU="6400" centerPointV="3200" focalLengthU="6400" focalLengthV="12800"
               radialDistortion1="0.1" radialDistortion2="0.01" radialDistortion3="0"
               tangentalDistortion1="0.001" tangentalDistortion2="0.002"/>
  </camera>
</cameras></calibration>"""


@pytest.fixture(scope="module")
def cams():
    need(CALIB, "Pose2Sim calibration")
    return load_qca_calibration(CALIB)


def test_parse_tiny_qca():
    cam = parse_qca(TINY_QCA)["camA"]
    np.testing.assert_allclose(cam.f, [100, 200])  # 1/64 px -> px
    np.testing.assert_allclose(cam.c, [100 - 10, 50])  # minus the fov_video window's corner
    np.testing.assert_allclose(cam.T, [0, 0, 5])  # mm -> m
    assert (cam.width, cam.height) == (200, 100)
    np.testing.assert_allclose(cam.k, [0.1, 0.01, 0])
    np.testing.assert_allclose(cam.p, [0.001, 0.002])
    # Identity Qualisys rotation at z = 5 m: the camera looks down -z (at the origin), y up.
    np.testing.assert_allclose(cam.world_to_camera(np.array([0.0, 0, 0])), [0, 0, 5])
    np.testing.assert_allclose(cam.world_to_camera(np.array([0.0, 1, 5 - 1])), [0, -1, 1])
    np.testing.assert_allclose(project_points(cam, np.array([0.0, 0, 0])), cam.c)


def test_undistort_inverts_project(cams):
    cam = cams["cam01"]
    x = np.random.default_rng(1).uniform([-1, -1, 0], [1, 1, 2], (100, 3))
    uv = project_points(cam, x)
    xc = cam.world_to_camera(x)
    np.testing.assert_allclose(undistort_points(cam, uv), xc[:, :2] / xc[:, 2:], atol=1e-9)


def test_calibration_orthonormal_and_facing_the_room(cams):
    assert sorted(cams) == ["cam01", "cam02", "cam03", "cam04"]
    for cam in cams.values():
        np.testing.assert_allclose(cam.R.T @ cam.R, np.eye(3), atol=1e-9)
        assert np.linalg.det(cam.R) == pytest.approx(1.0)
        # The lab's centre is in front of every camera and inside its image.
        z = cam.world_to_camera(np.array([0.0, 0.0, 1.0]))
        assert z[2] > 0
        u, v = project_points(cam, np.array([0.0, 0.0, 1.0]))
        assert 0 <= u < cam.width and 0 <= v < cam.height


def test_triangulation_exact_through_real_cameras(cams):
    cl = list(cams.values())
    x = np.random.default_rng(0).uniform([-1.5, -1.5, 0], [1.5, 1.5, 2], (2000, 3))
    uv = np.stack([project_points(c, x) for c in cl])
    # Keep points seen inside every image: far outside it the distortion polynomial (k2 > 0)
    # is no longer invertible, and no real observation comes from there.
    inside = np.all([(u[:, 0] >= 0) & (u[:, 0] < c.width) & (u[:, 1] >= 0) & (u[:, 1] < c.height)
                     for u, c in zip(uv, cl)], axis=0)
    x, uv = x[inside][:200], uv[:, inside][:, :200]
    assert len(x) == 200
    np.testing.assert_allclose(triangulate(cl, uv), x, atol=1e-6)
    np.testing.assert_allclose(triangulate(cl, uv, np.random.default_rng(1).uniform(0.1, 1, (4, 200))), x, atol=1e-6)
    # A corrupted view is dropped by the robust version; fewer than 2 views gives NaN.
    bad = uv.copy()
    bad[2, :50] += 80.0
    xr, used = triangulate_robust(cl, bad, np.ones((4, 200)))
    np.testing.assert_allclose(xr, x, atol=1e-6)
    assert not used[2, :50].any() and used[:, 50:].all()
    w = np.zeros((4, 200))
    w[0] = 1
    assert np.isnan(triangulate(cl, uv, w)).all()


@pytest.fixture(scope="module")
def reference_file(tmp_path_factory) -> Path:
    """The triangulated reference of the Pose2Sim sample's first REFERENCE_FRAMES frames, built
    here by scripts/pose2sim_reference.py from the sample at hand."""
    need(SAMPLE / "videos", "Pose2Sim sample videos")
    need(CALIB, "Pose2Sim calibration")
    spec = importlib.util.spec_from_file_location("pose2sim_reference", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path_factory.mktemp("pose2sim") / "reference.npz"
    assert script.main(["--videos", str(SAMPLE / "videos"), "--calibration", str(CALIB), "--out", str(out),
                        "--max-frames", str(REFERENCE_FRAMES)]) == 0
    return out


def test_reference_reprojects_onto_mediapipe(reference_file):
    ref = load_reference(reference_file)
    assert ref["mp_2d"].shape[0] == REFERENCE_FRAMES
    cl = list(ref["cameras"].values())
    F, P, V = ref["mp_2d"].shape[:3]
    assert ref["world_3d"].shape == (F, P, 33, 3) and ref["camera_3d"].shape == (F, P, V, 33, 3)
    used = ref["used"] & (ref["mp_score"] >= 0.5)
    for v, cam in enumerate(cl):
        uv = project_points(cam, ref["world_3d"])
        err = np.linalg.norm(uv - ref["mp_2d"][:, :, v], axis=-1)
        np.testing.assert_allclose(err[np.isfinite(err)], ref["reproj_err"][:, :, v][np.isfinite(err)], atol=1e-6)
        # MediaPipe 2D on 1088x1920 frames: a median of a few px up to ~15 (one view sees the
        # closest person from behind, partly cut off).
        assert np.median(err[used[:, :, v]]) < 15.0, cam.name
        np.testing.assert_allclose(ref["camera_3d"][:, :, v], cam.world_to_camera(ref["world_3d"]), atol=1e-9)
    # reprojection_errors agrees with the stored errors.
    e0 = reprojection_errors(cl, ref["world_3d"][0, 0], ref["mp_2d"][0, 0])
    np.testing.assert_allclose(e0[np.isfinite(e0)], ref["reproj_err"][0, 0][np.isfinite(e0)], atol=1e-6)


def test_scored_on_limbs_leaves_the_hips_out():
    """A pose right on the limbs and wrong at the hips, pelvis and nose scores 0 on the limb
    joints and more on the 14 shared; the rows given are not changed."""
    from snappose3d.data.readers.pose2sim import LIMB_JOINTS, SHARED_JOINTS, scored_on
    from snappose3d.data.rows import Rows
    from snappose3d.metrics import p_mpjpe

    rng = np.random.default_rng(3)
    truth = rng.normal(0, 0.3, (5, 17, 3))
    unshared = [j for j in range(17) if j not in SHARED_JOINTS]
    truth[:, unshared] = np.nan  # what reference_rows leaves NaN
    guess = truth.copy()
    guess[:, [0, 1, 4, 9]] += [0.0, 0.1, 0.0]  # hips, pelvis and nose 10 cm off, as MediaPipe's hips sit
    rows = Rows(np.zeros((5, 17, 2)), truth.copy(), np.full((5, 2), 100.0), np.array(["v"] * 5), np.arange(5),
                extra={"baseline_3d": guess.copy()})
    limbs = scored_on(rows)
    assert set(np.flatnonzero(np.isfinite(limbs.pose_3d[0, :, 0]))) == set(LIMB_JOINTS)
    assert set(np.flatnonzero(np.isfinite(limbs.extra["baseline_3d"][0, :, 0]))) == set(LIMB_JOINTS)
    np.testing.assert_allclose(p_mpjpe(limbs.extra["baseline_3d"], limbs.pose_3d), 0.0, atol=1e-9)
    assert (p_mpjpe(guess, truth) > 0.02).all()  # four of 14 joints 10 cm off: well above 0 there
    np.testing.assert_array_equal(rows.pose_3d, truth)  # the input untouched
    np.testing.assert_array_equal(rows.extra["baseline_3d"], guess)


def test_the_limbs_dataset_is_the_reference_scored_on_the_limb_joints(reference_file):
    from snappose3d.data.readers.pose2sim import LIMB_JOINTS
    from snappose3d.evaluation.runner import load_rows

    shared, _, _ = load_rows("pose2sim", reference_file)
    limbs, report, _ = load_rows("pose2sim_limbs", reference_file)
    np.testing.assert_array_equal(limbs.keypoints_2d, shared.keypoints_2d)  # the same rows, lifted alike
    scored = np.isfinite(limbs.pose_3d).all(-1)
    assert scored[:, list(LIMB_JOINTS)].any(0).all() and not scored[:, [0, 1, 4, 9]].any()
    np.testing.assert_array_equal(limbs.pose_3d[:, list(LIMB_JOINTS)], shared.pose_3d[:, list(LIMB_JOINTS)])
    assert "limb joints" in report["target"]
