"""Tracker: one number per person through crossings, missed frames, duplicates and low scores.

People are boxes with a stick figure drawn in them (FIGURE), so box overlap and pose both
tell who is who; every number below is worked out by hand.
"""
import numpy as np

from snappose3d.inference.detection.detect import Person
from snappose3d.inference.detection.tracking import HIGH_SCORE, LOW_SCORE, TRACK_MEMORY, Tracker, same_person

# The 17 H36M joints as fractions (x, y) of a box: pelvis, right leg, left leg, spine,
# thorax, neck, head, left arm, right arm.
FIGURE = np.array([(0.5, 0.5), (0.3, 0.5), (0.3, 0.75), (0.3, 1.0), (0.7, 0.5), (0.7, 0.75), (0.7, 1.0),
                   (0.5, 0.4), (0.5, 0.25), (0.5, 0.15), (0.5, 0.0), (0.8, 0.25), (0.9, 0.4), (1.0, 0.5),
                   (0.2, 0.25), (0.1, 0.4), (0.0, 0.5)])


def _person(x0: float, y0: float = 0.0, w: float = 40.0, h: float = 100.0, score: float = 0.9) -> Person:
    return Person(np.array([x0, y0]) + FIGURE * [w, h], np.ones(17), (x0, y0, x0 + w, y0 + h), score=score)


def _tracks(people: list[Person]) -> dict[float, int]:
    return {p.box[0]: p.track for p in people}  # left edge -> track number


def test_numbers_go_left_to_right_whatever_the_list_order():
    tracker = Tracker()
    assert _tracks(tracker([_person(100), _person(0)], 0, "v:0")) == {0: 0, 100: 1}
    assert [p.box[0] for p in tracker([_person(98), _person(2)], 1, "v:1")] == [2, 98]  # sorted by number
    # A newcomer (far from both) gets the next number.
    assert _tracks(tracker([_person(300), _person(96), _person(4)], 2, "v:2")) == {4: 0, 96: 1, 300: 2}


def test_crossing_people_keep_their_numbers():
    # A (40 x 100 px) walks right at 12 px/frame from x = 0; B, farther back (32 x 80 px, 30 px
    # lower), walks left from x = 200. Their left edges meet between frames 8 (96 | 104) and 9
    # (108 | 92); A is hidden behind B in frames 8 and 9. At frame 8 A's predicted box (96)
    # overlaps B's detection (104) by IoU 32 * 70 / 4320 = 0.52, but B's own track predicts
    # B exactly (similarity 1): B keeps B and A's track waits, reappearing at 120 in frame 10,
    # where the motion puts it. Without the motion A's last box (84) would overlap it by 0.05.
    tracker = Tracker()
    for i in range(20):
        a, b = _person(12 * i), _person(200 - 12 * i, 30, 32, 80)
        people = tracker([b] if i in (8, 9) else [b, a], i, f"walk:{i}")
        assert _tracks(people) == ({b.box[0]: 1} if i in (8, 9) else {a.box[0]: 0, b.box[0]: 1}), i
    assert a.box[0] > b.box[0]  # they swapped sides


def test_the_pose_tells_apart_people_whose_boxes_overlap():
    # A (x 0..40) and B (30..70) stand side by side. In frame 1 B is hidden and A stretches
    # the arm on B's side out to x = 75 and draws the other in to 5 (elbow 6, wrist 5): A's
    # box (5..75) overlaps B's more (IoU 4000 / 7000 = 0.57) than A's own (3500 / 7500 =
    # 0.47). But 13 of A's 17 joints stay put and the hand's moved 2 and 5 px (OKS 0.88,
    # likeness 1 - 0.53 x 0.12 = 0.93), while B's joints lie 30 px from A's (OKS 0.03,
    # likeness 0.58): A keeps A's number, and B theirs when seen again.
    a, b = _person(0), _person(30)
    stretched = a.keypoints.copy()
    stretched[[12, 13, 15, 16]] = (57, 25), (75, 25), (6, 40), (5, 50)
    a1 = Person(stretched, np.ones(17), (5.0, 0.0, 75.0, 100.0), score=0.9)
    tracker = Tracker()
    assert _tracks(tracker([a, b], 0, "v:0")) == {0: 0, 30: 1}
    assert _tracks(tracker([a1], 1, "v:1")) == {5: 0}
    assert _tracks(tracker([b, a1], 2, "v:2")) == {5: 0, 30: 1}


def test_a_missed_person_keeps_their_number_where_the_motion_puts_them():
    # A walks right at 10 px/frame, seen in frames 0-4 (x = 0..40), missed in 5-12, seen
    # again at x = 130 in frame 13: the filter's constant velocity predicts 130 exactly; the
    # last box seen (40) does not overlap it. B stands still at 500 throughout.
    tracker = Tracker()
    for i in range(5):
        assert _tracks(tracker([_person(10 * i), _person(500)], i, f"v:{i}")) == {10 * i: 0, 500: 1}
    for i in range(5, 13):
        assert _tracks(tracker([_person(500)], i, f"v:{i}")) == {500: 1}
    assert _tracks(tracker([_person(500), _person(130)], 13, "v:13")) == {130: 0, 500: 1}
    # Where the motion does not put them (back at 40 in frame 14, a jump of 90 px against the
    # 140 predicted), the box overlaps nothing: a newcomer.
    assert _tracks(tracker([_person(500), _person(40)], 14, "v:14")) == {40: 2, 500: 1}


