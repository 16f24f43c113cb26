"""Tests of the SGBM baseline."""

from dr_stereo_ros.data.motorcycle import load_motorcycle
from dr_stereo_ros.evaluation import metrics
from dr_stereo_ros.evaluation.sgbm import (disparities_for, median_runtime_ms,
                                           round_up_disparities, sgbm_disparity, SGBMBaseline,
                                           SGBMConfig)
import numpy as np
import pytest


def _shifted_pair(shift: int, height: int = 48, width: int = 160):
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (height // 4, (width + shift) // 4 + 1, 3), np.uint8)
    texture = np.kron(texture, np.ones((4, 4, 1), np.uint8))[:height]  # 4x4 blocks
    return texture[:, :width].copy(), texture[:, shift:shift + width].copy()


def test_sgbm_recovers_a_constant_shift_and_marks_the_border_invalid():
    left, right = _shifted_pair(9)
    disparity = sgbm_disparity(left, right, SGBMConfig(num_disparities=32))
    assert disparity.dtype == np.float32 and disparity.shape == left.shape[:2]
    assert np.all(np.isnan(disparity[:, :31]))  # no full search range at the left border
    inner = disparity[4:-4, 40:-4]
    assert np.mean(np.abs(inner - 9.0) < 0.5) > 0.9


def test_grayscale_and_colour_inputs_agree_on_a_gray_pair():
    left, right = _shifted_pair(5)
    gray_l, gray_r = left[..., 0], right[..., 0]
    colour = SGBMBaseline(SGBMConfig(num_disparities=16)).compute(
        np.repeat(gray_l[..., None], 3, 2), np.repeat(gray_r[..., None], 3, 2))
    mono = SGBMBaseline(SGBMConfig(num_disparities=16)).compute(gray_l, gray_r)
    ok = np.isfinite(colour) & np.isfinite(mono)
    assert ok.mean() > 0.5
    assert np.mean(np.abs(colour[ok] - mono[ok]) < 0.5) > 0.95


def test_search_range_rounding_and_choice_from_ground_truth():
    assert round_up_disparities(64) == 64
    assert round_up_disparities(65) == 80
    assert round_up_disparities(1) == 16
    assert SGBMConfig(num_disparities=100).search_range == 112
    assert disparities_for(np.array([1.0, 59.9, np.inf])) == 64
    assert disparities_for(np.array([150.0, np.nan])) == 160
    with pytest.raises(ValueError):
        SGBMConfig(block_size=4)
    with pytest.raises(ValueError):
        SGBMConfig(mode='fast')
    with pytest.raises(ValueError):
        SGBMBaseline().compute(np.zeros((8, 8), np.float32), np.zeros((8, 8), np.float32))


def test_runtime_helper_returns_positive_milliseconds():
    calls = []
    ms = median_runtime_ms(lambda: calls.append(1), repeats=3, warmup=2)
    assert len(calls) == 5 and ms >= 0.0


def test_sgbm_on_motorcycle_matches_the_documented_baseline():
    pair = load_motorcycle()
    disparity = SGBMBaseline().compute(pair.left, pair.right)
    scores = metrics.disparity_metrics(disparity, pair.disparity, pair.valid)
    # docs/performance.md: SGBM bad-2 18.7 % counting holes, density 86.8 %.
    assert 0.15 < scores['bad2'] < 0.22
    assert 0.8 < scores['density'] < 0.95
