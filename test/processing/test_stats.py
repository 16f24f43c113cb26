"""Tests of PipelineStats: counters, rates, diagnostics values and the health inputs."""

import math
from types import MappingProxyType, SimpleNamespace

from dr_stereo_ros.processing import Reason, Slot, SyncStats
from dr_stereo_ros.processing.errors import Issue
from dr_stereo_ros.processing.pipeline import SetOutcome
from dr_stereo_ros.processing.stats import LogLine, PipelineStats, SetCounts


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
