"""Tests of SetPipeline: one synchronised set to one typed outcome."""

from types import MappingProxyType, SimpleNamespace

from dr_stereo_ros.inference import StereoResult
from dr_stereo_ros.processing import MessageClasses, Output, ProcessingSettings, Reason, \
    StereoProcessor, SyncedSet
from dr_stereo_ros.processing.pipeline import SetPipeline
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores
from stereo_messages import camera_info, image_msg, motorcycle_infos, textured_pair

CLASSES = MessageClasses.from_typestore(get_typestore(Stores.ROS2_JAZZY))
H, W = 12, 40
STAMP = 7_000_000_123


class RampEstimator:
    """Disparity 0..20 px across, uncertainty 0..1 down; or raise ``error``."""

    def __init__(self, error=None):
        """Keep the error to raise, if any."""
        self.config = SimpleNamespace(max_disp=192)
        self.iterations, self.downscale = None, 1.0
        self.error = error

    def estimate(self, left, right):
        """Return the ramps."""
        if self.error is not None:
            raise self.error
        disparity = np.tile(np.linspace(0, 20, W, dtype=np.float32), (H, 1))
        uncertainty = np.tile(np.linspace(0, 1, H, dtype=np.float32)[:, None], (1, W))
        return StereoResult(disparity, uncertainty, {})


def synced(infos=True, left_width=W):
    """Return a SyncedSet of rosbags messages."""
    left, right = textured_pair(H, W)
    lm = image_msg(CLASSES, left[:, :left_width], 'rgb8', STAMP, 'left_optical')
    rm = image_msg(CLASSES, right, 'rgb8', STAMP, 'right_optical')
    li, ri = motorcycle_infos(CLASSES, H, W, STAMP) if infos else (None, None)
    return SyncedSet(lm, rm, li, ri, STAMP)


def pipeline(error=None, **settings):
    """Return a pipeline over a RampEstimator."""
    return SetPipeline(StereoProcessor(RampEstimator(error), ProcessingSettings(**settings)),
                       CLASSES)


def test_a_good_set_gives_the_messages_of_the_wanted_outputs():
    """Messages, result, timings; only the outputs asked for are built."""
    outcome = pipeline().run(synced(), {Output.DISPARITY, Output.DEPTH})
    assert outcome.published and outcome.skip is None and outcome.issues == ()
    assert set(outcome.messages) == {Output.DISPARITY, Output.DEPTH}
    assert isinstance(outcome.messages, MappingProxyType)
    depth = outcome.messages[Output.DEPTH]
    assert (depth.height, depth.width, depth.encoding) == (H, W, '32FC1')
    assert depth.header.stamp.nanosec == 123 and outcome.stamp_ns == STAMP
    np.testing.assert_allclose(outcome.messages[Output.DISPARITY].f, outcome.result.focal_length)
    assert set(outcome.timings) == {'decode', 'network', 'depth', 'messages', 'total'}
    assert outcome.timings['total'] >= outcome.timings['network'] >= 0
    with pytest.raises(AttributeError):
        outcome.skip = Reason.FX_ZERO


def test_no_outputs_skips_without_processing():
    """No output wanted: NO_SUBSCRIBERS, the network never runs."""
    outcome = pipeline(error=AssertionError('must not run')).run(synced(), ())
    assert outcome.skip is Reason.NO_SUBSCRIBERS and not outcome.messages
    assert outcome.result is None and outcome.error is None


def test_bad_input_is_a_skip_with_its_reason():
    """An InputError becomes the skip reason and its message the detail."""
    outcome = pipeline().run(synced(left_width=W - 2))
    assert outcome.skip is Reason.SIZE_MISMATCH
    assert outcome.detail == 'left image is 38x12 but right image is 40x12'
    assert not outcome.published and outcome.error is None and 'total' in outcome.timings


def test_missing_calibration_is_an_issue_or_nothing_to_publish():
    """Without CameraInfos: uncertainty is published with an issue; depth alone is not."""
    outcome = pipeline().run(synced(infos=False))
    assert set(outcome.messages) == {Output.UNCERTAINTY}
    assert [i.reason for i in outcome.issues] == [Reason.CAMERA_INFO_MISSING]
    outcome = pipeline().run(synced(infos=False), {Output.DEPTH})
    assert outcome.skip is Reason.NOTHING_TO_PUBLISH
    assert [i.reason for i in outcome.issues] == [Reason.CAMERA_INFO_MISSING]


def test_an_unexpected_error_is_a_processing_error_skip():
    """A RuntimeError in the network is caught, kept (with its traceback) and described."""
    outcome = pipeline(error=RuntimeError('out of memory')).run(synced())
    assert outcome.skip is Reason.PROCESSING_ERROR
    assert outcome.detail == 'unexpected RuntimeError: out of memory'
    assert outcome.error.__traceback__ is not None


def test_zero_baseline_camera_info():
    """A right CameraInfo without a baseline is an issue, uncertainty still published."""
    li, _ = motorcycle_infos(CLASSES, H, W, STAMP)
    ri = camera_info(CLASSES, H, W, stamp_ns=STAMP)
    s = synced()
    outcome = pipeline().run(SyncedSet(s.left, s.right, li, ri, STAMP))
    assert [i.reason for i in outcome.issues] == [Reason.ZERO_BASELINE]
    assert set(outcome.messages) == {Output.UNCERTAINTY}
