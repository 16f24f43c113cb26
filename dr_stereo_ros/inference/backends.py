"""Runtimes the network can run in: PyTorch, ONNX Runtime and OpenVINO (cached exports)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Callable, Optional, Tuple, Union

import numpy as np

from .devices import Precision

#: ONNX Runtime providers tried in this order, when installed (the CPU one comes last).
ORT_GPU_PROVIDERS = ('TensorrtExecutionProvider', 'CUDAExecutionProvider')

#: (left, right) float32 NCHW arrays -> (disparity, uncertainty) arrays.
Runner = Callable[[np.ndarray, np.ndarray], Tuple[np.ndarray, np.ndarray]]


class Backend(Enum):
    """Where the network runs."""

    TORCH = 'torch'
    ONNXRUNTIME = 'onnxruntime'
    OPENVINO = 'openvino'

    @classmethod
    def parse(cls, value: Union['Backend', str]) -> 'Backend':
        """Return the backend ``value`` names (an enum member or its value)."""
        if isinstance(value, cls):
            return value
        try:
            return cls(value)
        except ValueError:
            choices = ', '.join(b.value for b in cls)
            msg = f'unknown backend {value!r}; choose one of {choices}'
            raise ValueError(msg) from None


BACKENDS: Tuple[str, ...] = tuple(b.value for b in Backend)
#: Precisions only an exported backend runs (OpenVINO's int8).
EXPORTED_PRECISIONS: Tuple[str, ...] = (Precision.INT8.value,)


def backend_precision(backend: Backend, precision: str) -> str:
    """Return 'fp32' (also for 'auto') or OpenVINO's 'int8'; ValueError for others."""
    allowed = ('auto', 'fp32', 'int8') if backend is Backend.OPENVINO else ('auto', 'fp32')
    if precision not in allowed:
        msg = (f'backend {backend.value!r} runs precision {", ".join(allowed[1:])} '
               f'(or auto), not {precision!r}; use backend torch for bf16/fp16')
        raise ValueError(msg)
    return 'fp32' if precision == 'auto' else str(precision)


def onnxruntime_runner(path: Path, threads: Optional[int] = None) -> Runner:
    """Return a runner of the ONNX file in ONNX Runtime (TensorRT/CUDA providers when present)."""
    ort = _import('onnxruntime', 'the onnxruntime backend')
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    if threads:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    available = ort.get_available_providers()
    providers = [p for p in ORT_GPU_PROVIDERS if p in available] + ['CPUExecutionProvider']
    session = ort.InferenceSession(str(path), options, providers=providers)

    def run(left: np.ndarray, right: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        disparity, uncertainty = session.run(None, {'left': left, 'right': right})
        return disparity, uncertainty

    run.providers = session.get_providers()  # type: ignore[attr-defined]
    return run


def openvino_runner(path: Path, threads: Optional[int] = None) -> Runner:
    """Return an fp32 runner of an ONNX file or OpenVINO IR on OpenVINO's CPU plugin."""
    ov = _import('openvino', 'the openvino backend')
    core = ov.Core()
    config = {'INFERENCE_PRECISION_HINT': 'f32', 'PERFORMANCE_HINT': 'LATENCY'}
    if threads:
        config['INFERENCE_NUM_THREADS'] = str(threads)
    compiled = core.compile_model(core.read_model(str(path)), 'CPU', config)
    request = compiled.create_infer_request()

    def run(left: np.ndarray, right: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        results = request.infer({'left': left, 'right': right})
        return (np.asarray(results[compiled.output('disparity')]),
                np.asarray(results[compiled.output('uncertainty')]))

    return run


def _import(name: str, what: str):
    try:
        return __import__(name)
    except ImportError as exc:
        msg = f'{what} needs the {name!r} package (pinned in requirements.txt): {exc}'
        raise ImportError(msg) from exc
