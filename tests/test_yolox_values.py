"""yolox: the box decode, NMS and tiles against values worked out by hand (issue #29, item 2).

The ONNX session is replaced by a stand-in that returns a tiny synthetic output tensor, so no
model runs: what is tested is the decode around it.
"""
import math

import numpy as np
import pytest

from snappose3d.inference import onnx
from snappose3d.inference.detection import yolox

# Anchors: 52 x 52 cells at stride 8, then 26 x 26 at 16, 13 x 13 at 32 (416 / stride),
# 2704 + 676 + 169 = 3549 rows, each grid row-major (index = y * n + x).
ROWS = 52 * 52 + 26 * 26 + 13 * 13


class FakeSession:
    def __init__(self, out):
        self.out, self.inputs = out, []

    def run(self, names, feed):
        self.inputs.append(feed["images"])
        return [self.out[None]]


def _boxes(monkeypatch, out, **kw):
    session = FakeSession(out)
    monkeypatch.setattr(onnx, "cpu_session", lambda path, threads=0: session)
    return yolox.PersonBoxes(**kw), session


def _output():
    out = np.zeros((ROWS, 85), np.float32)
    # Row 107 = stride 8, cell x = 3, y = 2 (2 * 52 + 3): offsets (0.5, 0.25), log sizes
    # (ln 2, ln 4); objectness 0.9 x person 0.8 = 0.72.
    out[107, :6] = [0.5, 0.25, math.log(2), math.log(4), 0.9, 0.8]
    # Row 2809 = stride 16 (from 2704), cell x = 1, y = 4 (4 * 26 + 1 = 105): offsets 0, sizes
    # (ln 1, ln 0.5); 0.5 x 0.7 = 0.35.
    out[2809, :6] = [0, 0, 0, math.log(0.5), 0.5, 0.7]
    # Row 3463 = stride 32 (from 3380), cell x = 5, y = 6 (6 * 13 + 5 = 83): offsets (0.5, 0.5),
    # sizes 1; 0.6 x 0.51 = 0.306 >= MIN_SCORE 0.3: kept.
    out[3463, :6] = [0.5, 0.5, 0, 0, 0.6, 0.51]
    # Row 3381 (stride 32, cell 1, 0): offsets 0, sizes 1; 0.6 x 0.5 = 0.3 exactly: kept (>=).
    out[3381, :6] = [0, 0, 0, 0, 0.6, 0.5]
    # Row 3380 (stride 32, cell 0, 0): 0.5 x 0.59 = 0.295 < 0.3: dropped.
    out[3380, :6] = [0, 0, 0, 0, 0.5, 0.59]
    # Row 0: a confident object of class 1, not a person: 0.9 x 0.1 = 0.09, dropped.
    out[0, :7] = [0, 0, 0, 0, 0.9, 0.1, 0.9]
    return out


def test_box_decode_by_hand(monkeypatch):
    det, session = _boxes(monkeypatch, _output())
    image = np.zeros((104, 208, 3), np.uint8)  # scale min(416 / 104, 416 / 208) = 2
    image[..., 0] = 255  # red
    boxes = det(image)
    # Row 107: centre ((0.5 + 3) * 8, (0.25 + 2) * 8) = (28, 18), half sizes (2 * 8 / 2, 4 * 8 / 2)
    # = (8, 16): (20, 2, 36, 34) input px, / 2 = (10, 1, 18, 17).
    # Row 2809: centre (1 * 16, 4 * 16) = (16, 64), half (1 * 16 / 2, 0.5 * 16 / 2) = (8, 4):
    # (8, 60, 24, 68), / 2 = (4, 30, 12, 34).
    # Row 3463: centre (5.5 * 32, 6.5 * 32) = (176, 208), half 16: (160, 192, 192, 224), / 2 =
    # (80, 96, 96, 112). Row 3381: centre (32, 0), half 16: (16, -16, 48, 16), / 2 = (8, -8, 24, 8).
    # Best score first.
    np.testing.assert_allclose(boxes, [[10, 1, 18, 17, 0.72], [4, 30, 12, 34, 0.35], [80, 96, 96, 112, 0.306],
                                       [8, -8, 24, 8, 0.3]], rtol=0, atol=1e-5)
    # The input: (1, 3, 416, 416) float32, BGR (YOLOX's training order), the 208 x 416 resized
    # picture at the top left, grey 114 below it.
    (x,) = session.inputs
    assert x.shape == (1, 3, 416, 416) and x.dtype == np.float32
    assert (x[0, 2, :208] == 255).all() and (x[0, 0, :208] == 0).all() and (x[0, 1, :208] == 0).all()
    assert (x[0, :, 208:] == 114).all()
    # A higher min_score keeps only the first box.
    det, _ = _boxes(monkeypatch, _output(), min_score=0.5)
    np.testing.assert_allclose(det(image), [[10, 1, 18, 17, 0.72]], atol=1e-5)


