"""Tests of the message fields: image decoding and encoding, the calibration from CameraInfos."""

import dataclasses
from types import SimpleNamespace

from dr_stereo_ros import processing
from dr_stereo_ros.geometry import StereoCalibration
from dr_stereo_ros.processing.errors import InputError, Reason
from dr_stereo_ros.processing.messages import (decode_image, encode_compressed, image_fields,
                                               message_bytes, MessageClasses, stereo_calibration)
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores
from stereo_messages import (camera_info, MOTORCYCLE_B, MOTORCYCLE_DOFFS, MOTORCYCLE_F,
                             motorcycle_infos)


def raw_msg(pixels, encoding, step=None, bigendian=False, data=None):
    """Return an Image-like namespace holding ``pixels`` (optionally padded rows)."""
    height, width = pixels.shape[:2]
    wire = pixels.astype(pixels.dtype.newbyteorder('>' if bigendian else '<'))
    rows = wire.reshape(height, -1).view(np.uint8).reshape(height, -1)
    step = rows.shape[1] if step is None else step
    padded = np.zeros((height, step), np.uint8)
    padded[:, :rows.shape[1]] = rows
    return SimpleNamespace(height=height, width=width, encoding=encoding,
                           is_bigendian=int(bigendian), step=step,
                           data=padded.tobytes() if data is None else data)


RNG = np.random.default_rng(3)
CASES = {
    'mono8': RNG.integers(0, 256, (5, 7), dtype=np.uint8),
    'mono16': RNG.integers(0, 65536, (5, 7), dtype=np.uint16),
    'rgb8': RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8),
    'bgr8': RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8),
    'rgba8': RNG.integers(0, 256, (5, 7, 4), dtype=np.uint8),
    'bgra8': RNG.integers(0, 256, (5, 7, 4), dtype=np.uint8),
    '32FC1': RNG.standard_normal((5, 7)).astype(np.float32),
}


@pytest.mark.parametrize('encoding', sorted(CASES))
@pytest.mark.parametrize('bigendian', [False, True])
def test_raw_round_trip_with_padding_and_byte_order(encoding, bigendian):
    """Every encoding decodes exactly, with padded rows and either byte order."""
    pixels = CASES[encoding]
    row = pixels.shape[1] * pixels.dtype.itemsize * (pixels.shape[2] if pixels.ndim == 3
                                                     else 1)
    decoded = decode_image(raw_msg(pixels, encoding, step=row + 6, bigendian=bigendian))
    assert decoded.encoding == encoding
    assert decoded.pixels.dtype == pixels.dtype.newbyteorder('=')
    np.testing.assert_array_equal(decoded.pixels, pixels)


def test_image_fields_round_trip():
    """image_fields gives unpadded host-order data that decodes back."""
    pixels = CASES['32FC1']
    fields = image_fields(pixels, '32FC1')
    assert fields['step'] == 7 * 4 and len(fields['data']) == 5 * 28
    np.testing.assert_array_equal(decode_image(SimpleNamespace(**fields)).pixels, pixels)
    with pytest.raises(ValueError):
        image_fields(pixels, 'mono8')


def test_aliases_and_data_containers():
    """8UC1 reads as mono8; array.array, list and ndarray data all work."""
    import array
    pixels = CASES['mono8']
    for data in (array.array('B', pixels.tobytes()), list(pixels.tobytes()),
                 pixels.reshape(-1).copy()):
        msg = raw_msg(pixels, '8UC1', data=data)
        np.testing.assert_array_equal(decode_image(msg).pixels, pixels)
        assert message_bytes(data).size == pixels.size


@pytest.mark.parametrize('change, reason', [
    ({'encoding': 'yuv422'}, Reason.UNKNOWN_ENCODING),
    ({'height': 0}, Reason.EMPTY_IMAGE),
    ({'width': 0}, Reason.EMPTY_IMAGE),
    ({'step': 20}, Reason.BAD_STEP),
    ({'data': bytes(5 * 21 - 1)}, Reason.DATA_SIZE),
    ({'data': bytes(5 * 21 + 3)}, Reason.DATA_SIZE),
])
def test_bad_raw_images_raise_input_error(change, reason):
    """Each malformed message raises InputError with its reason code."""
    msg = raw_msg(CASES['rgb8'], 'rgb8')
    for key, value in change.items():
        setattr(msg, key, value)
    with pytest.raises(InputError) as info:
        decode_image(msg)
    assert info.value.reason is reason
    assert isinstance(info.value, ValueError)
    assert reason.value in str(info.value)


@pytest.mark.parametrize('encoding, fmt', [('rgb8', 'png'), ('bgr8', 'png'),
                                           ('mono8', 'png'), ('mono16', 'png'),
                                           ('rgba8', 'png'), ('rgb8', 'jpeg'),
                                           ('mono8', 'jpeg')])
