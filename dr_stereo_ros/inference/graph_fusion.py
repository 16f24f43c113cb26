"""oneDNN Graph fusion of the network's 2-D convolution stacks for bf16 CPU inference."""

from __future__ import annotations

from collections import OrderedDict
from contextlib import contextmanager
import logging
import math
import threading
from typing import Any, Dict, Iterator, Optional, Tuple
import warnings

import torch
from torch import nn

from ..model.pointwise_fusion import PointwiseFused

LOGGER = logging.getLogger(__name__)

#: Sub-networks of :class:`~dr_stereo_ros.model.DRStereo` fused with bf16-cast inputs.
FUSED_SUBNETWORKS = ('feature', 'stem_2', 'stem_4', 'conv', 'desc', 'cnet', 'uec',
                     'uec_image', 'spx_2_gru', 'spx_gru')

#: Sub-networks fused with their inputs' dtypes kept (the GRU update casts itself).
FUSED_KEEPING_DTYPES = ('update_block',)

#: Runs, in the first call, after which TorchScript's profiling executor has fused a graph.
PROFILING_RUNS = 2

#: Largest difference of a new graph's outputs from eager on the same inputs, as a
#: fraction of each output tensor's largest eager magnitude.
FUSION_TOLERANCE = 0.05

#: Traced graphs kept per sub-network (one per input signature), least recent dropped.
MAX_GRAPHS = 8


def resolve_graph_fusion(value: Optional[bool], device: torch.device,
                         precision: str) -> bool:
    """
    Return ``value``, or for None (auto) whether it runs bf16 on the CPU.

    :raises ValueError: if forced on for another device or precision.
    """
    supported = device.type == 'cpu' and precision == 'bf16'
    if value is None:
        return supported
    if value and not supported:
        msg = (f'graph fusion runs bf16 on the CPU only, not {precision} on '
               f'{device.type}; leave it off (or auto)')
        raise ValueError(msg)
    return bool(value)


class FusedGraph(nn.Module):
    """
    Run ``module`` as frozen oneDNN-fused TorchScript graphs, one per input signature.

    Float inputs are cast to bf16 if ``cast_inputs``. A module that fails to trace, or
    whose new graph differs from eager by more than :data:`FUSION_TOLERANCE`, runs eagerly
    from then on (:attr:`fallback_reason`, one INFO line). Non-tensor arguments, gradients
    and training mode run eagerly. Tracing is locked; graphs run concurrently.
    """

    def __init__(self, module: nn.Module, name: str, *, cast_inputs: bool = True) -> None:
        """Wrap ``module``; nothing is traced until the first call."""
        super().__init__()
        self.module = module
        self.name = name
        self.cast_inputs = cast_inputs
        self.graphs: 'OrderedDict[Tuple[Any, ...], torch.jit.ScriptModule]' = OrderedDict()
        self.failed = False
        #: Why the module runs eagerly (None while its graphs work).
        self.fallback_reason: Optional[str] = None
        self.bypass = False  # set by eager_subnetworks()
        self._lock = threading.Lock()

    def forward(self, *args: Any) -> Any:
        """Return what ``module(*args)`` returns, from the graph for these inputs."""
        if (self.failed or self.bypass or self.module.training
                or torch.is_grad_enabled() or not _traceable(args)):
            return self.module(*args)
        inputs = _as_graph_inputs(args, self.cast_inputs)
        key = _signature(inputs)
        device = next(t for t in _tensors(inputs)).device
        with torch.autocast(device.type, enabled=False):
            graph = self._graph_for(key, inputs)
            if graph is not None:
                return graph(*inputs)
        # Tracing failed: eager, under the caller's autocast (the images are fp32).
        return self.module(*args)

    def _graph_for(self, key: Tuple[Any, ...], inputs: Tuple[Any, ...]
                   ) -> Optional[torch.jit.ScriptModule]:
        """Return the cached or newly traced graph for ``key``; None if tracing failed."""
        with self._lock:
            graph = self.graphs.get(key)
            if graph is not None:
                self.graphs.move_to_end(key)
                return graph
            if self.failed:
                return None
            try:
                graph = _trace(self.module, inputs)
                # TorchScript profiles the first runs and fuses after them: run
                # those now, so that every result comes from the same fused graph.
                for _ in range(PROFILING_RUNS):
                    graph(*inputs)
                mismatch = _mismatch(graph(*inputs), self.module(*inputs))
            except Exception as error:  # noqa: B902 (any tracing failure: run eagerly)
                self._run_eagerly(f'graph fusion of {self.name!r} failed, running it '
                                  f'eagerly: {type(error).__name__}: {error}')
                return None
            if not mismatch <= FUSION_TOLERANCE:  # NaN counts as a mismatch
                self._run_eagerly(f'graph fusion of {self.name!r} computes differently '
                                  f'from eager on this CPU (off by {mismatch:.2f} of the '
                                  f'output scale, allowed {FUSION_TOLERANCE}), running it '
                                  'eagerly')
                return None
            self.graphs[key] = graph
            if len(self.graphs) > MAX_GRAPHS:
                self.graphs.popitem(last=False)
            return graph

    def _run_eagerly(self, reason: str) -> None:
        """Run the module eagerly from now on, for every signature; log why, once."""
        self.failed = True
        self.fallback_reason = reason
        self.graphs.clear()  # other signatures' graphs are not used again
        LOGGER.info(reason)


