"""Feet that stay put: when an ankle is planted, and smoothing that holds it still.

Camera frame as in :mod:`snappose3d.camera` (x right, y down, z forward, metres), one
person's track over a video of a *static* camera: ``pose`` (F, 17, 3) root-relative,
``root`` (F, 3) in the camera frame, NaN where the person was not lifted. Contacts are per
ankle, (F, 2) booleans in the order of :data:`snappose3d.floor.ANKLES` (right, left).

* :func:`foot_contacts`: an ankle is planted on a frame when it is near the floor (its
  height above the plane, less CONTACT_SIGMAS of its hypotheses' spread, at most
  CONTACT_HEIGHT_M) and slow (its speed at most MAX_PLANTED_SPEED body heights per
  second: the smoothed 2D's, :func:`image_foot_speed`, or without 2D the smoothed track's
  along the floor, :func:`contact_speed`); runs shorter than MIN_CONTACT_S are dropped.
* :func:`smooth_planted`: the smoother of :mod:`snappose3d.smoothing` with the planted feet
  held still. The pose is smoothed as before (root-relative, so its MPJPE is untouched);
  the root's track gets, on every frame with a planted ankle, a pseudo-measurement of its
  velocity: a planted ankle does not move, so ``root' = -(ankle - root)'``, the smoothed
  pose's ankle velocity turned round (both ankles planted: their mean), with an sd that
  grows with that speed (PLANTED_VELOCITY_STD, PLANTED_VELOCITY_REL: the lifted legs'
  velocity error). The whole body follows the root, so the foot stays where it was put
  while the root's noisy depth measurements place the run as a whole.
* :func:`smooth_with_contacts`: both in one: smooth, find the contacts on the smoothed
  track, smooth the root again with them held. What a video's offline smoothing calls.
* :class:`OnlinePlanted`: the same, causal, frame by frame (``--smooth online``).

The constants were chosen on Human3.6M training subjects (S1, S5-S8) only
(``scripts/measure_skating.py``, ``docs/results/skating``), the online ones by its online grid.
"""
from __future__ import annotations

import warnings
from collections import deque
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .checks import InputError
from .floor import ANKLES, UP_TO, Floor, foot_speed, windowed_step
from .skeleton import NUM_JOINTS, ROOT
from .smoothing import DEFAULT_ONLINE_PROCESS_NOISE, MIN_SPREAD, OnlineSmoother, root_spread, smooth

# An ankle on the ground stands at the floor (the plane the ankles stand on, floor.Floor); heel
# strike to toe off lifts it by a few centimetres, a swinging foot's by 10 to 20.
CONTACT_HEIGHT_M = 0.05
# The height test allows this many of the ankle's hypothesis spreads (joint_std): an ankle the
# lifter is unsure of is not ruled out of contact by its height alone.
CONTACT_SIGMAS = 1.0
# A planted ankle's speed along the floor, body heights per second: at most this. A stance foot
# stays put while the body moves over it; a swinging one moves at twice the walking speed,
# more than a body height per second. Chosen on the training subjects with the smoothed image
# speed (image_foot_speed), which is lower than floor.foot_speed of raw 2D
# (floor.MAX_CONTACT_SPEED, 0.5, picks the floor's points).
MAX_PLANTED_SPEED = 0.2
# Contact runs shorter than this are dropped: a stance lasts 0.3 s or more even when running.
MIN_CONTACT_S = 0.1
# image_foot_speed smooths the 2D track first (a detector's 2D jitters from frame to frame by
# a few per cent of the body; differences of raw frames see it as speed): the noise it
# assumes, body heights, and its process noise, body heights^2 / s^3 (the lifted poses'
# DEFAULT_PROCESS_NOISE over a 1.3 m body, rounded). Set beforehand; of the values tried on
# the training clips (noise 0.02 to 0.1, process noise 0.03 to 3) none gave less skating.
# The price: a sharp swing's speed spreads about a quarter second into the stance.
IMAGE_JITTER = 0.05
IMAGE_PROCESS_NOISE = 0.1
# The sd of the planted-root velocity pseudo-measurement, per axis: PLANTED_VELOCITY_STD m/s
# plus PLANTED_VELOCITY_REL times the planted ankle's speed relative to the root. It is the
# error of the smoothed pose's ankle velocity on true contacts, which grows with the speed
# (the lifter's stance leg sweeps back too slowly when walking), fitted on the training
# subjects (scripts/measure_skating.py, rounded).
PLANTED_VELOCITY_STD = 0.06
PLANTED_VELOCITY_REL = 0.33
# Causal (OnlinePlanted): the image speed is a filter's velocity, which sees no later frame and
# is about twice as noisy as the smoothed one on true contacts, so its filter is stiffer and the
# speed allowed higher. Chosen on the training subjects by scripts/measure_skating.py's online grid.
ONLINE_IMAGE_PROCESS_NOISE = 0.01
ONLINE_MAX_PLANTED_SPEED = 0.4
# The person's 2D size for that speed: the median over this many seconds so far (a long stream's
# whole past would cost a growing median each frame; offline, the track's whole median).
ONLINE_SIZE_WINDOW_S = 10.0


