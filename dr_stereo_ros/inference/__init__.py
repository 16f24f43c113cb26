"""Inference API: ``StereoEstimator`` and its ``StereoResult``."""

from .estimator import BUNDLED_WEIGHTS, StereoEstimator, StereoResult

__all__ = ['BUNDLED_WEIGHTS', 'StereoEstimator', 'StereoResult']
