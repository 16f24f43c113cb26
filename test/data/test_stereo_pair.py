"""Tests of the stereo pair type."""

from dr_stereo_ros.data.pair import StereoPair
import numpy as np
import pytest


def test_pair_rejects_mismatched_arrays():
    image = np.zeros((4, 5, 3), np.uint8)
    disp = np.ones((4, 5), np.float32)
    pair = StereoPair('ok', image, image, disp, np.ones((4, 5), bool))
    assert pair.size == (4, 5)
    with pytest.raises(ValueError, match='do not match'):
        StereoPair('bad', image, image[:, :4], disp, np.ones((4, 5), bool))
    with pytest.raises(ValueError, match='bool'):
        StereoPair('bad', image, image, disp, np.ones((4, 5)))
    with pytest.raises(ValueError, match='uint8'):
        StereoPair('bad', image.astype(float), image.astype(float), disp,
                   np.ones((4, 5), bool))


def test_ground_truth_is_optional_and_valid_defaults_to_finite_pixels():
    image = np.zeros((2, 3, 3), np.uint8)
    bare = StereoPair('bare', image, image)
    assert not bare.has_ground_truth and bare.valid is None and bare.size == (2, 3)
    with pytest.raises(ValueError, match='no ground-truth'):
        bare.require_ground_truth()
    disp = np.array([[1.0, np.nan, 2.0], [np.inf, 3.0, 4.0]], np.float32)
    pair = StereoPair('gt', image, image, disp)
    assert pair.require_ground_truth() is pair
    np.testing.assert_array_equal(pair.valid, [[True, False, True], [False, True, True]])
    with pytest.raises(ValueError, match='needs a ground-truth'):
        StereoPair('bad', image, image, valid=np.ones((2, 3), bool))
