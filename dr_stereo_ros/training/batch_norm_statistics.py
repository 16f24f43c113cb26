"""
Population BatchNorm statistics for the network used at inference ("precise BN").

During training every BatchNorm keeps running mean and variance as a moving average
(momentum 0.1) of batches of two crops, so the last few batches dominate the
statistics that evaluation and inference use, and they change from step to step.
Recomputing them as plain averages over many batches, with the weights frozen,
gives the statistics of the training distribution itself (Wu & Johnson, "Rethinking
'Batch' in BatchNorm", 2021, §3). The weights and the training trajectory are
untouched: in training mode BatchNorm normalises with the batch's own statistics.
"""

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
    Replace every BatchNorm's running statistics by their average over ``batches``.

    Runs ``forward(batch)`` for each batch with the model in training mode and no
    gradients, each BatchNorm averaging the batch means and (unbiased) variances
    with equal weights (``momentum=None``). Momentum and the model's mode are
    restored afterwards.

    :param model: the network; its parameters are not changed.
    :param batches: the batches to average over (at least one).
    :param forward: runs the model on one batch (with whatever autocast or device
        placement the caller trains with).
    :return: the number of batches used.
    :raises ValueError: when ``batches`` is empty (the statistics would be reset).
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
