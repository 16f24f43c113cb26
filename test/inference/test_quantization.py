"""
int8 quantization for OpenVINO: the synthetic calibration inputs and the cache name.

Quantizing even a 64x64 export takes minutes here (NNCF builds its graph and runs
bias correction), so the quantized model itself is measured by ``dr-stereo-bench``
(variant ``ov+int8``), not tested.
"""

from pathlib import Path

from dr_stereo_ros.inference.quantization import (calibration_inputs, CALIBRATION_SEED,
                                                  int8_path)
import numpy as np


def test_calibration_pairs_are_synthetic_network_inputs():
    """Deterministic 1x3xHxW float32 pairs in 0..255 whose views differ."""
    first = calibration_inputs(64, 96, count=2)
    again = calibration_inputs(64, 96, count=2)
    assert len(first) == 2 and set(first[0]) == {'left', 'right'}
    left = first[0]['left']
    assert left.shape == (1, 3, 64, 96) and left.dtype == np.float32
    assert 0.0 <= left.min() and left.max() <= 255.0
    assert np.array_equal(left, again[0]['left'])
    assert not np.array_equal(first[0]['left'], first[0]['right'])
    assert not np.array_equal(first[0]['left'], first[1]['left'])


def test_int8_model_is_cached_next_to_its_export_keyed_by_calibration():
    """The IR's name carries the export's, the pair count and seed, and the version."""
    path = int8_path(Path('/cache/dr_stereo_abc_64x64_it1.onnx'), count=2)
    assert path.parent == Path('/cache') and path.suffix == '.xml'
    assert path.name.startswith(f'dr_stereo_abc_64x64_it1_int8_cal2s{CALIBRATION_SEED}_q')
    assert int8_path(Path('/cache/x.onnx'), count=3) != int8_path(Path('/cache/x.onnx'))
