"""blazepose: the pure-numpy helpers (no model file), values worked out by hand (issue #29,
item 2), never produced by the code under test."""
import math

import cv2
import numpy as np
import pytest

from snappose3d.checks import InputError
from snappose3d.inference.detection import blazepose as bp
from snappose3d.inference.detection.blazepose import Roi


def test_sigmoid_by_hand():
    # 1 / (1 + e^-x): x = 0 -> 1/2; x = ln 3 -> 1 / (1 + 1/3) = 3/4; x = -ln 3 -> 1/4.
    np.testing.assert_allclose(bp.sigmoid(np.array([0.0, math.log(3), -math.log(3)])), [0.5, 0.75, 0.25],
                               rtol=0, atol=1e-15)
    with np.errstate(all="raise"):  # no overflow for large logits: exactly 1 and 0
        np.testing.assert_array_equal(bp.sigmoid(np.array([1000.0, -1000.0])), [1.0, 0.0])


def test_normalize_angle_by_hand():
    # Into [-pi, pi): pi -> -pi, -pi stays, 3 pi / 2 -> -pi / 2, -3 pi / 2 -> pi / 2, 5 pi -> -pi.
    for angle, expected in [(0.0, 0.0), (1.0, 1.0), (math.pi, -math.pi), (-math.pi, -math.pi),
                            (1.5 * math.pi, -0.5 * math.pi), (-1.5 * math.pi, 0.5 * math.pi), (5 * math.pi, -math.pi)]:
        out = bp._normalize_angle(angle)
        assert isinstance(out, float)
        assert out == pytest.approx(expected, abs=1e-12)


def test_roi_from_hip_and_scale_point_by_hand():
    # Scale point straight above the hip (y down): no turn; side 2 * 100 * ROI_SCALE 1.25 = 250.
    roi = bp._roi_from(np.array([100.0, 200.0]), np.array([100.0, 100.0]))
    assert roi.centre == (100.0, 200.0) and type(roi.centre[0]) is float
    assert roi.size == pytest.approx(250.0) and roi.rotation == pytest.approx(0.0, abs=1e-12)
    # To the right of the hip: pi / 2 - atan2(0, 10) = pi / 2, side 2 * 10 * 1.25 = 25.
    roi = bp._roi_from(np.array([0.0, 0.0]), np.array([10.0, 0.0]))
    assert roi.size == pytest.approx(25.0) and roi.rotation == pytest.approx(math.pi / 2)
    # Below it: pi / 2 - atan2(-10, 0) = pi / 2 + pi / 2 = pi -> -pi; (3, 4) away: side 2 * 5 * 1.25.
    roi = bp._roi_from(np.array([0.0, 0.0]), np.array([0.0, 10.0]))
    assert roi.rotation == pytest.approx(-math.pi)
    assert bp._roi_from(np.array([1.0, 1.0]), np.array([4.0, 5.0])).size == pytest.approx(12.5)
    assert isinstance(roi.size, float)


def test_project_crop_points_to_image_by_hand():
    # Centre (100, 50), side 200, upright: (x - 0.5) * 200 + centre.
    roi = Roi((100.0, 50.0), 200.0, 0.0)
    np.testing.assert_allclose(bp._project(np.array([[0.5, 0.5], [0.0, 0.0], [1.0, 0.25]]), roi),
                               [[100, 50], [0, -50], [200, 0]], atol=1e-12)
    # A quarter turn (cos 0, sin 1): (c u - s v, s u + c v) = (-v, u) + centre.
    # (1, 0.5): u = (100, 0) -> (0, 100) + centre = (100, 150); (0.5, 0): (0, -100) -> (200, 50).
    roi = Roi((100.0, 50.0), 200.0, math.pi / 2)
    np.testing.assert_allclose(bp._project(np.array([[1.0, 0.5], [0.5, 0.0]]), roi), [[100, 150], [200, 50]],
                               atol=1e-12)


