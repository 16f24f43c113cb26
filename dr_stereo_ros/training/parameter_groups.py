"""
What a run trains: the whole network or its uncertainty head, and at which rates.

The optimiser's parameter groups (a pretrained encoder may learn slower, or not at
all), the modules that stay frozen, and the training mode that keeps a frozen
module's BatchNorm on its running statistics.
"""

from __future__ import annotations

from enum import Enum
from typing import Any, Dict, List

from torch import nn

from ..model import DRStereo
from ..model.config import FeatureEncoder
from ..model.dr_stereo import UNCERTAINTY_HEAD
from ..model.layers import FrozenBatchNorm2d


class TrainedPart(Enum):
    """
    The part of the network a run trains.

    :cvar WHOLE: every trainable parameter (a pretrained encoder as
        ``encoder_lr_scale`` says).
    :cvar UNCERTAINTY: only the UEC head (:attr:`DRStereo.uec`, with its image cue
        :attr:`DRStereo.uec_image` where the network has one). Everything else is
        frozen and runs as at inference (BatchNorm on its running statistics), so
        the head learns the features, disparities and GRU updates it will be shown.
        The disparity still moves with the head, through UDR and UDC.
    :cvar REFINEMENT: what refines the initial disparity: UEC (hence UDR), the
        context encoder, the GRU update block and its upsampling weights. The feature
        encoder, cost volume and initial regression are frozen and run as at
        inference, so a step back-propagates through the updates only.
    """

    WHOLE = 'whole'
    UNCERTAINTY = 'uncertainty'
    REFINEMENT = 'refinement'


#: The network's modules each partial part trains.
PART_MODULES = {
    TrainedPart.UNCERTAINTY: UNCERTAINTY_HEAD,
    TrainedPart.REFINEMENT: UNCERTAINTY_HEAD + ('cnet', 'context_zqr_convs', 'update_block',
                                                'spx_2_gru', 'spx_gru'),
}


def trained_modules(model: DRStereo, part: TrainedPart) -> nn.Module:
    """
    Return the modules ``part`` trains, as one module.

    The network itself for the whole; for another part a
    :class:`~torch.nn.ModuleList` of the network's own modules in
    :data:`PART_MODULES` (those the network has).
    """
    if part is TrainedPart.WHOLE:
        return model
    modules = (getattr(model, name) for name in PART_MODULES[part])
    return nn.ModuleList(m for m in modules if m is not None)


def set_training_mode(model: DRStereo, part: TrainedPart) -> None:
    """
    Put ``model`` in training mode with only ``part`` training.

    The network's own flag is set (its forward returns the training outputs the
    loss needs); for a partial part every submodule outside it is then set back
    to evaluation mode, so its BatchNorms neither use batch
    statistics nor update their running ones. :attr:`TrainedPart.REFINEMENT` also
    keeps the BatchNorms inside it on their running statistics (their scale and
    shift still train).
    """
    model.train()
    trained = trained_modules(model, part)
    if trained is not model:
        heads = [id(m) for m in trained.children()]
        for child in model.children():
            child.train(id(child) in heads)
    if part is TrainedPart.REFINEMENT:
        for module in trained.modules():
            if isinstance(module, nn.modules.batchnorm._BatchNorm):
                module.eval()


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


def parameter_groups(model: DRStereo, lr: float, encoder_lr_scale: float = 0.0,
                     part: TrainedPart = TrainedPart.WHOLE) -> List[Dict[str, Any]]:
    """
    Return AdamW parameter groups: every trainable parameter at ``lr``.

    With ``encoder_lr_scale`` > 0, a pretrained encoder's convolutions are made
    trainable and form a second group at ``encoder_lr_scale * lr``; at 0 they stay
    frozen (``requires_grad`` False, as the network is built). For
    :attr:`TrainedPart.UNCERTAINTY` only the UEC head's parameters train; every other
    one is frozen; likewise for :attr:`TrainedPart.REFINEMENT`.

    :raises ValueError: for a scale > 0 on a network without a pretrained encoder,
        or with a part other than the whole network.
    """
    if part is not TrainedPart.WHOLE:
        if encoder_lr_scale:
            msg = (f'encoder_lr_scale {encoder_lr_scale} trains the encoder, but the run '
                   f'trains only the {part.value} part; leave it at 0')
            raise ValueError(msg)
        head = trained_modules(model, part)
        for p in model.parameters():
            p.requires_grad_(False)
        for p in head.parameters():
            p.requires_grad_(True)
        return [{'params': list(head.parameters()), 'lr': lr}]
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
