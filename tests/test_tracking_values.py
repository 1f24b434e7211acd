"""tracking: the box, pose and motion arithmetic against values worked out by hand (issue #29,
item 2), never produced by the code under test."""
import dataclasses
import math

import numpy as np
import pytest

from snappose3d.inference.detection import tracking
from snappose3d.inference.detection.detect import Person
from snappose3d.inference.detection.tracking import Tracker, iou, intersection, same_person, similarity

J = 17


def _p(box, points=None, scores=None, score=0.9) -> Person:
    """A person with the given box; joints at ``points`` ({joint: (x, y)}) with ``scores``
    ({joint: s}); every other joint at (0, 0) with score 0 (not visible)."""
    k = np.zeros((J, 2))
    s = np.zeros(J)
    for j, xy in (points or {}).items():
        k[j] = xy
    for j, v in (scores or {}).items():
        s[j] = v
    return Person(k, s, tuple(float(v) for v in box), score=score)


def test_intersection_by_hand():
    # (0, 2)-(10, 30) and (4, 6)-(12, 20): x 4..10 = 6, y 6..20 = 14: 84.
    assert intersection((0, 2, 10, 30), (4, 6, 12, 20)) == 84.0
    # (0, 0)-(10, 10) and (2, 0)-(8, 5), inside it: 6 x 5 = 30.
    assert intersection((0, 0, 10, 10), (2, 0, 8, 5)) == 30.0
    # Apart along x (but level), along y, and overlapping by half a pixel: 0, 0, 0.5 x 10.
    assert intersection((0, 0, 10, 10), (20, 0, 30, 10)) == 0.0
    assert intersection((0, 0, 10, 10), (0, 20, 10, 30)) == 0.0
    assert intersection((0, 0, 10, 10), (9.5, 0, 20, 10)) == 5.0
    assert intersection((0, 0, 10, 10), (0, 9.5, 10, 20)) == 5.0


def test_iou_by_hand():
    # (10, 20)-(30, 60), area 20 x 40 = 800, and (20, 30)-(50, 40), area 30 x 10 = 300: they
    # share x 20..30, y 30..40 = 100: union 800 + 300 - 100 = 1000, IoU 0.1.
    assert iou((10, 20, 30, 60), (20, 30, 50, 40)) == pytest.approx(0.1, abs=1e-15)
    assert iou((20, 30, 50, 40), (10, 20, 30, 60)) == pytest.approx(0.1, abs=1e-15)
    # (0, 2)-(10, 30) (280) and (4, 6)-(12, 20) (112), sharing 84: 84 / 308 = 3 / 11.
    assert iou((0, 2, 10, 30), (4, 6, 12, 20)) == pytest.approx(3 / 11, abs=1e-15)
    # Boxes under a pixel: a box on itself is 1 (area 0.25).
    assert iou((0, 0, 0.5, 0.5), (0, 0, 0.5, 0.5)) == 1.0
    # Zero-size boxes: no union, IoU 0 (no division by zero).
    assert iou((0, 0, 0, 0), (0, 0, 0, 0)) == 0.0
    assert iou((5, 5, 5, 5), (5, 5, 5, 5)) == 0.0


def test_height_and_anchor_by_hand():
    assert tracking._height((0, 10, 5, 30)) == 20.0
    assert tracking._height((0, 5, 5, 5.5)) == 1.0  # at least a pixel
    box = (10, 20, 50, 120)
    # The pelvis where it is seen; else (score 0, or no position) the box centre (30, 70).
    assert np.array_equal(tracking._anchor(_p(box, {0: (33, 77)}, {0: 0.2})), [33, 77])
    assert np.array_equal(tracking._anchor(_p(box, {0: (33, 77)}, {0: 0.0})), [30, 70])
    assert np.array_equal(tracking._anchor(_p(box, {0: (np.nan, np.nan)}, {0: 1.0})), [30, 70])


