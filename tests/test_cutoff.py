"""The joint in-view model: its features worked out by hand, the model's arithmetic, the shipped fit."""
import json

import numpy as np
import pytest

from snappose3d.inference.detection.blazepose import Roi
from snappose3d.inference.detection.cutoff import FEATURE_NAMES, FAR, NEAR_EDGE, CutoffModel, features, square_bounds

F = {n: i for i, n in enumerate(FEATURE_NAMES)}


def test_square_bounds_of_an_upright_and_a_turned_square():
    assert square_bounds(Roi((50.0, 180.0), 100.0, 0.0)) == pytest.approx((0, 130, 100, 230))
    half = 50 * np.sqrt(2)  # a square turned by 45 degrees reaches its half-diagonal each way
    assert square_bounds(Roi((50.0, 180.0), 100.0, np.pi / 4)) == pytest.approx(
        (50 - half, 180 - half, 50 + half, 180 + half))


def test_features_by_hand():
    # A 100 x 200 image; the person's square (side 100, their size) runs 30 px past the bottom.
    roi, box, size = Roi((50.0, 180.0), 100.0, 0.0), (20.0, 140.0, 80.0, 199.0), (100, 200)
    k = np.array([[50.0, 195.0],   # 5 px above the bottom edge, in the box
                  [10.0, 150.0],   # 10 px from the left edge, 10 px left of the box
                  [50.0, 100.0]])  # 50 px from the left, right and bottom: nearest the left (first)
    vis = np.array([0.9, 0.5, 0.1])
    pres = np.array([0.99, 0.5, 0.5])
    f = features(k, vis, pres, roi, box, size)
    assert f.shape == (3, len(FEATURE_NAMES))
    np.testing.assert_allclose(f[:, F["visibility_logit"]], np.log(vis / (1 - vis)))
    np.testing.assert_allclose(f[:, F["presence_logit"]], np.log(pres / (1 - pres)))
    np.testing.assert_allclose(f[:, F["edge_distance"]], [0.05, 0.1, FAR])
    np.testing.assert_allclose(f[:, F["square_beyond_edge"]], [0.3, 0.0, 0.0])
    np.testing.assert_allclose(f[:, F["near_edge_beyond"]], [0.3 * np.exp(-0.05 / NEAR_EDGE), 0.0, 0.0])
    np.testing.assert_allclose(f[:, F["outside_box"]], [0.0, 0.1, 0.4])  # the third: 40 px above the box
    np.testing.assert_allclose(f[:, F["box_edge_gap"]], [0.01, 0.2, 0.2])


def test_the_model_is_a_logistic_regression_on_standardized_features(tmp_path):
    w, mean, scale = np.arange(1.0, 8.0), np.full(7, 0.5), np.full(7, 2.0)
    model = CutoffModel(w, -1.0, mean, scale)
    x = np.ones((2, 7))
    x[1] = 0.0
    z = -1.0 + ((x - 0.5) / 2.0) @ w
    np.testing.assert_allclose(model(x), 1 / (1 + np.exp(-z)))
    doc = {"features": list(FEATURE_NAMES), "weights": w.tolist(), "bias": -1.0, "mean": mean.tolist(),
           "scale": scale.tolist()}
    (tmp_path / "m.json").write_text(json.dumps(doc))
    np.testing.assert_allclose(CutoffModel.load(tmp_path / "m.json")(x), model(x))
    (tmp_path / "old.json").write_text(json.dumps({**doc, "features": ["visibility_logit"]}))
    with pytest.raises(ValueError, match="fitted on features"):
        CutoffModel.load(tmp_path / "old.json")


def test_the_shipped_model_hides_a_leg_squeezed_into_the_frame_not_one_in_view():
    model = CutoffModel.load()
    # A 1000 x 1000 image, a person of size 400 px, equally sure of both joints (visibility 0.9).
    vis, pres = np.full(2, 0.9), np.full(2, 0.99)
    # Cut by the bottom edge: the square runs 200 px past it, the ankle 3 px above the edge.
    cut = features(np.array([[500.0, 997.0]] * 2), vis, pres, Roi((500.0, 1000.0), 400.0, 0.0),
                   (400.0, 600.0, 600.0, 999.0), (1000, 1000))
    # Standing in the middle: the ankle 300 px above the bottom, square and box inside.
    whole = features(np.array([[500.0, 700.0]] * 2), vis, pres, Roi((500.0, 500.0), 400.0, 0.0),
                     (400.0, 300.0, 600.0, 710.0), (1000, 1000))
    assert (model(cut) < 0.5).all() and (model(whole) > 0.5).all()