def test_decode_of_a_wide_image_scales_by_the_width(monkeypatch):
    # 832 x 104 (w x h): scale min(416 / 104, 416 / 832) = 0.5, so boxes are doubled.
    out = np.zeros((ROWS, 85), np.float32)
    out[107, :6] = [0.5, 0.25, math.log(2), math.log(4), 0.9, 0.8]
    det, session = _boxes(monkeypatch, out)
    np.testing.assert_allclose(det(np.zeros((104, 832, 3), np.uint8)), [[40, 4, 72, 68, 0.72]], atol=1e-4)
    assert (session.inputs[0][0, :, 52:] == 114).all()  # 104 * 0.5 = 52 rows of picture


def test_decode_at_the_tiles_input_size(monkeypatch):
    # At 640 px the grids are 80 x 80 (stride 8), 40 x 40 (16) and 20 x 20 (32): 8400 rows.
    out = np.zeros((80 * 80 + 40 * 40 + 20 * 20, 85), np.float32)
    # Row 6401 = stride 16 (from 6400), cell x = 1, y = 0: centre (16, 0), size 16: (8, -8, 24, 8)
    # input px; 0.9 x 0.8 = 0.72.
    out[6401, :6] = [0, 0, 0, 0, 0.9, 0.8]
    # Row 8399, the last: stride 32, cell (19, 19), offsets 0.5: centre 624, size 32: (608, 608,
    # 640, 640); 0.5 x 0.8 = 0.4.
    out[8399, :6] = [0.5, 0.5, 0, 0, 0.5, 0.8]
    det, session = _boxes(monkeypatch, out)
    boxes = det(np.zeros((320, 320, 3), np.uint8), yolox.TILE_INPUT_SIZE)  # scale 640 / 320 = 2
    np.testing.assert_allclose(boxes, [[4, -4, 12, 4, 0.72], [304, 304, 320, 320, 0.4]], atol=1e-5)
    assert session.inputs[0].shape == (1, 3, 640, 640)


def test_nms_by_hand(monkeypatch):
    det, _ = _boxes(monkeypatch, np.zeros((ROWS, 85), np.float32))
    a = [0, 0, 10, 10, 0.9]
    b = [1, 0, 11, 10, 0.8]  # IoU with a: 9 x 10 = 90 / (100 + 100 - 90) = 0.818 > 0.45: dropped
    c = [5, 0, 15, 10, 0.7]  # with a: 50 / 150 = 0.333 <= 0.45: kept; with b: 60 / 140 = 0.43
    d = [0, 20, 10, 30, 0.95]  # apart: kept, and first
    out = det._nms(np.array([c, b, a, d], float))
    np.testing.assert_allclose(out, [d, a, c])
    assert det._nms(np.zeros((0, 5))).shape == (0, 5)