def test_overlap_and_pose_by_hand():
    # a: box (0, 0)-(10, 100), height 100: s = 0.1 x 100 = 10, 2 s^2 = 200. Joints 0 at (0, 0)
    # (score 1) and 1 at (0, 0) (score exactly VISIBLE_THRESHOLD 0.5: visible).
    a = _p((0, 0, 10, 100), {0: (0, 0), 1: (0, 0)}, {0: 1.0, 1: 0.5})
    # q1: the same box (IoU 1); joint 0 10 px off (exp(-100 / 200) = exp(-0.5)), score 0.5;
    # joint 1 on a's: 1. OKS (exp(-0.5) + 1) / 2.
    q1 = _p((0, 0, 10, 100), {0: (10, 0), 1: (0, 0)}, {0: 0.5, 1: 1.0})
    # q2: box (0, 50)-(10, 150): shares 500 of 1500, IoU 1/3. Joint 0 10 px off (visible),
    # joint 1 with no position (NaN, score 1): left out. One joint: OKS exp(-0.5).
    q2 = _p((0, 50, 10, 150), {0: (0, 10), 1: (np.nan, np.nan)}, {0: 1.0, 1: 1.0})
    # q3: apart (IoU 0), no joint visible: OKS NaN.
    q3 = _p((100, 0, 110, 100))
    overlap, pose = tracking._overlap_and_pose([a], [q1, q2, q3])
    np.testing.assert_allclose(overlap, [[1.0, 1 / 3, 0.0]], rtol=0, atol=1e-15)
    e = math.exp(-0.5)
    np.testing.assert_allclose(pose[0, :2], [(e + 1) / 2, e], rtol=0, atol=1e-15)
    assert np.isnan(pose[0, 2])
    # similarity = 1 - (1 - IoU) (1 - OKS), a NaN OKS counting 0: 1; 1 - (2/3)(1 - e); 0.
    np.testing.assert_allclose(similarity([a], [q1, q2, q3]), [[1.0, 1 - 2 / 3 * (1 - e), 0.0]], rtol=0, atol=1e-15)


def _figure(box, n_exact, n_far, score=0.9):
    """A person whose joints 0..n_exact-1 lie at (0, 0) and the next n_far 10^4 px away (OKS
    exp(-10^8 / (2 s^2)) = 0 against _figure(..., n_exact + n_far, 0)), all visible."""
    pts = {j: (0.0, 0.0) for j in range(n_exact)}
    pts.update({j: (1e4, 0.0) for j in range(n_exact, n_exact + n_far)})
    return _p(box, pts, {j: 1.0 for j in pts}, score)


def test_same_person_by_hand():
    # Identical boxes (IoU 1). 2 of 5 joints agree: OKS 2/5 = 0.4 < DUPLICATE_POSE 0.5, but
    # (1 + 0.4) / 2 = 0.7 = DUPLICATE_SIMILARITY: the same person.
    box = (0, 0, 40, 100)
    assert same_person(_figure(box, 5, 0), _figure(box, 2, 3))
    # 3 of 7: (1 + 3/7) / 2 = 0.714: the same; 2 of 7: (1 + 2/7) / 2 = 0.643: not.
    assert same_person(_figure(box, 7, 0), _figure(box, 3, 4))
    assert not same_person(_figure(box, 7, 0), _figure(box, 2, 5))
    # Apart (IoU 0): 1 of 2 joints, OKS exactly 0.5 = DUPLICATE_POSE: the same person.
    assert same_person(_figure(box, 2, 0), _figure((500, 0, 540, 100), 1, 1))
    # No joint in common: the IoU alone, exactly 0.7 = 70 / 100 (a box inside the other): the same.
    assert same_person(_p((0, 0, 10, 10)), _p((0, 0, 10, 7)))
    assert not same_person(_p((0, 0, 10, 10)), _p((0, 0, 10, 6.9)))


