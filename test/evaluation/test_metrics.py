"""Metrics against hand-computed tiny cases."""

import math

from dr_stereo_ros.evaluation import metrics
import numpy as np
import pytest

# Errors 0, 0.5, 3 and a hole; one pixel without ground truth (inf).
PRED = np.array([[1.0, 2.0, 3.0, np.nan, 5.0]])
GT = np.array([[1.0, 2.5, 6.0, 4.0, np.inf]])


def test_threshold_metrics_count_holes_as_errors():
    assert metrics.bad_pixel_rate(PRED, GT, 1.0) == pytest.approx(0.5)
    assert metrics.bad_pixel_rate(PRED, GT, 2.0) == pytest.approx(0.5)
    # |3 - 6| = 3 is not > 3: only the hole is bad at tau = 3.
    assert metrics.bad_pixel_rate(PRED, GT, 3.0) == pytest.approx(0.25)
    assert metrics.d1_error(PRED, GT) == pytest.approx(0.25)
    assert metrics.density(PRED, GT) == pytest.approx(0.75)
    # The hole contributes |gt| = 4: (0 + 0.5 + 3 + 4) / 4.
    assert metrics.endpoint_error(PRED, GT) == pytest.approx(1.875)


def test_infinite_prediction_is_a_hole_too():
    pred = np.array([[np.inf, -np.inf, 2.0]])
    gt = np.array([[1.0, 1.0, 2.0]])
    assert metrics.bad_pixel_rate(pred, gt, 100.0) == pytest.approx(2 / 3)
    assert metrics.density(pred, gt) == pytest.approx(1 / 3)


def test_d1_needs_both_absolute_and_relative_error():
    pred = np.array([[104.0, 1.0, 20.0]])
    gt = np.array([[100.0, 5.0, 23.5]])
    # 4 px on 100 is 4 % (< 5 %): not D1; 4 px on 5 is D1; 3.5 px on 23.5 is D1.
    assert metrics.d1_error(pred, gt) == pytest.approx(2 / 3)


def test_valid_mask_restricts_the_ground_truth():
    valid = np.array([[True, True, False, False, True]])
    assert metrics.bad_pixel_rate(PRED, GT, 1.0, valid) == pytest.approx(0.0)
    assert metrics.endpoint_error(PRED, GT, valid) == pytest.approx(0.25)
    with pytest.raises(ValueError, match='no pixel'):
        metrics.endpoint_error(PRED, GT, np.zeros_like(valid))
    with pytest.raises(ValueError, match='shape'):
        metrics.endpoint_error(PRED[:, :3], GT)


def test_disparity_metrics_dict_matches_the_single_functions():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 50, (8, 9))
    pred = gt + rng.normal(0, 2.5, gt.shape)
    pred[0, :3] = np.nan
    out = metrics.disparity_metrics(pred, gt)
    assert out['epe'] == pytest.approx(metrics.endpoint_error(pred, gt))
    for tau in (1, 2, 3):
        assert out[f'bad{tau}'] == pytest.approx(metrics.bad_pixel_rate(pred, gt, tau))
    assert out['d1'] == pytest.approx(metrics.d1_error(pred, gt))
    assert out['density'] == pytest.approx(1 - 3 / 72)


def test_uncertainty_metrics_oracle_random_and_pue():
    pred = np.array([[0.0, 0.0, 0.0, np.nan]])
    gt = np.array([[0.0, 5.0, 1.0, 2.0]])  # errors 0, 5, 1, hole
    unc = np.array([[0.0, 1.0, 0.5, 0.8]])
    out = metrics.uncertainty_metrics(pred, gt, unc, threshold=2.0, steps=4)
    # Errors: pixels 1 and 3 (rate 0.5). Uncertainty order 1, 3, 2, 0 is perfect.
    assert out['random_auc'] == pytest.approx(0.5)
    oracle = (0.5 + 1 / 3 + 0.0 + 0.0) / 4
    assert out['oracle_auc'] == pytest.approx(oracle)
    assert out['auc'] == pytest.approx(oracle)

    def sig(z):
        return 1 / (1 + math.exp(-z))

    expected_pue = (abs(0 - sig(-3)) + abs(1 - sig(1.5 * 5 - 3)) + abs(0.5 - sig(1.5 - 3))
                    + abs(0.8 - 1.0)) / 4
    assert out['pue'] == pytest.approx(expected_pue)