def test_tiles_by_hand():
    assert yolox.tiles(800, 600) == []  # 800 <= 640 * 1.25
    assert yolox.tiles(600, 800) == []
    # 801 x 600: side 640, step 640 * 0.75 = 480; x: ceil((801 - 640) / 480) + 1 = 2 tiles at
    # 0 and 161; y: 600 <= 640, one row at 0, cut to the frame's height.
    assert yolox.tiles(801, 600) == [(0, 0, 640, 600), (161, 0, 801, 600)]
    # 1920 x 1080: x: ceil(1280 / 480) + 1 = 4 at round(i * 1280 / 3) = 0, 427, 853, 1280;
    # y: ceil(440 / 480) + 1 = 2 at 0 and 440.
    want = [(x, y, x + 640, y + 640) for y in (0, 440) for x in (0, 427, 853, 1280)]
    assert yolox.tiles(1920, 1080) == want
    # 8000 x 6000: side ceil(8000 / 3) = 2667, step 2000.25; x: ceil(5333 / 2000.25) + 1 = 4 at
    # 0, round(1777.67) = 1778, round(3555.33) = 3555, 5333; y: ceil(3333 / 2000.25) + 1 = 3 at
    # 0, round(1666.5) = 1666 (to even), 3333: 12 tiles.
    t = yolox.tiles(8000, 6000)
    assert len(t) == 12
    assert [x for x, _, _, _ in t[:4]] == [0, 1778, 3555, 5333]
    assert [y for _, y, _, _ in t[::4]] == [0, 1666, 3333]
    assert all(x1 - x0 == 2667 and y1 - y0 == 2667 for x0, y0, x1, y1 in t)


class CannedBoxes(yolox.PersonBoxes):
    """Boxes by the shape of the picture asked about, instead of a model."""

    def __init__(self, canned):
        self.min_score, self.canned, self.asked, self.sizes = yolox.MIN_SCORE, canned, [], []

    def __call__(self, image_rgb, size=yolox.INPUT_SIZE):
        self.asked.append(image_rgb.shape[:2])
        self.sizes.append(size)
        return np.array(self.canned.get(image_rgb.shape[:2], np.zeros((0, 5))), float).reshape(-1, 5)


def test_a_tiles_box_needs_the_tile_score_and_the_frames_does_not():
    # 801 x 600 frame, tiles as below. The frame's pass keeps its box at 0.35 (>= MIN_SCORE 0.3);
    # in the tiles a small whole box at 0.35 is dropped (< TILE_MIN_SCORE 0.4), one at 0.45 kept.
    assert yolox.MIN_SCORE < 0.35 < yolox.TILE_MIN_SCORE < 0.45
    frame = [[300, 100, 500, 500, 0.35]]
    tile = [[100, 100, 150, 200, 0.35], [400, 300, 450, 400, 0.45]]
    det = CannedBoxes({(600, 801): frame, (600, 640): tile})
    out = det.tiled(np.zeros((600, 801, 3), np.uint8))
    # tile 0 keeps (400, 300, 450, 400); tile 1 the same box moved by 161: (561, 300, 611, 400).
    np.testing.assert_allclose(out, [[400, 300, 450, 400, 0.45], [561, 300, 611, 400, 0.45],
                                     [300, 100, 500, 500, 0.35]])


