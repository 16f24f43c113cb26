"""Inference API: ``StereoEstimator``, its ``StereoResult``, the error-rate gate, ``Weights``."""

from .calibration import CalibrationError, UncertaintyCalibration
from .estimator import StereoEstimator, StereoResult
from .gating import error_rate_gate, error_rate_threshold
from .tone_correction import ToneCorrection, ToneCorrectionError
from .weights import BUNDLED_WEIGHTS, Weights, WeightsInfo, WeightsMetrics

__all__ = ['BUNDLED_WEIGHTS', 'CalibrationError', 'StereoEstimator', 'StereoResult',
           'ToneCorrection', 'ToneCorrectionError', 'UncertaintyCalibration', 'Weights',
           'WeightsInfo', 'WeightsMetrics', 'error_rate_gate', 'error_rate_threshold']
