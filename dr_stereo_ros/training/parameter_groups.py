"""What a run trains (the whole network or a part), at which rates; the rest stays frozen."""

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
    The part of the network a run trains; the rest is frozen and runs as at inference.

    :cvar WHOLE: every trainable parameter (a pretrained encoder per ``encoder_lr_scale``).
    :cvar UNCERTAINTY: only the UEC head (with its image cue, if any).
    :cvar REFINEMENT: UEC, context encoder, GRU update block and upsampling weights.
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


#: The modules that turn the GRU state into a disparity step (``update_lr_scale``).
UPDATE_HEAD = ('disp_head', 'encoder')


def trained_modules(model: DRStereo, part: TrainedPart) -> nn.Module:
    """Return the modules ``part`` trains: the model, or a ModuleList of its own modules."""
    if part is TrainedPart.WHOLE:
        return model
    modules = (getattr(model, name) for name in PART_MODULES[part])
    return nn.ModuleList(m for m in modules if m is not None)


def set_training_mode(model: DRStereo, part: TrainedPart) -> None:
    """
    Put ``model`` in training mode with only ``part`` training.

    The rest goes back to eval mode; ``REFINEMENT`` keeps its BatchNorms in eval mode too.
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
    """Return the conv weights of ``model``'s pretrained encoder (FrozenBatchNorm2d excluded)."""
    if model.config.feature_encoder is not FeatureEncoder.EFFICIENTNET_LITE0:
        return []
    return [p for m in model.feature.encoder.modules()
            if not isinstance(m, FrozenBatchNorm2d)
            for p in m.parameters(recurse=False)]


def parameter_groups(model: DRStereo, lr: float, encoder_lr_scale: float = 0.0,
                     part: TrainedPart = TrainedPart.WHOLE,
                     update_lr_scale: float = 1.0) -> List[Dict[str, Any]]:
    """
    Return AdamW parameter groups: every trainable parameter at ``lr``, and freeze the rest.

    ``encoder_lr_scale`` > 0 trains a pretrained encoder as a second group at that
    scale of ``lr`` (0: frozen); a partial ``part`` trains only its modules. A refinement
    run with ``update_lr_scale`` != 1 trains :data:`UPDATE_HEAD` (disparity head and
    motion encoder) as a second group at that multiple of ``lr``.

    :raises ValueError: for a scale > 0 without a pretrained encoder or with a part, or
        an ``update_lr_scale`` that is not positive or not for a refinement run.
    """
    if not update_lr_scale > 0:
        msg = f'update_lr_scale must be > 0 (1: the same rate), got {update_lr_scale}'
        raise ValueError(msg)
    if update_lr_scale != 1.0 and part is not TrainedPart.REFINEMENT:
        msg = (f'update_lr_scale {update_lr_scale} applies to refinement runs; this run '
               f'trains the {part.value} part')
        raise ValueError(msg)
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
        if update_lr_scale == 1.0:
            return [{'params': list(head.parameters()), 'lr': lr}]
        fast = {id(p) for name in UPDATE_HEAD
                for p in getattr(model.update_block, name).parameters()}
        return [{'params': [p for p in head.parameters() if id(p) not in fast], 'lr': lr},
                {'params': [p for p in head.parameters() if id(p) in fast],
                 'lr': lr * update_lr_scale}]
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