def test_tiled_keeps_small_whole_people_of_the_tiles():
    # 801 x 600 frame: tiles (0, 0)-(640, 600) and (161, 0)-(801, 600), both 600 x 640 (h x w).
    # The frame's pass finds one person; each tile returns the same boxes in its own pixels:
    # p (inside, 100 tall <= 0.5 x 600), q (touching the tile's right edge at x >= 640 - 6.4),
    # r (too tall: 400 > 300), s (at the left edge x <= 0 + 6.4; tile 0 is at the frame's edge,
    # so s is kept there, but cut in tile 1, whose left edge is inner).
    frame = [[300, 100, 500, 500, 0.9]]
    tile = [[100, 100, 150, 200, 0.8], [600, 100, 636, 200, 0.7], [200, 100, 300, 500, 0.6], [2, 300, 40, 400, 0.5]]
    det = CannedBoxes({(600, 801): frame, (600, 640): tile})
    out = det.tiled(np.zeros((600, 801, 3), np.uint8))
    assert det.asked == [(600, 801), (600, 640), (600, 640)]
    assert det.sizes == [416, 640, 640]  # the frame at the network's own size, tiles at 640
    # tile 0 keeps p, s (q touches x1 = 640 < 801: an inner edge; r too tall); tile 1 keeps p
    # moved by 161: (261, 100, 311, 200), and q at (761, 100, 797, 200) (its right edge 801 is
    # the frame's); s cut. Best first (p and its copy tie at 0.8: compared in x order).
    out = out[np.lexsort((out[:, 0], -out[:, 4]))]
    want = [[300, 100, 500, 500, 0.9], [100, 100, 150, 200, 0.8], [261, 100, 311, 200, 0.8],
            [761, 100, 797, 200, 0.7], [2, 300, 40, 400, 0.5]]
    np.testing.assert_allclose(out, want)


def test_missing_model_file(monkeypatch, tmp_path):
    monkeypatch.setattr(yolox, "MODEL", tmp_path / "none.onnx")
    with pytest.raises(FileNotFoundError, match="the person detector's model is missing"):
        yolox.PersonBoxes()


# --- issue #29: the survivors of the first mutation runs -------------------------------------
def test_the_session_is_made_from_the_model_file_with_the_threads(monkeypatch):
    made = []

    def cpu_session(path, threads):  # both arguments required, as onnx.cpu_session's are given
        made.append((path, threads))
        return FakeSession(np.zeros((ROWS, 85), np.float32))

    monkeypatch.setattr(onnx, "cpu_session", cpu_session)
    yolox.PersonBoxes()
    yolox.PersonBoxes(threads=3)
    assert made == [(yolox.MODEL, 0), (yolox.MODEL, 3)]  # 0: ONNX Runtime's choice


def test_decode_of_a_tall_image_scales_by_the_height(monkeypatch):
    # 104 x 208 (w x h): scale min(416 / 208, 416 / 104) = 2: row 107's box (20, 2, 36, 34)
    # input px / 2 = (10, 1, 18, 17); the picture fills the left 208 columns, grey beyond.
    out = np.zeros((ROWS, 85), np.float32)
    out[107, :6] = [0.5, 0.25, math.log(2), math.log(4), 0.9, 0.8]
    det, session = _boxes(monkeypatch, out)
    np.testing.assert_allclose(det(np.zeros((208, 104, 3), np.uint8)), [[10, 1, 18, 17, 0.72]], atol=1e-5)
    x = session.inputs[0]
    assert (x[0, :, :, :208] == 0).all() and (x[0, :, :, 208:] == 114).all()


def test_a_one_pixel_thin_image_is_resized_to_one_row(monkeypatch):
    # 832 x 1 (w x h): scale min(416, 0.5) = 0.5: 416 x max(1, int(0.5) = 0) = 416 x 1 px of
    # picture (red, BGR channel 2), then grey 114 from row 1 on.
    det, session = _boxes(monkeypatch, np.zeros((ROWS, 85), np.float32))
    image = np.zeros((1, 832, 3), np.uint8)
    image[..., 0] = 255
    det(image)
    x = session.inputs[0]
    assert (x[0, 2, 0] == 255).all() and (x[0, :, 1:] == 114).all()
    # The same on its side: 1 x 832: one column of picture, grey from column 1 on.
    det(np.ascontiguousarray(image.transpose(1, 0, 2)))
    x = session.inputs[1]
    assert (x[0, 2, :, 0] == 255).all() and (x[0, :, :, 1:] == 114).all()


