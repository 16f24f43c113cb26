"""Tests of the per-set pipeline: SetPipeline's outcomes, PipelineStats and its counters."""

import math
from types import MappingProxyType, SimpleNamespace

from dr_stereo_ros.inference import StereoResult
from dr_stereo_ros.processing import (MessageClasses, Output, ProcessingSettings, Reason, Slot,
                                      StereoProcessor, SyncedSet, SyncStats)
from dr_stereo_ros.processing.errors import Issue
from dr_stereo_ros.processing.pipeline import (LogLine, PipelineStats, ReasonCounter, SetCounts,
                                               SetOutcome, SetPipeline, WindowStats)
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


def test_reason_counter_throttles_per_reason_and_reports_what_it_suppressed():
    counter = ReasonCounter(['size_mismatch', 'fx_zero'], throttle_seconds=5.0)
    assert counter.counts() == {'size_mismatch': 0, 'fx_zero': 0}
    assert counter.record('size_mismatch', 0.0) == 0      # first: log, nothing suppressed
    assert counter.record('size_mismatch', 1.0) is None   # within 5 s: suppressed
    assert counter.record('size_mismatch', 4.9) is None
    assert counter.record('fx_zero', 2.0) == 0            # throttled per reason
    assert counter.record('size_mismatch', 6.0) == 2      # log, with the 2 suppressed
    assert counter.record('size_mismatch', 7.0) is None
    assert counter.record('size_mismatch', 11.0) == 1
    assert counter.counts() == {'size_mismatch': 6, 'fx_zero': 1}
    assert counter.total() == 7
    counter.record('processing_error', 0.0)  # an unlisted reason is counted too
    assert counter.counts()['processing_error'] == 1


def test_window_stats_rate_mean_and_maximum_over_the_window():
    stats = WindowStats(window_seconds=5.0)
    assert stats.rate(0.0) == 0.0
    assert math.isnan(stats.mean(0.0)) and math.isnan(stats.maximum(0.0))
    for t in range(5):                # events at 0, 1, 2, 3, 4 s, values 0..4
        stats.add(float(t), value=float(t))
    assert stats.rate(4.0) == pytest.approx(5 / 4)      # since the first event
    assert stats.mean(4.0) == pytest.approx(2.0)
    assert stats.maximum(4.0) == 4.0
    # At 8 s the window holds 3 and 4 only (events older than 5 s are dropped).
    assert stats.rate(8.0) == pytest.approx(2 / 5)
    assert stats.mean(8.0) == pytest.approx(3.5)
    assert stats.maximum(8.0) == 4.0
    assert stats.count == 5                              # the lifetime count stays
    assert stats.rate(20.0) == 0.0 and math.isnan(stats.mean(20.0))


def test_window_stats_count_in_window_and_last_event():
    stats = WindowStats(window_seconds=5.0)
    assert stats.last() is None and stats.count_in_window(0.0) == 0
    stats.add(1.0)
    stats.add(3.0)
    assert stats.last() == 3.0
    assert stats.count_in_window(4.0) == 2
    assert stats.count_in_window(7.0) == 1   # 1.0 left the window
    assert stats.count_in_window(9.0) == 0 and stats.last() == 3.0


def published(network_ms=10.0, total_ms=40.0, kept=0.25):
    """Return the outcome of a published set whose gate kept ``kept``."""
    result = SimpleNamespace(kept_fraction=kept, gate_threshold=0.3)
    return SetOutcome(1, MappingProxyType({'depth': object()}), result,
                      timings=MappingProxyType({'network': network_ms, 'total': total_ms}))


