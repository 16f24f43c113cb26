"""Fold inference-mode BatchNorm layers into the convolutions that feed them."""

from __future__ import annotations

from typing import Callable, Dict, Iterator, Set, Tuple, Type

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from ..model.backbone import DepthwiseSeparable, FeatureNetwork, InvertedResidual
from ..model.config import FeatureEncoder
from ..model.context import ContextEncoder
from ..model.efficientnet_lite import EfficientNetLite0, EfficientNetLite0Trunk, MBConv
from ..model.fast_stereo import ResidualConv
from ..model.layers import ConvBnAct, ResidualBlock

_BATCH_NORMS = (nn.BatchNorm2d, nn.BatchNorm3d)
_CONVOLUTIONS = (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d, nn.ConvTranspose3d)
_TRANSPOSED = (nn.ConvTranspose2d, nn.ConvTranspose3d)

#: (convolution, norm) attribute pairs where ``forward`` applies the norm directly to
#: the convolution's output; ConvBnAct's pair only counts when it uses its norm.
_PAIRS: Dict[Type[nn.Module], Callable[[nn.Module], Tuple[Tuple[str, str], ...]]] = {
    DepthwiseSeparable: lambda m: (('conv_dw', 'bn1'), ('conv_pw', 'bn2')),
    InvertedResidual: lambda m: (('conv_pw', 'bn1'), ('conv_dw', 'bn2'),
                                 ('conv_pwl', 'bn3')),
    FeatureNetwork: lambda m: ((('conv_stem', 'bn1'),)
                               if m.encoder_kind is FeatureEncoder.MOBILENETV2 else ()),
    MBConv: lambda m: ((('expand_conv', 'bn0'),) if m.has_expansion else ())
    + (('depthwise_conv', 'bn1'), ('project_conv', 'bn2')),
    EfficientNetLite0: lambda m: (('conv_stem', 'bn0'), ('conv_head', 'bn1')),
    EfficientNetLite0Trunk: lambda m: (('conv_stem', 'bn0'),),
    ContextEncoder: lambda m: (('conv1', 'norm1'),),
    ResidualBlock: lambda m: (('conv1', 'norm1'), ('conv2', 'norm2')),
    ConvBnAct: lambda m: (('conv', 'bn'),) if m.use_bn else (),
    ResidualConv: lambda m: (('conv', 'norm'),),
}


def fold_batch_norms(model: nn.Module) -> int:
    """
    Fold every BatchNorm that directly follows a convolution into it; return how many.

    In place, inference only (the ``state_dict`` changes); ValueError in training mode.
    """
    if model.training:
        msg = 'fold_batch_norms needs an eval-mode model (call model.eval() first)'
        raise ValueError(msg)
    folded: Set[int] = set()
    for module in list(model.modules()):
        for conv_name, norm_name in _fold_pairs(module):
            conv, norm = getattr(module, conv_name), getattr(module, norm_name)
            if not isinstance(conv, _CONVOLUTIONS) or not isinstance(norm, _BATCH_NORMS):
                continue
            with torch.no_grad():
                fused = fuse_conv_bn_eval(conv, norm, transpose=isinstance(conv, _TRANSPOSED))
            setattr(module, conv_name, fused)
            folded.add(id(norm))
    # A folded BatchNorm may be registered under a second name too (ResidualBlock's
    # ``norm3`` is also ``downsample[1]``): every reference becomes the identity.
    for module in list(model.modules()):
        for name, child in list(module.named_children()):
            if id(child) in folded:
                setattr(module, name, nn.Identity())
    return len(folded)


def _fold_pairs(module: nn.Module) -> Iterator[Tuple[str, str]]:
    pairs = _PAIRS.get(type(module))
    if pairs is not None:
        yield from pairs(module)
    elif isinstance(module, nn.Sequential):
        names = [name for name, _ in module.named_children()]
        yield from zip(names, names[1:])
