"""Diagnostics counters, throttles and rate meters (processing.counters)."""

import math

from dr_stereo_ros.processing.counters import ReasonCounter, WindowStats
import pytest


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
