"""The fast network: its volume lookup, its coarse disparity and its outputs."""

from dr_stereo_ros.model import (Architecture, build_network, DRStereo, DRStereoConfig,
                                 FastDRStereo)
from dr_stereo_ros.model.checkpoint import load_checkpoint, preset_name, save_checkpoint
from dr_stereo_ros.model.fast_stereo import volume_lookup
import pytest
import torch


def _fast(**changes):
    torch.manual_seed(0)
    return FastDRStereo(DRStereoConfig.fast().with_overrides(**changes)).eval()


def test_volume_lookup_reads_bins_interpolates_between_them_and_zero_outside():
    # Bin i of every pixel holds 10 * i + 1.
    volume = (10.0 * torch.arange(6.0) + 1.0).view(1, 6, 1, 1).repeat(1, 1, 2, 3)
    disp = torch.tensor([[[[2.0, 2.25, 0.5], [4.0, 5.0, 0.0]]]])
    taps = volume_lookup(volume, disp, radius=1)
    assert taps.shape == (1, 3, 2, 3)
    # Row 0: d = 2 reads bins 1, 2, 3; d = 2.25 reads 1.25, 2.25, 3.25; d = 0.5 reads
    # -0.5 (half of bin 0, the other half outside), 0.5 and 1.5.
    expected_row0 = torch.tensor([[11.0, 13.5, 0.5], [21.0, 23.5, 6.0], [31.0, 33.5, 16.0]])
    assert torch.allclose(taps[0, :, 0], expected_row0)
    # Row 1: d = 4 reads bins 3..5; d = 5 reads 4, 5 and nothing past the last bin.
    assert torch.allclose(taps[0, :, 1, 0], torch.tensor([31.0, 41.0, 51.0]))
    assert torch.allclose(taps[0, :, 1, 1], torch.tensor([41.0, 51.0, 0.0]))
    assert torch.allclose(taps[0, :, 1, 2], torch.tensor([0.0, 1.0, 11.0]))


def test_volume_lookup_is_channels_last_and_its_gradient_in_d_is_the_slope_between_bins():
    volume = (10.0 * torch.arange(6.0) + 1.0).view(1, 6, 1, 1).repeat(1, 1, 2, 3)
    disp = torch.full((1, 1, 2, 3), 2.25, requires_grad=True)
    taps = volume_lookup(volume, disp, radius=1)
    assert taps.is_contiguous(memory_format=torch.channels_last)
    taps.sum().backward()
    # Each of the 3 taps rises 10 per bin inside the volume: d(sum)/dd = 30 per pixel.
    assert torch.allclose(disp.grad, torch.full_like(disp, 30.0))


def test_the_coarse_disparity_is_the_soft_argmin_of_the_aggregated_volume_in_full_px():
    model = _fast()
    final = model.aggregate[-1]
    with torch.no_grad():
        final.weight.zero_()
        final.bias.fill_(-30.0)
        final.bias[5] = 30.0  # every pixel's 1/8 cost peaks at bin 5
    model.train()
    x = torch.rand(1, 3, 64, 96) * 255
    out = model(x, x)
    # Bin 5 at 1/8 resolution is 40 full-resolution pixels.
    assert torch.allclose(out.disparity_init, torch.full_like(out.disparity_init, 40.0),
                          atol=1e-3)
    assert torch.equal(out.disparity_udr, out.disparity_init)  # the preset has no UDR


def test_outputs_are_full_resolution_with_uncertainty_in_unit_range_and_every_stage():
    model = _fast(train_iters=2)
    left = torch.rand(2, 3, 64, 128) * 255
    with torch.no_grad():
        out = model(left, left.roll(-3, dims=-1))
    assert out.disparity.shape == out.uncertainty.shape == (2, 1, 64, 128)
    assert float(out.uncertainty.min()) >= 0.0 and float(out.uncertainty.max()) <= 1.0
    assert out.disparity_init is None and len(out.disparity_iterations) == 1
    model.train()
    out = model(left, left)
    assert len(out.disparity_iterations) == 2 and len(out.uncertainty_iterations) == 2
    assert all(bool(torch.isfinite(d).all()) for d in out.disparity_iterations)


def test_inputs_are_checked():
    model = _fast()
    with pytest.raises(ValueError, match='multiple of 32'):
        model(torch.zeros(1, 3, 60, 96), torch.zeros(1, 3, 60, 96))
    with pytest.raises(ValueError, match='differ'):
        model(torch.zeros(1, 3, 64, 96), torch.zeros(1, 3, 64, 128))


def test_the_fast_preset_builds_saves_and_loads_its_own_network(tmp_path):
    config = DRStereoConfig.preset('fast')
    assert config.architecture is Architecture.FAST
    assert config.to_dict()['architecture'] == 'fast'
    assert 'architecture' not in DRStereoConfig.lite().to_dict()  # older files unchanged
    assert DRStereoConfig.from_dict(config.to_dict()) == config
    assert isinstance(build_network(DRStereoConfig.lite()), DRStereo)
    model = _fast()
    path = save_checkpoint(tmp_path / 'fast.pt', model)
    loaded, _ = load_checkpoint(path)
    assert isinstance(loaded, FastDRStereo) and preset_name(loaded.config) == 'fast'
    x = torch.rand(1, 3, 64, 96) * 255
    with torch.no_grad():
        assert torch.allclose(loaded(x, x).disparity, model(x, x).disparity, atol=1e-5)
    with pytest.raises(ValueError, match='architecture must be one of'):
        DRStereoConfig(architecture='hitnet')
