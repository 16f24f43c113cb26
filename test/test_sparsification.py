"""The sparsification curve and its AUC against hand-computed cases."""

from dr_stereo_ros import sparsification as metrics
import numpy as np
import pytest


def test_sparsification_curve_by_hand():
    is_error = np.array([True, False, True, False])
    good_order = np.array([0.9, 0.1, 0.8, 0.2])
    fractions, rates = metrics.sparsification_curve(is_error, good_order, steps=2)
    np.testing.assert_allclose(fractions, [0.0, 0.5])
    np.testing.assert_allclose(rates, [0.5, 0.0])
    assert metrics.sparsification_auc(is_error, good_order, steps=2) == pytest.approx(0.25)
    assert metrics.sparsification_auc(is_error, -good_order, steps=2) == pytest.approx(0.75)
    # Ties are removed in random order in expectation: a constant score is flat.
    assert metrics.sparsification_auc(is_error, np.zeros(4), steps=2) == pytest.approx(0.5)
    # Four steps: remove 0, 1, 2, 3 pixels; one tie group {0.9, 0.9} holds an error
    # and a non-error, so removing one of them removes half an error.
    score = np.array([0.9, 0.9, 0.5, 0.1])
    _, rates = metrics.sparsification_curve(is_error, score, steps=4)
    np.testing.assert_allclose(rates, [0.5, 1.5 / 3, 0.5, 0.0])


def test_random_uncertainty_auc_is_close_to_the_error_rate():
    rng = np.random.default_rng(1)
    is_error = rng.random(20000) < 0.3
    auc = metrics.sparsification_auc(is_error, rng.random(20000), steps=20)
    assert auc == pytest.approx(is_error.mean(), abs=0.01)
    oracle = metrics.sparsification_auc(is_error, is_error.astype(float), steps=20)
    assert oracle < 0.5 * auc


def test_sparsification_curve_refuses_bad_input():
    with pytest.raises(ValueError, match='non-empty'):
        metrics.sparsification_curve([], [], 2)
    with pytest.raises(ValueError, match='non-empty'):
        metrics.sparsification_curve([True, False], [0.1], 2)
    with pytest.raises(ValueError, match='steps must be >= 1'):
        metrics.sparsification_curve([True], [0.1], 0)
