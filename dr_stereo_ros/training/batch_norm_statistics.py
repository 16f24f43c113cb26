"""Population BatchNorm statistics ("precise BN"; docs/training.md)."""

from __future__ import annotations

from typing import Any, Callable, Iterable, List

import torch
from torch import nn

from ..model.layers import FrozenBatchNorm2d


def batch_norm_layers(model: nn.Module) -> List[nn.modules.batchnorm._BatchNorm]:
    """Return the BatchNorm layers whose running statistics training updates."""
    return [m for m in model.modules()
            if isinstance(m, nn.modules.batchnorm._BatchNorm) and m.track_running_stats
            and not isinstance(m, FrozenBatchNorm2d)]


def recompute_batch_norm_statistics(model: nn.Module, batches: Iterable[Any],
                                    forward: Callable[[Any], Any]) -> int:
    """
    Set every BatchNorm's running statistics to their equal-weight average over ``batches``.

    Runs ``forward(batch)`` in training mode without gradients; weights, momentum and
    mode are kept (and the statistics, on an error).

    :return: the number of batches used.
    :raises ValueError: when ``batches`` is empty.
    """
    layers = batch_norm_layers(model)
    saved = [(layer, layer.momentum, layer.running_mean.clone(), layer.running_var.clone(),
              layer.num_batches_tracked.clone()) for layer in layers]
    was_training = model.training
    used = 0
    try:
        for layer in layers:
            layer.reset_running_stats()
            layer.momentum = None  # cumulative average: every batch weighs the same
        model.train()
        with torch.no_grad():
            for batch in batches:
                forward(batch)
                used += 1
        if used == 0:
            msg = 'no batches to recompute the BatchNorm statistics over'
            raise ValueError(msg)
    except BaseException:
        for layer, _, mean, var, count in saved:
            layer.running_mean.copy_(mean)
            layer.running_var.copy_(var)
            layer.num_batches_tracked.copy_(count)
        raise
    finally:
        for layer, momentum, *_ in saved:
            layer.momentum = momentum
        model.train(was_training)
    return used
