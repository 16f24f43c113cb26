"""error_rate_gate / error_rate_threshold on hand-made arrays."""

import math

from dr_stereo_ros.inference import error_rate_gate, error_rate_threshold
import numpy as np
import pytest


def test_keeps_the_largest_most_certain_prefix_within_the_rate():
    u = np.array([[0.5, 0.0, 0.1], [0.2, 0.04, 0.9]], np.float32)
    # Sorted: 0, .04, .1, .2, .5, .9 -> running means 0, .02, .047, .085, .168, ...
    np.testing.assert_array_equal(error_rate_gate(u, 0.09),
                                  [[False, True, True], [True, True, False]])
    assert error_rate_threshold(u, 0.09) == pytest.approx(0.2)
    np.testing.assert_array_equal(error_rate_gate(u, 0.02), u <= 0.04)  # mean exactly .02
    assert error_rate_gate(u, 0.019).sum() == 1


def test_ties_are_kept_or_dropped_together():
    u = np.array([0.0, 0.1, 0.1, 0.1, 0.3])
    # Keeping one 0.1 gives mean .05, all three .075: cut only between runs.
    np.testing.assert_array_equal(error_rate_gate(u, 0.06), [True, False, False, False, False])
    np.testing.assert_array_equal(error_rate_gate(u, 0.075), [True, True, True, True, False])


def test_nan_is_never_kept_and_does_not_count():
    u = np.array([np.nan, 0.02, 0.04, np.nan])
    np.testing.assert_array_equal(error_rate_gate(u, 0.03), [False, True, True, False])
    assert error_rate_threshold(np.full(3, np.nan), 0.5) == -math.inf
    assert not error_rate_gate(np.full((2, 2), np.nan), 1.0).any()
    assert not error_rate_gate(np.zeros((0, 4)), 0.5).any()


def test_all_certain_all_uncertain_and_the_extreme_targets():
    certain = np.zeros((3, 4), np.float32)
    assert error_rate_gate(certain, 0.0).all()
    doubtful = np.full((3, 4), 0.8, np.float32)
    assert not error_rate_gate(doubtful, 0.05).any()
    assert error_rate_gate(doubtful, 0.8).all()
    mixed = np.array([0.0, 0.0, 1e-3, 0.7, 1.0])
    np.testing.assert_array_equal(error_rate_gate(mixed, 0.0), [True, True, False, False, False])
    assert error_rate_gate(mixed, 1.0).all()
    for bad in (-0.01, 1.01, math.nan):
        with pytest.raises(ValueError, match='max_error_rate'):
            error_rate_gate(mixed, bad)


def test_matches_a_brute_force_search_on_random_frames():
    rng = np.random.default_rng(3)
    for trial in range(20):
        u = np.round(rng.beta(0.5, 3.0, size=200), 2)  # rounding makes ties
        target = float(rng.uniform(0.0, 0.3))
        kept = error_rate_gate(u, target)
        order = np.sort(u)
        best = max((k for k in range(u.size + 1)
                    if (k == 0 or order[:k].mean() <= target + 1e-12)
                    and (k == u.size or k == 0 or order[k] != order[k - 1])), default=0)
        assert kept.sum() == best, trial
