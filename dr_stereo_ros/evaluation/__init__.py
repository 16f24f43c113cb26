"""Evaluation: metrics, the SGBM baseline, calibration of the uncertainty."""

from .evaluate import evaluate_pairs
from .metrics import (bad_pixel_rate, d1_error, density, disparity_metrics, endpoint_error,
                      uncertainty_metrics)
from .sgbm import SGBMBaseline, SGBMConfig

__all__ = [
    'bad_pixel_rate', 'd1_error', 'density', 'disparity_metrics', 'endpoint_error',
    'evaluate_pairs', 'SGBMBaseline', 'SGBMConfig', 'uncertainty_metrics',
]
