"""Camera model: Human3.6M intrinsics with distortion, extrinsics, screen normalisation.

Conventions (checked against the real frames in ``shared/data/h36m/real_frames``):
world coordinates in metres with z up; ``R`` as stored in Human3.6M's ``cameras.pkl``
holds the camera axes in world coordinates as its *columns*, so
``X_cam = R.T @ (X_world - T)`` with ``T`` the camera centre. Camera frame: x right,
y down, z forward (metres). Pixels: x right, y down, origin at the top-left corner.
"""
from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Camera:
    """One calibrated camera. Lengths in metres, focal length and centre in pixels."""

    R: np.ndarray  # (3, 3) camera-to-world rotation (columns are camera axes)
    T: np.ndarray  # (3,) camera centre in world coordinates, metres
    f: np.ndarray  # (2,) focal lengths fx, fy in pixels
    c: np.ndarray  # (2,) principal point cx, cy in pixels
    k: np.ndarray = field(default_factory=lambda: np.zeros(3))  # radial k1, k2, k3
    p: np.ndarray = field(default_factory=lambda: np.zeros(2))  # tangential p1, p2
    width: int = 1000
    height: int = 1000
    name: str = ""

    def world_to_camera(self, x: np.ndarray) -> np.ndarray:
        """(..., 3) world metres -> (..., 3) camera metres."""
        return (np.asarray(x) - self.T) @ self.R

    def camera_to_world(self, x: np.ndarray) -> np.ndarray:
        """(..., 3) camera metres -> (..., 3) world metres."""
        return np.asarray(x) @ self.R.T + self.T

    def project(self, x_cam: np.ndarray, distort: bool = True) -> np.ndarray:
        """(..., 3) camera metres -> (..., 2) pixels."""
        return project(x_cam, self.f, self.c, self.k if distort else None, self.p if distort else None)

    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) pinhole matrix K."""
        return np.array([[self.f[0], 0, self.c[0]], [0, self.f[1], self.c[1]], [0, 0, 1.0]])


def project(x_cam: np.ndarray, f: np.ndarray, c: np.ndarray,
            k: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    """Project (..., 3) camera-frame points to (..., 2) pixels.

    ``f``, ``c``, ``k``, ``p`` are one camera's or per point, (..., 2), (..., 3) and (..., 2)
    broadcasting against the points. With ``k`` and ``p`` this is Human3.6M's own distortion model (its
    ``ProjectPointRadial``): radial 1 + k1 r^2 + k2 r^4 + k3 r^6 and tangential
    terms ``tan = p1 y + p2 x``, ``xy' = xy (radial + tan) + (p2, p1) r^2``.
    Without them it is the plain pinhole.
    """
    x = np.asarray(x_cam, dtype=np.float64)
    xy = x[..., :2] / x[..., 2:3]
    if k is not None or p is not None:
        k = np.zeros(3) if k is None else _params(k, 3)
        p = np.zeros(2) if p is None else _params(p, 2)
        r2 = (xy ** 2).sum(-1, keepdims=True)
        radial = 1 + k[..., 0:1] * r2 + k[..., 1:2] * r2 ** 2 + k[..., 2:3] * r2 ** 3
        tan = p[..., 0:1] * xy[..., 1:2] + p[..., 1:2] * xy[..., 0:1]
        xy = xy * (radial + tan) + p[..., ::-1] * r2
    return xy * _params(f, 2) + _params(c, 2)


def _params(v, size: int) -> np.ndarray:
    """A camera parameter as given: one camera's ``size`` values (any shape, e.g. a (2, 1)
    column) flattened, or per-point values (..., size) that broadcast against the points."""
    v = np.asarray(v, dtype=np.float64)
    return v.ravel() if v.size == size else v


def normalize_screen(xy: np.ndarray, width: float, height: float) -> np.ndarray:
    """Pixels (..., 2) -> [-1, 1] along x, keeping the aspect ratio: x / w * 2 - (1, h / w).

    ``width`` and ``height`` are scalars or arrays broadcasting against ``xy[..., 0]``.
    """
    xy = np.asarray(xy, dtype=np.float64)
    w, h = np.asarray(width, dtype=np.float64), np.asarray(height, dtype=np.float64)
    return np.stack([xy[..., 0] / w * 2 - 1, xy[..., 1] / w * 2 - h / w], axis=-1)


def unnormalize_screen(xy: np.ndarray, width: float, height: float) -> np.ndarray:
    """Inverse of :func:`normalize_screen`."""
    xy = np.asarray(xy, dtype=np.float64)
    w, h = np.asarray(width, dtype=np.float64), np.asarray(height, dtype=np.float64)
    return np.stack([(xy[..., 0] + 1) * w / 2, (xy[..., 1] + h / w) * w / 2], axis=-1)


def load_h36m_cameras(path: str | Path) -> dict[tuple[str, str], Camera]:
    """Load Human3.6M ``cameras.pkl``: {(subject, camera_id): Camera}."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Human3.6M camera file not found: {path}")
    try:
        with path.open("rb") as fh:
            raw = pickle.load(fh)
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, IndexError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable Human3.6M cameras.pkl ({exc})") from exc
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: not a Human3.6M cameras.pkl (a {type(raw).__name__}, not a dict keyed "
                         "(subject, camera id))")
    cams = {}
    for key, v in raw.items():
        try:
            cams[tuple(key)] = Camera(
                R=np.asarray(v["R"], dtype=np.float64), T=np.asarray(v["T"], dtype=np.float64).ravel(),
                f=np.asarray(v["f"], dtype=np.float64).ravel(), c=np.asarray(v["c"], dtype=np.float64).ravel(),
                k=np.asarray(v["k"], dtype=np.float64).ravel(), p=np.asarray(v["p"], dtype=np.float64).ravel(),
                width=int(v["w"]), height=int(v["h"]), name=str(v.get("id", key[1])))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{path}: camera {key!r} lacks field {exc}") from exc
    return cams


