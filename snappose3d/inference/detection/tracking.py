"""Track numbers for the people of a video's frames, ByteTrack-style (Zhang et al., ECCV 2022).

Each track follows its person with a constant-velocity Kalman filter
(:class:`snappose3d.smoothing.OnlineSmoother`) on the pelvis (x, y) and the log box height,
in units of the track's first box height, so that near and far people move alike. A frame's
people are matched to the tracks by optimal assignment on a similarity of box overlap with
the predicted box and of pose with the predicted pose (:func:`similarity`), in two stages
as in ByteTrack: confident detections against every track, then the less confident ones
against the tracks still unmatched that were found in the previous frame. A track missed for
a while keeps following its prediction and is found again by it.
"""
from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linear_sum_assignment

from ...skeleton import VISIBLE_THRESHOLD
from ...smoothing import OnlineSmoother
from .yolox import LOW_SCORE as LOW_BOX_SCORE, MIN_SCORE

if TYPE_CHECKING:
    from .detect import Person

# A detection may continue a track when their similarity (never below their boxes' IoU)
# reaches this; detect.py reuses a person's BlazePose region when boxes of consecutive
# frames overlap this much.
TRACK_MIN_IOU = 0.3
# A track missed for up to this many frames in a row is still found again (ByteTrack's 30: a
# second at 30 fps); after that its person gets a new number.
TRACK_MEMORY = 30
# Detections at least as confident as the person detector's threshold for a new person are
# matched first and may start a track (ByteTrack's two stages); those between its lower
# threshold and this only continue a track found in the previous frame, as they are as
# likely a false detection or a duplicate as an occluded person. Less confident ones are ignored.
HIGH_SCORE = MIN_SCORE
LOW_SCORE = LOW_BOX_SCORE
# Pose similarity is OKS-like: a joint off by this fraction of the box height counts
# exp(-1/2); a frame's motion and jitter (hundredths) count little, another person's joints
# (tenths away) nothing.
POSE_SIGMA = 0.1
# Two detections of one frame are one person detected twice (the less confident is dropped)
# when their joints agree to DUPLICATE_POSE (OKS at the taller one's scale: joints about an
# eighth of its height apart; a tile's box on part of someone, fitted as a small whole person,
# lies on their joints), or their IoU and OKS average DUPLICATE_SIMILARITY (a second fit in
# the same place; without joints in common, the IoU alone). People side by side or crossing
# overlap, but their joints lie apart.
DUPLICATE_POSE = 0.5
DUPLICATE_SIMILARITY = 0.7
# The motion filter's noise, in box heights and frames: ByteTrack's weights, 1/20 of the
# height for a measurement's sd and 1/160 for the sd of the velocity's change per frame.
MOTION_MEASUREMENT_SD = 1 / 20
MOTION_PROCESS_NOISE = (1 / 160) ** 2
PELVIS = 0  # H36M's root joint


@dataclasses.dataclass(eq=False)  # a track is itself only
class _Track:
    number: int
    person: Person  # its last detection
    seen: int  # the frame index of that detection
    unit: float  # px: the height of its first box, the filter's unit
    motion: OnlineSmoother  # (x, y) of the person's anchor (_anchor) and log box height, in units

    @classmethod
    def start(cls, number: int, person: Person, index: int) -> _Track:
        motion = OnlineSmoother(1.0, MOTION_PROCESS_NOISE, MOTION_MEASUREMENT_SD)  # time in frames
        motion.reset(1)
        track = cls(number, person, index, _height(person.box), motion)
        track.correct(person, index)
        return track

    def correct(self, person: Person, index: int) -> None:
        measured = [*(_anchor(person) / self.unit), np.log(_height(person.box) / self.unit)]
        self.motion.correct(np.array([measured]), np.array([MOTION_MEASUREMENT_SD]))
        self.person, self.seen = person, index

    def predicted(self) -> Person:
        """Its last detection moved and scaled to where the filter expects it in this frame."""
        x, y, log_h = self.motion.pos[0]
        ratio = self.unit * np.exp(log_h) / _height(self.person.box)
        anchor, moved = _anchor(self.person), np.array([x, y]) * self.unit
        x0, y0, x1, y1 = self.person.box
        (x0, y0), (x1, y1) = (np.array([[x0, y0], [x1, y1]]) - anchor) * ratio + moved
        keypoints = (self.person.keypoints - anchor) * ratio + moved
        return dataclasses.replace(self.person, keypoints=keypoints, box=(x0, y0, x1, y1))


def _anchor(person: Person) -> np.ndarray:
    """(x, y) px: the pelvis, which moves with the body, where it has a position, else the box
    centre (which moves with the arms too, and shrinks with a partly hidden person)."""
    if person.scores[PELVIS] > 0 and np.isfinite(person.keypoints[PELVIS]).all():
        return person.keypoints[PELVIS]
    x0, y0, x1, y1 = person.box
    return np.array([(x0 + x1) / 2, (y0 + y1) / 2])


