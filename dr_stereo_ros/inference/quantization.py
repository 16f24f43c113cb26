"""int8 post-training quantization of an ONNX export for OpenVINO's CPU plugin (NNCF)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Dict, List

import numpy as np

#: Seed of the calibration pairs (no training or validation run uses it).
CALIBRATION_SEED = 2026
#: Pairs the activation ranges are estimated on.
CALIBRATION_PAIRS = 16
#: Bump when the quantization settings change (the file name includes it).
QUANTIZATION_VERSION = 2
#: Operations left in fp32: everything but the convolutions.
FP32_TYPES = ('MatMul', 'Einsum', 'Multiply', 'Add', 'Subtract', 'Divide', 'ReduceSum',
              'ReduceMean', 'Interpolate', 'AvgPool', 'MVN', 'Concat', 'Power',
              'SquaredDifference')
#: Convolutions also left in fp32, by node name (regular expressions).
FP32_PATTERNS: tuple = ()


def calibration_inputs(height: int, width: int, count: int = CALIBRATION_PAIRS,
                       seed: int = CALIBRATION_SEED) -> List[Dict[str, np.ndarray]]:
    """Return ``count`` synthetic pairs as the network's inputs (1x3xHxW float32)."""
    from ..data.synthetic import SyntheticConfig, SyntheticStereo

    max_disparity = min(160.0, 4.0 * width)
    config = SyntheticConfig(height=height, width=width, max_disparity=max_disparity,
                             typical_max_disparity=min(100.0, max_disparity))
    dataset = SyntheticStereo(config, length=count, seed=seed)
    inputs = []
    for index in range(count):
        sample = dataset.sample(index)
        inputs.append({name: np.ascontiguousarray(
            image.transpose(2, 0, 1)[None], dtype=np.float32)
            for name, image in (('left', sample.left), ('right', sample.right))})
    return inputs


def int8_path(onnx_path: Path, count: int = CALIBRATION_PAIRS,
              seed: int = CALIBRATION_SEED) -> Path:
    """Return where the int8 IR of ``onnx_path`` is cached."""
    return onnx_path.with_name(
        f'{onnx_path.stem}_int8_cal{count}s{seed}_q{QUANTIZATION_VERSION}.xml')


def quantize_int8(onnx_path: Path, output: Path, count: int = CALIBRATION_PAIRS,
                  seed: int = CALIBRATION_SEED) -> Path:
    """
    Quantize the convolutions of ``onnx_path`` to int8 and save the IR at ``output``.

    Ranges from ``count`` synthetic pairs at the export's size; ImportError without nncf.
    """
    try:
        import nncf
        import openvino as ov
    except ImportError as exc:
        msg = f'int8 needs the nncf and openvino packages (pinned in requirements.txt): {exc}'
        raise ImportError(msg) from exc
    nncf.set_log_level(logging.WARNING)  # not one INFO line per unquantized node
    core = ov.Core()
    model = core.read_model(str(onnx_path))
    shape = model.input('left').get_shape()
    inputs = calibration_inputs(int(shape[2]), int(shape[3]), count, seed)
    ignored = nncf.IgnoredScope(types=list(FP32_TYPES), patterns=list(FP32_PATTERNS),
                                validate=False)
    quantized = nncf.quantize(model, nncf.Dataset(inputs), subset_size=count,
                              preset=nncf.QuantizationPreset.MIXED, ignored_scope=ignored,
                              fast_bias_correction=True)
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(output.stem + '.tmp.xml')
    ov.save_model(quantized, str(tmp), compress_to_fp16=False)
    tmp.with_suffix('.bin').replace(output.with_suffix('.bin'))
    tmp.replace(output)
    return output


def cached_int8_model(onnx_path: Path) -> Path:
    """Return the cached int8 IR of ``onnx_path``, quantizing it on a miss."""
    path = int8_path(onnx_path)
    if not (path.is_file() and path.with_suffix('.bin').is_file()):
        quantize_int8(onnx_path, path)
    return path