# How the lifter's 2D input is normalised (the model config's ``input_norm``):
#   screen  pixels / image width, centred (normalize_screen): the paper's and VideoPose3D's;
#   person  centred on the box of the visible joints and divided by half its longer side:
#           no trace of where the person is in the image, or how large;
#   rays    the pinhole rays (uv - c) / f: the geometry itself, given the intrinsics (or an
#           assumed field of view, ASSUMED_FOV_DEG along the longer image side);
#   crop    a virtual camera turned to look straight at the person (the rays rotated so that
#           the box centre's ray is the optical axis), then person-normalised: the geometry of
#           the rays with the invariance of "person". The lifter then works in that virtual
#           camera's frame: targets are turned into it (view_rotation) and outputs back.
INPUT_NORMS = ("screen", "person", "rays", "crop")
ASSUMED_FOV_DEG = 60.0


def assumed_intrinsics(image_size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 2) image sizes -> focal lengths (..., 2) and principal points (..., 2), px, of a
    centred pinhole with ``ASSUMED_FOV_DEG`` along the longer side."""
    wh = np.asarray(image_size, dtype=np.float64)
    focal = wh.max(-1, keepdims=True) / 2 / np.tan(np.radians(ASSUMED_FOV_DEG) / 2)
    return np.broadcast_to(focal, wh.shape).copy(), wh / 2


def estimate_translation(pose: np.ndarray, uv: np.ndarray, f: np.ndarray, c: np.ndarray,
                         visible: np.ndarray | None = None) -> np.ndarray:
    """Camera-frame translation (N, 3) placing root-relative ``pose`` (N, J, 3) so that its
    pinhole projection best matches pixels ``uv`` (N, J, 2), by linear least squares
    (the constraint x + tx = a (z + tz), a = (u - cx) / fx, per joint and axis). Joints
    that ``visible`` (N, J) hides take no part (their ``uv`` may be NaN)."""
    vis = np.ones(uv.shape[:2], bool) if visible is None else np.asarray(visible, bool)
    a = np.where(vis[..., None], (np.where(vis[..., None], uv, 0.0) - c) / f, 0.0)  # (N, J, 2)
    n, j = pose.shape[:2]
    rows = np.zeros((n, j, 2, 3))
    rows[..., 0, 0] = 1.0
    rows[..., 1, 1] = 1.0
    rows[..., :, 2] = -a
    rows *= vis[..., None, None]
    rhs = (a * pose[..., 2:3] - pose[..., :2]) * vis[..., None]
    A = rows.reshape(n, 2 * j, 3)
    b = rhs.reshape(n, 2 * j)
    # pinv, not solve: a frame whose visible joints cannot fix the depth (all on one ray)
    # gets the least-norm translation instead of an error.
    return (np.linalg.pinv(np.swapaxes(A, 1, 2) @ A) @ (np.swapaxes(A, 1, 2) @ b[..., None]))[..., 0]


def root_position(pose: np.ndarray, hypotheses: np.ndarray, uv: np.ndarray, f: np.ndarray, c: np.ndarray,
                  visible: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Where the root is in the camera frame (m): the translation that places the lifted
    ``pose`` (N, J, 3, root-relative) on its 2D joints ``uv`` (N, J, 2) px through the
    intrinsics ``f``, ``c`` ((2,) or (N, 2) px), and its standard deviation (N, 3) over the
    translations that place each of the ``hypotheses`` (N, H, J, 3) alike. Depth comes from
    the pose's size against its 2D size, so an error in the lifted bone lengths or in the
    focal length scales it."""
    n, hyp, j = hypotheses.shape[:3]
    f, c = (np.broadcast_to(np.asarray(v, dtype=np.float64), (n, 2))[:, None] for v in (f, c))
    root = estimate_translation(pose, uv, f, c, visible)
    rep = (np.repeat(a, hyp, axis=0) for a in (uv, f, c))
    vis = None if visible is None else np.repeat(np.asarray(visible, bool), hyp, axis=0)
    each = estimate_translation(hypotheses.reshape(n * hyp, j, 3), *rep, vis).reshape(n, hyp, 3)
    return root, each.std(axis=1)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 3, 3) minimal rotations taking unit vectors a ((3,) or (n, 3)) onto b (n, 3), about
    a x b (Rodrigues); opposite vectors take half a turn about an axis perpendicular to a."""
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), np.shape(b))
    v = np.cross(a, b)
    cos = (a * b).sum(-1)
    zero = np.zeros(len(a))
    k = np.stack([zero, -v[:, 2], v[:, 1], v[:, 2], zero, -v[:, 0], -v[:, 1], v[:, 0], zero], -1).reshape(-1, 3, 3)
    opposite = 1.0 + cos < 1e-10
    r = np.eye(3) + k + (k @ k) / np.where(opposite, 1.0, 1.0 + cos)[:, None, None]
    for i in np.flatnonzero(opposite):
        axis = np.cross(a[i], np.eye(3)[np.argmin(np.abs(a[i]))])
        axis /= np.linalg.norm(axis)
        r[i] = 2.0 * np.outer(axis, axis) - np.eye(3)
    return r


def _person_box(k: np.ndarray, vis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre (N, 2) and half the longer side (N,) of the box around the visible joints."""
    lo = np.where(vis[..., None], k, np.inf).min(1)
    hi = np.where(vis[..., None], k, -np.inf).max(1)
    return (lo + hi) / 2, np.maximum((hi - lo).max(-1) / 2, 1e-9)