def test_nms_measures_boxes_by_their_corners(monkeypatch):
    det, _ = _boxes(monkeypatch, np.zeros((ROWS, 85), np.float32))
    # Far from the origin, side by side, not overlapping (x 100..110 and 111..121): both kept.
    a, b = [100, 0, 110, 10, 0.9], [111, 0, 121, 10, 0.8]
    np.testing.assert_allclose(det._nms(np.array([a, b], float)), [a, b])


def test_tiles_of_a_frame_thinner_than_a_tile():
    # 2000 x 100: side max(640, ceil(2000 / 3) = 667) = 667, step 667 * 0.75 = 500.25; x:
    # ceil(1333 / 500.25) + 1 = 4 at round(i * 1333 / 3) = 0, 444, 889, 1333; y: 100 <= 667,
    # one row at 0, cut to the frame's height 100.
    assert yolox.tiles(2000, 100) == [(0, 0, 667, 100), (444, 0, 1111, 100), (889, 0, 1556, 100),
                                      (1333, 0, 2000, 100)]


def test_tiled_cuts_at_the_inner_top_and_bottom_edges():
    # 600 x 801 frame (w x h): tiles (0, 0)-(600, 640) and (0, 161)-(600, 801), both 640 x 600
    # (h x w): edge max(0.01 * 600, 1) = 6 px; a tile keeps people at most 0.5 x 640 = 320 tall.
    # Tile 0's bottom (640 < 801) and tile 1's top (161 > 0) are inner edges.
    frame = [[200, 300, 400, 700, 0.95]]
    tile = [[100, 100, 150, 200, 0.9],  # t1 inside: kept in both
            [100, 2, 150, 100, 0.85],  # t2 at the top (2 <= 6): cut in tile 1 only
            [100, 500, 150, 636, 0.8],  # t3 at the bottom (636 >= 634): cut in tile 0 only
            [300, 6, 350, 100, 0.75],  # t4 on the top limit (6 <= 6): cut in tile 1 only
            [300, 534, 350, 634, 0.7],  # t5 on the bottom limit (634 >= 634): cut in tile 0 only
            [400, 100, 450, 500, 0.65],  # t6 400 tall > 320: dropped in both
            [500, 200, 550, 520, 0.6]]  # t7 exactly 320 tall: not too tall, kept in both
    det = CannedBoxes({(801, 600): frame, (640, 600): tile})
    out = det.tiled(np.zeros((801, 600, 3), np.uint8))
    assert det.asked == [(801, 600), (640, 600), (640, 600)]
    # Tile 1's boxes move down by 161. No two overlap by more than NMS_IOU (t7 and its copy:
    # 159 / 481 = 0.33). Best first, ties by x then y.
    out = out[np.lexsort((out[:, 1], out[:, 0], -out[:, 4]))]
    want = [[200, 300, 400, 700, 0.95], [100, 100, 150, 200, 0.9], [100, 261, 150, 361, 0.9],
            [100, 2, 150, 100, 0.85], [100, 661, 150, 797, 0.8], [300, 6, 350, 100, 0.75],
            [300, 695, 350, 795, 0.7], [500, 200, 550, 520, 0.6], [500, 361, 550, 681, 0.6]]
    np.testing.assert_allclose(out, want)


def test_tiled_cuts_at_the_inner_left_and_right_edges_exactly():
    # 801 x 600 frame: tiles (0, 0)-(640, 600) and (161, 0)-(801, 600); edge 0.01 * 640 = 6.4 px.
    frame = [[300, 100, 500, 500, 0.95]]
    tile = [[8, 100, 50, 200, 0.9],  # 8 > 6.4 from tile 1's inner left edge: kept in both
            [6.4, 300, 50, 400, 0.8],  # on the limit of tile 1's left edge: cut there
            [590, 100, 633.6, 200, 0.7]]  # on the limit 640 - 6.4 of tile 0's inner right edge: cut there
    det = CannedBoxes({(600, 801): frame, (600, 640): tile})
    out = det.tiled(np.zeros((600, 801, 3), np.uint8))
    out = out[np.lexsort((out[:, 0], -out[:, 4]))]
    want = [[300, 100, 500, 500, 0.95], [8, 100, 50, 200, 0.9], [169, 100, 211, 200, 0.9],
            [6.4, 300, 50, 400, 0.8], [751, 100, 794.6, 200, 0.7]]
    np.testing.assert_allclose(out, want)


