"""Least-squares adapters: a new encoder reproduces the features of the one it replaces."""

from dr_stereo_ros.model.backbone import FeatureNetwork
from dr_stereo_ros.model.config import FeatureEncoder
from dr_stereo_ros.training.encoder_transfer import fit_encoder_adapters
import pytest
import torch
from torch import nn


class _LinearOfTarget(nn.Module):
    """A 'source encoder' whose features are known affine maps of the target's."""

    def __init__(self, target: FeatureNetwork):
        super().__init__()
        self.target = target
        gen = torch.Generator().manual_seed(3)
        self.maps = [(torch.randn(adapter.out_channels, adapter.in_channels, generator=gen),
                      torch.randn(adapter.out_channels, generator=gen))
                     for adapter in target.adapters]

    def _encode(self, x):
        stages = self.target.encoder(x * self.target.input_scale + self.target.input_shift)
        return [torch.einsum('oc,bchw->bohw', w, f) + b.view(1, -1, 1, 1)
                for (w, b), f in zip(self.maps, stages[1:])]


def _images(count=3, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return [torch.rand(2, 3, 64, 96, generator=gen) * 2 - 1 for _ in range(count)]


def test_an_exactly_linear_relation_is_recovered():
    torch.manual_seed(0)
    target = FeatureNetwork(FeatureEncoder.EFFICIENTNET_LITE0)
    source = _LinearOfTarget(target)
    fit = fit_encoder_adapters(target, source, _images(), ridge=1e-9)
    assert fit.images == 6
    assert all(r > 0.999 for r in fit.r_squared)
    # With the fitted adapters the feature network sees the source's features, on
    # images the fit never saw (the weights themselves need not be unique: random
    # encoder features can be collinear).
    x = _images(1, seed=5)[0]
    with torch.no_grad():
        ours = target._encode(x)
        theirs = source._encode(x)
    for a, b in zip(ours, theirs):
        assert torch.allclose(a, b, atol=1e-3, rtol=1e-3)


def test_a_real_mobilenet_source_is_fitted_better_than_by_chance():
    torch.manual_seed(1)
    target = FeatureNetwork(FeatureEncoder.EFFICIENTNET_LITE0)
    source = FeatureNetwork(FeatureEncoder.MOBILENETV2).train()
    fit = fit_encoder_adapters(target, source, _images(2))
    assert len(fit.r_squared) == 4
    assert all(0.0 < r <= 1.0 for r in fit.r_squared)
    assert source.training and target.training  # modes restored
    assert not target.encoder.training  # the frozen encoder stays in eval mode


def test_the_fit_needs_a_lite_target_and_images():
    with pytest.raises(ValueError, match='EfficientNet-Lite0'):
        fit_encoder_adapters(FeatureNetwork(), FeatureNetwork(), _images(1))
    with pytest.raises(ValueError, match='no images'):
        fit_encoder_adapters(FeatureNetwork(FeatureEncoder.EFFICIENTNET_LITE0),
                             FeatureNetwork(), [])