def _mismatch(got: Any, want: Any) -> float:
    """Return the largest per-tensor max |got - want| / max |want|; inf if they differ in kind."""
    got_tensors, want_tensors = list(_tensors(got)), list(_tensors(want))
    if len(got_tensors) != len(want_tensors):
        return math.inf
    worst = 0.0
    for g, w in zip(got_tensors, want_tensors):
        if g.shape != w.shape or g.dtype != w.dtype:
            return math.inf
        if not w.is_floating_point():
            if not torch.equal(g, w):
                return math.inf
            continue
        if not w.numel():
            continue
        g, w = g.float(), w.float()
        same_non_finite = (g.isnan() & w.isnan()) | (g.isinf() & (g == w))
        if not bool(((g.isfinite() == w.isfinite()) | same_non_finite).all()):
            return math.inf
        finite = w.isfinite()
        if not bool(finite.any()):
            continue
        scale = max(float(w[finite].abs().max()), 1e-6)
        worst = max(worst, float((g[finite] - w[finite]).abs().max()) / scale)
    return worst


def _traceable(value: Any) -> bool:
    """Return whether ``value`` is a tensor or a non-empty nest of lists and tuples of them."""
    if isinstance(value, torch.Tensor):
        return True
    return (isinstance(value, (list, tuple)) and len(value) > 0
            and all(_traceable(v) for v in value))


def _as_graph_inputs(value: Any, cast: bool) -> Any:
    """Return a copy of the nest ``value``, float tensors cast to bf16 if ``cast``."""
    if isinstance(value, torch.Tensor):
        return value.to(torch.bfloat16) if cast and value.is_floating_point() else value
    items = [_as_graph_inputs(v, cast) for v in value]
    return tuple(items) if isinstance(value, tuple) else items


def _tensors(value: Any) -> Iterator[torch.Tensor]:
    """Yield the tensors of a nest of lists and tuples, depth first."""
    if isinstance(value, torch.Tensor):
        yield value
    else:
        for item in value:
            yield from _tensors(item)


def _signature(value: Any) -> Tuple[Any, ...]:
    """Return what a traced graph is specific to: the nesting, shapes, strides, dtypes."""
    if isinstance(value, torch.Tensor):
        return (value.shape, value.stride(), value.dtype, value.device)
    return (type(value).__name__,) + tuple(_signature(v) for v in value)


def _trace(module: nn.Module, inputs: Tuple[Any, ...]) -> torch.jit.ScriptModule:
    """Trace and freeze ``module`` for ``inputs``, with oneDNN Graph fusion on."""
    torch.jit.enable_onednn_fusion(True)
    with warnings.catch_warnings():
        # Shape checks become graph constants (each signature is traced anew).
        warnings.simplefilter('ignore', torch.jit.TracerWarning)
        warnings.simplefilter('ignore', DeprecationWarning)
        traced = torch.jit.trace(module, inputs, check_trace=False)
        return torch.jit.freeze(traced.eval())


def fuse_graphs(model: nn.Module) -> int:
    """
    Wrap the fusable sub-networks in :class:`FusedGraph`, in place; return how many.

    Call it last: graphs freeze the weights at their first call. Inference only.
    """
    wrapped = 0
    for name in FUSED_SUBNETWORKS + FUSED_KEEPING_DTYPES:
        module = getattr(model, name, None)
        if module is None or isinstance(module, FusedGraph):
            continue
        setattr(model, name, FusedGraph(module, name,
                                        cast_inputs=name not in FUSED_KEEPING_DTYPES))
        wrapped += 1
    return wrapped


def fusion_fallbacks(model: nn.Module) -> Dict[str, str]:
    """Return ``{sub-network: reason}`` for every fused sub-network that runs eagerly."""
    return {m.name: m.fallback_reason for m in model.modules()
            if isinstance(m, FusedGraph) and m.fallback_reason is not None}


@contextmanager
def eager_subnetworks(model: nn.Module) -> Iterator[None]:
    """Run ``model``'s :class:`FusedGraph` and :class:`PointwiseFused` unfused in the block."""
    wrappers = [m for m in model.modules() if isinstance(m, (FusedGraph, PointwiseFused))]
    before = [w.bypass for w in wrappers]
    for wrapper in wrappers:
        wrapper.bypass = True
    try:
        yield
    finally:
        for wrapper, value in zip(wrappers, before):
            wrapper.bypass = value
