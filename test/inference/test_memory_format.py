"""Channels-last convolutions: when they are used, and that they change nothing."""

from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.inference.memory_format import resolve_channels_last, to_channels_last
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import save_checkpoint
import numpy as np
import pytest
import torch

CPU = torch.device('cpu')


def test_auto_is_channels_last_on_the_cpu_only():
    """None picks channels-last on the CPU (any precision); an explicit value always wins."""
    assert resolve_channels_last(None, CPU) is True
    assert resolve_channels_last(None, torch.device('cuda')) is False
    assert resolve_channels_last(True, torch.device('cuda')) is True
    assert resolve_channels_last(False, CPU) is False


def test_every_convolution_is_converted_to_its_rank_format():
    """2-D weights become channels_last, 3-D ones channels_last_3d; nothing is missed."""
    model = DRStereo(DRStereoConfig.lite())
    count = to_channels_last(model)
    conv2d = [m for m in model.modules()
              if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d))]
    conv3d = [m for m in model.modules()
              if isinstance(m, (torch.nn.Conv3d, torch.nn.ConvTranspose3d))]
    assert conv2d and conv3d and count == len(conv2d) + len(conv3d)
    # A 1x1 kernel over one input channel is the same memory in both layouts.
    assert all(m.weight.is_contiguous(memory_format=torch.channels_last) for m in conv2d)
    assert all(m.weight.is_contiguous(memory_format=torch.channels_last_3d) for m in conv3d)
    assert any(m.weight.shape[1] > 1 and not m.weight.is_contiguous() for m in conv3d)


@pytest.mark.parametrize('precision, tolerance', [('fp32', 1e-3), ('bf16', 0.25)])
def test_channels_last_gives_the_same_estimate(precision, tolerance, tmp_path):
    """Forced on or off, the same weights give the same disparity and uncertainty."""
    torch.manual_seed(0)
    weights = save_checkpoint(tmp_path / 'w.pt', DRStereo(DRStereoConfig.lite()))
    runs = {}
    for channels_last in (False, True):
        estimator = StereoEstimator(weights, device='cpu', precision=precision,
                                    iterations=2, channels_last=channels_last)
        assert estimator.channels_last is channels_last
        assert ('channels-last' in estimator.describe()) is channels_last
        rng = np.random.default_rng(1)
        left = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
        runs[channels_last] = estimator.estimate(left, np.roll(left, -4, axis=1))
    off, on = runs[False], runs[True]
    assert np.abs(on.disparity - off.disparity).max() < tolerance
    assert np.abs(on.uncertainty - off.uncertainty).max() < tolerance / 10