def test_compressed_round_trip(encoding, fmt):
    """PNG is lossless; JPEG stays close; colour decodes to RGB."""
    pixels = CASES[encoding] if fmt == 'png' else np.full(CASES[encoding].shape, 120,
                                                          np.uint8)
    format_string, data = encode_compressed(pixels, encoding, fmt)
    assert format_string.startswith(f'{encoding}; {fmt} compressed')
    decoded = decode_image(SimpleNamespace(format=format_string, data=data))
    expected = pixels
    if encoding == 'bgr8':
        expected = pixels[..., ::-1]
    assert decoded.encoding == {'bgr8': 'rgb8'}.get(encoding, encoding)
    if fmt == 'png':
        np.testing.assert_array_equal(decoded.pixels, expected)
    else:
        assert np.abs(decoded.pixels.astype(int) - expected).max() <= 2


@pytest.mark.parametrize('fmt, data, reason', [
    ('png', b'', Reason.EMPTY_IMAGE),
    ('jpeg', b'not a jpeg at all', Reason.DECODE_FAILED),
    ('16UC1; compressedDepth png', b'\x00' * 20, Reason.UNKNOWN_ENCODING),
    ('tiff', b'\x00' * 20, Reason.UNKNOWN_ENCODING),
])
def test_bad_compressed_images(fmt, data, reason):
    """Unsupported formats and corrupt data raise InputError with a reason."""
    with pytest.raises(InputError) as info:
        decode_image(SimpleNamespace(format=fmt, data=data))
    assert info.value.reason is reason


def test_encode_refuses_impossible_formats():
    """32FC1 and mono16-as-jpeg cannot be compressed."""
    with pytest.raises(ValueError):
        encode_compressed(CASES['32FC1'], '32FC1', 'png')
    with pytest.raises(ValueError):
        encode_compressed(CASES['mono16'], 'mono16', 'jpeg')


CLASSES = MessageClasses.from_typestore(get_typestore(Stores.ROS2_JAZZY))


def test_motorcycle_calibration():
    """f, B, principal points and the offset come from P as docs/node.md (Depth) says."""
    left, right = motorcycle_infos(CLASSES, 64, 96, cx_left=50.0)
    calib = stereo_calibration(left, right, (64, 96))
    assert calib.fx == pytest.approx(MOTORCYCLE_F)
    assert calib.baseline == pytest.approx(MOTORCYCLE_B, rel=1e-12)
    assert calib.cx_left == 50.0 and calib.cx_right == pytest.approx(50.0 + MOTORCYCLE_DOFFS)
    assert calib.principal_offset == pytest.approx(-MOTORCYCLE_DOFFS)
    assert calib.focal_baseline == pytest.approx(MOTORCYCLE_F * MOTORCYCLE_B)
    assert (calib.width, calib.height) == (96, 64)


def test_one_calibration_type_for_the_node_and_the_evaluation():
    """The node reads the geometry layer's one calibration type (also processing's name)."""
    assert processing.StereoCalibration is StereoCalibration


def test_calibration_from_infos_round_trips_through_projection():
    """P of each side rebuilt from the calibration equals the CameraInfo's P."""
    left, right = motorcycle_infos(CLASSES, 64, 96, cx_left=50.0)
    calib = stereo_calibration(left, right, (64, 96))
    np.testing.assert_allclose(calib.projection('left').reshape(-1), left.p)
    np.testing.assert_allclose(calib.projection('right').reshape(-1), right.p, rtol=1e-12)
    assert calib.doffs == pytest.approx(MOTORCYCLE_DOFFS)
    # Z = f * B / (d + doffs): a disparity of 100 - doffs px is f * B / 100 m.
    depth = calib.depth_from_disparity(np.array([[100.0 - MOTORCYCLE_DOFFS, 0.0]]))
    assert depth[0, 0] == pytest.approx(MOTORCYCLE_F * MOTORCYCLE_B / 100.0)
    assert depth[0, 1] == pytest.approx(MOTORCYCLE_F * MOTORCYCLE_B / MOTORCYCLE_DOFFS)


def _expect(reason, left, right, size=(64, 96)):
    with pytest.raises(InputError) as info:
        stereo_calibration(left, right, size)
    assert info.value.reason is reason
    return str(info.value)


def test_missing_info():
    """A None info is camera_info_missing and names the side."""
    left, _ = motorcycle_infos(CLASSES, 64, 96)
    assert 'right' in _expect(Reason.CAMERA_INFO_MISSING, left, None)
    assert 'left and right' in _expect(Reason.CAMERA_INFO_MISSING, None, None)