def test_gating_table_by_hand():
    """What depth_filtered keeps at each threshold, and its error among those pixels."""
    pred = np.array([[0.0, 0.0, 0.0, np.nan, 4.0, 9.0]])
    gt = np.array([[0.0, 5.0, 1.0, 2.0, 4.5, np.nan]])  # errors 0, 5, 1, hole, 0.5, no GT
    unc = np.array([[0.05, 0.6, 0.3, np.nan, 0.3, 0.0]])
    rows = metrics.gating_table(pred, gt, unc, thresholds=(0.0, 0.3, 0.6, 1.0))
    assert [r['threshold'] for r in rows] == [0.0, 0.3, 0.6, 1.0]
    # 5 valid-GT pixels; the NaN uncertainty (the hole) is never kept.
    assert [r['kept'] for r in rows] == pytest.approx([0.0, 0.6, 0.8, 0.8])
    assert rows[0]['bad'] is None and rows[0]['epe'] is None
    assert rows[1]['bad'] == 0.0 and rows[1]['epe'] == pytest.approx(1.5 / 3)
    assert rows[2]['bad'] == pytest.approx(0.25) and rows[2]['epe'] == pytest.approx(6.5 / 4)
    # A kept hole is an error and adds |gt| to the EPE.
    unc[0, 3] = 0.9
    last = metrics.gating_table(pred, gt, unc, thresholds=(1.0,))[0]
    assert last['kept'] == 1.0 and last['bad'] == pytest.approx(0.4)
    assert last['epe'] == pytest.approx(8.5 / 5)
    with pytest.raises(ValueError, match='uncertainty shape'):
        metrics.gating_table(pred, gt, unc[:, :3])


def test_ground_truth_uncertainty_is_one_half_at_two_pixels():
    u = metrics.ground_truth_uncertainty(np.array([2.0, 0.0, np.inf]))
    np.testing.assert_allclose(u, [0.5, 1 / (1 + math.exp(3.0)), 1.0])


def test_nan_uncertainty_ranks_first_and_counts_as_the_worst_pue():
    # NaN is removed first: with it on the error pixel, the curve drops to 0 at once.
    _, rates = metrics.sparsification_curve([True, False], [np.nan, 0.9], 2)
    np.testing.assert_allclose(rates, [0.5, 0.0])
    _, rates = metrics.sparsification_curve([False, True], [np.nan, 0.9], 2)
    np.testing.assert_allclose(rates, [0.5, 1.0])
    pred = np.array([[1.0, 5.0]])
    gt = np.array([[1.0, 1.0]])
    scores = metrics.uncertainty_metrics(pred, gt, np.array([[0.0, np.nan]]), steps=2)
    u_gt_exact = 1.0 / (1.0 + math.exp(3.0))  # error 0: sigmoid(-3)
    assert scores['pue'] == pytest.approx((u_gt_exact + 1.0) / 2)
    assert scores['auc'] == pytest.approx(0.25)  # [0.5, 0.0]: the NaN pixel is the error


def test_reliability_bins_and_ece_on_a_hand_made_case():
    p = np.array([0.1] * 5 + [0.5] * 5)
    bad = np.array([0, 0, 0, 0, 1] + [1, 1, 0, 0, 0], bool)  # observed .2 and .4
    rows = metrics.reliability_bins(p, bad, bins=2)
    assert [r['count'] for r in rows] == [5, 5]
    assert [r['observed'] for r in rows] == pytest.approx([0.2, 0.4])
    assert metrics.expected_calibration_error(p, bad, bins=2) == pytest.approx(0.1)
    assert metrics.expected_calibration_error(bad.astype(float), bad) == 0.0
    with pytest.raises(ValueError, match='as many'):
        metrics.reliability_bins(p, bad[:3])


def test_risk_coverage_model_oracle_and_random():
    bad = np.array([1, 0, 0, 1], bool)
    curves = metrics.risk_coverage(bad, np.array([0.9, 0.1, 0.2, np.nan]), steps=4)
    assert curves['coverage'] == [0.25, 0.5, 0.75, 1.0]
    assert curves['model'] == pytest.approx([0, 0, 1 / 3, 0.5])
    assert curves['oracle'] == pytest.approx([0, 0, 1 / 3, 0.5])
    assert curves['random'] == [0.5] * 4
    worst = metrics.risk_coverage(bad, np.array([0.0, 1.0, 1.0, 0.0]), steps=2)['model']
    assert worst == pytest.approx([1.0, 0.5])
