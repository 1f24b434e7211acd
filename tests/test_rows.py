"""Rows: selecting, joining and checking a set of 2D/3D rows."""
import pickle

import numpy as np
import pytest

from snappose3d.camera import load_h36m_cameras
from snappose3d.data.rows import Rows


def _rows(n: int, label: str = "a", **optional) -> Rows:
    k2d = np.stack([np.full((17, 2), 100.0 + i) + np.arange(17)[:, None] * 10 for i in range(n)])
    return Rows(k2d, np.zeros((n, 17, 3)), np.full((n, 2), 1000.0), np.full(n, label), np.arange(n),
                extra={"subject": np.array([f"S{i}" for i in range(n)])}, **optional)


def test_selection_applies_to_every_array_and_keeps_the_row_axis():
    rows = _rows(6, f=np.full((6, 2), 900.0), c=np.full((6, 2), 500.0))
    one = rows[2]
    assert len(one) == 1 and one.keypoints_2d.shape == (1, 17, 2) and one.extra["subject"].tolist() == ["S2"]
    strided = rows[::2]
    assert strided.frame.tolist() == [0, 2, 4] and strided.f.shape == (3, 2)
    masked = rows[np.array([True, False] * 3)]
    assert masked.extra["subject"].tolist() == ["S0", "S2", "S4"] and masked.visible is None
    assert rows.keypoints_2d.shape == (6, 17, 2)  # the original is untouched


def test_concatenate_in_order_and_refuses_different_fields():
    joined = Rows.concatenate([_rows(2, "a"), _rows(3, "b")])
    assert joined.group.tolist() == ["a", "a", "b", "b", "b"] and joined.frame.tolist() == [0, 1, 0, 1, 2]
    assert sorted(joined.extra) == ["subject"]
    with pytest.raises(ValueError, match="different fields"):
        Rows.concatenate([_rows(2), _rows(2, f=np.ones((2, 2)), c=np.ones((2, 2)))])
    with pytest.raises(ValueError, match="no rows"):
        Rows.concatenate([])


def test_check_names_the_problem():
    assert _rows(3).check("here").group.tolist() == ["a"] * 3
    bad = {"a group of 2 dims": (_rows(3).replace(group=np.full((3, 1), "a")), r"group must have shape \(N,\)"),
           "short extra": (_rows(3).replace(extra={"subject": np.array(["S1"])}), "subject has 1 rows, keypoints_2d 3"),
           "f alone": (_rows(3, f=np.full((3, 2), 900.0)), "give both f and c"),
           "distortion of the wrong width": (_rows(3, k=np.zeros((3, 2))), r"k must have shape \(3, 3\)"),
           "normalised 2D": (_rows(3).replace(keypoints_2d=np.random.default_rng(0).random((3, 17, 2))), "normalised")}
    for rows, message in bad.values():
        with pytest.raises(ValueError, match=message):
            rows.check("my file")
        with pytest.raises(ValueError, match="^my file: "):
            rows.check("my file")


def test_a_camera_file_that_is_not_one_is_a_clear_error(tmp_path):
    (tmp_path / "text.pkl").write_text("not a pickle")
    with pytest.raises(ValueError, match="not a readable Human3.6M cameras.pkl"):
        load_h36m_cameras(tmp_path / "text.pkl")
    (tmp_path / "list.pkl").write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(ValueError, match="a list, not a dict"):
        load_h36m_cameras(tmp_path / "list.pkl")