def test_anchor_centres_by_hand():
    # Strides 8, 16, 32 on 224 px: grids of 28, 14 and 7 cells; 2 anchors a cell for stride 8
    # and 16 (one layer each), 6 for stride 32 (three layers): 28^2 * 2 + 14^2 * 2 + 7^2 * 6 =
    # 1568 + 392 + 294 = 2254, x running fastest, each cell's anchors together.
    a = bp._anchor_centres()
    assert a.shape == (2254, 2)
    np.testing.assert_allclose(a[:3], [[0.5 / 28, 0.5 / 28], [0.5 / 28, 0.5 / 28], [1.5 / 28, 0.5 / 28]])
    np.testing.assert_allclose(a[56], [0.5 / 28, 1.5 / 28])  # row 1, col 0 of the 28 grid
    np.testing.assert_allclose(a[1567], [27.5 / 28, 27.5 / 28])
    np.testing.assert_allclose(a[1568:1571], [[0.5 / 14, 0.5 / 14], [0.5 / 14, 0.5 / 14], [1.5 / 14, 0.5 / 14]])
    np.testing.assert_allclose(a[1960:1967], [[0.5 / 7, 0.5 / 7]] * 6 + [[1.5 / 7, 0.5 / 7]])
    np.testing.assert_allclose(a[-1], [6.5 / 7, 6.5 / 7])


def test_weighted_nms_by_hand():
    # A (0, 0, 10, 10) 0.9 and B (1, 0, 11, 10) 0.6 overlap by 90 / (100 + 100 - 90) = 0.82;
    # C (20, 20, 30, 30) 0.8 overlaps neither. Best first: A takes B, weights 0.9 and 0.6 (sum
    # 1.5): x0 (0.9 * 0 + 0.6 * 1) / 1.5 = 0.4, x1 (9 + 6.6) / 1.5 = 10.4; its keypoint
    # (0.9 * 5 + 0.6 * 6) / 1.5 = 5.4; its own score 0.9. Then C alone.
    rects = np.array([[0.0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30]])
    kps = np.array([[[5.0, 5.0]], [[6.0, 5.0]], [[25.0, 25.0]]])
    out = bp._weighted_nms(rects, kps, np.array([0.9, 0.6, 0.8]))
    assert len(out) == 2
    np.testing.assert_allclose(out[0][0], [0.4, 0, 10.4, 10], atol=1e-12)
    np.testing.assert_allclose(out[0][1], [[5.4, 5.0]], atol=1e-12)
    assert out[0][2] == 0.9 and isinstance(out[0][2], float)
    np.testing.assert_allclose(out[1][0], [20, 20, 30, 30])
    np.testing.assert_allclose(out[1][1], [[25, 25]])
    assert out[1][2] == 0.8
    # IoU exactly NMS_MIN_IOU is not merged: (0, 0, 4, 2) and (2.5, 0, 5, 2): areas 8 and 5,
    # overlap 1.5 * 2 = 3, union 10: 0.3. Equal scores keep their order (stable).
    rects = np.array([[0.0, 0, 4, 2], [2.5, 0, 5, 2]])
    out = bp._weighted_nms(rects, np.zeros((2, 1, 2)), np.array([0.5, 0.5]))
    assert len(out) == 2
    np.testing.assert_array_equal(out[0][0], rects[0])
    np.testing.assert_array_equal(out[1][0], rects[1])
    # A zero-size best box overlaps nothing, not even itself: the search stops there.
    rects = np.array([[5.0, 5, 5, 5], [0, 0, 1, 1]])
    assert bp._weighted_nms(rects, np.zeros((2, 1, 2)), np.array([0.9, 0.5])) == []
    assert bp._weighted_nms(np.zeros((0, 4)), np.zeros((0, 1, 2)), np.zeros(0)) == []


def test_checked_images():
    img = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    view = img[:, ::2]  # not contiguous: a contiguous copy of the same pixels
    out = bp._checked(view)
    assert out.flags.c_contiguous
    np.testing.assert_array_equal(out, img[:, ::2])
    assert bp._checked(img) is img  # already contiguous: itself, never written
    bad = [(np.zeros((8, 8, 4), np.uint8), "shape (8, 8, 4) and dtype uint8"),
           (np.zeros((8, 8), np.uint8), "shape (8, 8) and dtype uint8"),
           (np.zeros((8, 8, 3), np.float32), "shape (8, 8, 3) and dtype float32"),
           (np.zeros((0, 8, 3), np.uint8), "shape (0, 8, 3) and dtype uint8"),
           (np.zeros((8, 0, 3), np.uint8), "shape (8, 0, 3) and dtype uint8"),
           ([[1, 2, 3]], "shape None and dtype list")]
    for image, text in bad:
        with pytest.raises(InputError) as info:
            bp._checked(image)
        assert str(info.value) == f"image_rgb must be an (H, W, 3) uint8 RGB array, got {text}"
    bp._checked(np.zeros((1, 1, 3), np.uint8))  # one pixel is an image


