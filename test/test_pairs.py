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
