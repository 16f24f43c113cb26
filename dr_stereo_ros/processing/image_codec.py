"""Image / CompressedImage messages (read by field name) to numpy arrays and back."""

from __future__ import annotations

import array
from dataclasses import dataclass
import sys
from typing import Any, Dict, Tuple

import cv2
import numpy as np

from .errors import InputError, Reason

#: Supported raw encodings: element dtype and channels.
ENCODINGS: Dict[str, Tuple[np.dtype, int]] = {
    'mono8': (np.dtype(np.uint8), 1),
    'mono16': (np.dtype(np.uint16), 1),
    'rgb8': (np.dtype(np.uint8), 3),
    'bgr8': (np.dtype(np.uint8), 3),
    'rgba8': (np.dtype(np.uint8), 4),
    'bgra8': (np.dtype(np.uint8), 4),
    '32FC1': (np.dtype(np.float32), 1),
}

#: Encodings that mean the same pixels as a supported one.
ENCODING_ALIASES = {'8UC1': 'mono8', '16UC1': 'mono16'}

_HOST_BIG_ENDIAN = sys.byteorder == 'big'


@dataclass(frozen=True)
class DecodedImage:
    """
    Pixels of one image message, in ``encoding`` (one of :data:`ENCODINGS`).

    :ivar pixels: (H, W) or (H, W, C), host byte order; may share the message's memory.
    """

    pixels: np.ndarray
    encoding: str


def normalize_encoding(encoding: str) -> str:
    """Return the supported name of ``encoding``; raise InputError (unknown_encoding) else."""
    name = ENCODING_ALIASES.get(encoding, encoding)
    if name not in ENCODINGS:
        msg = (f'image encoding {encoding!r} is not supported; use one of '
               f'{", ".join(ENCODINGS)}')
        raise InputError(Reason.UNKNOWN_ENCODING, msg)
    return name


def message_bytes(data: Any) -> np.ndarray:
    """Return a message's ``data`` field (bytes, array.array, list, ndarray) as uint8."""
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8) if data.dtype.itemsize == 1 else \
            np.frombuffer(data.tobytes(), np.uint8)
    if isinstance(data, (bytes, bytearray, memoryview, array.array)):
        return np.frombuffer(data, np.uint8)
    return np.asarray(data, dtype=np.uint8).reshape(-1)


def is_compressed(msg: Any) -> bool:
    """Return True for CompressedImage-like messages (a ``format``, no ``encoding``)."""
    return hasattr(msg, 'format') and not hasattr(msg, 'encoding')


def decode_image(msg: Any) -> DecodedImage:
    """Decode an Image or CompressedImage; raise InputError saying why it is unusable."""
    if is_compressed(msg):
        return decode_compressed(msg)
    return decode_raw(msg)


def decode_raw(msg: Any) -> DecodedImage:
    """
    Decode a sensor_msgs/Image, honouring ``step`` padding and ``is_bigendian``.

    :raises InputError: empty_image, unknown_encoding, bad_step, data_size.
    """
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height == 0 or width == 0:
        msg_ = f'image is empty ({width}x{height})'
        raise InputError(Reason.EMPTY_IMAGE, msg_)
    encoding = normalize_encoding(msg.encoding)
    dtype, channels = ENCODINGS[encoding]
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        msg_ = (f'step {step} is smaller than width {width} x {channels * dtype.itemsize} '
                f'bytes per pixel ({encoding})')
        raise InputError(Reason.BAD_STEP, msg_)
    buf = message_bytes(msg.data)
    if buf.size != step * height:
        msg_ = (f'data holds {buf.size} bytes but step x height = {step} x {height} = '
                f'{step * height}')
        raise InputError(Reason.DATA_SIZE, msg_)
    rows = buf.reshape(height, step)[:, :row_bytes]
    if step != row_bytes:
        rows = np.ascontiguousarray(rows)
    wire = dtype.newbyteorder('>' if msg.is_bigendian else '<')
    pixels = rows.view(wire).reshape((height, width, channels) if channels > 1
                                     else (height, width))
    if wire != dtype:
        pixels = pixels.astype(dtype)
    return DecodedImage(pixels, encoding)


