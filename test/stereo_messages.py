"""Helpers shared by the tests: stereo images and camera infos as messages."""

from dr_stereo_ros.processing.messages import image_fields
import numpy as np
from scipy.ndimage import gaussian_filter

# Middlebury 2014 Motorcycle at quarter resolution (bags/README.md, `motorcycle`).
MOTORCYCLE_F = 994.978
MOTORCYCLE_B = 0.193001
MOTORCYCLE_DOFFS = 31.086  # cx_r - cx_l


def textured_pair(height=64, width=96, shift=4, seed=0, colour=True):
    """Return a random-texture pair where the right view is the left shifted by ``shift``."""
    rng = np.random.default_rng(seed)
    base = rng.random((height, width + shift, 3))
    base = gaussian_filter(base, sigma=(1.2, 1.2, 0))
    base = (255 * (base - base.min()) / (base.max() - base.min())).astype(np.uint8)
    left = base[:, shift:shift + width]
    right = base[:, :width]
    if not colour:
        left, right = left[..., 1].copy(), right[..., 1].copy()
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def header(classes, stamp_ns, frame_id):
    """Return a Header of ``classes``."""
    stamp = classes.time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    return classes.header(stamp=stamp, frame_id=frame_id)


def image_msg(classes, pixels, encoding, stamp_ns=1_000_000_000, frame_id='left_optical',
              **overrides):
    """Return an Image of ``classes``; ``overrides`` replace fields (e.g. ``step``)."""
    fields = image_fields(pixels, encoding)
    fields.update(overrides)
    fields['data'] = classes.uint8_array(bytes(fields['data']))
    return classes.image(header=header(classes, stamp_ns, frame_id), **fields)


def camera_info(classes, height, width, *, fx=MOTORCYCLE_F, cx=40.0, cy=30.0, tx=0.0,
                stamp_ns=1_000_000_000, frame_id='left_optical'):
    """Return a rectified CameraInfo with P = [fx 0 cx tx; 0 fx cy 0; 0 0 1 0]."""
    p = np.array([fx, 0, cx, tx, 0, fx, cy, 0, 0, 0, 1, 0], dtype=np.float64)
    k = np.array([fx, 0, cx, 0, fx, cy, 0, 0, 1], dtype=np.float64)
    roi = classes.region_of_interest(x_offset=0, y_offset=0, height=0, width=0,
                                     do_rectify=False)
    return classes.camera_info(
        header=header(classes, stamp_ns, frame_id), height=height, width=width,
        distortion_model='plumb_bob', d=classes.float64_sequence(np.zeros(5)), k=k,
        r=np.eye(3).reshape(-1), p=p, binning_x=0, binning_y=0, roi=roi)


def motorcycle_infos(classes, height, width, stamp_ns=1_000_000_000, cx_left=40.0):
    """Return (left, right) infos with the Motorcycle f, B and cx_r - cx_l."""
    left = camera_info(classes, height, width, cx=cx_left, stamp_ns=stamp_ns,
                       frame_id='left_optical')
    right = camera_info(classes, height, width, cx=cx_left + MOTORCYCLE_DOFFS,
                        tx=-MOTORCYCLE_F * MOTORCYCLE_B, stamp_ns=stamp_ns,
                        frame_id='right_optical')
    return left, right
