"""Message fields to numpy and back: input images, CameraInfo calibrations, output messages."""

from __future__ import annotations

import array
from dataclasses import dataclass
import math
import sys
from typing import Any, Callable, Dict, Iterable, Optional, Tuple, TYPE_CHECKING

import cv2
import numpy as np

from .errors import InputError, Reason
from .sync import stamp_to_ns
from .topics import Output
from ..geometry import StereoCalibration

if TYPE_CHECKING:
    from .processor import ProcessingResult

# --- input images ------------------------------------------------------------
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


# --- the calibration of a pair from its CameraInfos ----------------------------
#: Relative difference allowed between the two cameras' fx, fy and cy.
RECTIFIED_TOLERANCE = 1e-3


def projection(info: Any) -> np.ndarray:
    """Return a CameraInfo's P as a (3, 4) float64 array."""
    p = np.asarray(info.p, dtype=np.float64).reshape(-1)
    if p.size != 12:
        msg = f'CameraInfo P has {p.size} values, expected 12'
        raise InputError(Reason.FX_ZERO, msg)
    return p.reshape(3, 4)


def info_size(info: Any) -> Tuple[int, int]:
    """Return (height, width) of a CameraInfo's full-resolution calibration."""
    return int(info.height), int(info.width)


def described_images(info: Any) -> Tuple[np.ndarray, Tuple[int, int]]:
    """
    Return the P and (height, width) of the images a CameraInfo describes (binning, ROI).

    :raises InputError: fx_zero (P without 12 values), info_size_mismatch (bad ROI).
    """
    p = projection(info).copy()
    height, width = info_size(info)
    bin_x = max(1, int(getattr(info, 'binning_x', 0) or 0))
    bin_y = max(1, int(getattr(info, 'binning_y', 0) or 0))
    roi = getattr(info, 'roi', None)
    roi_w = int(getattr(roi, 'width', 0) or 0)
    roi_h = int(getattr(roi, 'height', 0) or 0)
    if roi_w or roi_h:
        x0, y0 = int(roi.x_offset), int(roi.y_offset)
        if not (roi_w and roi_h) or x0 + roi_w > width or y0 + roi_h > height:
            msg = (f'camera_info roi {roi_w}x{roi_h} at ({x0}, {y0}) is not a window of '
                   f'its {width}x{height} calibration')
            raise InputError(Reason.INFO_SIZE_MISMATCH, msg)
        p[0, 2] -= x0
        p[1, 2] -= y0
        height, width = roi_h, roi_w
    p[0] /= bin_x
    p[1] /= bin_y
    return p, (height // bin_y, width // bin_x)


def stereo_calibration(left_info: Any, right_info: Any,
                       image_size: Tuple[int, int]) -> StereoCalibration:
    """
    Return the checked calibration of a rectified pair of ``image_size`` (height, width).

    :raises InputError: camera_info_missing, empty_image, fx_zero, zero_baseline,
        negative_baseline, not_rectified, info_size_mismatch.
    """
    if left_info is None or right_info is None:
        sides = (('left', left_info), ('right', right_info))
        missing = ' and '.join(name for name, info in sides if info is None)
        msg = f'no {missing} camera_info for this image pair; depth is skipped'
        raise InputError(Reason.CAMERA_INFO_MISSING, msg)
    if min(image_size) < 1:
        msg = f'images are {image_size[1]}x{image_size[0]}: no calibration for empty images'
        raise InputError(Reason.EMPTY_IMAGE, msg)
    (p_l, size_l), (p_r, size_r) = described_images(left_info), described_images(right_info)
    for name, p in (('left', p_l), ('right', p_r)):
        if not np.all(np.isfinite(p)) or p[0, 0] == 0.0 or p[1, 1] == 0.0:
            msg = (f'{name} camera_info has focal length fx={p[0, 0]:g} fy={p[1, 1]:g} in '
                   'P: the camera is not calibrated (P must be the rectified projection)')
            raise InputError(Reason.FX_ZERO, msg)
        if p[0, 0] < 0 or p[1, 1] < 0:
            msg = (f'{name} camera_info has a negative focal length fx={p[0, 0]:g} '
                   f'fy={p[1, 1]:g} in P: a rectified projection has fx, fy > 0')
            raise InputError(Reason.FX_ZERO, msg)
    fx = float(p_r[0, 0])
    baseline = -float(p_r[0, 3]) / fx
    if abs(baseline) < 1e-9:
        msg = ('right camera_info has P[3] = -fx*B = 0: zero baseline, so depth is '
               'undefined (P[3] of the right camera must hold -fx times the baseline)')
        raise InputError(Reason.ZERO_BASELINE, msg)
    if baseline < 0:
        msg = (f'baseline -P_r[3]/P_r[0] = {baseline:g} m is negative: left and right '
               'cameras look swapped (remap left/ and right/)')
        raise InputError(Reason.NEGATIVE_BASELINE, msg)
    for label, a, b in (('fx', p_l[0, 0], p_r[0, 0]), ('fy', p_l[1, 1], p_r[1, 1]),
                        ('cy', p_l[1, 2], p_r[1, 2])):
        if not math.isclose(a, b, rel_tol=RECTIFIED_TOLERANCE, abs_tol=1e-6):
            msg = (f'{label} differs between left ({a:g}) and right ({b:g}) P: the '
                   'images are not a rectified pair')
            raise InputError(Reason.NOT_RECTIFIED, msg)
    for name, info, size in (('left', left_info, size_l), ('right', right_info, size_r)):
        if size != tuple(image_size):
            full = info_size(info)
            window = ('' if size == full else
                      f' (its {full[1]}x{full[0]} calibration after binning and roi)')
            msg = (f'{name} camera_info describes {size[1]}x{size[0]} images{window} but '
                   f'the images are {image_size[1]}x{image_size[0]}')
            raise InputError(Reason.INFO_SIZE_MISMATCH, msg)
    return StereoCalibration.from_projections(p_l, p_r, width=int(image_size[1]),
                                              height=int(image_size[0]))


# --- output messages -----------------------------------------------------------
@dataclass(frozen=True)
class HeaderData:
    """The left image's stamp (``sec``, ``nanosec``) and ``frame_id``, copied to every output."""

    sec: int
    nanosec: int
    frame_id: str

    @classmethod
    def from_message(cls, header: Any) -> 'HeaderData':
        """Copy the stamp and frame of a Header-like object."""
        return cls(int(header.stamp.sec), int(header.stamp.nanosec), str(header.frame_id))

    @property
    def stamp_ns(self) -> int:
        """Return the stamp in nanoseconds."""
        return stamp_to_ns(self)


def _uint8_ndarray(data: bytes) -> np.ndarray:
    return np.frombuffer(data, dtype=np.uint8).copy()


def _float64_ndarray(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).copy()


@dataclass(frozen=True)
class MessageClasses:
    """
    The message types outputs are built from (``time``, ``header``, ``image``, ...).

    :ivar uint8_array: ``bytes`` to a ``uint8[]`` field; ``float64_sequence``: to ``float64[]``.
    """

    time: Any
    header: Any
    image: Any
    camera_info: Any
    region_of_interest: Any
    disparity_image: Any
    point_cloud2: Any
    point_field: Any
    uint8_array: Callable[[bytes], Any] = _uint8_ndarray
    float64_sequence: Callable[[np.ndarray], Any] = _float64_ndarray

    @classmethod
    def from_typestore(cls, typestore: Any) -> 'MessageClasses':
        """Return the classes of a rosbags typestore (e.g. ROS2_JAZZY)."""
        types = typestore.types
        return cls(time=types['builtin_interfaces/msg/Time'],
                   header=types['std_msgs/msg/Header'],
                   image=types['sensor_msgs/msg/Image'],
                   camera_info=types['sensor_msgs/msg/CameraInfo'],
                   region_of_interest=types['sensor_msgs/msg/RegionOfInterest'],
                   disparity_image=types['stereo_msgs/msg/DisparityImage'],
                   point_cloud2=types['sensor_msgs/msg/PointCloud2'],
                   point_field=types['sensor_msgs/msg/PointField'])


def header_message(classes: MessageClasses, header: HeaderData) -> Any:
    """Return a std_msgs/Header with ``header``'s stamp and frame."""
    stamp = classes.time(sec=header.sec, nanosec=header.nanosec)
    return classes.header(stamp=stamp, frame_id=header.frame_id)


def image_message(classes: MessageClasses, header: HeaderData, pixels: np.ndarray,
                  encoding: str) -> Any:
    """Return a sensor_msgs/Image holding ``pixels`` (see :func:`.image_fields`)."""
    fields = image_fields(pixels, encoding)
    fields['data'] = classes.uint8_array(fields['data'])
    return classes.image(header=header_message(classes, header), **fields)


def disparity_message(classes: MessageClasses, result: ProcessingResult) -> Any:
    """Return the stereo_msgs/DisparityImage of ``result``."""
    x, y, width, height = result.valid_window
    window = classes.region_of_interest(x_offset=x, y_offset=y, height=height, width=width,
                                        do_rectify=False)
    return classes.disparity_image(
        header=header_message(classes, result.header),
        image=image_message(classes, result.header, result.disparity, '32FC1'),
        f=float(result.focal_length), t=float(result.baseline), valid_window=window,
        min_disparity=float(result.min_disparity), max_disparity=float(result.max_disparity),
        delta_d=float(result.delta_d))


def camera_info_message(classes: MessageClasses, header: HeaderData, info: Any) -> Any:
    """Return a copy of the CameraInfo-like ``info`` with ``header``."""
    roi = info.roi
    return classes.camera_info(
        header=header_message(classes, header), height=int(info.height),
        width=int(info.width), distortion_model=str(info.distortion_model),
        d=classes.float64_sequence(np.asarray(info.d, dtype=np.float64)),
        k=np.asarray(info.k, dtype=np.float64).copy(),
        r=np.asarray(info.r, dtype=np.float64).copy(),
        p=np.asarray(info.p, dtype=np.float64).copy(),
        binning_x=int(info.binning_x), binning_y=int(info.binning_y),
        roi=classes.region_of_interest(x_offset=int(roi.x_offset), y_offset=int(roi.y_offset),
                                       height=int(roi.height), width=int(roi.width),
                                       do_rectify=bool(roi.do_rectify)))


def calibration_info_message(classes: MessageClasses, calibration: StereoCalibration,
                             side: str, header: HeaderData) -> Any:
    """Return the rectified CameraInfo of ``side`` ('left' or 'right'); raise ValueError else."""
    roi = classes.region_of_interest(x_offset=0, y_offset=0, height=0, width=0,
                                     do_rectify=False)
    return classes.camera_info(
        header=header_message(classes, header), height=calibration.height,
        width=calibration.width, distortion_model='plumb_bob',
        d=classes.float64_sequence(np.zeros(5)),
        k=calibration.intrinsics(side).reshape(-1), r=np.eye(3).reshape(-1),
        p=calibration.projection(side).reshape(-1), binning_x=0, binning_y=0, roi=roi)


def point_cloud_message(classes: MessageClasses, header: HeaderData, points: np.ndarray,
                        colors: Optional[np.ndarray] = None) -> Any:
    """Return an organised PointCloud2 of ``points``: float32 x, y, z (+ packed rgb)."""
    height, width = points.shape[:2]
    names = ['x', 'y', 'z'] + (['rgb'] if colors is not None else [])
    order = '>' if sys.byteorder == 'big' else '<'
    cloud = np.empty((height, width), dtype=[(n, f'{order}f4') for n in names])
    cloud['x'], cloud['y'], cloud['z'] = points[..., 0], points[..., 1], points[..., 2]
    if colors is not None:
        cloud['rgb'] = colors
    fields = [classes.point_field(name=n, offset=4 * i, datatype=classes.point_field.FLOAT32,
                                  count=1) for i, n in enumerate(names)]
    step = 4 * len(names)
    return classes.point_cloud2(
        header=header_message(classes, header), height=height, width=width, fields=fields,
        is_bigendian=sys.byteorder == 'big', point_step=step, row_step=step * width,
        data=classes.uint8_array(cloud.tobytes()), is_dense=False)


def build_output_messages(result: ProcessingResult, classes: MessageClasses,
                          outputs: Optional[Iterable[Output]] = None) -> Dict[Output, Any]:
    """Return {:class:`~.topics.Output`: message} of ``result`` (or of ``outputs`` only)."""
    chosen = result.outputs if outputs is None else result.outputs & frozenset(outputs)
    header = result.header
    builders = {
        Output.DISPARITY: lambda: disparity_message(classes, result),
        Output.UNCERTAINTY: lambda: image_message(classes, header, result.uncertainty,
                                                  '32FC1'),
        Output.DEPTH: lambda: image_message(classes, header, result.depth, '32FC1'),
        Output.DEPTH_INFO: lambda: camera_info_message(classes, header, result.left_info),
        Output.DEPTH_FILTERED: lambda: image_message(classes, header, result.depth_filtered,
                                                     '32FC1'),
        Output.DEPTH_FILTERED_INFO: lambda: camera_info_message(classes, header,
                                                                result.left_info),
        Output.POINTS: lambda: point_cloud_message(classes, header, result.points,
                                                   result.colors),
    }
    return {out: build() for out, build in builders.items() if out in chosen}
