"""Benchmark variants (``bf16+ds0.5+it6``): how a StereoEstimator is set for one timed row."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

import torch
from torch import nn

from .. import ranges
from ..inference import StereoEstimator
from ..inference.backends import Backend
from ..inference.devices import Precision, PRECISIONS, TORCH_PRECISIONS
from ..model import DRStereoConfig
from ..model.checkpoint import preset_name, read_checkpoint

#: Variants timed for a model with weights (the accuracy of each is measured too).
DEFAULT_VARIANTS = ('default', 'fp32', 'fp32+nocl', 'fp32+it16', 'bf16', 'bf16+nocl',
                    'bf16+nofuse', 'fp32+it4', 'fp32+ds0.5', 'bf16+it4', 'bf16+ds0.5',
                    'bf16+it6+ds0.5')
#: Variants timed for a random-init ``paper`` network (slow: keep the list short).
PAPER_VARIANTS = ('fp32', 'bf16', 'bf16+ds0.5')
#: Added to each preset's list by ``--compile``.
COMPILE_VARIANTS = ('fp32+compile', 'bf16+compile')
#: Added to the lite list by ``--backends``: fp32 exports and OpenVINO int8.
BACKEND_VARIANTS = ('ort', 'ov', 'ov+int8')
_BACKEND_TOKENS = {Backend.ONNXRUNTIME.value: 'ort', Backend.OPENVINO.value: 'ov'}
_TOKEN_BACKENDS = {token: name for name, token in _BACKEND_TOKENS.items()}


@dataclass(frozen=True)
class Variant:
    """
    One estimator configuration; None fields keep the estimator's defaults.

    :ivar precision: 'auto', 'fp32', 'bf16', 'fp16' (or 'int8' with OpenVINO).
    :ivar iterations: GRU updates; ``downscale``: in :data:`~dr_stereo_ros.ranges.DOWNSCALE`.
    :ivar channels_last: force on (True) or off (False); ``graph_fusion`` the same.
    :ivar compiled: wrap the network in ``torch.compile``.
    :ivar backend: 'onnxruntime' or 'openvino' (None: torch).
    :raises ValueError: for a combination the estimator would refuse.
    """

    precision: Optional[str] = None
    iterations: Optional[int] = None
    downscale: Optional[float] = None
    channels_last: Optional[bool] = None
    graph_fusion: Optional[bool] = None
    compiled: bool = False
    backend: Optional[str] = None

    def __post_init__(self) -> None:
        """Reject values the estimator would refuse, at construction."""
        if self.backend is not None:
            self._check_backend()
        elif self.precision is not None:
            Precision.parse(self.precision, TORCH_PRECISIONS)
        if self.iterations is not None:
            ranges.GRU_UPDATES.check(self.iterations)
        if self.downscale is not None:
            ranges.DOWNSCALE.check(self.downscale)
        if self.graph_fusion and self.precision in ('fp32', 'fp16'):
            msg = f'fuse needs bf16 (fused graphs are bf16 CPU only), not {self.precision}'
            raise ValueError(msg)
        if self.graph_fusion and self.compiled:
            msg = 'fuse and compile exclude each other (torch.compile cannot trace TorchScript)'
            raise ValueError(msg)

    def _check_backend(self) -> None:
        if Backend.parse(self.backend) is Backend.TORCH:
            msg = 'the torch backend is the default: leave backend None'
            raise ValueError(msg)
        if self.precision not in (None, 'fp32', 'int8') or (
                self.precision == 'int8' and self.backend != Backend.OPENVINO.value):
            msg = f'backend {self.backend} runs fp32 (openvino also int8), not {self.precision}'
            raise ValueError(msg)
        if (self.channels_last is not None or self.graph_fusion is not None
                or self.compiled):
            msg = 'cl/nocl, fuse/nofuse and compile are torch settings, not for ort/ov'
            raise ValueError(msg)

    @property
    def name(self) -> str:
        """Return the canonical spec (``parse_variant(v.name) == v``)."""
        tokens = []
        if self.backend is not None:
            tokens.append(_BACKEND_TOKENS[self.backend])
        if self.precision is not None:
            tokens.append(self.precision)
        if self.iterations is not None:
            tokens.append(f'it{self.iterations}')
        if self.downscale is not None:
            tokens.append(f'ds{self.downscale:g}')
        if self.channels_last is not None:
            tokens.append('cl' if self.channels_last else 'nocl')
        if self.graph_fusion is not None:
            tokens.append('fuse' if self.graph_fusion else 'nofuse')
        if self.compiled:
            tokens.append('compile')
        return '+'.join(tokens) or 'default'

    def estimator_kwargs(self) -> Dict[str, Any]:
        """Return the :class:`StereoEstimator` keyword arguments this variant sets."""
        kwargs: Dict[str, Any] = {}
        if self.backend is not None:
            kwargs['backend'] = self.backend
        if self.precision is not None:
            kwargs['precision'] = self.precision
        if self.iterations is not None:
            kwargs['iterations'] = self.iterations
        if self.downscale is not None:
            kwargs['downscale'] = self.downscale
        if self.channels_last is not None:
            kwargs['channels_last'] = self.channels_last
        if self.graph_fusion is not None:
            kwargs['graph_fusion'] = self.graph_fusion
        elif self.compiled:
            kwargs['graph_fusion'] = False  # torch.compile cannot trace TorchScript
        return kwargs


def parse_variant(spec: str) -> Variant:
    """
    Return the :class:`Variant` of a spec such as ``'bf16+ds0.5+it6'``.

    Tokens: ``default``, a precision, ``itN``, ``dsX``, ``cl``/``nocl``,
    ``fuse``/``nofuse``, ``compile``, ``ort``/``ov`` (``ov+int8``).

    :raises ValueError: for an unknown, repeated or malformed token.
    """
    spec = spec.strip()
    if spec == 'default':
        return Variant()
    values: Dict[str, Any] = {}
    for token in spec.split('+'):
        token = token.strip()
        if token in {p.value for p in Precision}:
            key, value = 'precision', token
        elif token in _TOKEN_BACKENDS:
            key, value = 'backend', _TOKEN_BACKENDS[token]
        elif token.startswith('it') and token[2:].isdigit():
            key, value = 'iterations', int(token[2:])
        elif token.startswith('ds'):
            key, value = 'downscale', _parse_float(token[2:], spec)
        elif token in ('cl', 'nocl'):
            key, value = 'channels_last', token == 'cl'
        elif token in ('fuse', 'nofuse'):
            key, value = 'graph_fusion', token == 'fuse'
        elif token == 'compile':
            key, value = 'compiled', True
        else:
            msg = (f'unknown token {token!r} in variant {spec!r}; use default, a precision '
                   f'{PRECISIONS} or int8, itN, dsX, cl, nocl, fuse, nofuse, compile, ort or '
                   'ov joined by +')
            raise ValueError(msg)
        if key in values:
            msg = f'variant {spec!r} sets {key} twice'
            raise ValueError(msg)
        values[key] = value
    return Variant(**values)


def parse_variants(specs: str) -> Tuple[Variant, ...]:
    """Return the variants of a comma-separated list, deduplicated; ValueError if none or bad."""
    variants: Dict[str, Variant] = {}
    for spec in specs.split(','):
        if spec.strip():
            variant = parse_variant(spec)
            variants.setdefault(variant.name, variant)
    if not variants:
        msg = f'no variant in {specs!r}'
        raise ValueError(msg)
    return tuple(variants.values())


def _parse_float(text: str, spec: str) -> float:
    try:
        return float(text)
    except ValueError as exc:
        msg = f'bad downscale {text!r} in variant {spec!r}; e.g. ds0.5'
        raise ValueError(msg) from exc


@dataclass(frozen=True)
class ModelSource:
    """
    Which network a benchmark row runs.

    :ivar checkpoint: a checkpoint file, or ``bundled`` weights; neither: a random
        initialisation seeded by ``seed``.
    """

    preset: str
    checkpoint: Optional[Path] = None
    bundled: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        """Check the preset name and that at most one weight source is given."""
        DRStereoConfig.preset(self.preset)
        if self.bundled and self.checkpoint is not None:
            msg = 'give either bundled weights or a checkpoint, not both'
            raise ValueError(msg)

    @property
    def trained(self) -> bool:
        """Return True when the network has weights (its accuracy means something)."""
        return self.bundled or self.checkpoint is not None

    @property
    def weights(self) -> str:
        """Return a short name of the weights."""
        if self.bundled:
            return 'bundled'
        if self.checkpoint is not None:
            return self.checkpoint.name
        return 'random init'


def build_estimator(source: ModelSource, variant: Variant,
                    device: Optional[str] = None) -> StereoEstimator:
    """
    Return a fresh estimator of ``source`` configured as ``variant``.

    A compile failure raises on the first estimate, not here.

    :param device: torch device, or None for the estimator's default ('auto').
    :raises FileNotFoundError: when the bundled weights or the checkpoint are missing.
    :raises ValueError: when the checkpoint is not a ``source.preset`` network.
    """
    kwargs = variant.estimator_kwargs()
    if device is not None:
        kwargs['device'] = device
    if source.bundled:
        estimator = StereoEstimator.from_pretrained(**kwargs)
    elif source.checkpoint is not None:
        estimator = StereoEstimator(source.checkpoint, **kwargs)
    else:
        torch.manual_seed(source.seed)
        estimator = StereoEstimator(None, DRStereoConfig.preset(source.preset), **kwargs)
    if source.trained and preset_name(estimator.config) != source.preset:
        # A checkpoint of another architecture would be reported under a wrong name.
        msg = (f'{source.weights} is not a {source.preset!r} network; pass it with the '
               'matching preset')
        raise ValueError(msg)
    if variant.compiled:
        estimator.model = torch.compile(estimator.model)
    return estimator


def checkpoint_preset(path: Path) -> str:
    """Return the preset whose architecture the checkpoint at ``path`` has."""
    return preset_name(DRStereoConfig.from_dict(read_checkpoint(path)['config']))


def uncompiled(model: nn.Module) -> nn.Module:
    """Return the module ``torch.compile`` wrapped, or ``model`` itself."""
    return getattr(model, '_orig_mod', model)
