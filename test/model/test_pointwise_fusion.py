"""Fused ReLUs and residual sums: the fused network computes what the plain one does."""

from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.inference.batch_norm_folding import fold_batch_norms
from dr_stereo_ros.inference.graph_fusion import eager_subnetworks
from dr_stereo_ros.model import DRStereoConfig
from dr_stereo_ros.model.pointwise_fusion import (fuse_pointwise,
                                                  fused_convolutions_available,
                                                  PointwiseFused)
from networks import network_with_trained_statistics
import numpy as np
import pytest
import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

pytestmark = pytest.mark.skipif(not fused_convolutions_available(),
                                reason='this torch build has no oneDNN fused convolutions')


def _folded(preset: str) -> nn.Module:
    """Return an eval-mode network with BatchNorms far from the identity, folded."""
    model = network_with_trained_statistics(preset=preset)
    fold_batch_norms(model)
    return model


def _pair():
    gen = torch.Generator().manual_seed(3)
    left = torch.rand(1, 3, 64, 96, generator=gen) * 255
    return left, torch.roll(left, -5, dims=3)


def _fused_calls(model: nn.Module, run) -> int:
    """Return how many times ``run()`` takes a fused block's fused path."""
    calls = []
    originals = {}
    for module in model.modules():
        if isinstance(module, PointwiseFused) and id(type(module)) not in originals:
            cls = type(module)
            originals[id(cls)] = (cls, cls.fused)

            def counting(self, x, _fused=cls.fused):
                calls.append(1)
                return _fused(self, x)
            cls.fused = counting
    try:
        run()
    finally:
        for cls, fused in originals.values():
            cls.fused = fused
    return len(calls)


@pytest.mark.parametrize('preset, expected', [('fast', 21), ('lite', 14)])
def test_fusion_keeps_the_output_the_weights_and_the_state_dict(preset, expected):
    model = _folded(preset)
    left, right = _pair()
    keys = list(model.state_dict())
    with torch.inference_mode():
        before = model(left, right, iters=2)
    assert fuse_pointwise(model) == expected
    assert fuse_pointwise(model) == 0  # nothing left to fuse
    assert list(model.state_dict()) == keys

    def run():
        with torch.inference_mode():
            return model(left, right, iters=2)
    assert _fused_calls(model, run) >= expected  # some blocks run more than once
    after = run()
    assert torch.allclose(after.disparity, before.disparity, atol=1e-4)
    assert torch.allclose(after.uncertainty, before.uncertainty, atol=1e-5)


def test_training_gradients_and_flop_counting_run_the_plain_blocks():
    model = _folded('fast')
    fuse_pointwise(model)
    left, right = _pair()
    with torch.no_grad():
        reference = model(left, right, iters=1).disparity
    # With gradients on, the plain blocks run and gradients reach the weights.
    assert _fused_calls(model, lambda: model(left, right, iters=1).disparity.sum().backward()) == 0
    assert model.refine[0].conv.weight.grad is not None
    # Inside eager_subnetworks the FLOP counter sees every convolution.
    with torch.no_grad():
        with eager_subnetworks(model), FlopCounterMode(display=False) as fused_count:
            bypassed = model(left, right, iters=1).disparity
        plain = _folded('fast')
        with FlopCounterMode(display=False) as plain_count:
            plain(left, right, iters=1)
    assert fused_count.get_total_flops() == plain_count.get_total_flops() > 0
    assert torch.allclose(bypassed, reference, atol=1e-4)


def test_the_fp32_cpu_estimator_fuses_and_gives_the_plain_estimate():
    rng = np.random.default_rng(4)
    left = rng.integers(0, 256, (60, 90, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    torch.manual_seed(0)
    estimator = StereoEstimator(None, DRStereoConfig.fast(), device='cpu', precision='fp32',
                                iterations=2)
    fused = [m for m in estimator.model.modules() if isinstance(m, PointwiseFused)]
    assert len(fused) >= 21
    got = estimator.estimate(left, right)
    for module in fused:
        module.bypass = True
    want = estimator.estimate(left, right)
    np.testing.assert_allclose(got.disparity, want.disparity, atol=1e-4)
    np.testing.assert_allclose(got.uncertainty, want.uncertainty, atol=1e-5)
