"""
oneDNN Graph fusion of the network's 2-D convolution stacks for bf16 CPU inference.

In eager mode every activation, normalisation and addition after a convolution is
one more pass over memory. Tracing a stack of 2-D convolutions to a frozen
TorchScript graph with oneDNN Graph fusion (``torch.jit.enable_onednn_fusion``)
lets oneDNN run them as fused kernels (convolution plus its elementwise tail).

:class:`FusedGraph` wraps one sub-network; its graph is traced and frozen on the
first call for each input signature (shapes, strides, dtypes), run until it is
fused and once more eagerly to check it, and reused after that, so that equal
inputs give equal outputs from the first call on. A sub-network that cannot be
traced runs eagerly, with one INFO log line, and so does
one whose new graph computes differently from the sub-network run eagerly (oneDNN
has been seen to miscompute a fusion on one CPU kind). Only sub-networks whose
floating-point inputs autocast would cast to bf16 anyway are fused with their inputs
cast (:data:`FUSED_SUBNETWORKS`), so that the graph computes what eager bf16 does,
to rounding. The GRU update keeps its fp32 hidden states and casts what its
convolutions read itself (:data:`FUSED_KEEPING_DTYPES`). The 3-D cost aggregation
(slower fused) and the geometry lookups stay eager.
"""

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

LOGGER = logging.getLogger(__name__)

#: Sub-networks of :class:`~dr_stereo_ros.model.DRStereo` that run as fused graphs:
#: the feature network and stems, the matching-feature head, the context encoder,
#: the UEC head and its image cue, and the GRU's upsampling-mask head. All are
#: stacks of 2-D convolutions fed bf16 activations (or the fp32 images, which their
#: first convolution casts).
FUSED_SUBNETWORKS = ('feature', 'stem_2', 'stem_4', 'conv', 'desc', 'cnet', 'uec',
                     'uec_image', 'spx_2_gru', 'spx_gru')

#: Sub-networks fused with their inputs' dtypes kept: the GRU update, whose hidden
#: states stay fp32 (see :mod:`dr_stereo_ros.model.update`) and which casts what
#: each convolution reads to the weights' dtype itself, as autocast would.
FUSED_KEEPING_DTYPES = ('update_block',)

#: Runs after which TorchScript's profiling executor has fused a traced graph (it
#: profiles one run by default; more are harmless). They happen in the first call.
PROFILING_RUNS = 2

#: Largest difference a new graph's outputs may have from the same module run
#: eagerly on the same inputs, as a fraction of each output tensor's largest eager
#: magnitude. Rounding stays under about 0.012 (the GRU update, on a 2-core AMD EPYC
#: with AVX512-BF16); that CPU's oneDNN miscomputed the fused context encoder by 0.34
#: to 0.64 of its outputs' scale, which this check catches. It sees a graph's first
#: inputs only, and an error small against its tensor's largest value passes.
FUSION_TOLERANCE = 0.05

#: Traced graphs kept per sub-network, least recently used dropped first: one per
#: input signature, which is one per image size except for the UEC (two: the UDR
#: probes run as one batch of two).
MAX_GRAPHS = 8


def resolve_graph_fusion(value: Optional[bool], device: torch.device,
                         precision: str) -> bool:
    """
    Return whether to run :data:`FUSED_SUBNETWORKS` as fused oneDNN graphs.

    ``None`` (auto) chooses it for bf16 on the CPU, where it is faster
    (``dr-stereo-bench``, variant ``nofuse``; docs/performance.md) with the same output to bf16
    rounding. fp32 (the reference path) and CUDA stay eager; forcing it on is
    refused off the CPU or outside bf16, the only case it is made for.

    :param value: True or False to force, None for auto.
    :param device: the device the network runs on.
    :param precision: the resolved precision ('fp32', 'bf16' or 'fp16').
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
    Run ``module`` as a frozen, oneDNN-fused TorchScript graph of its bf16 inputs.

    Floating-point tensor arguments, also inside lists and tuples, are cast to bf16
    (what autocast would feed the first convolution) unless ``cast_inputs`` is
    False, and the graph runs with autocast off. One graph is traced per
    input signature, at its first call, with the weights the module has then. A
    module that fails to trace (or whose graph fails in its profiling runs) runs
    eagerly from then on, for every signature, after one INFO log line
    (:attr:`fallback_reason` keeps it); so does one
    whose new graph's output differs from the module run eagerly on the same
    inputs by more than :data:`FUSION_TOLERANCE` (a fusion the CPU's oneDNN gets
    wrong). An error in a later run of a working graph is raised. Arguments other
    than tensors and (non-empty) lists and tuples of them run eagerly, without a
    log line, and so do calls with gradients enabled or on a module in training
    mode. Tracing and the cache are serialised by a lock; graphs themselves run
    concurrently.

    :param module: an inference-mode (eval) sub-network with bf16 weights.
    :param name: its name, for the log line.
    :param cast_inputs: cast floating-point inputs to bf16; False passes them as
        they are, for a module that casts what its convolutions read itself.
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
    """
    Return the largest difference of two equal nests of outputs, relative to ``want``.

    The nests are compared as their tensors, depth first. Each floating-point
    tensor's largest absolute difference is divided by the largest magnitude in its
    ``want`` (at least 1e-6); the result is the largest ratio. Other tensors must be
    equal. Another number of tensors, another shape or dtype, or a NaN (or infinity)
    that ``want`` does not have in the same place counts as infinitely different.
    """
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
    """
    Return a copy of the nest ``value`` (see :func:`_traceable`) for the graph.

    Lists stay lists and tuples tuples; floating-point tensors are cast to bf16 if
    ``cast`` is set.
    """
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
        # Shape checks in the sub-networks become constants of the traced graph,
        # which is traced again for any other input signature. TorchScript is
        # deprecated upstream but works in the pinned torch (and if a later one
        # drops it, FusedGraph runs eagerly, with a log line).
        warnings.simplefilter('ignore', torch.jit.TracerWarning)
        warnings.simplefilter('ignore', DeprecationWarning)
        traced = torch.jit.trace(module, inputs, check_trace=False)
        return torch.jit.freeze(traced.eval())


def fuse_graphs(model: nn.Module) -> int:
    """
    Wrap the model's fusable sub-networks in :class:`FusedGraph`, in place.

    They are :data:`FUSED_SUBNETWORKS` (inputs cast to bf16) and
    :data:`FUSED_KEEPING_DTYPES` (inputs as they are).

    Call it last, after the BatchNorm folding, the bf16 cast and the channels-last
    conversion: each graph freezes the weights the module has at the graph's first
    call, so later changes to the weights reach only graphs traced after them.
    Wrapping renames the sub-networks' parameters (``feature.module.*``); the model
    is for inference only.

    :param model: a :class:`~dr_stereo_ros.model.DRStereo` in eval mode.
    :return: the number of sub-networks wrapped.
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
    """
    Run every :class:`FusedGraph` of ``model`` eagerly inside the block.

    For tools that observe the eager operations, such as a FLOP counter (the fused
    graphs run below the dispatcher it hooks into).
    """
    wrappers = [m for m in model.modules() if isinstance(m, FusedGraph)]
    before = [w.bypass for w in wrappers]
    for wrapper in wrappers:
        wrapper.bypass = True
    try:
        yield
    finally:
        for wrapper, value in zip(wrappers, before):
            wrapper.bypass = value