def _track(name: str, value: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array: {exc}") from exc
    if a.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {a.shape}")
    if np.isinf(a).any():
        raise InputError(f"{name} holds infinite values (NaN marks a frame not lifted)")
    return a


def _frames(pose: ArrayLike) -> int:
    shape = np.shape(pose)
    if len(shape) != 3 or shape[1:] != (NUM_JOINTS, 3) or shape[0] == 0:
        raise InputError(f"pose must have shape (F, {NUM_JOINTS}, 3) with F >= 1, got {shape}")
    return shape[0]


def _number(name: str, value: object, zero: bool) -> float:
    """A finite number > 0 (>= 0 with ``zero``), or InputError."""
    if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, bool) \
            or not np.isfinite(value) or value < 0 or (value == 0 and not zero):
        raise InputError(f"{name} must be a finite number {'>= 0' if zero else '> 0'}, got {value!r}")
    return float(value)


def _fps(fps: float) -> float:
    return _number("fps", fps, zero=False)


def contact_speed(pose_camera: ArrayLike, floor: Floor, fps: float) -> np.ndarray:
    """Each ankle's speed along the floor, (F, 2) body heights per second, from camera-frame
    poses (F, 17, 3) m: its displacement over floor.SPEED_WINDOW_S either side (as
    :func:`floor.foot_speed` does in the image) with the part along the floor's normal taken
    out, over the person's size (the thorax to the ankles' midpoint, 3D). Frames near the
    ends use the frames they have; NaN where a pose is. Pass smoothed poses: a lifted
    root's depth jumps from frame to frame by tens of centimetres."""
    fps = _fps(fps)
    p = _track("pose_camera", pose_camera, (_frames(pose_camera), NUM_JOINTS, 3))
    ankles = p[:, list(ANKLES)]
    move, dt = windowed_step(ankles, fps)
    move = move - (move @ floor.normal)[..., None] * floor.normal
    size = np.linalg.norm(p[:, UP_TO] - ankles.mean(1), axis=-1)
    return np.linalg.norm(move, axis=-1) / dt[:, None] / size[:, None]


