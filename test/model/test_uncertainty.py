"""UEC head (and its image cue), UDR and UDC against hand-computed values."""

import math

from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import warm_start_state_dict
from dr_stereo_ros.model.uncertainty import (ImageCue, udc_update, udr_update,
                                             UncertaintyEstimator)
import pytest
import torch


def test_udr_moves_towards_the_more_certain_probe():
    disp = torch.tensor([[[[10.0, 20.0]]]])

    def uncertainty_of(d):
        # More certain (lower U) at larger disparity: U = 1 - d / 100.
        return 1.0 - d / 100.0

    out = udr_update(disp, uncertainty_of, step=2.0)
    # d + s * (U(d - s) - U(d + s)) = d + 2 * ((1 - (d-2)/100) - (1 - (d+2)/100))
    expected = disp + 2.0 * (4.0 / 100.0)
    assert torch.allclose(out, expected)


def test_udr_with_zero_step_is_identity():
    disp = torch.rand(1, 1, 3, 4)
    assert torch.equal(udr_update(disp, lambda d: d, 0.0), disp)


def test_udc_hand_values():
    disp = torch.tensor([5.0, 5.0, 5.0, 5.0])
    delta = torch.tensor([0.5, 8.0, -8.0, 100.0])
    unc = torch.tensor([0.0, 0.0, 1.0, 0.5])
    m = 4.0
    out = udc_update(disp, delta, unc, m)
    expected = [5.0 + m * math.tanh(0.5 / m),
                5.0 + m * math.tanh(2.0),
                5.0 - m * math.tanh(2.0) * 1.5,
                5.0 + m * math.tanh(25.0) * 1.25]
    assert torch.allclose(out, torch.tensor(expected))
    # A single update is bounded by 1.5 m whatever the raw update.
    assert float((out - disp).abs().max()) <= 1.5 * m


def test_uec_outputs_probabilities_and_has_paper_size():
    head = UncertaintyEstimator(162, (64, 32)).eval()
    assert sum(p.numel() for p in head.parameters()) == 171_137
    with torch.no_grad():
        u = head(torch.randn(2, 162, 5, 7) * 10)
    assert u.shape == (2, 1, 5, 7)
    assert float(u.min()) > 0.0 and float(u.max()) < 1.0


def test_the_image_term_enters_the_first_block_and_is_repeated_for_every_probe():
    torch.manual_seed(0)
    head = UncertaintyEstimator(18, (8, 4)).eval()
    geo = torch.randn(4, 18, 5, 7)  # two probes of the same two pairs, probe-major
    term = torch.randn(2, 8, 5, 7)
    with torch.no_grad():
        stacked = head(geo, term)
        per_probe = torch.cat([head(geo[:2], term), head(geo[2:], term)])
        # The term is added to the first block's normalised convolution.
        res1 = head.res1
        inner = res1.norm1(res1.conv1(geo[:2])) + term
        y = torch.relu(res1.norm2(res1.conv2(torch.relu(inner))))
        by_hand = torch.sigmoid(head.head(head.res2(torch.relu(res1.downsample(geo[:2]) + y))))
        plain = head(geo)
    assert torch.allclose(stacked, per_probe, atol=1e-6)
    assert torch.allclose(stacked[:2], by_hand, atol=1e-6)
    assert float((stacked - plain).abs().max()) > 1e-3
    with pytest.raises(ValueError, match='not whole probes'):
        head(geo[:3], term)


def test_the_image_cue_starts_at_zero_with_a_gradient_on_its_last_layer():
    torch.manual_seed(0)
    cue = ImageCue(6, 4, 8)
    features = torch.randn(2, 6, 5, 7)
    out = cue(features)
    assert out.shape == (2, 8, 5, 7) and float(out.detach().abs().max()) == 0.0
    out.sum().backward()
    assert float(cue.expand.weight.grad.abs().sum()) > 0


def test_a_network_with_the_cue_warm_started_without_it_computes_the_same():
    torch.manual_seed(0)
    source = DRStereo(DRStereoConfig.lite()).eval()
    target = DRStereo(DRStereoConfig.lite().with_overrides(uec_image_channels=8)).eval()
    report = warm_start_state_dict(target, source.state_dict())
    assert report.missing and all(k.startswith('uec_image.') for k in report.missing)
    assert not report.unexpected
    left = torch.rand(1, 3, 64, 96) * 255
    right = torch.roll(left, -4, dims=3)
    with torch.no_grad():
        before, after = source(left, right, iters=1), target(left, right, iters=1)
        torch.nn.init.normal_(target.uec_image.expand.weight)
        moved = target(left, right, iters=1)
    assert torch.equal(before.disparity, after.disparity)
    assert torch.equal(before.uncertainty, after.uncertainty)
    # Once the cue is non-zero it changes U (and, through UDR and UDC, the disparity).
    assert float((moved.uncertainty - before.uncertainty).abs().max()) > 1e-3


def test_the_cue_is_configured_and_absent_by_default():
    assert DRStereo(DRStereoConfig.lite()).uec_image is None
    # Without the cue the config is written as before it existed (older releases read it).
    assert 'uec_image_channels' not in DRStereoConfig.lite().to_dict()
    with_cue = DRStereoConfig.lite().with_overrides(uec_image_channels=8)
    assert with_cue.to_dict()['uec_image_channels'] == 8
    assert DRStereoConfig.from_dict(with_cue.to_dict()) == with_cue
    assert DRStereoConfig.from_dict(DRStereoConfig.lite().to_dict()) == DRStereoConfig.lite()
    with pytest.raises(ValueError, match='uec_image_channels must be >= 0'):
        DRStereoConfig.lite().with_overrides(uec_image_channels=-1)
