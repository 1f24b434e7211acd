"""The floor: the ground plane in the camera frame from people's feet, and depth from it.

Camera frame as in :mod:`snappose3d.camera` (x right, y down, z forward, metres). The floor
is the plane ``normal . X + height = 0``: ``normal`` a unit vector pointing up (towards the
camera's side of the plane) and ``height`` the camera's height above it. The plane is the
one the *ankles* stand on (the skeleton has no toes or heels), a few centimetres above the
ground itself; depths from it are the ankles' and need no such offset.

* :func:`fit_floor` fits it to foot points (M, 3) robustly (MSAC over samples of three,
  then least squares on the inliers), with its covariance; an optional
  prior on the normal (the people's up axes) steers the robust search and lets one
  person's two feet fix it.
* :func:`floor_from_video` picks the contacts of a static camera's video (the lower ankle of
  each person and frame, kept when it is still in the image) and fits them, with the
  upright bodies' mean up axis as a loose prior (VIDEO_UP_STD_DEG);
  :func:`floor_from_image` fits the feet of one image (on the ground) with the bodies'
  up axes as the prior.
* :attr:`Floor.pitch_deg`, :attr:`Floor.roll_deg` and :attr:`Floor.height` are the
  camera's pitch, roll and height above the floor; :attr:`Floor.angles_std_deg`,
  :attr:`Floor.height_std` their uncertainties.
* :func:`depth_from_floor` intersects a foot pixel's ray with the plane;
  :func:`combine_depths` weighs two depth estimates by their inverse variances, and
  :func:`place_on_floor` does both for lifted people (the bone-length root of
  :func:`camera.root_position` and the foot on the floor).
* :func:`focal_from_floor`: with an assumed field of view the lifted people are placed in a
  camera space stretched along z (depth scales with the focal length), where the floor fitted
  to their feet is still a plane but tilted; the bodies' up axes, which the lifter gives
  in the camera's orientation, are not stretched. The focal length at which the floor's
  normal and the bodies' up axes agree is the camera's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import estimate_translation, rotate_rows, view_rotation
from .checks import InputError
from .skeleton import JOINT_NAMES, ROOT

_J = {n: i for i, n in enumerate(JOINT_NAMES)}
ANKLES = (_J["r_ankle"], _J["l_ankle"])
# The body's up axis: from the ankles' midpoint to the thorax. Of the axes tried on the
# Human3.6M training subjects' mocap (S1, S5-S8, every 10th frame; pelvis, thorax, head,
# shoulders against ankles, knees, hips), it is the nearest to the vertical: median 8.2
# degrees, RMS 11.7 (pelvis to thorax: 12.0 and 21.4; ankles to head: 9.1 and 12.4).
UP_FROM, UP_TO = ANKLES, _J["thorax"]
# The spread of that axis about the vertical, per tangent direction (the RMS above over
# sqrt(2)): the prior's standard deviation when the bodies' up axes stand in for gravity.
BODY_UP_STD_DEG = 8.3
# How far a contact ankle sits from the plane through the others: heel strike to toe off
# lifts the ankle by a few centimetres. Used where the fit has too few points to measure it,
# and as the scale of the robust search's inlier threshold (INLIER_SIGMAS of it, at least).
CONTACT_STD_M = 0.03
# 2D detector noise at a foot, px: how a foot pixel's error moves its floor depth.
FOOT_PIXEL_STD = 3.0
# A stance foot stays put while the body moves over it; a swinging one moves at twice the
# walking speed, more than one body height per second. Image speeds (px/s over the person's
# 2D height) above this are no contact. Speeds are differences over SPEED_WINDOW_S each side.
MAX_CONTACT_SPEED = 0.5
SPEED_WINDOW_S = 0.1
# People's sizes spread by about 4 % (adult stature, s.d. over mean) and the lifter cannot
# see it in 2D: the bone-length depth's relative error on top of its hypotheses' spread.
SIZE_REL_STD = 0.04
# A foot whose bone-length placement lies more than this many standard deviations above the
# floor is in the air (a jump, a raised leg): its floor depth is not used.
CONTACT_GATE_SIGMAS = 3.0
# In a single image an ankle this far above the person's other one (along their up axis) is
# a foot off the ground: a swinging foot's ankle rises 10 to 20 cm, a stance foot's under 5.
RAISED_FOOT_M = 0.1
# The robust search (MSAC): samples of three points drawn (enough for 50 % outliers at
# 99.9 % certainty takes 52); points each candidate is scored on at most (a random subset).
RANSAC_SAMPLES = 100
RANSAC_POINTS = 2000
INLIER_SIGMAS = 2.5  # inliers: residuals under this many standard deviations
# A set of points whose second principal spread is below this fraction of the first is a
# line: it leaves the plane free to turn about it.
COLLINEAR_RATIO = 1e-3
GAUSS_NEWTON_STEPS = 10
# floor_from_video's prior on the normal: the mean up axis of a video's upright bodies, off
# the vertical by 0.3 to 1.1 degrees for the lifter on the Human3.6M test views (0.25 to
# 0.64 for their mocap) and about 5 on Pose2Sim's wide-stance poses: its standard deviation.
# Feet spread over the room fix the floor better than that; two people standing in place
# do not, and then the prior holds the floor.
VIDEO_UP_STD_DEG = 2.0
# Upright bodies: those whose up axis is within this angle of the floor's normal (a seated
# or lying body's ankles-to-thorax axis is no vertical, and their share and headings in a
# video bias the mean by tens of degrees). Only their up axes stand in for the vertical, and
# the robust plane search keeps to planes within this angle of the up axis.
UPRIGHT_DEG = 30.0
# Focal lengths tried by focal_from_floor: this factor either side of the assumed one.
FOCAL_RANGE = 2.0


class FloorError(InputError):
    """Input that cannot fix a floor or be placed on one: too few foot points, non-finite
    values, points on one line, bad shapes, a floor not below the camera."""


@dataclass(frozen=True, eq=False)  # arrays: no elementwise __eq__ or hash
class Floor:
    """A ground plane ``normal . X + height = 0`` in the camera frame (module docstring).

    ``covariance`` (4, 4) is that of (normal, height); its normal block has rank 2 (the
    normal turns only in its tangent plane). ``contacts`` is the number of foot points the
    fit kept, ``residual_std`` (m) their spread about the plane. ``scales``, for a fit by
    groups (:func:`fit_floor`), each group's size factor by its label: the distance along the
    rays by which its points were scaled to stand on the floor (1.1: lifted 10 % too near)."""

    normal: np.ndarray
    height: float
    covariance: np.ndarray
    contacts: int = 0
    residual_std: float = float("nan")
    scales: dict | None = None

    def __post_init__(self):
        n = np.asarray(self.normal, dtype=np.float64)
        cov = np.asarray(self.covariance, dtype=np.float64)
        if n.shape != (3,) or not np.isfinite(n).all() or abs(np.linalg.norm(n) - 1) > 1e-6:
            raise FloorError(f"a floor's normal must be a finite unit (3,) vector, got {self.normal!r}")
        if not np.isfinite(self.height):
            raise FloorError(f"a floor's height must be finite, got {self.height!r}")
        if cov.shape != (4, 4) or not np.isfinite(cov).all():
            raise FloorError(f"a floor's covariance must be a finite (4, 4) matrix, got shape {cov.shape}")
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "height", float(self.height))
        object.__setattr__(self, "covariance", cov)

    @classmethod
    def from_angles(cls, pitch_deg: float, roll_deg: float, height: float) -> Floor:
        """The floor of a camera ``height`` m up, pitched down by ``pitch_deg`` and rolled by
        ``roll_deg`` (the inverse of :attr:`pitch_deg`, :attr:`roll_deg`), exactly known."""
        p, r = np.radians(pitch_deg), np.radians(roll_deg)
        n = np.array([np.sin(r) * np.cos(p), -np.cos(r) * np.cos(p), -np.sin(p)])
        return cls(n, float(height), np.zeros((4, 4)))

    @property
    def pitch_deg(self) -> float:
        """How far the optical axis looks below the horizon, degrees (up: negative)."""
        return float(np.degrees(-np.arcsin(np.clip(self.normal[2], -1.0, 1.0))))

    @property
    def roll_deg(self) -> float:
        """The camera's roll: the angle from the image's up (-y) to the floor's up as the
        image sees it, positive towards +x, degrees."""
        return float(np.degrees(np.arctan2(self.normal[0], -self.normal[1])))

    @property
    def height_std(self) -> float:
        """The height's standard deviation, m."""
        return float(np.sqrt(max(self.covariance[3, 3], 0.0)))

    @property
    def normal_std_deg(self) -> float:
        """The normal's angular uncertainty: the RMS of its two tangent standard deviations."""
        return float(np.degrees(np.sqrt(max(np.trace(self.covariance[:3, :3]) / 2, 0.0))))

    @property
    def angles_std_deg(self) -> tuple[float, float]:
        """Standard deviations of (pitch, roll), degrees, from the covariance."""
        n = self.normal
        d_pitch = np.array([0.0, 0.0, -1.0 / max(np.sqrt(1 - n[2] ** 2), 1e-12)])
        d_roll = np.array([-n[1], n[0], 0.0]) / max(n[0] ** 2 + n[1] ** 2, 1e-12)
        cov = self.covariance[:3, :3]
        return tuple(float(np.degrees(np.sqrt(max(d @ cov @ d, 0.0)))) for d in (d_pitch, d_roll))

    def above(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points -> (...) their height above the floor, m."""
        return np.asarray(points, dtype=np.float64) @ self.normal + self.height


def _finite_points(name: str, points: np.ndarray, minimum: int) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise FloorError(f"{name} must be (M, 3) camera-frame points, got shape {p.shape}")
    if not np.isfinite(p).all():
        i = int(np.argmax(~np.isfinite(p).all(1)))
        raise FloorError(f"{name} holds NaN or infinite values (first at point {i}: {p[i].tolist()})")
    if len(p) < minimum:
        raise FloorError(f"{name}: {len(p)} point(s), a floor needs at least {minimum} contacts")
    return p


def _tangents(n: np.ndarray) -> np.ndarray:
    """(2, 3) unit vectors spanning the plane perpendicular to unit ``n``."""
    a = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(n, a)])


def _plane_svd(p: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """The least-squares plane (normal, offset) through points ``p`` with weights ``w``."""
    w = np.ones(len(p)) if w is None else w
    centre = (w[:, None] * p).sum(0) / w.sum()
    _, _, vt = np.linalg.svd(np.sqrt(w)[:, None] * (p - centre), full_matrices=False)
    n = vt[-1]
    return n, float(-n @ centre)


def _msac(p: np.ndarray, rng: np.random.Generator, near: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """The plane (normal, offset) of RANSAC_SAMPLES triples of ``p`` (M, 3) with the lowest
    truncated squared residuals (MSAC: each point counts min(r^2, T^2), T = INLIER_SIGMAS *
    CONTACT_STD_M), over at most RANSAC_POINTS of the points. Given ``near`` (3,), a unit up
    direction, only planes within UPRIGHT_DEG of it compete, and the plane of normal
    ``near`` through the points' median height with them. A fixed T rather than a scale
    measured from the points (least median of squares): people standing in place give
    clusters of contacts, and a sliver plane through two of them, within millimetres of
    most points, would otherwise beat the floor through all."""
    sub = p if len(p) <= RANSAC_POINTS else p[rng.choice(len(p), RANSAC_POINTS, replace=False)]
    triples = np.stack([rng.choice(len(p), 3, replace=False) for _ in range(RANSAC_SAMPLES)])
    a, b, c = p[triples[:, 0]], p[triples[:, 1]], p[triples[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n = n[ok] / norm[ok, None]
    d = -(n * a[ok]).sum(1)
    if near is not None:
        within = np.abs(n @ near) >= np.cos(np.radians(UPRIGHT_DEG))
        n = np.concatenate([n[within], near[None]])
        d = np.concatenate([d[within], [-float(np.median(p @ near))]])
    if not len(n):  # every triple on a line: no plane to start from but all the points'
        return _plane_svd(p)
    cost = np.minimum((sub @ n.T + d) ** 2, (INLIER_SIGMAS * CONTACT_STD_M) ** 2).sum(0)
    best = int(np.argmin(cost))
    return n[best], float(d[best])


def fit_floor(points: np.ndarray, up_prior: np.ndarray | None = None, up_std_deg: float | None = BODY_UP_STD_DEG,
              point_std: float | None = None, robust: bool = True, seed: int = 0,
              groups: np.ndarray | None = None) -> Floor:
    """The floor through foot points (M, 3) m in the camera frame.

    With ``robust`` (and more than three points) outliers (a foot in the air, a wrong
    detection) are found by MSAC (:func:`_msac`) and left out; the plane is then the
    least-squares one through the rest. ``up_prior`` (3,), an up direction, keeps that search
    to planes within UPRIGHT_DEG of it; with a standard deviation ``up_std_deg`` (degrees,
    per tangent direction) it also joins the fit as two observations of the normal: then two
    points (one person's feet) suffice, and a set on one line is not degenerate. With
    ``up_std_deg`` None it only steers the search. ``point_std`` (m) is the points' noise
    about the plane; None: measured from the residuals but at least CONTACT_STD_M (a contact
    ankle's height is never known better: heel and toe; and noise along the rays makes a
    tight cluster of one person's contacts look flat), CONTACT_STD_M with too few points.

    A person whose lifted size is off by a fraction e stands off by e along the rays, so all
    their feet are off the true plane by about e times the camera's height: their contacts
    share that error, and two people standing in place whose sizes are misjudged differently
    tilt a plane through both. ``groups`` (M,), the person each point belongs to, frees each
    person's size: the fit scales each group's points about the camera by a factor of its
    own, about 1 with standard deviation SIZE_REL_STD (the prior that fixes the scale the
    heights share), so the normal comes from the spread of each person's own contacts (and
    the prior) and the height from all of them; the covariance then holds the sizes'
    uncertainty, and :attr:`Floor.scales` the factors. Without ``groups`` the points are
    taken as independent and the covariance is a lower bound where few people make the floor.

    Raises :class:`FloorError` for fewer than 3 points (1 with a prior observation),
    non-finite values, or points on one line without a prior observation.
    """
    prior = None
    if up_prior is not None:
        prior = np.asarray(up_prior, dtype=np.float64)
        if prior.shape != (3,) or not np.isfinite(prior).all() or np.linalg.norm(prior) == 0:
            raise FloorError(f"up_prior must be a finite non-zero (3,) direction, got {up_prior!r}")
        prior = prior / np.linalg.norm(prior)
    if up_std_deg is not None and not (np.isfinite(up_std_deg) and up_std_deg > 0):
        raise FloorError(f"up_std_deg must be a positive number of degrees or None, got {up_std_deg!r}")
    observed = prior is not None and up_std_deg is not None
    prior_std = np.radians(up_std_deg) if observed else 1.0
    p = _finite_points("foot points", points, 1 if observed else 3)
    g = _group_index(groups, len(p))
    spread = np.linalg.svd(p - p.mean(0), compute_uv=False) if len(p) > 1 else np.zeros(3)
    on_a_line = spread[1] <= COLLINEAR_RATIO * spread[0]
    if not observed and on_a_line:
        raise FloorError(f"the {len(p)} foot points lie on one line (or one point): they leave the floor free to "
                         "turn about it; give more people or frames, or an up_prior with up_std_deg")
    obs = prior if observed else None

    def plane(q: np.ndarray, gq: np.ndarray | None) -> tuple[np.ndarray, float, np.ndarray, float]:
        """(normal, height, group log-scales, point noise) fitted to ``q`` (M', 3) in groups
        ``gq``: with the prior's weight against the points', their noise is measured after a
        first fit."""
        start = prior if prior is not None else _plane_svd(q)[0]
        noise = CONTACT_STD_M if point_std is None else point_std
        n, h, u = _gauss_newton(q, start, obs, prior_std, noise, gq)
        free = 3 + (0 if gq is None else gq.max() + 1)
        if point_std is None and len(q) > free:  # never below CONTACT_STD_M (see there)
            r = _scaled(q, u, gq) @ n + h
            noise = max(float(np.sqrt((r ** 2).sum() / (len(q) - free))), CONTACT_STD_M)
            if obs is not None or gq is not None:
                n, h, u = _gauss_newton(q, n, obs, prior_std, noise, gq)
        return n, h, u, noise

    keep = np.ones(len(p), bool)
    if robust and len(p) > 3 and not on_a_line:
        # The search on the points scaled by each group's first guess (its median height along
        # the up direction against everyone's), so that a person lifted too near or too far
        # is not taken for feet in the air.
        start = _scaled(p, _start_scales(p, g, prior if prior is not None else _plane_svd(p)[0]), g)
        keep = _inliers(start, seed, prior, lambda x: plane(x, None)[:2])
    q, gq = p[keep], None if g is None else _group_index(g[keep], int(keep.sum()))
    n, h, u, noise = plane(q, gq)
    r = _scaled(q, u, gq) @ n + h
    cov = _covariance(q, n, obs, prior_std, noise, gq, u)
    if h < 0:  # up is towards the camera's side
        n, h = -n, -h
    scales = None
    if g is not None:  # a group all of whose points were left out keeps its prior factor
        factors = np.ones(g.max() + 1)
        factors[np.unique(g[keep])] = np.exp(u)
        scales = dict(zip(np.unique(np.asarray(groups)).tolist(), factors.tolist()))
    return Floor(n, float(h), cov, len(q), float(np.sqrt((r ** 2).mean())), scales)


def _inliers(p: np.ndarray, seed: int, near: np.ndarray | None, refit) -> np.ndarray:
    """(M,) which points of ``p`` (M, 3) are inliers of the MSAC plane (searched near
    ``near``): within INLIER_SIGMAS of it in units of their spread about it (at least
    CONTACT_STD_M), refined three times (``refit`` (normal, offset) on the inliers, then
    that plane's inliers)."""
    n, d = _msac(p, np.random.default_rng(seed), near)
    scale = CONTACT_STD_M
    keep = np.ones(len(p), bool)
    for _ in range(3):
        close = np.abs(p @ n + d) <= INLIER_SIGMAS * scale
        if close.sum() < 3:
            break
        keep = close
        n, d = refit(p[keep])
        r = p[keep] @ n + d
        scale = max(float(np.sqrt((r ** 2).sum() / max(keep.sum() - 3, 1))), CONTACT_STD_M)
    return keep


def _group_index(groups: np.ndarray | None, m: int) -> np.ndarray | None:
    """(M,) group labels -> (M,) indices 0..G-1 in the labels' sorted order; None stays None."""
    if groups is None:
        return None
    labels = np.asarray(groups)
    if labels.shape != (m,):
        raise FloorError(f"groups must be one label per foot point, ({m},), got shape {labels.shape}")
    return np.unique(labels, return_inverse=True)[1].reshape(m)


def _scaled(q: np.ndarray, u: np.ndarray | None, g: np.ndarray | None) -> np.ndarray:
    """Points ``q`` (M, 3) scaled about the camera by their group's factor exp(u)."""
    return q if g is None else q * np.exp(u)[g][:, None]


def _start_scales(p: np.ndarray, g: np.ndarray | None, up: np.ndarray) -> np.ndarray | None:
    """Each group's first log-scale: the log ratio of everyone's median height along ``up``
    (negative: below the camera) to the group's."""
    if g is None:
        return None
    a = p @ up
    overall = np.median(a)
    medians = np.array([np.median(a[g == k]) for k in range(g.max() + 1)])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(overall * medians > 0, np.log(overall / medians), 0.0)


def _rows(q: np.ndarray, n: np.ndarray, h: float, prior: np.ndarray | None, prior_std: float,
          point_std: float = 1.0, g: np.ndarray | None = None, u: np.ndarray | None = None
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jacobian (R, 3 + G) of the weighted residuals in (tangent a, tangent b, height, the G
    groups' log-scales), the residuals (R,), and the tangents (2, 3), at the plane (``n``,
    ``h``) with the groups ``g`` (M,) scaled by exp(``u``) (G,)."""
    t = _tangents(n)
    groups = 0 if g is None else len(u)
    x = _scaled(q, u, g)
    jac = np.concatenate([x @ t.T, np.ones((len(q), 1))], 1) / point_std
    res = (x @ n + h) / point_std
    if groups:  # d(res)/d(u_g) = exp(u_g) q . n: the group's points moving along their rays
        by_group = np.zeros((len(q), groups))
        by_group[np.arange(len(q)), g] = x @ n / point_std
        jac = np.concatenate([jac, by_group], 1)
    if prior is not None:
        tp = _tangents(prior)  # n's components off the prior are its angle from it (small)
        jac = np.concatenate([jac, np.concatenate([tp @ t.T, np.zeros((2, 1 + groups))], 1) / prior_std])
        res = np.concatenate([res, tp @ n / prior_std])
    if groups:  # each size factor about 1
        jac = np.concatenate([jac, np.concatenate([np.zeros((groups, 3)), np.eye(groups)], 1) / SIZE_REL_STD])
        res = np.concatenate([res, u / SIZE_REL_STD])
    return jac, res, t


def _gauss_newton(q: np.ndarray, n: np.ndarray, prior: np.ndarray | None, prior_std: float,
                  point_std: float, g: np.ndarray | None = None) -> tuple[np.ndarray, float, np.ndarray | None]:
    """The plane (normal, height) and the groups' log-scales (G,) (None without ``g``)
    minimising the squared point distances (over ``point_std``) plus, given a ``prior``, its
    squared tangent angles (over ``prior_std``) and, given groups, their squared log-scales
    (over SIZE_REL_STD), from normal ``n``."""
    u = _start_scales(q, g, n)
    h = -float((_scaled(q, u, g) @ n).mean())
    for _ in range(GAUSS_NEWTON_STEPS):
        jac, res, t = _rows(q, n, h, prior, prior_std, point_std, g, u)
        step = np.linalg.lstsq(jac, -res, rcond=None)[0]
        n = n + step[:2] @ t
        n /= np.linalg.norm(n)
        h += step[2]
        if g is not None:
            u = u + step[3:]
        if np.abs(step).max() < 1e-12:
            break
    return n, float(h), u


def _covariance(q: np.ndarray, n: np.ndarray, prior: np.ndarray | None, prior_std: float,
                point_std: float, g: np.ndarray | None = None, u: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) covariance of (normal, height): (J^T J)^-1 in the tangent parameters (the
    groups' log-scales marginalised out), mapped (the height is the plane's offset at the
    camera, a parameter of its own in J)."""
    jac, _, t = _rows(q, n, 0.0, prior, prior_std, point_std, g, u)
    cov3 = np.linalg.pinv(jac.T @ jac)[:3, :3]
    m = np.zeros((4, 3))
    m[:3, :2] = t.T
    m[3, 2] = 1.0
    return m @ cov3 @ m.T


def body_up(pose: np.ndarray) -> np.ndarray:
    """(..., 17, 3) poses -> (..., 3) unit up axes (the ankles' midpoint to the thorax)."""
    p = np.asarray(pose, dtype=np.float64)
    v = p[..., UP_TO, :] - p[..., list(UP_FROM), :].mean(-2)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def lower_ankle(pose: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(..., 17, 3) poses -> (...) the joint index of the ankle lower along ``up`` (3,)."""
    heights = np.asarray(pose, dtype=np.float64)[..., list(ANKLES), :] @ np.asarray(up, dtype=np.float64)
    return np.asarray(ANKLES)[np.argmin(np.nan_to_num(heights, nan=np.inf), axis=-1)]


def foot_speed(keypoints_2d: np.ndarray, fps: float) -> np.ndarray:
    """Image speed of each ankle, (F, ..., 2) person heights per second, from one track's
    (or aligned tracks') 2D keypoints (F, ..., 17, 2) px: the ankle's displacement over
    SPEED_WINDOW_S either side, over the 2D height of the person (the thorax to the ankles).
    Frames near the ends use the frames they have; NaN where the 2D is."""
    k = np.asarray(keypoints_2d, dtype=np.float64)
    ankles = k[..., list(ANKLES), :]
    move, dt = windowed_step(ankles, fps)
    size = np.linalg.norm(k[..., UP_TO, :] - ankles.mean(-2), axis=-1)
    return np.linalg.norm(move, axis=-1) / dt.reshape((-1,) + (1,) * (move.ndim - 2)) / size[..., None]


def windowed_step(points: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """The displacement of a track's ``points`` (F, ...) over SPEED_WINDOW_S either side of
    each frame, (F, ...), and its duration (F,) s: frames near the ends use the frames they
    have (a one-frame track: no displacement over one frame's time)."""
    frames = len(points)
    w = max(1, int(round(SPEED_WINDOW_S * fps)))
    before, after = np.maximum(np.arange(frames) - w, 0), np.minimum(np.arange(frames) + w, frames - 1)
    return points[after] - points[before], np.maximum(after - before, 1) / fps


def contacts(pose_camera: np.ndarray, up: np.ndarray, speed: np.ndarray | None = None,
             max_speed: float = MAX_CONTACT_SPEED) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact candidates of lifted people (N, 17, 3) m in the camera frame (NaN rows: no
    one): the lower ankle of each along ``up`` (3,), kept when finite and, given each
    ankle's ``speed`` (N, 2) (:func:`foot_speed`), at most ``max_speed``. Only the lower one:
    the other, where both feet are down, sits higher by the selection, and a floor raised by
    a centimetre puts the people's floor depths out by ``depth * 0.01 / height``, while
    :func:`place_on_floor` puts the lower ankle on the floor likewise.
    Returns the points (M, 3), their rows (M,) and their joints (M,)."""
    p = np.asarray(pose_camera, dtype=np.float64)
    joint = lower_ankle(p, up)
    rows = np.arange(len(p))
    pts = p[rows, joint]
    keep = np.isfinite(pts).all(1)
    if speed is not None:
        s = np.asarray(speed, dtype=np.float64)
        s = np.where(joint == ANKLES[0], s[:, 0], s[:, 1])
        keep &= np.nan_to_num(s, nan=np.inf) <= max_speed
    return pts[keep], rows[keep], joint[keep]


def upright(ups: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(N,) which up axes (N, 3) (:func:`body_up`) are finite and within UPRIGHT_DEG of ``normal`` (3,)."""
    with np.errstate(invalid="ignore"):  # NaN axes compare False
        return np.isfinite(ups).all(1) & (np.nan_to_num(ups) @ normal >= np.cos(np.radians(UPRIGHT_DEG)))


def upright_up(pose: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, int]:
    """The mean up axis (3,) of the bodies (N, 17, 3) within UPRIGHT_DEG of ``normal`` (3,)
    (a seated or lying body's ankles-to-thorax axis is no vertical) and how many they are;
    NaN and 0 where none is."""
    ups = body_up(pose)
    ups = ups[upright(ups, normal)]
    if not len(ups):
        return np.full(3, np.nan), 0
    up = ups.mean(0)
    return up / np.linalg.norm(up), len(ups)


def floor_from_video(pose_camera: np.ndarray, speed: np.ndarray | None = None, seed: int = 0,
                     up_std_deg: float | None = VIDEO_UP_STD_DEG, people: np.ndarray | None = None) -> Floor:
    """The floor of a static camera from lifted people (N, 17, 3) m in its frame (all frames
    and people together; NaN rows: no one), their ankles' ``speed`` (N, 2) where known
    (:func:`foot_speed`), and with ``people`` (N,), who each row is (a track number), each
    person's size freed (:func:`fit_floor`'s groups). The contacts are the lower ankles (:func:`contacts`) along the
    bodies' mean up axis; the plane is fitted to them robustly, with the mean up axis of the
    upright bodies (:func:`upright_up`) as a prior on its normal of standard deviation
    ``up_std_deg`` (None: the feet alone, the prior only steering the robust search); then
    the contacts are taken again along the fitted normal, and the floor refitted once.
    Raises :class:`FloorError` where no pose is finite or too few contacts are left."""
    p = np.asarray(pose_camera, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (len(JOINT_NAMES), 3):
        raise FloorError(f"pose_camera must be (N, {len(JOINT_NAMES)}, 3), got shape {p.shape}")
    if people is not None and np.shape(people) != (len(p),):
        raise FloorError(f"people must be one label per row, ({len(p)},), got shape {np.shape(people)}")
    ups = body_up(p)
    up = np.nanmean(ups, axis=0) if np.isfinite(ups).all(1).any() else np.full(3, np.nan)
    if not np.isfinite(up).all():
        raise FloorError("no finite pose to find the feet of")
    up /= np.linalg.norm(up)
    floor = None
    for _ in range(2):
        prior, count = upright_up(p, up)
        if not count:  # nobody upright about this axis: it steers the search alone
            prior = up
        pts, rows, _ = contacts(p, up, speed)
        floor = fit_floor(pts, up_prior=prior, up_std_deg=up_std_deg if count else None, seed=seed,
                          groups=None if people is None else np.asarray(people)[rows])
        up = floor.normal
    return floor


def floor_from_image(pose_camera: np.ndarray, up_std_deg: float = BODY_UP_STD_DEG,
                     people: np.ndarray | None = None) -> Floor:
    """The floor of one image whose people (P, 17, 3) m in the camera frame stand upright on
    it: the ankles of each (the higher one left out where it is more than RAISED_FOOT_M above
    the other along the person's up axis: a swinging or raised foot), with the mean of their
    up axes as the prior on the normal (its standard deviation ``up_std_deg`` shrinking as one
    over the square root of the people). A person who sits or lies has no upright axis: the
    prior is then wrong, and so is the floor. Each person's size is freed (:func:`fit_floor`'s
    groups, labelled by ``people`` (P,), default 0 to P-1): several people's feet fix the
    plane's tilt only as far as their sizes allow. Raises :class:`FloorError` where no person has finite ankles and thorax."""
    p = np.asarray(pose_camera, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (len(JOINT_NAMES), 3):
        raise FloorError(f"pose_camera must be (P, {len(JOINT_NAMES)}, 3), got shape {p.shape}")
    ups = body_up(p)
    ok = np.isfinite(ups).all(1)
    if not ok.any():
        raise FloorError("no person with finite ankles and thorax in this image")
    feet = p[ok][:, list(ANKLES)]  # (P', 2, 3)
    rise = np.einsum("pkj,pj->pk", feet, ups[ok])
    low = rise <= rise.min(1, keepdims=True) + RAISED_FOOT_M
    labels = np.arange(len(p)) if people is None else np.asarray(people)
    if labels.shape != (len(p),):
        raise FloorError(f"people must be one label per person, ({len(p)},), got shape {labels.shape}")
    person = np.broadcast_to(labels[ok][:, None], low.shape)
    return fit_floor(feet[low], up_prior=ups[ok].mean(0), up_std_deg=up_std_deg / np.sqrt(ok.sum()), robust=False,
                     groups=person[low])


def _rays(pixels: np.ndarray, f: np.ndarray, c: np.ndarray) -> np.ndarray:
    xy = (np.asarray(pixels, dtype=np.float64) - c) / f
    return np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], -1)


def depth_from_floor(floor: Floor, pixels: np.ndarray, f: np.ndarray, c: np.ndarray,
                     pixel_std: float = FOOT_PIXEL_STD, contact_std: float = CONTACT_STD_M
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Where the rays of foot ``pixels`` (N, 2) px meet the floor: the points (N, 3) m and
    the standard deviation of their depth (N,) m, from the floor's covariance, the pixel's
    noise ``pixel_std`` px and how far the foot may be off the plane, ``contact_std`` m.
    ``f``, ``c`` (2,) or (N, 2) px: the pinhole intrinsics. A ray at or above the horizon
    never meets the floor, and a non-finite pixel (a foot not seen) has no ray: NaN. Raises
    :class:`FloorError` for a floor not below the camera (height <= 0) or bad shapes."""
    if floor.height <= 0:
        raise FloorError(f"the camera is {floor.height:g} m above the floor: no ray from it meets the floor in front")
    px = np.asarray(pixels, dtype=np.float64)
    if px.ndim != 2 or px.shape[1] != 2:
        raise FloorError(f"foot pixels must be (N, 2), got shape {px.shape}")
    f, c = np.asarray(f, dtype=np.float64), np.asarray(c, dtype=np.float64)
    if not (np.isfinite(f).all() and (f > 0).all() and np.isfinite(c).all()):
        raise FloorError(f"intrinsics must be finite with a positive focal length, got f={f.tolist()}, c={c.tolist()}")
    r = _rays(px, f, c)
    along = r @ floor.normal  # < 0: the ray goes down to the floor
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(along < 0, -floor.height / along, np.nan)
    z = t  # the rays have unit z
    # z = -h / (n . r): dz/dh = -1 / (n . r) = z / h, dz/dn = z^2 / h r, dz/d(uv) = z^2 / h n_xy / f;
    # a foot off the plane by e is a plane shifted by e: dz = z e / h.
    jac = np.concatenate([(z ** 2 / floor.height)[:, None] * r, (z / floor.height)[:, None]], 1)
    var_plane = np.einsum("ni,ij,nj->n", jac, floor.covariance, jac)
    var_pixel = (z ** 2 / floor.height) ** 2 * ((floor.normal[:2] / f) ** 2).sum(-1) * pixel_std ** 2
    var_contact = (z * contact_std / floor.height) ** 2
    return t[:, None] * r, np.sqrt(var_plane + var_pixel + var_contact)


def combine_depths(depth_a: np.ndarray, std_a: np.ndarray, depth_b: np.ndarray, std_b: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-variance weighted mean of two depth estimates and its standard deviation
    (1 / sqrt(1 / s_a^2 + 1 / s_b^2)). An estimate that is NaN, or has a NaN or infinite
    standard deviation, has no weight; where both have none the result is NaN."""
    za, sa, zb, sb = (np.asarray(v, dtype=np.float64) for v in (depth_a, std_a, depth_b, std_b))
    with np.errstate(divide="ignore", invalid="ignore"):
        wa = np.where(np.isfinite(za) & np.isfinite(sa), 1 / sa ** 2, 0.0)
        wb = np.where(np.isfinite(zb) & np.isfinite(sb), 1 / sb ** 2, 0.0)
        total = wa + wb
        z = (wa * np.nan_to_num(za) + wb * np.nan_to_num(zb)) / total
        return np.where(total > 0, z, np.nan), np.where(total > 0, 1 / np.sqrt(total), np.nan)


def size_from_ankles(floor: Floor, pose_camera: np.ndarray) -> float:
    """The size factor of one person (their lifted poses (F, 17, 3) m in the camera frame, NaN
    rows: not seen) who gave ``floor`` no contact (every foot too fast for one: a run, a
    dance): the factor about the camera that puts the median height of their lower ankle,
    over their upright frames, on the floor. Where the frames disagree (a person in the air
    much of the time) and are few, it is shrunk towards 1: the median's log factor with its
    standard error (the frames' MAD, at least CONTACT_STD_M of the height, each frame taken as
    independent like :func:`fit_floor`'s contacts) weighed against SIZE_REL_STD, the sizes'
    prior there. 1 where no frame is upright and below the camera."""
    p = np.asarray(pose_camera, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (len(JOINT_NAMES), 3):
        raise FloorError(f"pose_camera must be (F, {len(JOINT_NAMES)}, 3), got shape {p.shape}")
    p = p[np.isfinite(p).all(axis=(1, 2))]
    along = contacts(p[upright(body_up(p), floor.normal)], floor.normal)[0] @ floor.normal
    along = along[along < 0]  # below the camera: on the floor at factor -height / along
    if not len(along):
        return 1.0
    log_s = np.log(floor.height / -along)
    m = float(np.median(log_s))
    spread = max(1.4826 * float(np.median(np.abs(log_s - m))), CONTACT_STD_M / floor.height)
    error = 1.2533 * spread / np.sqrt(len(log_s))  # a median's standard error: sqrt(pi / 2) s / sqrt(n)
    return float(np.exp(m * SIZE_REL_STD ** 2 / (SIZE_REL_STD ** 2 + error ** 2)))


@dataclass(frozen=True, eq=False)
class FloorPlacement:
    """:func:`place_on_floor`'s result for N people: ``root`` (N, 3) m, the combined root;
    ``depth_std`` (N,) m its depth's standard deviation; the two estimates it combines,
    ``depth_bone`` (N,) and ``depth_floor`` (N,) m (NaN: no floor contact), with their
    standard deviations ``std_bone``, ``std_floor``; ``foot`` (N,) the ankle on the floor."""

    root: np.ndarray
    depth_std: np.ndarray
    depth_bone: np.ndarray
    std_bone: np.ndarray
    depth_floor: np.ndarray
    std_floor: np.ndarray
    foot: np.ndarray


def place_on_floor(floor: Floor, pose: np.ndarray, root: np.ndarray, root_std: np.ndarray,
                   keypoints_2d: np.ndarray, f: np.ndarray, c: np.ndarray, hypotheses: np.ndarray | None = None,
                   visible: np.ndarray | None = None) -> FloorPlacement:
    """Lifted people placed with the floor's help.

    ``pose`` (N, 17, 3) m root-relative in the camera frame, ``root`` (N, 3) and ``root_std``
    (N, 3) m where :func:`camera.root_position` put it (``LiftResult.root_camera`` and
    ``root_camera_std``), ``keypoints_2d`` (N, 17, 2) px with ``f``, ``c`` ((2,) or (N, 2)
    px, the intrinsics the root was solved with), optionally the ``hypotheses`` (N, H, 17, 3)
    and ``visible`` (N, 17). The lower ankle (along the floor's normal), when seen, puts the
    root at depth ``depth_from_floor + (root - ankle)_z``; its variance adds the spread of
    that offset over the hypotheses. The bone-length depth's variance is its spread plus
    SIZE_REL_STD of it. A foot whose bone-length placement is more than CONTACT_GATE_SIGMAS
    above the floor is in the air and gives no floor depth. The combined root is the
    bone-length one moved along its ray to the combined depth.

    The two depths are weighed given the floor's height: an error in it scales every
    placement alike (the scene's scale, which the people's sizes fix: :func:`fit_floor`), so
    it is no reason to lift a standing person off the floor; it joins the combined depth's
    standard deviation (``depth_std``) after the weighing, while ``std_floor`` holds all of it."""
    pose = np.asarray(pose, dtype=np.float64)
    root = np.asarray(root, dtype=np.float64)
    n = len(pose)
    joints = len(JOINT_NAMES)
    for name, value, shape in (("pose", pose, (n, joints, 3)), ("root", root, (n, 3)),
                               ("root_std", root_std, (n, 3)), ("keypoints_2d", keypoints_2d, (n, joints, 2))):
        if np.shape(value) != shape:
            raise FloorError(f"{name} must be {shape} for {n} people, got shape {np.shape(value)}")
    rows = np.arange(n)
    foot = lower_ankle(pose, floor.normal)
    f2, c2 = (np.broadcast_to(np.asarray(v, dtype=np.float64), (n, 2)) for v in (f, c))
    pixels = np.asarray(keypoints_2d, dtype=np.float64)[rows, foot]
    point, std_point = depth_from_floor(floor, pixels, f2, c2)
    given = np.array(floor.covariance)
    given[3, :] = given[:, 3] = 0.0  # the floor's height known: what is left of the floor's uncertainty
    _, std_given = depth_from_floor(Floor(floor.normal, floor.height, given), pixels, f2, c2)
    offset = pose[rows, ROOT] - pose[rows, foot]  # the root seen from the contact ankle
    z_floor = point[:, 2] + offset[:, 2]
    var_offset = np.zeros(n)
    if hypotheses is not None:
        h = np.asarray(hypotheses, dtype=np.float64)
        var_offset = (h[rows, :, ROOT, 2] - h[rows, :, foot, 2]).var(axis=1)
    std_floor = np.sqrt(std_point ** 2 + var_offset)
    std_floor_given = np.sqrt(std_given ** 2 + var_offset)
    z_bone = root[:, 2]
    std_bone = np.sqrt(np.asarray(root_std, dtype=np.float64)[:, 2] ** 2 + (SIZE_REL_STD * z_bone) ** 2)
    # In the air: the bone-length ankle's height above the floor against both depths' spread,
    # turned into height by the ray's slope (a depth error e moves the ankle up by e * |n . r|).
    ankle = root + pose[rows, foot] - pose[rows, ROOT]
    slope = np.abs(_rays(np.asarray(keypoints_2d, dtype=np.float64)[rows, foot], f2, c2) @ floor.normal)
    lift = floor.above(ankle)
    airborne = lift > CONTACT_GATE_SIGMAS * np.hypot(std_bone, std_floor) * slope
    if visible is not None:
        airborne |= ~np.asarray(visible, bool)[rows, foot]
    z_floor = np.where(airborne, np.nan, z_floor)
    z, std = combine_depths(z_bone, std_bone, z_floor, std_floor_given)
    scale = np.where(np.isfinite(z_floor), z * floor.height_std / floor.height, 0.0)  # the shared scale's share
    return FloorPlacement(root * (z / z_bone)[:, None], np.sqrt(std ** 2 + scale ** 2), z_bone, std_bone, z_floor,
                          std_floor, foot)


def replace_with_focal(pose: np.ndarray, keypoints_2d: np.ndarray, f_from: np.ndarray, f_to: np.ndarray,
                       c: np.ndarray, visible: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Lifted people re-placed for another focal length: the poses (N, 17, 3), lifted in the
    frame of a camera of focal ``f_from`` (2,) px, turned so that the lifter's view of each
    (:func:`camera.view_rotation`, the ``crop`` normalisation) is the same through ``f_to``,
    and their roots (N, 3) m solved again (:func:`camera.estimate_translation`)."""
    k = np.asarray(keypoints_2d, dtype=np.float64)
    n = len(k)
    wh = np.broadcast_to(np.asarray(c, dtype=np.float64) * 2, (n, 2))  # only the rays matter, not the size
    fa, fb, cc = (np.broadcast_to(np.asarray(v, dtype=np.float64), (n, 2)) for v in (f_from, f_to, c))
    qa = view_rotation(k, wh, "crop", visible, fa, cc)
    qb = view_rotation(k, wh, "crop", visible, fb, cc)
    turned = rotate_rows(rotate_rows(pose, np.swapaxes(qa, 1, 2)), qb)
    return turned, estimate_translation(turned, k, fb[:, None], cc[:, None], visible)


def _pitch(v: np.ndarray) -> float:
    """How far a unit up vector (3,) leans towards the camera: the pitch it implies, radians."""
    return float(-np.arcsin(np.clip(v[2], -1.0, 1.0)))


@dataclass(frozen=True, eq=False)
class FocalEstimate:
    """:func:`focal_from_floor`'s result: ``focal`` (2,) px, its relative standard deviation
    ``rel_std``, and the ``floor`` fitted with it."""

    focal: np.ndarray
    rel_std: float
    floor: Floor


def focal_from_floor(pose: np.ndarray, keypoints_2d: np.ndarray, f: np.ndarray, c: np.ndarray,
                     speed: np.ndarray | None = None, visible: np.ndarray | None = None,
                     span: float = FOCAL_RANGE, seed: int = 0) -> FocalEstimate:
    """The focal length of a static camera whose people were lifted with a wrong one.

    ``pose`` (N, 17, 3) root-relative poses lifted through focal ``f`` (2,) px (the assumed
    field of view) and principal point ``c`` (2,) px from ``keypoints_2d`` (N, 17, 2), all
    frames and people of one camera; ``speed`` as :func:`floor_from_video`. For a candidate
    focal length the people are re-placed (:func:`replace_with_focal`) and the floor fitted
    to their feet: its pitch grows as the focal length shrinks (depth is stretched by it),
    while the mean up axis of the upright bodies (within UPRIGHT_DEG of that floor's normal)
    keeps the pitch the lifter saw. The focal length where the
    two pitches agree is returned, searched within ``span`` times ``f`` either side; its
    relative standard deviation comes from the spread of the bodies' pitches over the
    frames. Both the floor's tilt in the re-placed space and the turn of the bodies come from
    the angle at which the camera sees the floor under the people, so a level camera above
    their feet is no harder than a pitched one; but the sensitivity is low (about 3 degrees of
    disagreement per unit of log focal length on synthetic cameras), so a mean lean of the
    bodies (about a degree in Human3.6M) or of the lifter's up axes biases the focal length
    by tens of per cent. Raises :class:`FloorError` where the disagreement keeps one sign
    over the span (the focal length lies outside it).
    """
    f = np.asarray(f, dtype=np.float64)

    def disagreement(scale: float) -> tuple[float, Floor, np.ndarray]:
        turned, root = replace_with_focal(pose, keypoints_2d, f, f * scale, c, visible)
        floor = floor_from_video(turned + root[:, None], speed, seed, up_std_deg=None)  # the feet alone
        ups = body_up(turned)
        ups = ups[np.isfinite(ups).all(1)]
        ups = ups[ups @ floor.normal >= np.cos(np.radians(UPRIGHT_DEG))]  # the upright bodies only
        if len(ups) < 2:
            raise FloorError(f"fewer than two bodies stand within {UPRIGHT_DEG:g} degrees of the floor's normal: "
                             "no up axis to compare it with")
        up = ups.mean(0)
        return _pitch(floor.normal) - _pitch(up / np.linalg.norm(up)), floor, ups

    logs = np.linspace(-np.log(span), np.log(span), 9)
    values = [disagreement(np.exp(x))[0] for x in logs]
    change = [i for i in range(len(logs) - 1) if np.sign(values[i]) != np.sign(values[i + 1])]
    if not change:
        raise FloorError(f"no focal length within {span:g} times {f.tolist()} px makes the floor and the people's up "
                         f"axes agree (their pitches differ by {np.degrees(values[0]):+.2f} to "
                         f"{np.degrees(values[-1]):+.2f} degrees over that span): the focal length lies outside it")
    lo, hi = logs[change[0]], logs[change[0] + 1]
    v_lo = values[change[0]]
    for _ in range(GAUSS_NEWTON_STEPS + 4):  # bisection to span**(1/8) / 2**14, under 0.01 %
        mid = (lo + hi) / 2
        v_mid = disagreement(np.exp(mid))[0]
        if np.sign(v_mid) == np.sign(v_lo):
            lo, v_lo = mid, v_mid
        else:
            hi = mid
    best = (lo + hi) / 2
    _, floor, ups = disagreement(np.exp(best))
    # d(disagreement)/d(log focal) by a central difference; the bodies' mean pitch has the
    # standard error of their spread over the frames.
    step = 0.01
    slope = (disagreement(np.exp(best + step))[0] - disagreement(np.exp(best - step))[0]) / (2 * step)
    pitches = -np.arcsin(np.clip(ups[:, 2], -1.0, 1.0))
    rel_std = float(pitches.std() / np.sqrt(len(pitches)) / max(abs(slope), 1e-12))
    return FocalEstimate(f * np.exp(best), rel_std, floor)
