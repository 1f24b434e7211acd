"""The world frame: the floor at height 0, z up, heading from the camera (issue #25, item 3).

The camera frame is :mod:`snappose3d.camera`'s (x right, y down, z forward, metres); the
floor is a :class:`snappose3d.floor.Floor` in it (``normal . X + height = 0``, the plane the
ankles stand on). The world frame is right-handed, metres:

* z: the floor's normal (up, against gravity); a point's z is its height above the floor;
* x: the camera's x axis projected on the floor (where the camera's x is vertical, a camera
  rolled by 90 degrees, x is taken at right angles to its optical axis's projection instead);
* y = z cross x: the camera's optical axis projected on the floor (forward);
* the origin: the floor's point straight below the camera, which stands at (0, 0, height).

``world = rotation @ camera + translation`` (:class:`WorldFrame`). Its uncertainty comes from
the floor's covariance of (normal, height) and a point's own camera-frame spread, taken as
independent (:meth:`WorldFrame.std`).

:func:`estimate_floor` finds the floor of one image (:func:`floor.floor_from_image`, the
people standing on it) or of a video's people over all its frames
(:func:`floor.floor_from_video`, which assumes a static camera).
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from . import floor as fl
from .floor import Floor, FloorError
from .skeleton import NUM_JOINTS

# The world frame as the JSON outputs state it.
WORLD_FRAME_TEXT = ("m, world frame: z up (the floor's normal), the floor at z = 0, x the camera's x projected "
                    "on the floor, y forward (z cross x), the origin on the floor below the camera")
# Below this length the camera's x projected on the floor is no direction (x along the normal).
_PROJECTED_MIN = 1e-3
# Step (in normal components) of the numerical derivative of the rotation by the normal.
_STEP = 1e-6


def rotation_from_normal(normal: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose rows are the world's x, y, z axes in the camera frame, for a
    floor of unit up ``normal`` (3,) in the camera frame (the module docstring); ``normal``
    is normalised first, so a perturbed one still gives a rotation."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    x = np.array([1.0, 0.0, 0.0]) - n[0] * n
    if np.linalg.norm(x) < _PROJECTED_MIN:  # the camera's x is vertical: use its optical axis
        y = np.array([0.0, 0.0, 1.0]) - n[2] * n
        y /= np.linalg.norm(y)
        return np.stack([np.cross(y, n), y, n])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(n, x), n])


@dataclass(frozen=True, eq=False)  # arrays: no elementwise __eq__ or hash
class WorldFrame:
    """The world frame of a ``floor`` (module docstring): ``rotation`` (3, 3) and
    ``translation`` (3,) m take camera-frame points to it."""

    floor: Floor
    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def from_floor(cls, floor: Floor) -> WorldFrame:
        """The world frame standing on ``floor``: the camera at (0, 0, floor.height)."""
        return cls(floor, rotation_from_normal(floor.normal), np.array([0.0, 0.0, floor.height]))

    def points(self, camera: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points, m -> (..., 3) world points, m (NaN stays NaN)."""
        return np.asarray(camera, dtype=np.float64) @ self.rotation.T + self.translation

    def std(self, camera: np.ndarray, camera_std: np.ndarray) -> np.ndarray:
        """Per world axis standard deviations (..., 3) m of the world points of ``camera``
        (..., 3) m whose camera-frame standard deviations are ``camera_std`` (..., 3) m
        (independent axes): that spread turned into the world frame plus the floor's
        uncertainty, (normal, height) covariance, at each point (its normal turns the frame
        about the camera, so a point's share grows with its distance from the camera)."""
        x = np.asarray(camera, dtype=np.float64)
        s = np.asarray(camera_std, dtype=np.float64)
        var_point = (s ** 2) @ (self.rotation ** 2).T  # diag(R diag(s^2) R^T)
        # d(world)/d(normal_i) X, numerically (the rotation renormalises), and d/d(height) = e_z.
        jac = np.concatenate([np.einsum("iab,...b->...ai", self._rotation_by_normal, x),
                              np.broadcast_to([[0.0], [0.0], [1.0]], x.shape + (1,))], -1)  # (..., 3, 4)
        var_floor = np.einsum("...ai,ij,...aj->...a", jac, self.floor.covariance, jac)
        return np.sqrt(var_point + var_floor)

    @functools.cached_property
    def _rotation_by_normal(self) -> np.ndarray:
        """(3, 3, 3): d(rotation)/d(normal_i), by central differences."""
        n = self.floor.normal
        return np.stack([(rotation_from_normal(n + _STEP * e) - rotation_from_normal(n - _STEP * e)) / (2 * _STEP)
                         for e in np.eye(3)])

    def record(self, source: str) -> dict:
        """The JSON fields of this frame: the floor (its normal and height in the camera frame,
        their uncertainty, the contacts it was fitted to), the camera's pose on it (pitch,
        roll, height, and the rotation and position that take camera points to the world),
        and ``source``, how the floor was found."""
        floor = self.floor
        pitch_std, roll_std = floor.angles_std_deg
        r = 6  # a microradian, a micrometre: far finer than the fit
        return {"source": source,
                "floor": {"normal": np.round(floor.normal, r).tolist(), "height": round(floor.height, r),
                          "normal_std_deg": round(floor.normal_std_deg, 4), "height_std": round(floor.height_std, r),
                          "covariance": np.round(floor.covariance, 12).tolist(), "contacts": floor.contacts,
                          "residual_std": None if not np.isfinite(floor.residual_std) else round(floor.residual_std, r)},
                "camera": {"pitch_deg": round(floor.pitch_deg, 4), "roll_deg": round(floor.roll_deg, 4),
                           "height": round(floor.height, r), "pitch_std_deg": round(pitch_std, 4),
                           "roll_std_deg": round(roll_std, 4), "height_std": round(floor.height_std, r),
                           "rotation": np.round(self.rotation, 9).tolist(),
                           "position": np.round(self.translation, r).tolist()}}