def test_people_are_compared_by_the_joints_seen_not_only_in_view():
    # 2 of 7 joints agree: not the same person (as above). The 5 others hidden behind the
    # body in one of them (``seen`` 0, yet in view, ``scores`` 1): 2 of 2 agree, OKS 1.
    box = (0, 0, 40, 100)
    a, b = _figure(box, 7, 0), _figure(box, 2, 5)
    assert not same_person(a, b)
    occluded = dataclasses.replace(b, seen=np.where(np.arange(J) < 2, 1.0, 0.0))
    assert same_person(a, occluded) and same_person(occluded, a)


def test_same_person_measures_the_pose_at_the_taller_scale():
    # A joint 10 px apart: at the taller's scale (height 100, s = 10) OKS exp(-100 / 200) =
    # 0.61 >= 0.5, the same person; at the shorter's (height 50, s = 5) it would be exp(-2) =
    # 0.14 and, the boxes apart, not. Either order of the arguments.
    tall = _p((0, 0, 40, 100), {0: (0, 0)}, {0: 1.0})
    short = _p((100, 0, 140, 50), {0: (10, 0)}, {0: 1.0})
    assert same_person(tall, short) and same_person(short, tall)


def test_predicted_moves_and_scales_the_last_detection():
    # First box (10, 20)-(50, 120): unit 100 px; the pelvis at (30, 70) is the anchor.
    person = _p((10, 20, 50, 120), {0: (30, 70), 1: (10, 20)}, {0: 1.0, 1: 1.0})
    track = tracking._Track.start(7, person, 3)
    assert (track.number, track.seen, track.unit) == (7, 3, 100.0)
    # The filter's state, set by hand: anchor at (0.5, 1.0) units = (50, 100) px, log height
    # ln 2: twice the height. Points move as anchor + 2 (p - (30, 70)):
    # (10, 20) -> (50, 100) + 2 (-20, -50) = (10, 0); (50, 120) -> (50, 100) + 2 (20, 50) = (90, 200).
    track.motion.pos = np.array([[0.5, 1.0, math.log(2)]])
    p = track.predicted()
    np.testing.assert_allclose(p.box, (10, 0, 90, 200), rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.keypoints[[0, 1]], [[50, 100], [10, 0]], rtol=0, atol=1e-12)
    assert p.score == person.score and np.array_equal(p.scores, person.scores)


def test_track_motion_filter_parameters():
    # Time in frames (fps 1), ByteTrack's noise: measurement sd 1/20, velocity change sd 1/160.
    track = tracking._Track.start(0, _p((0, 0, 10, 20)), 0)
    assert track.motion.dt == 1.0
    assert track.motion.q == pytest.approx((1 / 160) ** 2, rel=1e-15)
    assert track.motion.min_spread == pytest.approx(1 / 20, rel=1e-15)


def _at(x0, score=0.9):
    """A person 40 x 100 px at x = x0, 3 joints visible inside the box."""
    pts = {j: (x0 + 10.0 * j, 20.0 * j) for j in range(3)}
    return _p((x0, 0, x0 + 40, 100), pts, {j: 1.0 for j in pts}, score)


def _two_then_right(tracker, names):
    """Two people (x 0 and 200) in the first frame, the right one alone in the second: its
    number is 1 if the second frame continues the first, 0 if it starts afresh."""
    tracker([_at(0), _at(200)], 0, names[0])
    (p,) = tracker([_at(200)], 1, names[1])
    return p.track


def test_which_frames_follow_which():
    assert _two_then_right(Tracker(), ["v:0", "v:1"]) == 1
    # A video's name may hold colons: its stem is all before the last one.
    assert _two_then_right(Tracker(), ["cam:1:0", "cam:1:1"]) == 1
    assert _two_then_right(Tracker(), ["cam:1:0", "cam:2:1"]) == 0
    # Images (no ':') never follow anything, not even an empty-stem video frame ':0'.
    assert _two_then_right(Tracker(), ["a.jpg", "b.jpg"]) == 0
    assert _two_then_right(Tracker(), [":0", "b.jpg"]) == 0
    assert _two_then_right(Tracker(), ["a.jpg", ":1"]) == 0
    assert _two_then_right(Tracker(), [":0", ":1"]) == 1