def _image():
    # 4 x 4 px, every value distinct: R = 10 * (4 y + x), G = R + 1, B = R + 2.
    r = 10 * np.arange(16, dtype=np.uint8).reshape(4, 4)
    return np.stack([r, r + 1, r + 2], axis=-1)


def test_crop_maps_the_roi_onto_the_tensor_by_hand():
    img = _image()
    # The ROI of the whole image (centre (2, 2), side 4), upright, into 4 x 4: the corners
    # (0, 0)-(4, 4) map onto the tensor's, tensor pixel (u, v) samples the image at (u, v):
    # the image itself, v / 255 for the range (0, 1).
    out = bp._crop(img, Roi((2.0, 2.0), 4.0, 0.0), 4, (0.0, 1.0), cv2.BORDER_REPLICATE)
    assert out.shape == (1, 4, 4, 3) and out.dtype == np.float32
    np.testing.assert_allclose(out[0], img / 255.0, rtol=0, atol=1e-6)
    # Range (-1, 1): v * 2 / 255 - 1.
    out = bp._crop(img, Roi((2.0, 2.0), 4.0, 0.0), 4, (-1.0, 1.0), cv2.BORDER_REPLICATE)
    np.testing.assert_allclose(out[0], img.astype(float) * 2 / 255.0 - 1, rtol=0, atol=1e-6)
    # Into 2 x 2: tensor pixel (u, v) samples the image at (2u, 2v): every other pixel.
    out = bp._crop(img, Roi((2.0, 2.0), 4.0, 0.0), 2, (0.0, 1.0), cv2.BORDER_REPLICATE)
    np.testing.assert_allclose(out[0], img[::2, ::2] / 255.0, rtol=0, atol=1e-6)
    # Half a turn: (u, v) samples centre - (u - 2, v - 2) = (4 - u, 4 - v); column and row 4
    # lie outside the image, the edge replicated (pixel 3), or 0 with a constant border.
    idx = [3, 3, 2, 1]  # 4 - u, clipped to 3
    out = bp._crop(img, Roi((2.0, 2.0), 4.0, math.pi), 4, (0.0, 1.0), cv2.BORDER_REPLICATE)
    np.testing.assert_allclose(out[0], img[idx][:, idx] / 255.0, rtol=0, atol=1e-6)
    out = bp._crop(img, Roi((2.0, 2.0), 4.0, math.pi), 4, (0.0, 1.0), cv2.BORDER_CONSTANT)
    expected = img[idx][:, idx] / 255.0
    expected[0], expected[:, 0] = 0.0, 0.0
    np.testing.assert_allclose(out[0], expected, rtol=0, atol=1e-6)
    # Shifted by (-2, -2): (u, v) samples (u - 2, v - 2); the first two rows and columns are
    # outside: the constant border is black, -1 in the detector's range.
    out = bp._crop(img, Roi((0.0, 0.0), 4.0, 0.0), 4, (-1.0, 1.0), cv2.BORDER_CONSTANT)
    expected = np.full((4, 4, 3), -1.0)
    expected[2:, 2:] = img[:2, :2].astype(float) * 2 / 255.0 - 1
    np.testing.assert_allclose(out[0], expected, rtol=0, atol=1e-6)


def test_crop_samples_between_pixels_bilinearly():
    # A ramp R = 10 x along x: the ROI shifted by half a pixel, centre (2.5, 2), samples at
    # (u + 0.5, v): the mean of two neighbours, 10 u + 5 (the last column: the edge, 30 and 30).
    img = np.zeros((4, 4, 3), np.uint8)
    img[..., 0] = 10 * np.arange(4)
    out = bp._crop(img, Roi((2.5, 2.0), 4.0, 0.0), 4, (0.0, 255.0), cv2.BORDER_REPLICATE)
    np.testing.assert_allclose(out[0, 0, :, 0], [5, 15, 25, 30], atol=1e-4)