def estimate_floor(pose_camera: np.ndarray, video: bool, speed: np.ndarray | None = None,
                   people: np.ndarray | None = None) -> Floor:
    """The floor under lifted people (N, 17, 3) m in the camera frame (NaN rows: no one):
    a video's, all frames and people together (``speed`` (N, 2) and ``people`` (N,), who each
    row is, whose sizes the fit frees: :func:`floor.floor_from_video`; a static camera
    assumed), or one image's people
    (:func:`floor.floor_from_image`, standing on it). Raises :class:`FloorError` where no
    floor can be found (too few feet, people on one line without a prior), or where the floor
    found faces away from the people (their mean up axis below it: the camera would stand
    under the floor)."""
    p = np.asarray(pose_camera, dtype=np.float64)
    if p.ndim != 3 or not len(p) or not np.isfinite(p).all(axis=(1, 2)).any():
        raise FloorError("no lifted person to find the floor under")
    if not video:
        lifted = np.isfinite(p).all(axis=(1, 2))
        p, people = p[lifted], None if people is None else np.asarray(people)[lifted]
    floor = fl.floor_from_video(p, speed, people=people) if video else fl.floor_from_image(p, people=people)
    ups = fl.body_up(p)
    up = np.nanmean(ups[np.isfinite(ups).all(1)], axis=0)
    if up @ floor.normal <= 0:
        raise FloorError(f"the floor found (normal {np.round(floor.normal, 3).tolist()} in the camera frame) faces "
                         "away from the people's up axes: the camera would stand below it")
    if video and people is not None:  # a person with no contact in the fit: sized by their ankles
        labels = np.asarray(people)
        missing = [t for t in np.unique(labels).tolist() if t not in floor.scales]
        sizes = {t: fl.size_from_ankles(floor, p[labels == t]) for t in missing}
        floor = dataclasses.replace(floor, scales={**floor.scales, **sizes})
    return floor


# A streamed video's floor (--smooth online): fitted over the frames so far after
# ONLINE_FIRST_FIT_S, refitted each time they have doubled, last at ONLINE_FIT_UNTIL_S: a
# static camera's floor does not move, and the feet of that long pin it down (the floor of a
# 5 s Human3.6M clip is off by a few degrees). Doubling keeps the fits' total cost about twice
# the last one's (some 0.3 s for two people at 60 fps on two cores).
ONLINE_FIRST_FIT_S = 1.0
ONLINE_FIT_UNTIL_S = 30.0


