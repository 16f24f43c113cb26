"""Build output messages from a :class:`~.processor.ProcessingResult` with given classes."""

from __future__ import annotations

from dataclasses import dataclass
import sys
from typing import Any, Callable, Dict, Iterable, Optional

import numpy as np

from .image_codec import image_fields
from .processor import HeaderData, Output, ProcessingResult
from ..geometry import StereoCalibration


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
