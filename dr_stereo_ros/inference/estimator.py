"""``StereoEstimator``: numpy images in, disparity and uncertainty out."""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
import time
from typing import Any, Dict, Optional, Tuple, Union

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

from . import memory
from .backends import (Backend, backend_precision, onnxruntime_runner, openvino_runner,
                       Runner)
from .batch_norm_folding import fold_batch_norms
from .devices import resolve_device, resolve_precision
from .export import cached_export, ExportSpec, file_sha256, state_sha256
from .graph_fusion import (eager_subnetworks, fuse_graphs, fusion_fallbacks,
                           resolve_graph_fusion)
from .memory_format import resolve_channels_last, to_channels_last
from .tone_correction import ToneCorrection
from .uncertainty_map import UncertaintyCalibration
from .weights import Weights
from .. import ranges
from ..model import Architecture, build_network, DRStereoConfig
from ..model.checkpoint import CheckpointError, load_checkpoint
from ..model.efficientnet_lite import inline_same_padding
from ..model.pointwise_fusion import fuse_pointwise


@dataclass(frozen=True)
class StereoResult:
    """
    Output of :meth:`StereoEstimator.estimate`, at the input resolution.

    :ivar disparity: (H, W) float32 left-view disparity in px, unclamped (< 0: failed match).
    :ivar uncertainty: (H, W) float32 in [0, 1]: P(|error| > 2 px) if calibrated, else raw U.
    :ivar timings: milliseconds for 'preprocess', 'network', 'postprocess' and 'total'.
    :ivar downscale: the factor the network ran at (the memory budget may lower it).
    """

    disparity: np.ndarray
    uncertainty: np.ndarray
    timings: Dict[str, float] = field(default_factory=dict)
    downscale: float = 1.0


