"""Fuse ReLUs and residual sums into the CPU convolutions before them (oneDNN post-ops)."""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from .fast_stereo import ResidualConv
from .layers import ResidualBlock


def fused_convolutions_available() -> bool:
    """Return whether this torch build has oneDNN's fused CPU convolution operators."""
    if not torch.backends.mkldnn.is_available():
        return False
    try:
        torch.ops.mkldnn._convolution_pointwise.binary
    except (AttributeError, RuntimeError):
        return False
    return True


class PointwiseFused:
    """
    Mixin of a block's fused class: CPU inference runs :meth:`fused`, the rest the block.

    :meth:`fused` gives the block's own result. The block's ``forward`` runs instead
    while gradients are on, in training mode, under tracing, export or
    ``torch.compile``, off the CPU, for other dtypes than float32, with extra tensor
    arguments, and while :attr:`bypass` is set.
    """

    bypass = False  # set per instance by inference.graph_fusion.eager_subnetworks()

    def forward(self, x: torch.Tensor, *args: Optional[torch.Tensor]) -> torch.Tensor:
        """Return the block's output for ``(x, *args)``, fused where it can be."""
        if (self.bypass or self.training or torch.is_grad_enabled()
                or x.device.type != 'cpu' or x.dtype != torch.float32
                or any(a is not None for a in args) or torch.jit.is_tracing()
                or torch.jit.is_scripting() or torch.compiler.is_compiling()
                or torch.onnx.is_in_onnx_export()):
            return super().forward(x, *args)
        return self.fused(x)

    def fused(self, x: torch.Tensor) -> torch.Tensor:
        """Return the block's output for ``x`` (oneDNN convolutions)."""
        raise NotImplementedError


def _convolve(conv: nn.Conv2d, x: torch.Tensor, other: Optional[torch.Tensor] = None
              ) -> torch.Tensor:
    """Return ``relu(conv(x))``, or ``relu(conv(x) + other)``, as one oneDNN call."""
    geometry = (list(conv.padding), list(conv.stride), list(conv.dilation), conv.groups)
    if other is None:
        return torch.ops.mkldnn._convolution_pointwise(
            x, conv.weight, conv.bias, *geometry, 'relu', [], '')
    return torch.ops.mkldnn._convolution_pointwise.binary(
        x, other, conv.weight, conv.bias, *geometry, 'add', 1.0, 'relu', [], '')


class FusedConvReLU(PointwiseFused, nn.Sequential):
    """``Sequential(Conv2d, Identity, ReLU)`` (a folded convolution-BatchNorm-ReLU)."""

    def fused(self, x: torch.Tensor) -> torch.Tensor:
        """Return ``relu(conv(x))``."""
        return _convolve(self[0], x)


class FusedResidualConv(PointwiseFused, ResidualConv):
    """:class:`~dr_stereo_ros.model.fast_stereo.ResidualConv` with its BatchNorm folded."""

    def fused(self, x: torch.Tensor) -> torch.Tensor:
        """Return ``relu(x + conv(x))``."""
        return _convolve(self.conv, x, x)


class FusedResidualBlock(PointwiseFused, ResidualBlock):
    """:class:`~dr_stereo_ros.model.layers.ResidualBlock` with its BatchNorms folded."""

    def fused(self, x: torch.Tensor) -> torch.Tensor:
        """Return ``relu(shortcut(x) + relu(conv2(relu(conv1(x)))))``."""
        y = _convolve(self.conv2, _convolve(self.conv1, x))
        if self.downsample is None:
            return torch.relu_(x + y)
        return _convolve(self.downsample[0], x, y)


def _is_plain(conv: nn.Module) -> bool:
    """Return whether ``conv`` is a zero-padded 2-D convolution with explicit padding."""
    return (type(conv) is nn.Conv2d and conv.padding_mode == 'zeros'
            and not isinstance(conv.padding, str))


def _fused_class(module: nn.Module) -> Optional[type]:
    """Return the fused class for ``module``'s exact type and pattern, None if none."""
    if type(module) is ResidualConv:
        ok = _is_plain(module.conv) and isinstance(module.norm, nn.Identity)
        return FusedResidualConv if ok else None
    if type(module) is ResidualBlock:
        shortcut = module.downsample
        ok = (_is_plain(module.conv1) and _is_plain(module.conv2)
              and isinstance(module.norm1, nn.Identity)
              and isinstance(module.norm2, nn.Identity)
              and (shortcut is None or (len(shortcut) == 2 and _is_plain(shortcut[0])
                                        and isinstance(shortcut[1], nn.Identity))))
        return FusedResidualBlock if ok else None
    if type(module) is nn.Sequential and len(module) == 3:
        conv, norm, act = module
        ok = _is_plain(conv) and isinstance(norm, nn.Identity) and type(act) is nn.ReLU
        return FusedConvReLU if ok else None
    return None


def fuse_pointwise(model: nn.Module) -> int:
    """
    Give every fusable block of ``model`` its :class:`PointwiseFused` class, in place.

    Call it after :func:`~dr_stereo_ros.inference.batch_norm_folding.fold_batch_norms`
    (only folded blocks match). Weights, module names and the ``state_dict`` stay as
    they are. Returns how many blocks changed; 0 where this torch build lacks the
    operators (:func:`fused_convolutions_available`).
    """
    if not fused_convolutions_available():
        return 0
    changed = 0
    for module in model.modules():
        fused = _fused_class(module)
        if fused is not None:
            module.__class__ = fused
            changed += 1
    return changed