def test_uncalibrated_and_bad_baselines():
    """Refuse fx = 0 (all-zero P), zero and negative baselines."""
    left, right = motorcycle_infos(CLASSES, 64, 96)
    zero = camera_info(CLASSES, 64, 96, fx=0.0)
    _expect(Reason.FX_ZERO, zero, right)
    _expect(Reason.FX_ZERO, left, zero)
    no_baseline = camera_info(CLASSES, 64, 96, cx=40.0 + MOTORCYCLE_DOFFS)
    _expect(Reason.ZERO_BASELINE, left, no_baseline)
    swapped = camera_info(CLASSES, 64, 96, tx=+MOTORCYCLE_F * MOTORCYCLE_B)
    assert 'swapped' in _expect(Reason.NEGATIVE_BASELINE, left, swapped)
    nan = camera_info(CLASSES, 64, 96)
    nan.p[0] = np.nan
    _expect(Reason.FX_ZERO, nan, right)


def test_negative_focal_length_is_an_input_error():
    """A negative fx or fy in P is fx_zero, before the calibration is built."""
    left, right = motorcycle_infos(CLASSES, 64, 96)
    # Both cameras mirrored with a matching P[3]: B = -P_r[3] / P_r[0] would be > 0.
    sides = ((40.0, 0.0), (40.0 + MOTORCYCLE_DOFFS, MOTORCYCLE_F * MOTORCYCLE_B))
    mirrored = [camera_info(CLASSES, 64, 96, fx=-MOTORCYCLE_F, cx=cx, tx=tx) for cx, tx in sides]
    assert 'negative focal length' in _expect(Reason.FX_ZERO, *mirrored)
    flipped = camera_info(CLASSES, 64, 96)
    flipped.p[5] = -MOTORCYCLE_F
    assert 'left camera_info' in _expect(Reason.FX_ZERO, flipped, right)
    # Still an InputError when the image size is empty.
    _expect(Reason.EMPTY_IMAGE, left, right, size=(0, 96))


def test_not_rectified():
    """Different focal lengths or cy between the cameras are refused."""
    left, _ = motorcycle_infos(CLASSES, 64, 96)
    other_f = camera_info(CLASSES, 64, 96, fx=MOTORCYCLE_F * 1.01, tx=-200.0)
    _expect(Reason.NOT_RECTIFIED, left, other_f)
    other_cy = camera_info(CLASSES, 64, 96, cy=35.0, tx=-200.0)
    _expect(Reason.NOT_RECTIFIED, left, other_cy)


def test_size_mismatch():
    """An info whose size differs from the images is info_size_mismatch."""
    left, right = motorcycle_infos(CLASSES, 64, 96)
    assert '96x64' in _expect(Reason.INFO_SIZE_MISMATCH, left, right, size=(32, 48))
    small_left, _ = motorcycle_infos(CLASSES, 32, 48)
    _expect(Reason.INFO_SIZE_MISMATCH, small_left, right)


def test_binned_and_cropped_infos_describe_the_smaller_images():
    """Binning and roi (crop_decimate's output) shift and scale P as image_geometry does."""
    full = motorcycle_infos(CLASSES, 128, 192, cx_left=100.0)
    roi = CLASSES.region_of_interest(x_offset=8, y_offset=4, height=120, width=176,
                                     do_rectify=False)
    left, right = (dataclasses.replace(info, binning_x=2, binning_y=2, roi=roi)
                   for info in full)
    calib = stereo_calibration(left, right, (60, 88))
    assert (calib.fx, calib.fy) == pytest.approx((MOTORCYCLE_F / 2, MOTORCYCLE_F / 2))
    assert calib.cx_left == pytest.approx((100.0 - 8) / 2)
    assert calib.cx_right == pytest.approx((100.0 + MOTORCYCLE_DOFFS - 8) / 2)
    assert calib.cy == pytest.approx((30.0 - 4) / 2)
    assert calib.baseline == pytest.approx(MOTORCYCLE_B, rel=1e-12)
    assert (calib.width, calib.height) == (88, 60)
    # Binning alone, the default roi (all zero): half the full size.
    halves = [dataclasses.replace(info, binning_x=2, binning_y=2) for info in full]
    assert stereo_calibration(*halves, (64, 96)).cx_left == pytest.approx(50.0)
    message = _expect(Reason.INFO_SIZE_MISMATCH, left, right, size=(128, 192))
    assert ('left camera_info describes 88x60 images (its 192x128 calibration after '
            'binning and roi)') in message
    outside = CLASSES.region_of_interest(x_offset=100, y_offset=0, height=10, width=100,
                                         do_rectify=False)
    message = _expect(Reason.INFO_SIZE_MISMATCH, full[0],
                      dataclasses.replace(full[1], roi=outside), size=(10, 100))
    assert 'roi 100x10 at (100, 0) is not a window of its 192x128 calibration' in message