class OnlineFloor:
    """A static camera's floor while its video streams: :meth:`add` each frame's lifted people,
    get the floor fitted so far (:func:`estimate_floor` over the frames added, each track's
    size freed, the ankles' speed :func:`floor.foot_speed` of each track's 2D), or None
    before one is found. Fitted after ONLINE_FIRST_FIT_S, refitted whenever the frames have
    doubled and at ONLINE_FIT_UNTIL_S, then kept; a refit that fails keeps the floor before it."""

    def __init__(self, fps: float):
        if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a finite number > 0, got {fps!r}")
        self.fps = float(fps)
        self.until = int(round(ONLINE_FIT_UNTIL_S * self.fps))
        self.next_fit = min(max(1, int(round(ONLINE_FIRST_FIT_S * self.fps))), self.until)
        self.frames = 0
        self.seen: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}  # track -> (frame, pose, 2D)
        self.floor: Floor | None = None

    def add(self, people: dict[int, tuple[np.ndarray, np.ndarray]]) -> Floor | None:
        """One frame's people by track number: (pose (17, 3) m placed in the camera frame,
        keypoints (17, 2) px). Returns the floor so far (None: none yet)."""
        if self.frames < self.until:
            for t, (pose, keypoints) in people.items():
                self.seen.setdefault(t, []).append((self.frames, np.asarray(pose, float), np.asarray(keypoints, float)))
        self.frames += 1
        if self.frames == self.next_fit:
            self.next_fit = min(2 * self.next_fit, self.until) if self.next_fit < self.until else -1
            if self.seen:
                self._refit()
        return self.floor

    def _refit(self) -> None:
        poses, speeds, who = [], [], []
        for t, rows in self.seen.items():
            first, last = rows[0][0], rows[-1][0]
            pose = np.full((last - first + 1, NUM_JOINTS, 3), np.nan)
            k2d = np.full((last - first + 1, NUM_JOINTS, 2), np.nan)
            for f, p, k in rows:
                pose[f - first], k2d[f - first] = p, k
            with np.errstate(divide="ignore", invalid="ignore"):  # a 2D pose of no height: no speed
                speeds.append(fl.foot_speed(k2d, self.fps))
            poses.append(pose)
            who.append(np.full(len(pose), t))
        try:
            self.floor = estimate_floor(np.concatenate(poses), True, np.concatenate(speeds), np.concatenate(who))
        except FloorError:
            pass  # too few feet so far: the floor before stays


@dataclass(frozen=True, eq=False)
class WorldPoses:
    """Lifted people in a :class:`WorldFrame`, m: ``pose`` (N, 17, 3) placed (not
    root-relative: the feet of people standing on the floor near z = 0) with ``pose_std``
    (N, 17, 3) per joint and world axis, ``root`` (N, 3) the root (pelvis) with ``root_std``
    (N, 3); NaN where a person has no pose."""

    pose: np.ndarray
    pose_std: np.ndarray
    root: np.ndarray
    root_std: np.ndarray


def world_poses(frame: WorldFrame, pose: np.ndarray, root: np.ndarray, joint_std: np.ndarray,
                root_std: np.ndarray) -> WorldPoses:
    """People lifted as ``pose`` (N, 17, 3) m root-relative in the camera frame, placed at
    ``root`` (N, 3) m in it, with the hypotheses' spread ``joint_std`` (N, 17) m (per
    coordinate) and ``root_std`` (N, 3) m, in ``frame``. A joint's camera-frame spread is
    its own and its root's, taken as independent (``sqrt(joint_std^2 + root_std^2)`` per
    axis), then :meth:`WorldFrame.std` adds the floor's."""
    pose, root = np.asarray(pose, dtype=np.float64), np.asarray(root, dtype=np.float64)
    joint_std, root_std = np.asarray(joint_std, dtype=np.float64), np.asarray(root_std, dtype=np.float64)
    placed = pose + root[:, None]
    spread = np.sqrt(root_std[:, None] ** 2 + joint_std[..., None] ** 2)
    return WorldPoses(frame.points(placed), frame.std(placed, spread), frame.points(root), frame.std(root, root_std))