def decode_compressed(msg: Any) -> DecodedImage:
    """Decode a jpeg or png CompressedImage; raise InputError with the reason."""
    fmt = str(msg.format).lower()
    if 'compresseddepth' in fmt:
        msg_ = (f'compressed format {msg.format!r} (compressedDepth) is not supported; '
                'publish jpeg or png images')
        raise InputError(Reason.UNKNOWN_ENCODING, msg_)
    if fmt and not any(name in fmt for name in ('jpeg', 'jpg', 'png')):
        msg_ = f'compressed format {msg.format!r} is not supported; use jpeg or png'
        raise InputError(Reason.UNKNOWN_ENCODING, msg_)
    buf = message_bytes(msg.data)
    if buf.size == 0:
        raise InputError(Reason.EMPTY_IMAGE, 'compressed image holds no data')
    pixels = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if pixels is None or pixels.size == 0:
        msg_ = f'could not decode {buf.size} bytes of {msg.format or "compressed"} data'
        raise InputError(Reason.DECODE_FAILED, msg_)
    if pixels.ndim == 2:
        if pixels.dtype == np.uint8:
            return DecodedImage(pixels, 'mono8')
        if pixels.dtype == np.uint16:
            return DecodedImage(pixels, 'mono16')
    elif pixels.dtype == np.uint8 and pixels.shape[2] == 3:
        return DecodedImage(cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB), 'rgb8')
    elif pixels.dtype == np.uint8 and pixels.shape[2] == 4:
        return DecodedImage(cv2.cvtColor(pixels, cv2.COLOR_BGRA2RGBA), 'rgba8')
    msg_ = f'decoded image has unsupported layout {pixels.shape} {pixels.dtype}'
    raise InputError(Reason.UNKNOWN_ENCODING, msg_)


def image_fields(pixels: np.ndarray, encoding: str) -> Dict[str, Any]:
    """
    Return the Image fields (no header) of ``pixels``: ``data`` bytes, unpadded, host order.

    :raises ValueError: when the array does not fit ``encoding``.
    """
    encoding = normalize_encoding(encoding)
    dtype, channels = ENCODINGS[encoding]
    shape_ok = pixels.ndim == 2 if channels == 1 else (
        pixels.ndim == 3 and pixels.shape[2] == channels)
    if not shape_ok or pixels.dtype != dtype:
        msg = f'array {pixels.shape} {pixels.dtype} does not fit encoding {encoding}'
        raise ValueError(msg)
    height, width = pixels.shape[:2]
    return {
        'height': height, 'width': width, 'encoding': encoding,
        'is_bigendian': int(_HOST_BIG_ENDIAN and dtype.itemsize > 1),
        'step': width * channels * dtype.itemsize,
        'data': np.ascontiguousarray(pixels).tobytes(),
    }


def encode_compressed(pixels: np.ndarray, encoding: str, fmt: str = 'png',
                      jpeg_quality: int = 95) -> Tuple[str, bytes]:
    """
    Compress as image_transport's ``compressed`` plugin; return (``format``, ``data``).

    :raises ValueError: for 32FC1 input, mono16 jpeg or an unknown ``fmt``.
    """
    encoding = normalize_encoding(encoding)
    if fmt not in ('png', 'jpeg'):
        msg = f"compressed format must be 'png' or 'jpeg', got {fmt!r}"
        raise ValueError(msg)
    conversions = {'rgb8': (cv2.COLOR_RGB2BGR, 'bgr8'), 'rgba8': (cv2.COLOR_RGBA2BGRA, 'bgra8')}
    if encoding == '32FC1' or (encoding == 'mono16' and fmt == 'jpeg'):
        msg = f'cannot compress {encoding} images as {fmt}'
        raise ValueError(msg)
    wire = encoding
    if encoding in conversions:
        code, wire = conversions[encoding]
        pixels = cv2.cvtColor(pixels, code)
    if fmt == 'jpeg' and wire in ('bgra8',):
        pixels, wire = cv2.cvtColor(pixels, cv2.COLOR_BGRA2BGR), 'bgr8'
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if fmt == 'jpeg' else []
    ok, buf = cv2.imencode('.jpg' if fmt == 'jpeg' else '.png', pixels, params)
    if not ok:
        msg = f'OpenCV could not encode a {pixels.shape} image as {fmt}'
        raise ValueError(msg)
    return f'{encoding}; {fmt} compressed {wire}', buf.tobytes()
