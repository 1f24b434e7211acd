"""Virtual cameras: a random camera for every pose, and the pose's view through it.

Poses come in a world frame with z up, root-relative, in metres. A camera is drawn around
the root (:class:`CameraModel`): azimuth all round, elevation from below the hips to a
high corner view, distance, field of view, image size (portrait or landscape), an
off-centre principal point and a small roll; it is then turned so that the root lands at
a random pixel, which puts the person anywhere in the frame, partly outside it at times.
That turn is the smallest rotation taking the optical axis onto the root's ray, so it
tilts the camera's horizon a little more, the more so the farther the ray is from the
axis (with no drawn roll: median 2.7 degrees, 95 % below 13, at most 30 over the default
ranges): a handheld camera is seldom level either.
Joints outside the image, or too close to the camera, are reported as not visible.

Camera frame as everywhere in snappose3d: x right, y down, z forward, metres; pixels x
right, y down from the top-left corner.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...camera import rotation_between

# Image sizes (width, height) px of common cameras: webcams, phones, video, Human3.6M's.
IMAGE_SIZES: tuple[tuple[int, int], ...] = (
    (640, 480), (1280, 720), (1920, 1080), (4032, 3024), (1000, 1000), (1000, 1002),
    (480, 640), (720, 1280), (1080, 1920), (3024, 4032),
)
NEAR_M = 0.2  # a joint nearer the camera than this is not visible (and never projected)
WORLD_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CameraModel:
    """The ranges cameras are drawn from (degrees, metres, fractions of the image size)."""

    distance_m: tuple[float, float] = (1.5, 12.0)  # log-uniform
    elevation_deg: tuple[float, float] = (-20.0, 50.0)  # of the camera seen from the root
    min_camera_height_m: float = 0.1  # above the lowest joint: no camera under the floor
    fov_deg: tuple[float, float] = (35.0, 95.0)  # along the image's long side
    principal_offset: float = 0.05  # |c - centre| up to this fraction of the size
    roll_sd_deg: float = 4.0  # drawn roll, before the aiming turn adds its own (module doc)
    roll_clip_deg: float = 12.0
    root_margin: float = 0.12  # the root lands in [margin, 1 - margin] of the image


@dataclass(frozen=True)
class Views:
    """``n`` poses seen by ``n`` cameras."""

    keypoints_2d: np.ndarray  # (n, 17, 2) px, pinhole projection
    pose_3d: np.ndarray  # (n, 17, 3) camera frame, metres, root-relative
    root_camera: np.ndarray  # (n, 3) camera-frame root, metres
    visible: np.ndarray  # (n, 17) bool: inside the image and in front of the camera
    image_size: np.ndarray  # (n, 2) image width, height px
    f: np.ndarray  # (n, 2) focal lengths px
    c: np.ndarray  # (n, 2) principal point px
    rotation: np.ndarray  # (n, 3, 3) camera-to-world (columns: camera axes in world)
    centre: np.ndarray  # (n, 3) camera centre, world metres, the root at the origin


def look_at(forward: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """(n, 3) viewing directions -> (n, 3, 3) camera-to-world rotations (columns x, y, z):
    x right (forward x up), y down, z forward. ``forward`` must not be parallel to ``up``."""
    z = forward / np.linalg.norm(forward, axis=-1, keepdims=True)
    x = np.cross(z, up)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def sample_views(rng: np.random.Generator, world: np.ndarray, model: CameraModel = CameraModel()) -> Views:
    """Draw one camera per (n, 17, 3) root-relative world pose (z up, metres) and view it."""
    n = len(world)
    lo, hi = np.log(model.distance_m)
    dist = np.exp(rng.uniform(lo, hi, n))
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    # Lowest elevation that keeps the camera above the floor (the lowest joint).
    floor = world[..., 2].min(-1) + model.min_camera_height_m  # relative to the root, <= 0 usually
    min_elev = np.degrees(np.arcsin(np.clip(floor / dist, -1.0, 1.0)))
    elev = np.radians(rng.uniform(np.maximum(model.elevation_deg[0], min_elev),
                                  np.maximum(model.elevation_deg[1], min_elev + 1.0)))
    centre = dist[:, None] * np.stack([np.cos(elev) * np.cos(azimuth), np.cos(elev) * np.sin(azimuth),
                                       np.sin(elev)], -1)  # camera centre, root at the origin
    rot = look_at(-centre)
    # Roll about the optical axis.
    roll = np.radians(np.clip(rng.normal(0, model.roll_sd_deg, n), -model.roll_clip_deg, model.roll_clip_deg))
    cr, sr = np.cos(roll), np.sin(roll)
    roll_m = np.zeros((n, 3, 3))
    roll_m[:, 0, 0], roll_m[:, 0, 1], roll_m[:, 1, 0], roll_m[:, 1, 1], roll_m[:, 2, 2] = cr, -sr, sr, cr, 1.0
    rot = rot @ roll_m
    wh = np.asarray(IMAGE_SIZES, dtype=np.float64)[rng.integers(len(IMAGE_SIZES), size=n)]
    fov = np.radians(rng.uniform(*model.fov_deg, n))
    focal = wh.max(-1) / 2 / np.tan(fov / 2)
    f = np.stack([focal, focal], -1)
    c = wh / 2 + rng.uniform(-model.principal_offset, model.principal_offset, (n, 2)) * wh
    # Aim: turn the camera so that the root, now on the optical axis, lands at pixel uv.
    uv = rng.uniform(model.root_margin, 1 - model.root_margin, (n, 2)) * wh
    ray = np.concatenate([(uv - c) / f, np.ones((n, 1))], -1)
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    turn = rotation_between(ray, np.broadcast_to([0.0, 0.0, 1.0], (n, 3)))  # takes the ray onto z
    rot = rot @ turn  # new axes in world: X_cam' = turn^T X_cam, so the root's direction becomes ray
    cam = np.einsum("nji,nkj->nki", rot, world - centre[:, None, :])  # (X - C) @ R, per row
    depth = cam[..., 2]
    front = depth > NEAR_M
    xy = cam[..., :2] / np.where(front, depth, 1.0)[..., None]
    k2d = xy * f[:, None] + c[:, None]
    inside = (k2d >= 0).all(-1) & (k2d[..., 0] < wh[:, None, 0]) & (k2d[..., 1] < wh[:, None, 1])
    root = cam[:, 0]
    return Views(keypoints_2d=k2d, pose_3d=cam - root[:, None], root_camera=root, visible=front & inside, image_size=wh, f=f, c=c,
                 rotation=rot, centre=centre)
