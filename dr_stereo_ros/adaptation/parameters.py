"""Which parameters of DR-Stereo the adaptation updates (the rest stay frozen)."""

from __future__ import annotations

import enum
from typing import List

from torch import nn

from ..model import Architecture, StereoNetwork
from ..model.dr_stereo import UNCERTAINTY_HEAD

#: Modules of the refinement per architecture: the GRUs (or the fast network's
#: refinement), their context biases, the upsampling weights and the UEC head (with its
#: image cue, where the network has one).
_REFINEMENT = {
    Architecture.IGEV: ('update_block', 'context_zqr_convs', *UNCERTAINTY_HEAD,
                        'spx_2_gru', 'spx_gru'),
    Architecture.FAST: ('uec', 'refine_in', 'refine', 'delta', 'mask'),
}


class AdaptedParameters(enum.Enum):
    """The parameter groups an adaptation may update."""

    NORM = 'norm'                    #: BatchNorm scales and shifts only
    NORM_REFINEMENT = 'norm_refinement'  #: those plus the GRU update, upsampling and UEC
    REFINEMENT = 'refinement'        #: the GRU update, upsampling and UEC only
    ALL = 'all'                      #: every parameter


def batch_norm_parameters(model: nn.Module) -> List[nn.Parameter]:
    """Return the affine parameters of the model's BatchNorm layers."""
    params = []
    for module in model.modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm) and module.affine:
            params.extend(p for p in (module.weight, module.bias) if p is not None)
    return params


def select_parameters(model: StereoNetwork, which: AdaptedParameters) -> List[nn.Parameter]:
    """Freeze all of ``model`` but the ``which`` group and return it; ValueError if it is empty."""
    if which is AdaptedParameters.ALL:
        chosen = list(model.parameters())
    else:
        chosen = []
        if which in (AdaptedParameters.NORM, AdaptedParameters.NORM_REFINEMENT):
            chosen.extend(batch_norm_parameters(model))
        if which in (AdaptedParameters.REFINEMENT, AdaptedParameters.NORM_REFINEMENT):
            for name in _REFINEMENT[model.config.architecture]:
                module = getattr(model, name)
                if module is not None:
                    chosen.extend(module.parameters())
    ids = {id(p) for p in chosen}
    unique = []
    for param in model.parameters():
        param.requires_grad_(id(param) in ids)
        if id(param) in ids:
            unique.append(param)
    if not unique:
        msg = f'the network has no parameters in the group {which.value!r}'
        raise ValueError(msg)
    return unique
