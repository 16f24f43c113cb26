"""The optimiser's parameter groups: a pretrained encoder may learn slower, or not at all."""

from __future__ import annotations

from typing import Any, Dict, List

from torch import nn

from ..model import DRStereo
from ..model.config import FeatureEncoder
from ..model.layers import FrozenBatchNorm2d


def pretrained_encoder_weights(model: DRStereo) -> List[nn.Parameter]:
    """
    Return the convolution weights of ``model``'s pretrained encoder (none for others).

    The encoder's BatchNorms (:class:`FrozenBatchNorm2d`) are left out: their scale,
    shift and statistics stay ImageNet's.
    """
    if model.config.feature_encoder is not FeatureEncoder.EFFICIENTNET_LITE0:
        return []
    return [p for m in model.feature.encoder.modules()
            if not isinstance(m, FrozenBatchNorm2d)
            for p in m.parameters(recurse=False)]


def parameter_groups(model: DRStereo, lr: float,
                     encoder_lr_scale: float = 0.0) -> List[Dict[str, Any]]:
    """
    Return AdamW parameter groups: every trainable parameter at ``lr``.

    With ``encoder_lr_scale`` > 0, a pretrained encoder's convolutions are made
    trainable and form a second group at ``encoder_lr_scale * lr``; at 0 they stay
    frozen (``requires_grad`` False, as the network is built).

    :raises ValueError: for a scale > 0 on a network without a pretrained encoder.
    """
    encoder = pretrained_encoder_weights(model)
    if encoder_lr_scale and not encoder:
        msg = (f'encoder_lr_scale {encoder_lr_scale} needs a pretrained encoder; the '
               f'{model.config.feature_encoder.value} encoder trains at the full rate')
        raise ValueError(msg)
    for p in encoder:
        p.requires_grad_(encoder_lr_scale > 0)
    chosen = {id(p) for p in encoder}
    rest = [p for p in model.parameters() if p.requires_grad and id(p) not in chosen]
    groups: List[Dict[str, Any]] = [{'params': rest, 'lr': lr}]
    if encoder_lr_scale > 0:
        groups.append({'params': encoder, 'lr': lr * encoder_lr_scale})
    return groups
