"""Inference API: ``StereoEstimator``, its ``StereoResult``, the error-rate gate, ``Weights``."""

from .estimator import StereoEstimator, StereoResult
from .tone_correction import ToneCorrection, ToneCorrectionError
from .uncertainty_map import (CalibrationError, error_rate_gate, error_rate_threshold,
                              UncertaintyCalibration)
from .weights import BUNDLED_WEIGHTS, Weights, WeightsInfo, WeightsMetrics

__all__ = ['BUNDLED_WEIGHTS', 'CalibrationError', 'StereoEstimator', 'StereoResult',
           'ToneCorrection', 'ToneCorrectionError', 'UncertaintyCalibration', 'Weights',
           'WeightsInfo', 'WeightsMetrics', 'error_rate_gate', 'error_rate_threshold']