def _hidden_right_of(person: Person, fraction: float) -> Person:
    """The person with the joints right of ``fraction`` of their box width hidden (score 0, no position)."""
    hidden = FIGURE[:, 0] > fraction
    keypoints = np.where(hidden[:, None], np.nan, person.keypoints)
    box = (*np.nanmin(keypoints, 0), *np.nanmax(keypoints, 0))
    return Person(keypoints, np.where(hidden, 0.0, 1.0), tuple(map(float, box)), score=person.score)


def test_a_person_hidden_bit_by_bit_is_followed_by_the_pelvis_not_the_box():
    # A walks right at 10 px/frame behind something: in frames 3, 4, 5 the joints right of
    # 0.85, 0.75, 0.6 of the box width are hidden, so the box's right edge is 32, 28, 20 px
    # from its left and its centre moves by 6, 8, 6 px; then A is missed for 9 frames. The
    # pelvis (the box's middle in FIGURE) keeps 10 px/frame, and A is found again at x = 150
    # in frame 15, where it predicts (the predicted box, 20 px wide as last seen, overlaps
    # A's by 0.5; the joints agree).
    tracker = Tracker()
    for i, fraction in enumerate((1, 1, 1, 0.85, 0.75, 0.6)):
        assert _tracks(tracker([_hidden_right_of(_person(10 * i), fraction)], i, f"v:{i}")) == {10 * i: 0}
    for i in range(6, 15):
        assert tracker([], i, f"v:{i}") == []
    assert _tracks(tracker([_person(150)], 15, "v:15")) == {150: 0}


def test_a_person_missed_longer_than_the_memory_gets_a_new_number():
    for missed, number in ((TRACK_MEMORY, 0), (TRACK_MEMORY + 1, 1)):
        tracker = Tracker()
        for i in range(3):
            assert _tracks(tracker([_person(50)], i, f"v:{i}")) == {50: 0}
        for i in range(3, 3 + missed):
            assert tracker([], i, f"v:{i}") == []
        assert _tracks(tracker([_person(50)], 3 + missed, f"v:{3 + missed}")) == {50: number}, missed


def test_a_person_detected_twice_gets_one_track():
    # A' is A 2 px to the right (IoU 3800 / 4200 = 0.90, every joint 2 px off: similarity
    # 0.94): one person detected twice, the less confident copy dropped. C, 20 px to the right
    # (IoU 0.33, joints 20 px off: 0.23), is someone else and gets a track.
    tracker = Tracker()
    for i in range(3):
        a, twice, c = _person(i), _person(i + 2, score=0.8), _person(i + 20, score=0.7)
        people = tracker([twice, c, a], i, f"v:{i}")
        assert _tracks(people) == {a.box[0]: 0, c.box[0]: 1}
        assert [p.score for p in people] == [0.9, 0.7]


def test_part_of_a_person_fitted_as_a_small_person_is_that_person():
    # A tile's box on A's upper body, fitted as a small person: A's joints 7-16 (spine up, the
    # arms; box 0-100 x 0-200 px of A's 100 x 400) moved 20 px right, the rest unseen. Their
    # boxes' IoU is (80 x 200) / (40,000 + 20,000 - 16,000) = 0.36, but the 10 joints they
    # share lie 20 px apart: OKS exp(-20^2 / (2 (0.1 x 400)^2)) = 0.88 at A's scale, so it is A
    # again (dropped) though IoU and OKS average only 0.62.
    a = _person(0, w=100, h=400)
    scores = np.r_[np.zeros(7), np.ones(10)]
    part = Person(a.keypoints + [20, 0], scores, (20.0, 0.0, 120.0, 200.0), score=0.5)
    assert same_person(a, part) and same_person(part, a)
    assert not same_person(a, _person(150, w=100, h=400))  # someone beside A
    people = Tracker()([part, a], 0, "v:0")
    assert [(p.box, p.track) for p in people] == [(a.box, 0)]


def test_a_low_score_detection_continues_a_track_but_starts_none():
    low = (HIGH_SCORE + LOW_SCORE) / 2
    tracker = Tracker()
    assert _tracks(tracker([_person(0)], 0, "v:0")) == {0: 0}
    # A, now doubtful, continues track 0; B, doubtful and new, is not returned.
    assert _tracks(tracker([_person(5, score=low), _person(300, score=low)], 1, "v:1")) == {5: 0}
    assert _tracks(tracker([_person(10, score=low), _person(300, score=low)], 2, "v:2")) == {10: 0}
    # Below LOW_SCORE a detection counts for nothing, even where A is expected; a doubtful one
    # does not revive a track missed in the previous frame either (ByteTrack's second stage).
    assert tracker([_person(15, score=LOW_SCORE / 2)], 3, "v:3") == []
    assert tracker([_person(20, score=low)], 4, "v:4") == []
    # Confident again at the predicted 25: still track 0; B, now confident, starts track 1.
    assert _tracks(tracker([_person(300), _person(25)], 5, "v:5")) == {25: 0, 300: 1}


def test_a_new_video_restarts_the_numbers():
    tracker = Tracker()
    assert _tracks(tracker([_person(0), _person(100)], 0, "a:0")) == {0: 0, 100: 1}
    assert tracker.follows(1, "a:1") and not tracker.follows(1, "b:1") and not tracker.follows(2, "a:2")
    # Someone where nobody was gets number 0 only if the numbers start afresh: another video,
    # a gap in the frames, a photo.
    for x, index, name in ((200, 1, "b:1"), (300, 5, "b:5"), (400, 6, "photo.jpg")):
        assert _tracks(tracker([_person(x)], index, name)) == {x: 0}, name
    assert not tracker.follows(7, "photo.jpg:7")