def test_outcomes_are_counted_by_kind_and_reason():
    """Published, skipped by reason, issues, errors; network time averaged."""
    stats = PipelineStats(clock=lambda: 0.0)
    for _ in range(3):
        stats.set_synced(0.0)
    stats.set_submitted(replaced=False)
    stats.set_submitted(replaced=True)
    lines = stats.record(published(network_ms=10.0), 0.1, latency_ms=50.0)
    assert lines == []
    stats.record(SetOutcome(2, issues=(Issue(Reason.FX_ZERO, 'fx is 0'),),
                            skip=Reason.NOTHING_TO_PUBLISH), 0.2)
    lines = stats.record(SetOutcome(3, skip=Reason.SIZE_MISMATCH, detail='38 vs 40'), 0.3)
    assert lines == [LogLine(Reason.SIZE_MISMATCH, '38 vs 40; set skipped')]
    stats.record(SetOutcome(4, skip=Reason.NO_SUBSCRIBERS), 0.4)
    stats.record(published(network_ms=30.0), 0.5)
    (line,) = stats.record(SetOutcome(5, skip=Reason.PROCESSING_ERROR, detail='boom'), 0.6)
    assert line.is_error and line.text() == 'processing failed [processing_error]: boom'
    assert stats.counts == SetCounts(sets=3, submitted=2, dropped=1, processed=2, rejected=2,
                                     no_subscribers=1, errors=1)
    assert stats.skipped() == {Reason.NOTHING_TO_PUBLISH: 1, Reason.SIZE_MISMATCH: 1,
                               Reason.NO_SUBSCRIBERS: 1, Reason.PROCESSING_ERROR: 1}
    assert stats.issues() == {Reason.FX_ZERO: 1}
    bad = stats.bad_input_counts()
    assert bad['fx_zero'] == 1 and bad['size_mismatch'] == 1 and bad['processing_error'] == 1
    assert Reason.NO_SUBSCRIBERS not in bad and bad['decode_failed'] == 0
    assert stats.network_ms_mean == 20.0 and stats.last_gate == (0.3, 0.25)


def test_log_lines_are_throttled_per_reason():
    """One line per reason per throttle period, then the number suppressed."""
    stats = PipelineStats(throttle_seconds=5.0, clock=lambda: 0.0)
    first = stats.count_skip(Reason.TIME_JUMP_BACKWARDS, message='went back', now=0.0)
    assert first == LogLine(Reason.TIME_JUMP_BACKWARDS, 'went back', 0)
    assert stats.count_skip(Reason.TIME_JUMP_BACKWARDS, message='again', now=1.0) is None
    later = stats.count_skip(Reason.TIME_JUMP_BACKWARDS, message='and again', now=6.0)
    assert later.suppressed == 1 and later.text().endswith('(+1 more since the last report)')
    assert stats.count_skip(Reason.UNMATCHED_IMAGE, 4) is None  # not bad input: no line
    assert stats.count_skip(Reason.UNMATCHED_IMAGE, 0) is None
    assert stats.skipped() == {Reason.TIME_JUMP_BACKWARDS: 3, Reason.UNMATCHED_IMAGE: 4}


def test_diagnostic_values_and_health_snapshot():
    """Rates over the window, counts, gate; bad inputs since the previous verdict."""
    stats = PipelineStats(window_seconds=5.0, clock=lambda: 0.0)
    for t in range(10):
        stats.input_received(Slot.LEFT_IMAGE, 0.5 * t)
        stats.input_received(Slot.LEFT_INFO, 0.5 * t)
        stats.input_received(Slot.RIGHT_INFO, 0.5 * t)
    stats.set_synced(1.0)
    stats.record(published(total_ms=40.0), 2.0, latency_ms=60.0)
    stats.record(SetOutcome(2, skip=Reason.DECODE_FAILED, detail='truncated'), 3.0)
    values = stats.diagnostic_values(SyncStats(sets=1, incomplete_sets=2), now=5.0)
    assert values['input_rate_hz.left/image_rect'] == '2.00'
    assert values['input_rate_hz.right/image_rect'] == '0.00'
    assert values['latency_ms.mean'] == '60.0' and values['processing_ms.mean'] == '40.0'
    assert values['sets_synced'] == '1' and values['sets_rejected'] == '1'
    assert values['sets_without_camera_info'] == '2'
    assert values['bad_input.decode_failed'] == '1' and values['gate.kept_fraction'] == '0.2500'
    assert 'bad_input.no_subscribers' not in values
    snapshot = stats.health(random_weights=False, subscribed=True, now=6.0)
    assert snapshot.bad_inputs == 1 and snapshot.processed == 1
    assert snapshot.silent_inputs == ['right/image_rect']
    (left, right) = snapshot.cameras
    assert (left.images, left.infos, right.images, right.infos) == (8, 8, 0, 8)
    assert stats.health(random_weights=False, subscribed=True, now=6.0).bad_inputs == 0


def test_before_anything_rates_are_zero_and_values_nan():
    """A fresh stats object reports zeros and NaN (no events), no cameras yet."""
    stats = PipelineStats(clock=lambda: 0.0)
    values = stats.diagnostic_values(SyncStats(), now=1.0)
    assert values['output_rate_hz'] == '0.00' and values['latency_ms.mean'] == 'nan'
    assert math.isnan(stats.last_gate[0]) and stats.network_ms_mean == 0.0
    assert stats.health(random_weights=True, subscribed=False, now=1.0).cameras == []