def test_score_thresholds_are_inclusive():
    low, high = tracking.LOW_SCORE, tracking.HIGH_SCORE
    assert (low, high) == (0.1, 0.3)
    # A detection scoring exactly HIGH_SCORE starts a track.
    assert [p.track for p in Tracker()([_at(0, high)], 0, "v:0")] == [0]
    # One scoring exactly LOW_SCORE continues the previous frame's track.
    tracker = Tracker()
    tracker([_at(0)], 0, "v:0")
    assert [p.track for p in tracker([_at(0, low)], 1, "v:1")] == [0]


def test_a_detection_at_high_score_is_matched_once():
    # Frame 0: A (x 0..40) and B (x 20..60), not duplicates (IoU 20 / 60 = 1/3; their joints
    # 20 px apart, OKS exp(-400 / 200) = 0.14). Frame 1: A alone, scoring exactly HIGH_SCORE:
    # a confident detection, matched to A's track in the first stage and to no other (B's
    # track, also seen in frame 0, is alike enough: 1 - (2/3)(1 - 0.14) = 0.42 >= 0.3).
    def fig(x0, score=0.9):
        pts = {j: (x0 + 2.0 * j, 5.0 * j) for j in range(5)}
        return _p((x0, 0, x0 + 40, 100), pts, {j: 1.0 for j in pts}, score)

    tracker = Tracker()
    assert [p.track for p in tracker([fig(0), fig(20)], 0, "v:0")] == [0, 1]
    out = tracker([fig(0, tracking.HIGH_SCORE)], 1, "v:1")
    assert [p.track for p in out] == [0]


def test_a_pair_exactly_at_the_match_threshold_is_matched():
    # No joints (OKS NaN): the likeness is the IoU. Frame 0: (-2, -1)-(2, 1), centred on the
    # origin, so the filter (anchor 0, log height ln(2 / 2) = 0) predicts it exactly. Frame 1:
    # (0.5, -1)-(3, 1): shares 1.5 x 2 = 3 of 8 + 5 - 3 = 10: IoU 0.3 = TRACK_MIN_IOU: the same track
    # (the likeness 1 - (1 - 0.3) x 1 rounds to 0.30000000000000004, so this holds for > as for >=).
    tracker = Tracker()
    tracker([_p((-2, -1, 2, 1))], 0, "v:0")
    assert [p.track for p in tracker([_p((0.5, -1, 3, 1))], 1, "v:1")] == [0]
    tracker = Tracker()
    tracker([_p((-2, -1, 2, 1))], 0, "v:0")
    assert [p.track for p in tracker([_p((0.6, -1, 3, 1))], 1, "v:1")] == [1]  # IoU 2.8 / 9.6 < 0.3


class _Stub:
    """A track as _match sees it: only its predicted detection is read (by similarity)."""

    def __init__(self, name):
        self.name = name

    def predicted(self):
        return self.name


def test_match_tells_likenesses_apart_in_the_last_bit(monkeypatch):
    # Two tracks, two people; likenesses [[1 - 2^-53, 1], [1, 1 - 2^-53]] (set by a stand-in
    # similarity): the costs 1 - s are [[2^-53, 0], [0, 2^-53]], exact, so the optimal
    # assignment is the cross one (cost 0 against 2^-52): person 1 to track 0, person 0 to
    # track 1. (Costs 2 - s would all round to 1: a tie.)
    e = 2.0 ** -53
    monkeypatch.setattr(tracking, "similarity", lambda tracks, people: np.array([[1 - e, 1.0], [1.0, 1 - e]]))
    a, b = _Stub("a"), _Stub("b")
    assert tracking._match([a, b], ["p0", "p1"]) == {1: a, 0: b}