def test_refine_moves_onto_a_confident_cell_by_hand():
    heatmap = np.full((16, 16, 5), -20.0, np.float32)  # sigmoid(-20) = 2e-9: nothing
    for i in range(5):
        heatmap[3, 5, i] = 20.0  # every landmark's map peaks at row 3, col 5
    heatmap[3, 0, 3] = 20.0
    heatmap[3, 5, 3] = -20.0  # landmark 3's at row 3, col 0
    xy = np.array([
        [5.5 / 16, 3.5 / 16],  # on the peak's cell: refined to its index / size (5/16, 3/16)
        [12.5 / 16, 12.5 / 16],  # 7 cells away, beyond the 9-cell kernel's 4: stays
        [1.2, 3.5 / 16],  # outside the heatmap (col 19): stays
        [-0.5 / 16, 3.5 / 16],  # col -0.5 truncates to 0 (towards zero, as C++): refined to (0, 3/16)
        [np.nan, 0.2],  # no position: stays NaN
    ])
    out = bp._refine(xy, heatmap)
    np.testing.assert_allclose(out[0], [5 / 16, 3 / 16], atol=1e-6)
    np.testing.assert_array_equal(out[1], xy[1])
    np.testing.assert_array_equal(out[2], xy[2])
    np.testing.assert_allclose(out[3], [0, 3 / 16], atol=1e-6)
    assert np.isnan(out[4, 0]) and out[4, 1] == 0.2
    assert np.array_equal(xy[1], [12.5 / 16, 12.5 / 16])  # the input is left unchanged
    # Rows and cols apart: a 4-row, 8-col heatmap, a peak at row 1, col 6: (6/8, 1/4).
    hm = np.full((4, 8, 1), -20.0)
    hm[1, 6, 0] = 20.0
    np.testing.assert_allclose(bp._refine(np.array([[6.2 / 8, 1.9 / 4]]), hm), [[6 / 8, 1 / 4]], atol=1e-6)
    # Two confident cells 2 apart in one kernel: the weighted mean of their indices, col 4.
    hm = np.full((4, 8, 1), -20.0)
    hm[1, 3, 0] = hm[1, 5, 0] = 20.0
    np.testing.assert_allclose(bp._refine(np.array([[4.5 / 8, 1.5 / 4]]), hm), [[4 / 8, 1 / 4]], atol=1e-6)


# --- issue #29: the survivors of the first mutation run ---------------------------------------
# Heatmap logits +-100 give confidences of exactly 1 and 0: 0.5 (1 +- tanh(50)) with tanh(50) = 1.0.
ON, OFF = 100.0, -100.0


def _heatmap(rows, cols, peaks):
    """(rows, cols, len(peaks)) logits OFF but for each landmark's peaks {i: [(row, col, logit)]}."""
    hm = np.full((rows, cols, len(peaks)), OFF)
    for i, cells in peaks.items():
        for r, c, v in cells:
            hm[r, c, i] = v
    return hm


def test_refine_kernel_reaches_four_cells_each_way():
    # 20 x 20: landmark 0 at cell (10, 10) with confident cells at cols 14 (4 away: in the
    # 9-cell kernel) and 15 (5 away: out): the mean is col 14 -> (14 / 20, 10 / 20). Landmark 1
    # the same along the rows: (10 / 20, 14 / 20).
    hm = _heatmap(20, 20, {0: [(10, 14, ON), (10, 15, ON)], 1: [(14, 10, ON), (15, 10, ON)]})
    xy = np.array([[10.5 / 20, 10.5 / 20], [10.5 / 20, 10.5 / 20]])
    np.testing.assert_allclose(bp._refine(xy, hm), [[14 / 20, 10 / 20], [10 / 20, 14 / 20]], rtol=0, atol=1e-12)


def test_refine_at_the_heatmap_edges():
    # 16 x 16; each landmark reads its own channel. Outside the heatmap (col or row 16 or 17)
    # a landmark is never refined, even with a confident cell within the kernel's reach.
    peaks = {0: [(3, 15, ON)], 1: [(3, 15, ON)], 2: [(15, 3, ON)], 3: [(15, 3, ON)],
             4: [(0, 8, ON)], 5: [(15, 8, ON)], 6: [(8, 15, ON)], 7: [(8, 8, 0.0)]}
    xy = np.array([
        [17.5 / 16, 3.5 / 16],  # col 17: outside, stays
        [16.5 / 16, 3.5 / 16],  # col 16 = cols: outside, stays
        [3.5 / 16, 17.5 / 16],  # row 17: stays
        [3.5 / 16, 16.5 / 16],  # row 16: stays
        [8.5 / 16, 0.5 / 16],  # row 0, a peak on row 0: (8/16, 0)
        [8.5 / 16, 15.5 / 16],  # the last row, a peak on it: (8/16, 15/16) (no cell beyond it)
        [15.5 / 16, 8.5 / 16],  # the last col: (15/16, 8/16)
        [8.5 / 16, 8.5 / 16],  # one cell of confidence exactly 0.5 = HEATMAP_MIN_CONFIDENCE: (8/16, 8/16)
    ])
    out = bp._refine(xy, _heatmap(16, 16, peaks))
    np.testing.assert_array_equal(out[:4], xy[:4])
    np.testing.assert_allclose(out[4:], [[8 / 16, 0], [8 / 16, 15 / 16], [15 / 16, 8 / 16], [8 / 16, 8 / 16]],
                               rtol=0, atol=1e-12)