class StereoEstimator:
    """
    Run DR-Stereo on rectified image pairs of any size; every option: docs/api.md.

    ``None`` for ``channels_last``, ``graph_fusion`` and ``reuse_freed_memory`` means auto.

    :param checkpoint: a checkpoint file; None builds a randomly initialised ``config``.
    :param config: architecture; with a checkpoint it must match, and its run settings win.
    :param precision: 'auto' (:func:`~.devices.resolve_precision`), 'fp32', 'bf16', 'fp16'.
    :param downscale: factor in (0, 1] for the network input; outputs stay at input size.
    :param reuse_freed_memory: tune the process-wide ``malloc`` for good (:mod:`.memory`).
    :param backend: :class:`~.backends.Backend`; the ONNX ones run a cached export on the CPU.
    :param max_memory_mb: budget of one estimate in MiB (:mod:`.memory`); 0 = automatic.
    :raises ValueError: for bad settings, e.g. an ONNX backend off the CPU.
    :raises ~dr_stereo_ros.model.checkpoint.CheckpointError: for bad checkpoint metadata.
    """

    def __init__(self, checkpoint: Optional[Union[str, Path]] = None,
                 config: Optional[DRStereoConfig] = None, *, device: str = 'auto',
                 precision: str = 'auto', iterations: Optional[int] = None,
                 downscale: float = 1.0, channels_last: Optional[bool] = None,
                 graph_fusion: Optional[bool] = None,
                 reuse_freed_memory: Optional[bool] = None,
                 backend: Union[Backend, str] = Backend.TORCH,
                 cache_dir: Optional[Union[str, Path]] = None,
                 calibrate: bool = True, correct_tone: bool = True,
                 max_memory_mb: int = 0) -> None:
        """Load the network and place it on the chosen device."""
        self.metadata: Dict[str, Any] = {}
        self._backend = Backend.parse(backend)
        exported = self._backend is not Backend.TORCH
        self.device = resolve_device('cpu' if exported and device == 'auto' else device)
        if exported and self.device.type != 'cpu':
            msg = (f'backend {self._backend.value!r} runs an export of the CPU network; '
                   f"device {device!r} is for the torch backend (use 'auto' or 'cpu'; "
                   'ONNX Runtime picks its CUDA/TensorRT providers itself)')
            raise ValueError(msg)
        if reuse_freed_memory or (reuse_freed_memory is None and self.device.type == 'cpu'):
            memory.reuse_freed_memory()
        if checkpoint is not None:
            model, self.metadata = load_checkpoint(checkpoint, config=config)
        else:
            model = build_network(config or DRStereoConfig.lite())
        self.checkpoint = None if checkpoint is None else Path(checkpoint)
        try:
            stored = UncertaintyCalibration.from_metadata(self.metadata)
            tone = ToneCorrection.from_metadata(self.metadata)
        except ValueError as exc:
            msg = f'{checkpoint}: {exc}'
            raise CheckpointError(msg) from exc
        #: The map from the UEC's output to P(|e| > 2 px); None publishes it raw.
        self.calibration: Optional[UncertaintyCalibration] = stored if calibrate else None
        #: The maps applied to every pair first; None feeds the images unchanged.
        self.tone_correction: Optional[ToneCorrection] = tone if correct_tone else None
        self._precision = (backend_precision(self._backend, precision) if exported
                           else resolve_precision(precision, self.device))
        self.model = model.to(self.device).eval()
        # Inference only: BatchNorms fold into the convolutions before them.
        fold_batch_norms(self.model)
        # A fixed kernel per convolution (ONNX export needs it; no per-call kernel pad).
        inline_same_padding(self.model)
        if self._precision == 'bf16' and self.device.type == 'cpu':
            # Cast once to run the whole network in bf16; BatchNorms left stay fp32.
            self.model.to(torch.bfloat16)
            for module in self.model.modules():
                if isinstance(module, nn.modules.batchnorm._BatchNorm):
                    module.float()
        self._channels_last = (not exported
                               and resolve_channels_last(channels_last, self.device))
        if self._channels_last:
            to_channels_last(self.model)
        self._graph_fusion = (not exported and resolve_graph_fusion(
            graph_fusion, self.device, self._precision))
        if self._graph_fusion:
            fuse_graphs(self.model)  # last: graphs freeze the weights at first use
        elif not exported and self.device.type == 'cpu' and self._precision == 'fp32':
            fuse_pointwise(self.model)
        self.iterations = iterations
        self.downscale = downscale
        self.max_memory_mb = max_memory_mb
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self._weights_sha256: Optional[str] = None
        self._runner: Optional[Tuple[ExportSpec, Path, Runner]] = None

    @classmethod
    def from_pretrained(cls, weights: Weights = Weights.DEFAULT,
                        **kwargs: Any) -> 'StereoEstimator':
        """Load shipped weights (:class:`~.weights.Weights`; default: ``Weights.DEFAULT``)."""
        path = weights.info.path
        if not path.is_file():
            msg = (f'shipped weights {path} ({weights.name}) are missing; reinstall the '
                   'package or pass checkpoint=PATH')
            raise FileNotFoundError(msg)
        return cls(path, **kwargs)

    @property
    def config(self) -> DRStereoConfig:
        """Architecture of the loaded network."""
        return self.model.config

    @property
    def precision(self) -> str:
        """Numeric precision the network runs in: 'fp32', 'bf16' or 'fp16'."""
        return self._precision

    @property
    def backend(self) -> Backend:
        """Where the network runs."""
        return self._backend

    @property
    def weights_sha256(self) -> str:
        """Return the sha256 of the checkpoint file (of the weights without one)."""
        if self._weights_sha256 is None:
            self._weights_sha256 = (file_sha256(self.checkpoint) if self.checkpoint
                                    else state_sha256(self.model))
        return self._weights_sha256

    @property
    def exported_path(self) -> Optional[Path]:
        """Return the export the last estimate ran (None for the torch backend or before)."""
        return None if self._runner is None else self._runner[1]

    @property
    def channels_last(self) -> bool:
        """Whether the convolutions run in channels-last memory."""
        return self._channels_last

    @property
    def graph_fusion(self) -> bool:
        """Whether the 2-D convolution stacks run as fused oneDNN graphs."""
        return self._graph_fusion

    @property
    def iterations(self) -> int:
        """GRU updates per estimate."""
        return self._iterations

    @iterations.setter
    def iterations(self, value: Optional[int]) -> None:
        value = self.model.config.valid_iters if value is None else int(value)
        if value != getattr(self, '_iterations', None):  # an unchanged value was checked
            self._iterations = ranges.GRU_UPDATES.check(value)

    @property
    def max_memory_mb(self) -> int:
        """Return the budget setting in MiB (0 = automatic); see :attr:`memory_budget`."""
        return self._max_memory_mb

    @max_memory_mb.setter
    def max_memory_mb(self, value: int) -> None:
        if getattr(self, '_max_memory_mb', None) == int(value):
            return
        self.memory_budget = memory.resolve_budget_bytes(int(value))
        self._max_memory_mb = int(value)

    def network_plan(self, height: int, width: int) -> Tuple[float, bool]:
        """Return (downscale, fused) for a ``height x width`` pair; MemoryError if none fits."""
        mode = self._memory_mode()
        eager = memory.fitting_downscale(height, width, self.downscale, self.memory_budget,
                                         fused=False, **mode)
        if not self._graph_fusion:
            return eager, False
        try:
            fused = memory.fitting_downscale(height, width, self.downscale,
                                             self.memory_budget, fused=True, **mode)
        except MemoryError:
            return eager, False
        return (fused, True) if fused >= eager else (eager, False)

    def _memory_mode(self) -> Dict[str, object]:
        """Return the memory model's keyword arguments for this estimator."""
        config = getattr(self.model, 'config', None)
        bins = config.disparity_bins if config is not None else memory.DEFAULT_BINS
        architecture = config.architecture if config is not None else Architecture.IGEV
        return {'disparity_bins': bins, 'precision': self.precision,
                'backend': self._backend, 'architecture': architecture}

    def fusion_fallbacks(self) -> Dict[str, str]:
        """Return ``{sub-network: reason}`` for fused graphs this CPU runs eagerly."""
        return fusion_fallbacks(self.model) if self._graph_fusion else {}

    def warm_up(self, height: int, width: int) -> StereoResult:
        """Run and return one estimate on a textured pair of this size (traces graphs, exports)."""
        rng = np.random.default_rng(0)
        small = rng.integers(0, 256, (height // 4 + 2, width // 4 + 3, 3), dtype=np.uint8)
        image = np.repeat(np.repeat(small, 4, axis=0), 4, axis=1)
        left = np.ascontiguousarray(image[:height, 4:width + 4])
        right = np.ascontiguousarray(image[:height, :width])
        return self.estimate(left, right)

    @property
    def downscale(self) -> float:
        """Factor the images are resized by before the network."""
        return self._downscale

    @downscale.setter
    def downscale(self, value: float) -> None:
        value = float(value)
        if value != getattr(self, '_downscale', None):  # an unchanged value was checked
            self._downscale = ranges.DOWNSCALE.check(value)

    def estimate(self, left: np.ndarray, right: np.ndarray) -> StereoResult:
        """
        Estimate disparity and uncertainty of a rectified pair.

        :param left: (H, W, 3) uint8 RGB or (H, W) / (H, W, 1) uint8 mono.
        :param right: same shape and dtype as ``left``.
        :raises ValueError: for empty, mismatched, non-uint8 or wrongly shaped arrays.
        :raises MemoryError: when the pair fits :attr:`memory_budget` at no downscale.
        """
        t0 = time.perf_counter()
        factor, fused, (l_t, r_t), to_input = self._prepare(left, right)
        t1 = time.perf_counter()
        with nullcontext() if fused or not self._graph_fusion else eager_subnetworks(
                self.model):
            disp, unc = self._network(l_t, r_t)
        t2 = time.perf_counter()
        disparity = to_input(disp, True)
        uncertainty = np.clip(to_input(unc, False), 0.0, 1.0)
        if self.calibration is not None:
            uncertainty = self.calibration(uncertainty)
        t3 = time.perf_counter()
        timings = {'preprocess': 1e3 * (t1 - t0), 'network': 1e3 * (t2 - t1),
                   'postprocess': 1e3 * (t3 - t2), 'total': 1e3 * (t3 - t0)}
        return StereoResult(disparity, uncertainty, timings, factor)

    def estimate_stages(self, left: np.ndarray, right: np.ndarray) -> Dict[str, np.ndarray]:
        """Return ``{stage: disparity}`` at input size, as :meth:`estimate`; torch backend only."""
        if self._backend is not Backend.TORCH:
            msg = f'per-stage output needs the torch backend, not {self._backend.value!r}'
            raise ValueError(msg)
        _, _, (l_t, r_t), to_input = self._prepare(left, right)
        with torch.inference_mode(), self._autocast(), eager_subnetworks(self.model):
            out = self.model(l_t, r_t, iters=self.iterations, stages=True)
        return {name: to_input(d, True) for name, d in out.stages().items()}

    def _prepare(self, left: np.ndarray, right: np.ndarray):
        """Return (downscale, fused, padded tensors, ``to_input(map, is_disparity)``)."""
        validate_pair(left, right)
        height, width = left.shape[:2]
        factor, fused = self.network_plan(height, width)
        if self.tone_correction is not None:
            left, right = self.tone_correction.apply(left, right)
        run_size = _scaled_size(height, width, factor)
        l_t = to_network_tensor(left, run_size, self.device)
        r_t = to_network_tensor(right, run_size, self.device)
        l_t, r_t, crop = _pad_to_multiple(l_t, r_t, 32)

        def to_input(values: torch.Tensor, is_disparity: bool) -> np.ndarray:
            values = values[..., :crop[0], :crop[1]].float()
            if run_size != (height, width):
                values = F.interpolate(values, (height, width), mode='bilinear',
                                       align_corners=False)
                if is_disparity:
                    values = values * (width / run_size[1])
            return values[0, 0].cpu().numpy().astype(np.float32)

        return factor, fused, (l_t, r_t), to_input

    def _network(self, left: torch.Tensor, right: torch.Tensor
                 ) -> Tuple[torch.Tensor, torch.Tensor]:
        """Return the network's (disparity, uncertainty) for padded (1, 3, H, W) images."""
        if self._backend is Backend.TORCH:
            if self.device.type == 'cpu':
                memory.map_large_blocks(memory.maps_large_blocks(
                    left.shape[-2], left.shape[-1], **self._memory_mode()))
            with torch.inference_mode(), self._autocast():
                out = self.model(left, right, iters=self.iterations)
            if self.device.type == 'cuda':
                torch.cuda.synchronize(self.device)
            return out.disparity, out.uncertainty
        spec = ExportSpec(left.shape[-2], left.shape[-1], self.iterations)
        if self._runner is None or self._runner[0] != spec:
            self._runner = None  # free the old session before building the next
            self._runner = (spec, *self._load_runner(spec))
        # A 32-multiple image is not padded: its tensor is a permuted view of the
        # HWC image, which the runtimes need as one NCHW block.
        disparity, uncertainty = self._runner[2](np.ascontiguousarray(left.numpy()),
                                                 np.ascontiguousarray(right.numpy()))
        return torch.from_numpy(disparity), torch.from_numpy(uncertainty)

    def _load_runner(self, spec: ExportSpec) -> Tuple[Path, Runner]:
        """Export (or find in the cache) the graph at ``spec`` and open a runtime on it."""
        path = cached_export(self.model, spec, self.weights_sha256, self.cache_dir)
        threads = torch.get_num_threads()
        if self._backend is Backend.ONNXRUNTIME:
            return path, onnxruntime_runner(path, threads)
        if self._precision == 'int8':
            from .quantization import cached_int8_model  # lazy: needs nncf
            path = cached_int8_model(path)
        return path, openvino_runner(path, threads)

    def _autocast(self):
        if self.precision == 'fp32':
            return torch.autocast(self.device.type, enabled=False)
        dtype = torch.bfloat16 if self.precision == 'bf16' else torch.float16
        return torch.autocast(self.device.type, dtype=dtype)

    def describe(self) -> str:
        """One line naming the weights, device, precision and settings."""
        weights = self.checkpoint.name if self.checkpoint else 'random init'
        layout = ', channels-last' if self.channels_last else ''
        layout += ', fused graphs' if self.graph_fusion else ''
        where = (str(self.device) if self._backend is Backend.TORCH
                 else f'{self._backend.value} (cpu)')
        calibration = (self.calibration.describe() if self.calibration is not None
                       else 'raw (uncalibrated) UEC uncertainty')
        tone = (f', {self.tone_correction.describe()}' if self.tone_correction is not None
                else '')
        return (f'DR-Stereo ({weights}) on {where} {self.precision}{layout}, '
                f"{self.iterations} GRU update{'s' if self.iterations != 1 else ''}, "
                f'downscale {self.downscale:g}, {calibration}{tone}')


def _scaled_size(height: int, width: int, factor: float) -> Tuple[int, int]:
    if factor == 1.0:
        return height, width
    return max(1, int(round(height * factor))), max(1, int(round(width * factor)))


def _pad_to_multiple(left: torch.Tensor, right: torch.Tensor, multiple: int):
    """Edge-pad right/bottom to a multiple; return tensors and the crop (H, W)."""
    h, w = left.shape[-2:]
    size = (h + (-h) % multiple, w + (-w) % multiple)
    if size != (h, w):
        left, right = _edge_padded(left, size), _edge_padded(right, size)
    return left, right, (h, w)


def _edge_padded(image: torch.Tensor, size: Tuple[int, int]) -> torch.Tensor:
    """Return (B, C, h, w) ``image`` at ``size``: last row and column repeated, same layout."""
    h, w = image.shape[-2:]
    layout = (torch.channels_last if image.is_contiguous(memory_format=torch.channels_last)
              else torch.contiguous_format)
    out = torch.empty((*image.shape[:-2], *size), dtype=image.dtype, device=image.device,
                      memory_format=layout)
    out[..., :h, :w] = image
    out[..., :h, w:] = image[..., w - 1:]
    out[..., h:, :] = out[..., h - 1:h, :]
    return out


def validate_pair(left: np.ndarray, right: np.ndarray) -> None:
    """Raise ValueError unless both are non-empty, equal-shape (H, W[, 1 or 3]) uint8 arrays."""
    for name, img in (('left', left), ('right', right)):
        if not isinstance(img, np.ndarray):
            msg = f'{name} image must be a numpy array, got {type(img).__name__}'
            raise ValueError(msg)
        if img.size == 0:
            msg = f'{name} image is empty (shape {img.shape})'
            raise ValueError(msg)
        if img.dtype != np.uint8:
            msg = (f'{name} image has dtype {img.dtype}; expected uint8 (convert 16-bit '
                   'or float images to 8-bit first)')
            raise ValueError(msg)
        if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] in (1, 3))):
            msg = (f'{name} image has shape {img.shape}; expected (H, W), (H, W, 1) or '
                   '(H, W, 3)')
            raise ValueError(msg)
    if left.shape != right.shape:
        msg = f'left {left.shape} and right {right.shape} images differ in shape'
        raise ValueError(msg)


def to_network_tensor(image: np.ndarray, size: Tuple[int, int],
                      device: torch.device) -> torch.Tensor:
    """(H, W[, C]) uint8 -> (1, 3, h, w) float32 in [0, 255], resized to ``size``."""
    arr = image if image.ndim == 3 else image[..., None]
    if arr.shape[2] == 1:
        arr = np.repeat(arr, 3, axis=2)
    arr = np.ascontiguousarray(arr)
    if not arr.flags.writeable:  # e.g. a decoded message's buffer (torch warns on those)
        arr = arr.copy()
    tensor = torch.from_numpy(arr).to(device)
    tensor = tensor.permute(2, 0, 1).unsqueeze(0).float()
    if tuple(tensor.shape[-2:]) != tuple(size):
        tensor = F.interpolate(tensor, size, mode='bilinear', align_corners=False,
                               antialias=True)
    return tensor
