"""Tests of sensor_msgs Image / CompressedImage <-> numpy conversion."""

from types import SimpleNamespace

from dr_stereo_ros.processing.errors import InputError, Reason
from dr_stereo_ros.processing.image_codec import (decode_image, encode_compressed,
                                                  image_fields, message_bytes)
import numpy as np
import pytest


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
