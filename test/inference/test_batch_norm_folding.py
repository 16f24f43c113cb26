"""BatchNorm folding: the folded network computes what the original one does."""

from dr_stereo_ros.inference import estimator as estimator_module
from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.inference.batch_norm_folding import fold_batch_norms
from dr_stereo_ros.model.checkpoint import save_checkpoint
from networks import network_with_trained_statistics
import numpy as np
import pytest
import torch
from torch import nn


def _pair(seed: int = 2):
    gen = torch.Generator().manual_seed(seed)
    left = torch.rand(1, 3, 64, 96, generator=gen) * 255
    return left, torch.roll(left, -5, dims=3)


def _batch_norms_called(model: nn.Module, run) -> int:
    """Return how many BatchNorm calls ``run()`` makes in ``model``."""
    calls = []
    hooks = [m.register_forward_hook(lambda *args: calls.append(1))
             for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    with torch.no_grad():
        run()
    for hook in hooks:
        hook.remove()
    return len(calls)


@pytest.mark.parametrize('preset, applied', [('lite', 80), ('lite-imagenet', 80), ('fast', 25)])
def test_folding_removes_every_applied_batch_norm_and_keeps_the_output(preset, applied):
    model = network_with_trained_statistics(preset=preset)
    left, right = _pair()

    def run():
        return model(left, right, iters=2)
    assert _batch_norms_called(model, run) >= applied
    with torch.no_grad():
        before = model(left, right, iters=2)
    folded = fold_batch_norms(model)
    assert folded >= applied
    assert _batch_norms_called(model, run) == 0
    with torch.no_grad():
        after = model(left, right, iters=2)
    assert torch.allclose(after.disparity, before.disparity, atol=1e-3)
    assert torch.allclose(after.uncertainty, before.uncertainty, atol=1e-4)
    if preset != 'fast':
        # The BatchNorm IGEV owns but never applies stays, untouched and unused.
        assert isinstance(model.cost_agg.conv1_up.bn, nn.BatchNorm3d)
    assert fold_batch_norms(model) == 0  # nothing left to fold


def test_folding_keeps_the_image_cues_term_after_the_folded_batch_norm():
    """The cue's term enters UEC's first block after its BatchNorm, so folding keeps it."""
    model = network_with_trained_statistics(uec_image_channels=8)
    nn.init.normal_(model.uec_image.expand.weight, std=0.5)
    left, right = _pair()
    with torch.no_grad():
        before = model(left, right, iters=1)
        fold_batch_norms(model)
        after = model(left, right, iters=1)
        model.uec_image.expand.weight.zero_()
        without = model(left, right, iters=1)
    assert isinstance(model.uec.res1.norm1, nn.Identity)
    assert torch.allclose(after.uncertainty, before.uncertainty, atol=1e-4)
    assert torch.allclose(after.disparity, before.disparity, atol=1e-3)
    assert float((without.uncertainty - after.uncertainty).abs().max()) > 1e-2


def test_folding_the_shared_downsample_norm_replaces_both_names():
    model = network_with_trained_statistics()
    fold_batch_norms(model)
    blocks = [m for m in model.modules() if getattr(m, 'downsample', None) is not None]
    assert blocks
    for block in blocks:
        assert isinstance(block.norm3, nn.Identity) and isinstance(block.downsample[1],
                                                                   nn.Identity)


def test_folding_refuses_a_training_model():
    model = network_with_trained_statistics().train()
    with pytest.raises(ValueError, match='eval-mode'):
        fold_batch_norms(model)


@pytest.mark.parametrize('precision', ['fp32', 'bf16'])
def test_estimator_folds_and_matches_the_unfolded_network(tmp_path, monkeypatch, precision):
    """Folded and unfolded estimators of the same weights and precision agree."""
    path = save_checkpoint(tmp_path / 'w.pt', network_with_trained_statistics())
    left = np.random.default_rng(3).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    folded = StereoEstimator(path, device='cpu', precision=precision, iterations=2)
    results = []
    assert _batch_norms_called(folded.model, lambda: results.append(
        folded.estimate(left, right))) == 0
    monkeypatch.setattr(estimator_module, 'fold_batch_norms', lambda model: 0)
    unfolded = StereoEstimator(path, device='cpu', precision=precision, iterations=2)
    assert _batch_norms_called(unfolded.model, lambda: results.append(
        unfolded.estimate(left, right))) > 100
    disparity = np.abs(results[0].disparity - results[1].disparity)
    uncertainty = np.abs(results[0].uncertainty - results[1].uncertainty)
    if precision == 'fp32':
        assert disparity.max() < 1e-3 and uncertainty.max() < 1e-4
    else:  # bf16 rounds the folded weights instead of the BatchNorm's output
        assert disparity.mean() < 0.05 and uncertainty.mean() < 0.01
