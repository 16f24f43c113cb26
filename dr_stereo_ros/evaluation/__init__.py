"""
Evaluation: metrics, the SGBM baseline, the held-out Motorcycle pair, ``dr-stereo-eval``.

The CLI (``cli``) and the pair sources (``sources``, which read training datasets)
are not imported here, so that the training package can import the pair types.
"""

from .evaluate import evaluate_pairs
from .metrics import (bad_pixel_rate, d1_error, density, disparity_metrics, endpoint_error,
                      uncertainty_metrics)
from .motorcycle import load_motorcycle, MOTORCYCLE_CALIBRATION
from .pairs import StereoCalibration, StereoPairWithGT
from .sgbm import SGBMBaseline, SGBMConfig

__all__ = [
    'bad_pixel_rate', 'd1_error', 'density', 'disparity_metrics', 'endpoint_error',
    'evaluate_pairs', 'load_motorcycle', 'MOTORCYCLE_CALIBRATION', 'SGBMBaseline',
    'SGBMConfig', 'StereoCalibration', 'StereoPairWithGT', 'uncertainty_metrics',
]