def _intrinsics(wh: np.ndarray, f, c) -> tuple[np.ndarray, np.ndarray]:
    if f is None or c is None:
        f, c = assumed_intrinsics(wh)
    n = len(wh)
    return (np.broadcast_to(np.asarray(f, dtype=np.float64), (n, 2)),
            np.broadcast_to(np.asarray(c, dtype=np.float64), (n, 2)))


def _rays(k2d: np.ndarray, f: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N, J, 2) px -> (N, J, 3) rays (x, y, 1) of the pinhole."""
    xy = (k2d - c[:, None]) / f[:, None]
    return np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], -1)


def view_rotation(keypoints_2d: np.ndarray, image_size: np.ndarray, mode: str, visible: np.ndarray | None = None,
                  f: np.ndarray | None = None, c: np.ndarray | None = None) -> np.ndarray:
    """(N, 3, 3) rotations from the camera frame into the lifter's frame: for ``crop`` the
    virtual camera that looks at the centre of the person's box (a 3D point ``X`` becomes
    ``X @ Q.T``; an output ``Y`` goes back as ``Y @ Q``), the identity for the other modes."""
    k2d = np.asarray(keypoints_2d, dtype=np.float64)
    n = len(k2d)
    if mode != "crop":
        return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    wh = np.broadcast_to(np.asarray(image_size, dtype=np.float64), (n, 2))
    vis = np.ones(k2d.shape[:2], bool) if visible is None else np.asarray(visible, bool)
    f, c = _intrinsics(wh, f, c)
    centre, _ = _person_box(np.where(vis[..., None], k2d, 0.0), vis)
    d = _rays(centre[:, None], f, c)[:, 0]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return rotation_between(d, np.broadcast_to([0.0, 0.0, 1.0], (n, 3)))


def lifter_inputs(keypoints_2d: np.ndarray, image_size: np.ndarray, mode: str, visible: np.ndarray | None = None,
                  f: np.ndarray | None = None, c: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(N, J, 2) px -> the (N, J, 2) lifter input by ``mode`` (``INPUT_NORMS``) and the
    (N, 3, 3) :func:`view_rotation` Q of the lifter's frame, computed once for both.

    ``image_size`` (N, 2) px; ``visible`` (N, J) bool (hidden joints take no part in the
    person box and come out as 0); ``f``, ``c`` (N, 2) px intrinsics for ``rays`` and
    ``crop`` (None: :func:`assumed_intrinsics`). Returns new float64 arrays.
    """
    if mode not in INPUT_NORMS:
        raise ValueError(f"unknown input normalisation {mode!r}; known: {', '.join(INPUT_NORMS)}")
    k2d = np.asarray(keypoints_2d, dtype=np.float64)
    wh = np.broadcast_to(np.asarray(image_size, dtype=np.float64), (len(k2d), 2))
    vis = np.ones(k2d.shape[:2], bool) if visible is None else np.asarray(visible, bool)
    k = np.where(vis[..., None], k2d, 0.0)
    q = view_rotation(k, wh, mode, vis, f, c)
    if mode == "screen":
        out = normalize_screen(k, wh[:, None, 0], wh[:, None, 1])
    elif mode == "rays":
        out = _rays(k, *_intrinsics(wh, f, c))[..., :2]
    else:
        if mode == "crop":  # the rays seen by the virtual camera, on its image plane at z = 1
            rays = _rays(k, *_intrinsics(wh, f, c)) @ np.swapaxes(q, 1, 2)
            k = rays[..., :2] / rays[..., 2:]
        centre, half = _person_box(k, vis)
        out = (k - centre[:, None]) / half[:, None, None]
    return np.where(vis[..., None], out, 0.0), q


def normalize_inputs(keypoints_2d: np.ndarray, image_size: np.ndarray, mode: str, visible: np.ndarray | None = None,
                     f: np.ndarray | None = None, c: np.ndarray | None = None) -> np.ndarray:
    """The lifter input of :func:`lifter_inputs` alone, (N, J, 2)."""
    return lifter_inputs(keypoints_2d, image_size, mode, visible, f, c)[0]


def rotate_rows(points: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Row vectors times a matrix per row: (N, ..., 3) ``points`` @ (N, 3, 3) ``rotation``.
    With :func:`view_rotation`'s Q, ``rotate_rows(X, Q.T)`` goes into the lifter's frame and
    ``rotate_rows(Y, Q)`` back into the camera's."""
    p = np.asarray(points, dtype=np.float64)
    r = np.asarray(rotation, dtype=np.float64)
    return (p.reshape(len(p), -1, 3) @ r).reshape(p.shape)