def test_nms_keeps_tied_scores_in_their_order(monkeypatch):
    # 20 boxes 20 px apart along x (no two overlap): NMS keeps all, best first by the float64
    # scores, equal scores in the order given (by x). The scores 0.5 + 2e-9, 0.5 + 1e-9 and 0.5
    # in a fixed pattern are one value in float32 (0.5: float32's spacing there is 6e-8), as
    # OpenCV compares them, so OpenCV hands the boxes back in their own order and the final
    # order is the float64 scores' sort of it.
    det, _ = _boxes(monkeypatch, np.zeros((ROWS, 85), np.float32))
    level = np.array([2, 0, 1, 0, 2, 1, 0, 2, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0])
    x = 20.0 * np.arange(20)
    boxes = np.stack([x, np.zeros(20), x + 10, np.full(20, 10.0), 0.5 + level * 1e-9], axis=1)
    want = [0, 4, 7, 9, 12, 15, 18, 2, 5, 8, 11, 14, 17, 1, 3, 6, 10, 13, 16, 19]  # levels 2, 1, 0
    np.testing.assert_array_equal(det._nms(boxes), boxes[want])
    # Scores tied exactly (0.9, 0.7, 0.5 in the same pattern): the same order.
    boxes[:, 4] = np.array([0.5, 0.7, 0.9])[level]
    np.testing.assert_array_equal(det._nms(boxes), boxes[want])


class OrderedBoxes(yolox.PersonBoxes):
    """Boxes by the order of the pictures asked about (the frame, then its tiles), instead of a model."""

    def __init__(self, answers):
        self.min_score, self.answers, self.asked = yolox.MIN_SCORE, list(answers), []

    def __call__(self, image_rgb, size=yolox.INPUT_SIZE):
        self.asked.append(image_rgb.shape[:2])
        return np.array(self.answers.pop(0), float).reshape(-1, 5)


def test_tiled_cuts_at_an_inner_edge_one_pixel_from_the_frames():
    # 641 x 900 frame (w x h): side 640; x: ceil(1 / 480) + 1 = 2 tiles at 0 and 1; y: ceil(260 /
    # 480) + 1 = 2 at 0 and 260: tiles (0, 0), (1, 0), (0, 260), (1, 260), 640 x 640 each. The
    # tiles at x = 1 have an inner left edge (1 > 0): edge 6.4 px. Tile (1, 0) finds a box,
    # at its x = 2 (frame x = 3 <= 1 + 6.4): cut. Tile (0, 260) finds one at its x = 2, at the
    # frame's own left edge: kept, moved down by 260.
    small = [[2, 100, 40, 200, 0.8]]
    det = OrderedBoxes([[], [], small, small, []])
    out = det.tiled(np.zeros((900, 641, 3), np.uint8))
    assert det.asked == [(900, 641)] + [(640, 640)] * 4
    np.testing.assert_array_equal(out, [[2, 360, 40, 460, 0.8]])
    # 900 x 641 (w x h): the same by rows; tiles (0, 0), (260, 0), (0, 1), (260, 1). Tile (0, 1)
    # finds a box, at its y = 2 (frame y = 3 <= 1 + 6.4): cut. Tile (260, 0) finds one at
    # its y = 2, at the frame's top: kept, moved right by 260.
    small = [[100, 2, 200, 40, 0.8]]
    det = OrderedBoxes([[], [], small, small, []])
    out = det.tiled(np.zeros((641, 900, 3), np.uint8))
    assert det.asked == [(641, 900)] + [(640, 640)] * 4
    np.testing.assert_array_equal(out, [[360, 2, 460, 40, 0.8]])