def test_refine_of_a_small_heatmap_and_a_missing_landmark():
    # 4 x 4: the kernel around a missing landmark (cell -1) reaches -5, which must be clipped
    # before it indexes the heatmap. The other landmark: a peak at (1, 2): (2/4, 1/4).
    hm = _heatmap(4, 4, {0: [], 1: [(1, 2, ON)]})
    out = bp._refine(np.array([[np.nan, np.nan], [2.5 / 4, 1.5 / 4]]), hm)
    assert np.isnan(out[0]).all()
    np.testing.assert_allclose(out[1], [2 / 4, 1 / 4], rtol=0, atol=1e-12)


def test_refine_warns_nothing():
    import warnings

    # A huge finite landmark (its cell beyond any integer: an invalid cast) and one whose kernel
    # holds no confidence at all (0 / 0 for its mean): both left as they are, silently.
    hm = _heatmap(16, 16, {0: [], 1: []})
    xy = np.array([[1e300, 0.5], [0.5, 0.5]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = bp._refine(xy, hm)
    np.testing.assert_array_equal(out, xy)


def test_crop_far_along_the_image():
    # 64 px wide, R = 3 x: the ROI centred on (50, 2), side 4: tensor pixel u samples x = 48 + u,
    # R = 3 (48 + u) = 144 .. 153 (well past 32 px, where sub-pixel positions pass 1024).
    img = np.zeros((4, 64, 3), np.uint8)
    img[..., 0] = 3 * np.arange(64)
    out = bp._crop(img, Roi((50.0, 2.0), 4.0, 0.0), 4, (0.0, 255.0), cv2.BORDER_REPLICATE)
    np.testing.assert_allclose(out[0, :, :, 0], np.tile(3 * (48 + np.arange(4)), (4, 1)), atol=1e-3)


def test_crop_beyond_the_int16_range_is_border():
    # 65536 px away (2^16: where an int16 would wrap round to 0): outside the image, so the
    # constant border, 0, not the image's pixels.
    img = _image()
    for x in (65538.0, -65534.0):
        out = bp._crop(img, Roi((x, 2.0), 4.0, 0.0), 4, (0.0, 1.0), cv2.BORDER_CONSTANT)
        np.testing.assert_array_equal(out, 0.0)


def test_crop_at_half_pixels_both_ways():
    img = _image()  # R = 10 x + 40 y
    # Centre (1.5, 2): samples at x = u - 0.5, y = v: u = 0 is half on the black border (x = -1):
    # R / 2 = 20 v; then the means of neighbours: 40 v + 5, + 15, + 25.
    out = bp._crop(img, Roi((1.5, 2.0), 4.0, 0.0), 4, (0.0, 255.0), cv2.BORDER_CONSTANT)
    v = np.arange(4)[:, None]
    np.testing.assert_allclose(out[0, :, :, 0], np.hstack([20 * v, 40 * v + 5, 40 * v + 15, 40 * v + 25]), atol=1e-3)
    # Centre (2, 1.5): y = v - 0.5: row 0 is half black: 5 u; then 10 u + 20, + 60, + 100.
    out = bp._crop(img, Roi((2.0, 1.5), 4.0, 0.0), 4, (0.0, 255.0), cv2.BORDER_CONSTANT)
    u = np.arange(4)[None, :]
    np.testing.assert_allclose(out[0, :, :, 0], np.vstack([5 * u, 10 * u + 20, 10 * u + 60, 10 * u + 100]), atol=1e-3)
    # Centre (2.5, 2.5): x = u + 0.5, y = v + 0.5, the mean of four: 10 (u + 0.5) + 40 (v + 0.5),
    # the last row and column between pixel 3 and its replicated copy: x, y at most 3.
    out = bp._crop(img, Roi((2.5, 2.5), 4.0, 0.0), 4, (0.0, 255.0), cv2.BORDER_REPLICATE)
    x, y = np.minimum(np.arange(4) + 0.5, 3)[None, :], np.minimum(np.arange(4) + 0.5, 3)[:, None]
    np.testing.assert_allclose(out[0, :, :, 0], 10 * x + 40 * y, atol=1e-3)


def test_weighted_nms_in_normalised_units():
    # The detector's boxes are in [0, 1]. A (0, 0, 0.1, 0.1) 0.9 and B (0.05, 0, 0.15, 0.1) 0.6:
    # they share 0.05 x 0.1 = 0.005 of 0.01 + 0.01 - 0.005 = 0.015: IoU 1/3 > 0.3, merged:
    # x0 (0.6 x 0.05) / 1.5 = 0.02, x1 (0.9 x 0.1 + 0.6 x 0.15) / 1.5 = 0.12; score 0.9.
    rects = np.array([[0.0, 0, 0.1, 0.1], [0.05, 0, 0.15, 0.1]])
    out = bp._weighted_nms(rects, np.zeros((2, 1, 2)), np.array([0.9, 0.6]))
    assert len(out) == 1
    np.testing.assert_allclose(out[0][0], [0.02, 0, 0.12, 0.1], rtol=0, atol=1e-15)
    assert out[0][2] == 0.9


def test_weighted_nms_of_a_zero_size_box_warns_nothing():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 0 / 0 for the zero-size box's IoU with itself
        assert bp._weighted_nms(np.array([[5.0, 5, 5, 5]]), np.zeros((1, 1, 2)), np.array([0.9])) == []


def test_weighted_nms_keeps_tied_scores_in_their_order():
    # 20 unit boxes 2 apart along x (no two overlap) scored 0.5, 0.7 or 0.9 in a fixed pattern:
    # each is its own cluster, best first, and equal scores in the order given (by x).
    scores = np.array([0.5, 0.9, 0.7, 0.9, 0.5, 0.7, 0.9, 0.5, 0.7, 0.5,
                       0.9, 0.7, 0.5, 0.9, 0.7, 0.5, 0.9, 0.7, 0.5, 0.9])
    x = 2.0 * np.arange(20)
    rects = np.stack([x, np.zeros(20), x + 1, np.ones(20)], axis=1)
    out = bp._weighted_nms(rects, x[:, None, None] * np.ones((1, 1, 2)), scores)
    want = [1, 3, 6, 10, 13, 16, 19, 2, 5, 8, 11, 14, 17, 0, 4, 7, 9, 12, 15, 18]  # 0.9s, 0.7s, 0.5s
    assert [o[2] for o in out] == [float(scores[i]) for i in want]
    np.testing.assert_array_equal([o[0][0] for o in out], x[want])


def test_crop_divides_by_the_homogeneous_coordinate():
    # boxPoints gives the ROI's corners in float32, so the crop's homography is not exactly
    # affine: its homogeneous w differs from 1 by up to ~1e-5, and a sample's position is
    # x / w. At x = 4000 px multiplying by w instead would move samples by up to 2 x 4000 x
    # |w - 1|, tenths of a pixel. A float32 ramp R = x - 3980 (1 a pixel, constant along y)
    # reads each sample's x back. The ROI centred on (4000.3, 3.7), side 4, turned 0.3 rad, into
    # 16 x 16: tensor pixel (u, v) samples centre + rot(0.3) ((u / 16 - 0.5) 4, (v / 16 - 0.5) 4),
    # to within the 1/64 px of the 1/32 px snapping (and the float32 corners' 0.001 px).
    img = np.zeros((8, 4100, 3), np.float32)
    img[..., 0] = np.arange(4100) - 3980.0
    out = bp._crop(img, Roi((4000.3, 3.7), 4.0, 0.3), 16, (0.0, 255.0), cv2.BORDER_REPLICATE)
    du, dv = ((np.arange(16)[None, :] / 16 - 0.5) * 4, (np.arange(16)[:, None] / 16 - 0.5) * 4)
    x = 4000.3 + math.cos(0.3) * du - math.sin(0.3) * dv
    np.testing.assert_allclose(out[0, :, :, 0], x - 3980.0, rtol=0, atol=1 / 64 + 0.002)
