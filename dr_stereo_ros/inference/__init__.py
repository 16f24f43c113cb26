"""Inference API: ``StereoEstimator``, its ``StereoResult`` and the error-rate gate."""

from .calibration import CalibrationError, UncertaintyCalibration
from .estimator import BUNDLED_WEIGHTS, StereoEstimator, StereoResult
from .gating import error_rate_gate, error_rate_threshold

__all__ = ['BUNDLED_WEIGHTS', 'CalibrationError', 'StereoEstimator', 'StereoResult',
           'UncertaintyCalibration', 'error_rate_gate', 'error_rate_threshold']
