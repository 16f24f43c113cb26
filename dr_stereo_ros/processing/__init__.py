"""The ROS-free processing core shared by the node and bag replay."""

from .errors import InputError, Issue, Reason
from .loading import create_estimator, ModelSettings
from .messages import (build_output_messages, decode_image, DecodedImage, encode_compressed,
                       HeaderData, image_fields, MessageClasses, stereo_calibration)
from .parameters import (load_parameters_file, PARAMETERS, ParameterSpec,
                         settings_from_parameters, StereoConfig)
from .pipeline import ReasonCounter, WindowStats
from .processor import (ALL_OUTPUTS, gate_by_uncertainty, GateMode, Output, ProcessingResult,
                        ProcessingSettings, StereoProcessor)
from .sync import Slot, StereoSynchronizer, SyncedSet, SyncSettings, SyncStats
# Part of this package's public API (docs/api.md), defined in the geometry layer.
from ..geometry import depth_from_disparity, points_from_depth, StereoCalibration

__all__ = [
    'ALL_OUTPUTS', 'DecodedImage', 'GateMode', 'HeaderData', 'InputError', 'Issue',
    'MessageClasses',
    'ModelSettings', 'Output', 'PARAMETERS', 'ParameterSpec', 'ProcessingResult',
    'ProcessingSettings', 'Reason', 'ReasonCounter', 'Slot', 'StereoCalibration',
    'StereoConfig', 'StereoProcessor', 'StereoSynchronizer', 'SyncSettings', 'SyncStats',
    'SyncedSet', 'WindowStats', 'build_output_messages', 'create_estimator',
    'decode_image', 'depth_from_disparity', 'encode_compressed', 'gate_by_uncertainty',
    'image_fields', 'load_parameters_file', 'points_from_depth', 'settings_from_parameters',
    'stereo_calibration',
]
