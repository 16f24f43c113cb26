"""
Evaluation: metrics, the SGBM baseline, calibration of the uncertainty.

The pairs it scores (the held-out Motorcycle pair, datasets, the synthetic validation
set) come from :mod:`dr_stereo_ros.data`; the commands that run it, ``dr-stereo-eval``
and ``dr-stereo-calibrate``, are in :mod:`dr_stereo_ros.commands`.
"""

from .evaluate import evaluate_pairs
from .metrics import (bad_pixel_rate, d1_error, density, disparity_metrics, endpoint_error,
                      uncertainty_metrics)
from .sgbm import SGBMBaseline, SGBMConfig

__all__ = [
    'bad_pixel_rate', 'd1_error', 'density', 'disparity_metrics', 'endpoint_error',
    'evaluate_pairs', 'SGBMBaseline', 'SGBMConfig', 'uncertainty_metrics',
]
