"""The decoded pair -> uint8 network images conversion (processing.network_input)."""

from dr_stereo_ros.processing.errors import InputError, Reason
from dr_stereo_ros.processing.messages import DecodedImage
from dr_stereo_ros.processing.network_input import network_pair
import numpy as np
import pytest

RNG = np.random.default_rng(7)


def _pair(left, right, encoding):
    return network_pair(DecodedImage(left, encoding), DecodedImage(right, encoding))


@pytest.mark.parametrize('encoding, channels', [('bgr8', 3), ('bgra8', 4)])
def test_bgr_encodings_become_rgb(encoding, channels):
    rgb = RNG.integers(0, 256, (4, 5, 3), dtype=np.uint8)
    pixels = rgb[..., ::-1]
    if channels == 4:
        pixels = np.concatenate([pixels, np.full((4, 5, 1), 9, np.uint8)], axis=2)
    pair = _pair(pixels, pixels.copy(), encoding)
    assert pair.left.shape == (4, 5, 3) and pair.left.dtype == np.uint8
    np.testing.assert_array_equal(pair.left, rgb)
    np.testing.assert_array_equal(pair.right, rgb)
    assert pair.issue is None and pair.left_invalid is None


def test_rgba_drops_alpha_and_mono8_stays_mono():
    rgba = RNG.integers(0, 256, (3, 4, 4), dtype=np.uint8)
    np.testing.assert_array_equal(_pair(rgba, rgba, 'rgba8').left, rgba[..., :3])
    mono = RNG.integers(0, 256, (3, 4), dtype=np.uint8)
    pair = _pair(mono, mono, 'mono8')
    np.testing.assert_array_equal(pair.left, mono)
    np.testing.assert_array_equal(pair.left_rgb(), np.repeat(mono[..., None], 3, axis=2))


def test_mono16_uses_one_scale_for_both_images():
    """The pair's peak maps to 255 in both images, so matching intensities stay equal."""
    left = np.array([[0, 500, 1000]], np.uint16)
    right = np.array([[0, 1000, 2000]], np.uint16)
    pair = _pair(left, right, 'mono16')
    np.testing.assert_array_equal(pair.left, [[0, 64, 128]])  # 500/2000 * 255 = 63.75
    np.testing.assert_array_equal(pair.right, [[0, 128, 255]])
    dark = _pair(np.zeros((1, 2), np.uint16), np.zeros((1, 2), np.uint16), 'mono16')
    np.testing.assert_array_equal(dark.left, [[0, 0]])  # no division by a zero peak


def test_32fc1_scales_the_pairs_finite_range_and_masks_nan():
    left = np.array([[-1.0, 1.0, np.nan]], np.float32)
    right = np.array([[3.0, np.inf, 0.0]], np.float32)
    pair = _pair(left, right, '32FC1')
    # finite range [-1, 3] -> [0, 255]; 1.0 -> 127.5 -> 128; 0.0 -> 63.75 -> 64
    np.testing.assert_array_equal(pair.left, [[0, 128, 0]])
    np.testing.assert_array_equal(pair.right, [[255, 0, 64]])
    np.testing.assert_array_equal(pair.left_invalid, [[False, False, True]])
    np.testing.assert_array_equal(pair.right_invalid, [[False, True, False]])
    assert pair.issue.reason is Reason.NON_FINITE_PIXELS
    assert '1 left and 1 right' in pair.issue.message


def test_32fc1_constant_pair_is_black_and_finite_pair_has_no_issue():
    flat = np.full((2, 2), 0.5, np.float32)
    pair = _pair(flat, flat, '32FC1')
    np.testing.assert_array_equal(pair.left, np.zeros((2, 2), np.uint8))
    assert pair.issue is None and pair.left_invalid is None and pair.right_invalid is None


@pytest.mark.parametrize('side', ['left', 'right'])
def test_32fc1_without_a_finite_pixel_is_refused(side):
    bad = np.full((2, 2), np.nan, np.float32)
    good = np.ones((2, 2), np.float32)
    left, right = (bad, good) if side == 'left' else (good, bad)
    with pytest.raises(InputError, match=f'{side} image has no finite pixel') as error:
        _pair(left, right, '32FC1')
    assert error.value.reason is Reason.NON_FINITE_PIXELS


def test_mismatched_pairs_are_refused_with_their_reason():
    mono = np.zeros((2, 3), np.uint8)
    with pytest.raises(InputError, match='left image is mono8 but right image is rgb8') as e:
        network_pair(DecodedImage(mono, 'mono8'),
                     DecodedImage(np.zeros((2, 3, 3), np.uint8), 'rgb8'))
    assert e.value.reason is Reason.ENCODING_MISMATCH
    with pytest.raises(InputError, match='left image is 3x2 but right image is 4x2') as e:
        _pair(mono, np.zeros((2, 4), np.uint8), 'mono8')
    assert e.value.reason is Reason.SIZE_MISMATCH
    with pytest.raises(InputError) as e:
        _pair(np.zeros((0, 3), np.uint8), np.zeros((0, 3), np.uint8), 'mono8')
    assert e.value.reason is Reason.EMPTY_IMAGE