class Tracker:
    """Track numbers for the people of a video's frames (named ``<stem>:<index>``).

    ``tracker(people, index, name)`` returns the people that carry a track, with ``track``
    set, sorted by number: every detection scoring at least HIGH_SCORE (a new one gets the
    next number, new ones left to right, from 0 in each video), and those scoring at least
    LOW_SCORE only when they continue a track found in the previous frame; the others, and
    the less confident of two detections of one person (:func:`same_person`), are not
    returned. A person missed for up to TRACK_MEMORY frames keeps their number when found
    again where their motion predicts. A frame that does not follow the previous one
    of the same video (or an image) starts afresh.
    """

    def __init__(self):
        self._tracks: list[_Track] = []
        self._last: tuple[str, int] | None = None
        self._next = 0

    def follows(self, index: int, name: str) -> bool:
        """Whether frame ``index`` named ``name`` is the next frame of the last one's video."""
        video = name.rpartition(":")[0] if ":" in name else None
        return video is not None and self._last == (video, index - 1)

    def __call__(self, people: list[Person], index: int, name: str) -> list[Person]:
        video = name.rpartition(":")[0] if ":" in name else None
        if not self.follows(index, name):
            self._tracks, self._next = [], 0
        self._tracks = [t for t in self._tracks if index - t.seen - 1 <= TRACK_MEMORY]  # frames missed
        for t in self._tracks:
            t.motion.predict()
        people = _without_duplicates([p for p in people if p.score >= LOW_SCORE])
        high = [p for p in people if p.score >= HIGH_SCORE]
        low = [p for p in people if p.score < HIGH_SCORE]
        matched = _match(self._tracks, high)
        recent = [t for t in self._tracks if t.seen == index - 1 and t not in matched.values()]
        tracked = [(high[i], t) for i, t in matched.items()] + [(low[i], t) for i, t in _match(recent, low).items()]
        for p, t in tracked:
            t.correct(p, index)
        for i in sorted(set(range(len(high))) - set(matched), key=lambda i: high[i].box[0]):
            self._tracks.append(_Track.start(self._next, high[i], index))
            tracked.append((high[i], self._tracks[-1]))
            self._next += 1
        self._last = (video, index) if video is not None else None
        return sorted((dataclasses.replace(p, track=t.number) for p, t in tracked), key=lambda p: p.track)


def _match(tracks: list[_Track], people: list[Person]) -> dict[int, _Track]:
    """The optimal assignment of people to tracks, {person's index: track}; pairs less
    similar than TRACK_MIN_IOU stay apart."""
    if not tracks or not people:
        return {}
    sim = similarity([t.predicted() for t in tracks], people)
    # A pair below the threshold costs as much as leaving both apart, so the assignment never
    # trades a likely pair for two unlikely ones.
    rows, cols = linear_sum_assignment(1.0 - np.maximum(sim, TRACK_MIN_IOU))
    return {int(c): tracks[r] for r, c in zip(rows, cols) if sim[r, c] >= TRACK_MIN_IOU}


def _without_duplicates(people: list[Person]) -> list[Person]:
    """The people, most confident first, less any that is :func:`same_person` as one kept."""
    kept: list[Person] = []
    for p in sorted(people, key=lambda p: -p.score):
        if not any(same_person(p, q) for q in kept):
            kept.append(p)
    return kept


def same_person(a: Person, b: Person) -> bool:
    """Whether two detections of one frame are one person (DUPLICATE_POSE, DUPLICATE_SIMILARITY)."""
    taller, other = (a, b) if _height(a.box) >= _height(b.box) else (b, a)
    overlap, pose = (float(v[0, 0]) for v in _overlap_and_pose([taller], [other]))
    if np.isnan(pose):
        return overlap >= DUPLICATE_SIMILARITY
    return pose >= DUPLICATE_POSE or (overlap + pose) / 2 >= DUPLICATE_SIMILARITY


def similarity(a: list[Person], b: list[Person]) -> np.ndarray:
    """(len(a), len(b)) likeness in [0, 1] of people, as unlike as both their boxes and their
    poses are: 1 - (1 - IoU) (1 - OKS) (:func:`_overlap_and_pose`). Never below the IoU, so a
    pose that changes (a limb misplaced in one frame) does not undo a good overlap, and
    above it where the joints agree, which tells apart people whose boxes overlap."""
    overlap, pose = _overlap_and_pose(a, b)
    return 1 - (1 - overlap) * (1 - np.nan_to_num(pose, nan=0.0))


def _overlap_and_pose(a: list[Person], b: list[Person]) -> tuple[np.ndarray, np.ndarray]:
    """(len(a), len(b)) IoU of the boxes, and an OKS: the mean over the joints visible in both
    (:func:`_seen`, VISIBLE_THRESHOLD) of exp(-d^2 / 2 s^2), s = POSE_SIGMA times the height of a's box;
    NaN where no joint is visible in both."""
    overlap = np.array([[iou(p.box, q.box) for q in b] for p in a])
    ka, kb = np.array([p.keypoints for p in a]), np.array([q.keypoints for q in b])
    both = (np.array([_seen(p) for p in a])[:, None] >= VISIBLE_THRESHOLD) & \
        (np.array([_seen(q) for q in b])[None] >= VISIBLE_THRESHOLD)  # (A, B, J)
    both &= np.isfinite(ka).all(-1)[:, None] & np.isfinite(kb).all(-1)[None]
    d2 = np.nan_to_num(((ka[:, None] - kb[None]) ** 2).sum(-1), nan=0.0)
    scale = np.array([POSE_SIGMA * _height(p.box) for p in a])[:, None, None]
    n = both.sum(-1)
    oks = np.where(both, np.exp(-d2 / (2 * scale ** 2)), 0.0).sum(-1) / np.maximum(n, 1)
    return overlap, np.where(n > 0, oks, np.nan)


def _seen(person: Person) -> np.ndarray:
    """(17,) how surely each joint is seen: hidden behind the body, a joint's position is a
    guess that two detections of one person need not share."""
    return person.scores if person.seen is None else person.seen


def intersection(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """The area two (x0, y0, x1, y1) boxes share, px^2."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Intersection over union of two (x0, y0, x1, y1) boxes."""
    inter = intersection(a, b)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _height(box: tuple[float, ...]) -> float:
    return max(box[3] - box[1], 1.0)  # px; a box around one row of joints still has a scale
