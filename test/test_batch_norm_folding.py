"""BatchNorm folding: the folded network computes what the original one does."""

from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.inference.batch_norm_folding import fold_batch_norms
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import save_checkpoint
import numpy as np
import pytest
import torch
from torch import nn


def _network_with_trained_statistics(seed: int = 0) -> DRStereo:
    """Return a lite network whose BatchNorms are far from the identity."""
    torch.manual_seed(seed)
    model = DRStereo(DRStereoConfig.lite())
    gen = torch.Generator().manual_seed(seed + 1)
    for module in model.modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm):
            n = module.num_features
            module.weight.data = 0.5 + torch.rand(n, generator=gen)
            module.bias.data = 0.2 * torch.randn(n, generator=gen)
            module.running_mean = 0.2 * torch.randn(n, generator=gen)
            module.running_var = 0.5 + torch.rand(n, generator=gen)
    return model.eval()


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


def test_folding_removes_every_applied_batch_norm_and_keeps_the_output():
    model = _network_with_trained_statistics()
    left, right = _pair()

    def run():
        return model(left, right, iters=2)
    assert _batch_norms_called(model, run) > 100
    with torch.no_grad():
        before = model(left, right, iters=2)
    folded = fold_batch_norms(model)
    assert folded > 100
    assert _batch_norms_called(model, run) == 0
    with torch.no_grad():
        after = model(left, right, iters=2)
    assert torch.allclose(after.disparity, before.disparity, atol=1e-3)
    assert torch.allclose(after.uncertainty, before.uncertainty, atol=1e-4)
    # The BatchNorm IGEV owns but never applies stays, untouched and unused.
    assert isinstance(model.cost_agg.conv1_up.bn, nn.BatchNorm3d)
    assert fold_batch_norms(model) == 0  # nothing left to fold


def test_folding_the_shared_downsample_norm_replaces_both_names():
    model = _network_with_trained_statistics()
    fold_batch_norms(model)
    blocks = [m for m in model.modules() if getattr(m, 'downsample', None) is not None]
    assert blocks
    for block in blocks:
        assert isinstance(block.norm3, nn.Identity) and isinstance(block.downsample[1],
                                                                   nn.Identity)


def test_folding_refuses_a_training_model():
    model = _network_with_trained_statistics().train()
    with pytest.raises(ValueError, match='eval-mode'):
        fold_batch_norms(model)


@pytest.mark.parametrize('precision, tolerance', [('fp32', 1e-3), ('bf16', 0.5)])
def test_estimator_folds_and_matches_the_unfolded_network(tmp_path, precision, tolerance):
    model = _network_with_trained_statistics()
    path = save_checkpoint(tmp_path / 'w.pt', model)
    estimator = StereoEstimator(path, device='cpu', precision=precision, iterations=2)
    left = np.random.default_rng(3).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    results = []
    assert _batch_norms_called(estimator.model, lambda: results.append(
        estimator.estimate(left, right))) == 0
    result = results[0]
    tensor = (torch.from_numpy(left).permute(2, 0, 1)[None].float(),
              torch.from_numpy(right).permute(2, 0, 1)[None].float())
    with torch.no_grad():
        reference = model(*tensor, iters=2)
    assert np.abs(result.disparity - reference.disparity[0, 0].numpy()).mean() < tolerance / 10
    assert np.abs(result.disparity - reference.disparity[0, 0].numpy()).max() < 10 * tolerance
    assert np.abs(result.uncertainty - reference.uncertainty[0, 0].numpy()).max() < tolerance
