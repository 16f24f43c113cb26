"""Networks shared by the tests of inference-time transforms (folding, fusion)."""

from dr_stereo_ros.model import build_network, DRStereoConfig
import torch
from torch import nn


def network_with_trained_statistics(seed: int = 0, preset: str = 'lite',
                                    **overrides) -> nn.Module:
    """Return an eval-mode network whose BatchNorms are far from the identity."""
    torch.manual_seed(seed)
    model = build_network(DRStereoConfig.preset(preset).with_overrides(**overrides))
    gen = torch.Generator().manual_seed(seed + 1)
    for module in model.modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm):
            n = module.num_features
            module.weight.data = 0.5 + torch.rand(n, generator=gen)
            module.bias.data = 0.2 * torch.randn(n, generator=gen)
            module.running_mean = 0.2 * torch.randn(n, generator=gen)
            module.running_var = 0.5 + torch.rand(n, generator=gen)
    return model.eval()
