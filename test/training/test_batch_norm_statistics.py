"""Precise BatchNorm statistics: equal-weight averages of the batches' own statistics."""

from dr_stereo_ros.training.batch_norm_statistics import (batch_norm_layers,
                                                          recompute_batch_norm_statistics)
import pytest
import torch
from torch import nn


def _network():
    torch.manual_seed(0)
    return nn.Sequential(nn.Conv2d(2, 3, 3, padding=1), nn.BatchNorm2d(3), nn.ReLU(),
                         nn.Conv2d(3, 2, 1), nn.BatchNorm2d(2, momentum=0.3))


def _batches():
    gen = torch.Generator().manual_seed(1)
    # Batches with very different statistics: a moving average would favour the last.
    return [torch.randn(2, 2, 5, 6, generator=gen) * scale + shift
            for scale, shift in ((1.0, 0.0), (3.0, 2.0), (0.5, -1.0))]


def test_statistics_are_the_mean_of_every_batch_statistics():
    net = _network().eval()
    params = {k: v.clone() for k, v in net.named_parameters()}
    batches = _batches()
    assert recompute_batch_norm_statistics(net, batches, net) == 3
    # Expected: the first BatchNorm's input per batch, with the first conv as is.
    inputs = [net[0](x).detach() for x in batches]
    means = torch.stack([x.mean(dim=(0, 2, 3)) for x in inputs])
    variances = torch.stack([x.transpose(0, 1).reshape(3, -1).var(dim=1) for x in inputs])
    bn = net[1]
    torch.testing.assert_close(bn.running_mean, means.mean(0))
    torch.testing.assert_close(bn.running_var, variances.mean(0))
    assert int(bn.num_batches_tracked) == 3
    assert bn.momentum == 0.1 and net[4].momentum == 0.3  # restored
    assert not net.training  # the mode it was in
    for key, value in net.named_parameters():
        assert torch.equal(value, params[key]), key
    assert len(batch_norm_layers(net)) == 2


def test_no_batches_is_an_error_and_keeps_the_statistics():
    net = _network()
    net.train()
    net(torch.randn(2, 2, 5, 6))
    before = [(bn.running_mean.clone(), bn.running_var.clone()) for bn in batch_norm_layers(net)]
    with pytest.raises(ValueError, match='no batches'):
        recompute_batch_norm_statistics(net, [], net)
    for bn, (mean, var) in zip(batch_norm_layers(net), before):
        assert torch.equal(bn.running_mean, mean) and torch.equal(bn.running_var, var)
        assert bn.momentum in (0.1, 0.3)
    assert net.training


def test_frozen_batch_norms_keep_their_statistics():
    from dr_stereo_ros.model.layers import FrozenBatchNorm2d
    frozen = FrozenBatchNorm2d(3)
    frozen.running_mean.fill_(0.7)
    net = nn.Sequential(nn.Conv2d(2, 3, 1), frozen, nn.BatchNorm2d(3))
    assert batch_norm_layers(net) == [net[2]]
    recompute_batch_norm_statistics(net, _batches()[:1], lambda b: net(b))
    assert torch.all(frozen.running_mean == 0.7)
    net.train()
    assert not frozen.training and net[2].training