def image_foot_speed(keypoints_2d: ArrayLike, fps: float, visible: ArrayLike | None = None,
                     jitter: float = IMAGE_JITTER, process_noise: float = IMAGE_PROCESS_NOISE) -> np.ndarray:
    """Each ankle's image speed, (F, 2) body heights per second, of one track's 2D keypoints
    (F, 17, 2) px (``visible`` (F, 17): the joints seen; the others, and NaN ones, are
    missing): the track smoothed (:func:`smoothing.smooth`, in units of the person's median
    2D size, the thorax to the ankles' midpoint, with noise ``jitter`` and
    ``process_noise``, body heights^2 / s^3), then :func:`floor.foot_speed`. The image
    speed sees no motion along the camera's rays, but no depth noise either."""
    fps = _fps(fps)
    k = np.asarray(keypoints_2d, dtype=np.float64)
    if k.ndim != 3 or k.shape[1:] != (NUM_JOINTS, 2) or k.shape[0] == 0:
        raise InputError(f"keypoints_2d must have shape (F, {NUM_JOINTS}, 2) with F >= 1, got {k.shape}")
    if visible is not None:
        v = np.asarray(visible, bool)
        if v.shape != k.shape[:2]:
            raise InputError(f"visible must have shape {k.shape[:2]}, got {v.shape}")
        k = np.where(v[..., None], k, np.nan)
    k = np.where(np.isfinite(k), k, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no frame with both: a NaN size
        size = float(np.nanmedian(np.linalg.norm(k[:, UP_TO] - k[:, list(ANKLES)].mean(1), axis=-1)))
    if not (np.isfinite(size) and size > 0):
        return np.full((len(k), len(ANKLES)), np.nan)
    x = np.concatenate([k / size, np.zeros(k.shape[:2] + (1,))], -1)
    s = np.where(np.isnan(x).any(-1), np.nan, jitter)
    smoothed = smooth(x, s, fps, process_noise=process_noise)[..., :2] * size
    return foot_speed(smoothed, fps)


def drop_short_runs(contacts: np.ndarray, frames: int) -> np.ndarray:
    """(F, K) booleans with every run of True shorter than ``frames`` set False (a new array)."""
    c = np.asarray(contacts, bool)
    out = c.copy()
    padded = np.concatenate([np.zeros((1,) + c.shape[1:], bool), c, np.zeros((1,) + c.shape[1:], bool)])
    for k in range(c.shape[1]):
        edges = np.flatnonzero(np.diff(padded[:, k].astype(np.int8)))
        for start, end in zip(edges[::2], edges[1::2]):
            if end - start < frames:
                out[start:end, k] = False
    return out


def foot_contacts(pose_camera: ArrayLike, joint_std: ArrayLike, floor: Floor, fps: float,
                  speed: ArrayLike | None = None, max_speed: float = MAX_PLANTED_SPEED,
                  max_height: float = CONTACT_HEIGHT_M, sigmas: float = CONTACT_SIGMAS,
                  min_run_s: float = MIN_CONTACT_S) -> np.ndarray:
    """Which ankles are planted on which frames: (F, 2) bool, columns floor.ANKLES (right, left).

    ``pose_camera`` (F, 17, 3) m: one person's track in the camera frame (pose + root;
    smoothed is best, :func:`contact_speed`), ``joint_std`` (F, 17) m its hypotheses' spread,
    ``floor`` the plane the ankles stand on (:func:`floor.floor_from_video`), ``fps`` frames
    per second. An ankle is planted where ``floor.above(ankle) - sigmas * std <= max_height``
    (m) and its ``speed`` (F, 2) body heights per second is at most ``max_speed``. Give
    ``speed = image_foot_speed(keypoints_2d, fps, visible)`` of the track's 2D, for which
    MAX_PLANTED_SPEED was chosen; None: :func:`contact_speed` of the poses, which the root's
    depth noise makes a weaker test (on Human3.6M it finds about half the true contacts and
    removes a fifth of the skating, against two thirds). Runs shorter than ``min_run_s``
    seconds are dropped. A NaN pose, spread or speed is no contact."""
    fps = _fps(fps)
    frames = _frames(pose_camera)
    p = _track("pose_camera", pose_camera, (frames, NUM_JOINTS, 3))
    s = _track("joint_std", joint_std, (frames, NUM_JOINTS))
    v = contact_speed(p, floor, fps) if speed is None else _track("speed", speed, (frames, len(ANKLES)))
    near_and_slow = _near_and_slow(floor.above(p[:, list(ANKLES)]), s[:, list(ANKLES)], v, sigmas, max_height,
                                   max_speed)
    return drop_short_runs(near_and_slow, max(1, int(round(min_run_s * fps))))


def _near_and_slow(height: np.ndarray, std: np.ndarray, speed: np.ndarray, sigmas: float, max_height: float,
                   max_speed: float) -> np.ndarray:
    """:func:`foot_contacts`'s tests before runs: each ankle's ``height`` above the floor less
    ``sigmas`` of its ``std`` at most ``max_height``, its ``speed`` at most ``max_speed``; NaN fails."""
    with np.errstate(invalid="ignore"):
        near = np.nan_to_num(height - sigmas * std, nan=np.inf) <= max_height
        slow = np.nan_to_num(speed, nan=np.inf) <= max_speed
    return near & slow


def planted_root_velocity(pose: ArrayLike, contacts: ArrayLike, fps: float,
                          velocity_std: float = PLANTED_VELOCITY_STD,
                          velocity_rel: float = PLANTED_VELOCITY_REL) -> tuple[np.ndarray, np.ndarray]:
    """The root's velocity where a foot is planted: (F, 3) m/s, minus the planted ankles' mean
    velocity relative to the root, and its sd (F,) m/s per axis, ``velocity_std`` plus
    ``velocity_rel`` times that velocity's norm, over the square root of the planted ankles;
    NaN on frames with none. An ankle's velocity is the difference of ``pose`` (F, 17, 3) m
    (root-relative, smoothed) over the frames of its run: central inside, one-sided at the
    run's ends (the step the foot takes into or out of the run belongs to the swing); a run of
    one frame, or a NaN position, gives none."""
    fps = _fps(fps)
    frames = _frames(pose)
    p = _track("pose", pose, (frames, NUM_JOINTS, 3))
    c = np.asarray(contacts)
    if c.shape != (frames, len(ANKLES)) or c.dtype != bool:
        raise InputError(f"contacts must be booleans of shape {(frames, len(ANKLES))}, got {c.dtype} {c.shape}")
    rel = p[:, list(ANKLES)] - p[:, [ROOT]]  # (F, 2, 3)
    before, after = np.zeros_like(c), np.zeros_like(c)  # the run goes on to the frame before / after
    before[1:] = c[1:] & c[:-1]
    after[:-1] = c[:-1] & c[1:]
    previous = np.concatenate([rel[:1], rel[:-1]])
    following = np.concatenate([rel[1:], rel[-1:]])
    steps = before.astype(int) + after.astype(int)
    with np.errstate(invalid="ignore"):
        vel = (np.where(after[..., None], following, rel) - np.where(before[..., None], previous, rel)) \
            * fps / np.maximum(steps, 1)[..., None]
    c = c & (steps > 0) & np.isfinite(vel).all(-1)
    n = c.sum(1)
    mean = np.where(c[..., None], vel, 0.0).sum(1) / np.maximum(n, 1)[:, None]
    planted = n > 0
    sd = (velocity_std + velocity_rel * np.linalg.norm(mean, axis=-1)) / np.sqrt(np.maximum(n, 1))
    return np.where(planted[:, None], -mean, np.nan), np.where(planted, sd, np.nan)


def smooth_planted(pose: ArrayLike, std: ArrayLike, root: ArrayLike, root_std: ArrayLike, fps: float,
                   contacts: ArrayLike | None, process_noise: float | None = None,
                   velocity_std: float = PLANTED_VELOCITY_STD, velocity_rel: float = PLANTED_VELOCITY_REL,
                   min_spread: float = MIN_SPREAD) -> tuple[np.ndarray, np.ndarray]:
    """One track smoothed offline with its planted feet held still (module docstring).

    ``pose`` (F, 17, 3) m root-relative (``pose_3d``) with ``std`` (F, 17) m (``joint_std``);
    ``root`` (F, 3) m in the camera frame (``root_camera``) with ``root_std`` (F, 3) m
    (``root_camera_std``; its three axes' RMS is the root's noise, as for the plain
    smoother); ``fps``; ``contacts`` (F, 2) bool (:func:`foot_contacts`) or None (no
    contacts: the plain smoother's result). ``process_noise`` m^2/s^3 (None: the offline
    default); ``velocity_std`` m/s and ``velocity_rel``: the planted-velocity
    pseudo-measurement's sd (:func:`planted_root_velocity`).
    Returns the smoothed pose (F, 17, 3) (root-relative; the contacts leave it as the plain
    smoother gives it) and root (F, 3), metres."""
    pose_s = smooth(pose, std, fps, process_noise=process_noise, min_spread=min_spread)
    return pose_s, smooth_root(root, root_std, fps, pose_s, contacts, process_noise, velocity_std, velocity_rel,
                               min_spread)


def smooth_root(root: ArrayLike, root_std: ArrayLike, fps: float, pose_s: np.ndarray, contacts: ArrayLike | None,
                process_noise: float | None = None, velocity_std: float = PLANTED_VELOCITY_STD,
                velocity_rel: float = PLANTED_VELOCITY_REL, min_spread: float = MIN_SPREAD) -> np.ndarray:
    """The root (F, 3) m smoothed, with the planted-velocity pseudo-measurements of ``contacts``
    given ``pose_s`` (F, 17, 3), the pose already smoothed: :func:`smooth_planted` without
    smoothing the pose again (arguments as there)."""
    frames = len(pose_s)
    root = _track("root", root, (frames, 3))
    root_std = _track("root_std", root_std, (frames, 3))
    _number("velocity_std", velocity_std, zero=False)
    _number("velocity_rel", velocity_rel, zero=True)
    spread = root_spread(root_std)
    vel = vel_std = None
    if contacts is not None:
        v, vs = planted_root_velocity(pose_s, contacts, fps, velocity_std, velocity_rel)
        vel, vel_std = v[:, None], vs[:, None]
    return smooth(root[:, None], spread, fps, process_noise=process_noise, min_spread=min_spread,
                  velocity=vel, velocity_std=vel_std)[:, 0]


class PlantedTrack(NamedTuple):
    """:func:`smooth_with_contacts`'s result: ``pose`` (F, 17, 3) m root-relative, ``root``
    (F, 3) m camera frame, both smoothed, and the ``contacts`` (F, 2) held."""

    pose: np.ndarray
    root: np.ndarray
    contacts: np.ndarray


def smooth_with_contacts(pose: ArrayLike, std: ArrayLike, root: ArrayLike, root_std: ArrayLike, fps: float,
                         floor: Floor, speed: ArrayLike | None = None, process_noise: float | None = None,
                         velocity_std: float = PLANTED_VELOCITY_STD,
                         velocity_rel: float = PLANTED_VELOCITY_REL) -> PlantedTrack:
    """One track of a static camera smoothed offline with its planted feet held still: the
    plain smoother first (:func:`smooth_planted` without contacts), the contacts found on its
    result (:func:`foot_contacts` with the track's ``std``, the ``floor`` and ``speed`` as
    there: give ``image_foot_speed`` of the track's 2D), then the root smoothed again with
    them held. ``pose`` (F, 17, 3) m root-relative, ``std`` (F, 17) m, ``root`` (F, 3) m
    camera frame, ``root_std`` (F, 3) m, ``fps``; the rest as :func:`smooth_planted`."""
    pose_s = smooth(pose, std, fps, process_noise=process_noise)
    plain = smooth_root(root, root_std, fps, pose_s, None, process_noise)
    contacts = foot_contacts(pose_s + plain[:, None], std, floor, fps, speed)
    root_s = smooth_root(root, root_std, fps, pose_s, contacts, process_noise, velocity_std, velocity_rel)
    return PlantedTrack(pose_s, root_s, contacts)


class OnlineStep(NamedTuple):
    """One frame of :class:`OnlinePlanted`: ``pose`` (17, 3) m root-relative and ``root`` (3,)
    m camera frame, both filtered (NaN before the person's first frame), and the
    ``contacts`` (2,) held on that frame."""

    pose: np.ndarray
    root: np.ndarray
    contacts: np.ndarray


class OnlinePlanted:
    """The causal :func:`smooth_with_contacts`: one track of a static camera, frame by frame
    (``--smooth online``), each output using the frames so far only.

    The pose and a plain root are filtered as :class:`smoothing.OnlineSmoother` does; the
    ankles' image speed is the velocity of a causal filter of their 2D (in units of the
    track's median 2D size over the last ONLINE_SIZE_WINDOW_S, noise IMAGE_JITTER, process noise
    ``image_process_noise``); an ankle is planted where :func:`foot_contacts`'s tests hold
    on the plain track (scaled by the person's ``scale`` on the ``floor``; speed at most
    ``max_speed``), counted once the run has lasted ``min_run_s`` (the causal form of
    dropping shorter runs); the held root is filtered with :func:`planted_root_velocity`'s
    pseudo-measurement from the frame before to this one. Without a floor nothing is held,
    and the held root is the plain one. A causal hold cannot average a run's later frames:
    each frame's root measurement still moves the root, less as the run goes on.
    """

    def __init__(self, fps: float, process_noise: float | None = None,
                 image_process_noise: float = ONLINE_IMAGE_PROCESS_NOISE, max_speed: float = ONLINE_MAX_PLANTED_SPEED,
                 max_height: float = CONTACT_HEIGHT_M, sigmas: float = CONTACT_SIGMAS,
                 min_run_s: float = MIN_CONTACT_S, velocity_std: float = PLANTED_VELOCITY_STD,
                 velocity_rel: float = PLANTED_VELOCITY_REL):
        self.fps = _fps(fps)
        q = DEFAULT_ONLINE_PROCESS_NOISE if process_noise is None else _number("process_noise", process_noise, False)
        self.pose_f, self.plain_f, self.held_f = (OnlineSmoother(self.fps, q) for _ in range(3))
        self.image_f = OnlineSmoother(self.fps, _number("image_process_noise", image_process_noise, False))
        self.max_speed, self.max_height, self.sigmas = max_speed, max_height, sigmas
        self.velocity_std, self.velocity_rel = velocity_std, velocity_rel
        self.min_run = max(1, int(round(min_run_s * self.fps)))
        self.sizes: deque[float] = deque(maxlen=max(1, int(round(ONLINE_SIZE_WINDOW_S * self.fps))))
        self.run = np.zeros(len(ANKLES), int)
        self.previous: tuple[np.ndarray, np.ndarray] | None = None  # (pose, contacts) of the frame before

    def _image_speed(self, keypoints_2d: np.ndarray, visible: np.ndarray) -> np.ndarray:
        k = np.where(visible[:, None] & np.isfinite(keypoints_2d), keypoints_2d, np.nan)
        size = float(np.linalg.norm(k[UP_TO] - k[list(ANKLES)].mean(0)))
        if np.isfinite(size) and size > 0:
            self.sizes.append(size)
        if not self.sizes:
            self.image_f.update(np.full((len(ANKLES), 3), np.nan), np.full(len(ANKLES), np.nan))
            return np.full(len(ANKLES), np.nan)
        scale = float(np.median(self.sizes))
        ankles = np.concatenate([k[list(ANKLES)] / scale, np.zeros((len(ANKLES), 1))], -1)
        self.image_f.update(ankles, np.where(np.isnan(ankles).any(-1), np.nan, IMAGE_JITTER))
        return np.where(self.image_f.seen, np.linalg.norm(self.image_f.vel[:, :2], axis=-1), np.nan)

    def update(self, pose: ArrayLike, std: ArrayLike, root: ArrayLike, root_std: ArrayLike,
               keypoints_2d: ArrayLike, visible: ArrayLike, floor: Floor | None = None,
               scale: float = 1.0, planted: ArrayLike | None = None) -> OnlineStep:
        """Add one frame of the person: ``pose`` (17, 3) m root-relative with ``std`` (17,) m,
        ``root`` (3,) m with ``root_std`` (3,) m, their 2D ``keypoints_2d`` (17, 2) px and
        ``visible`` (17,) bool; ``floor`` the static camera's floor so far (None: not known
        yet) and ``scale`` the person's size factor on it (:attr:`floor.Floor.scales`).
        ``planted`` (2,) bool: the ankles known to be planted on this frame (a force plate's,
        say), instead of those detected."""
        p = _track("pose", pose, (NUM_JOINTS, 3))
        s = _track("std", std, (NUM_JOINTS,))
        r = _track("root", root, (3,))
        rs = _track("root_std", root_std, (3,))
        k = _track("keypoints_2d", keypoints_2d, (NUM_JOINTS, 2))
        v = np.asarray(visible)
        if v.shape != (NUM_JOINTS,) or v.dtype != bool:
            raise InputError(f"visible must be booleans of shape ({NUM_JOINTS},), got {v.dtype} {v.shape}")
        scale = _number("scale", scale, zero=False)
        speed = self._image_speed(k, v)
        pose_s = self.pose_f.update(p, s)
        spread = root_spread(rs)
        plain = self.plain_f.update(r[None], spread)[0]
        if planted is not None:
            planted = np.asarray(planted)
            if planted.shape != (len(ANKLES),) or planted.dtype != bool:
                raise InputError(f"planted must be booleans of shape ({len(ANKLES)},), got {planted.dtype} "
                                 f"{planted.shape}")
        elif floor is None:
            planted = np.zeros(len(ANKLES), bool)
        else:
            now = _near_and_slow(floor.above(scale * (pose_s + plain)[list(ANKLES)]), s[list(ANKLES)], speed,
                                 self.sigmas, self.max_height, self.max_speed)
            self.run = np.where(now, self.run + 1, 0)
            planted = self.run >= self.min_run
        vel = vel_std = None
        if self.previous is not None and planted.any():
            prev_pose, prev_planted = self.previous
            v2, vs2 = planted_root_velocity(np.stack([prev_pose, pose_s]), np.stack([prev_planted, planted]), self.fps,
                                            self.velocity_std, self.velocity_rel)
            if np.isfinite(vs2[1]):
                vel, vel_std = v2[1][None], vs2[1:]
        held = self.held_f.update(r[None], spread, vel, vel_std)[0]
        self.previous = (pose_s, planted)
        return OnlineStep(pose_s, held, planted)

    def missing(self) -> OnlineStep:
        """A frame without the person: every filter predicts only, and no foot is held."""
        nan17, nan1 = np.full((NUM_JOINTS, 3), np.nan), np.full((1, 3), np.nan)
        self.image_f.update(np.full((len(ANKLES), 3), np.nan), np.full(len(ANKLES), np.nan))
        pose_s = self.pose_f.update(nan17, np.full(NUM_JOINTS, np.nan))
        self.plain_f.update(nan1, np.full(1, np.nan))
        held = self.held_f.update(nan1, np.full(1, np.nan))[0]
        self.run[:] = 0
        self.previous = None
        return OnlineStep(pose_s, held, np.zeros(len(ANKLES), bool))
