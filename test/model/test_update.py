"""The GRU update block: restarting its disparity head, its leaky activation, the mask's detach."""

from dr_stereo_ros.model.config import DRStereoConfig
from dr_stereo_ros.model.dr_stereo import DRStereo
from dr_stereo_ros.model.update import DisparityHead, MotionEncoder
import pytest
import torch


def test_a_restarted_head_outputs_zero_has_live_units_and_is_seeded():
    head = DisparityHead(16, 24)
    with torch.no_grad():
        head.conv1.bias.fill_(-10.0)  # every ReLU dead, as in the bundled weights
    head.restart(seed=5)
    h = torch.rand(2, 16, 12, 20) * 2 - 1
    assert torch.count_nonzero(head(h)) == 0
    hidden = torch.relu(head.conv1(h))
    assert 0.2 < float((hidden > 0).float().mean()) < 0.8
    again = DisparityHead(16, 24)
    again.restart(seed=5)
    assert torch.equal(again.conv1.weight, head.conv1.weight)
    other = DisparityHead(16, 24)
    other.restart(seed=6)
    assert not torch.equal(other.conv1.weight, head.conv1.weight)


def test_a_restarted_head_learns_from_its_first_step():
    head = DisparityHead(8, 12)
    head.restart(seed=1)
    h = torch.rand(1, 8, 6, 6)
    head(h).sub(1.0).abs().mean().backward()
    assert head.conv2.weight.grad.abs().sum() > 0


def test_a_leaky_head_passes_gradient_through_units_a_relu_head_has_lost():
    grads = {}
    for leak in (0.0, 0.1):
        head = DisparityHead(8, 12, leak)
        with torch.no_grad():
            head.conv1.bias.fill_(-10.0)  # every pre-activation negative
        head(torch.rand(1, 8, 6, 6)).sum().backward()
        grads[leak] = float(head.conv1.weight.grad.abs().sum())
    assert grads[0.0] == 0.0
    assert grads[0.1] > 0.0


def test_the_head_leak_is_part_of_the_architecture_only_when_set():
    assert 'disp_head_leak' not in DRStereoConfig.lite().to_dict()
    leaky = DRStereoConfig.lite().with_overrides(disp_head_leak=0.1)
    assert DRStereoConfig.from_dict(leaky.to_dict()) == leaky
    assert DRStereo(leaky).update_block.disp_head.leak == 0.1
    with pytest.raises(ValueError, match=r'disp_head_leak must be in \[0, 1\)'):
        DRStereoConfig.lite().with_overrides(disp_head_leak=1.0)


def test_rescaling_the_motion_encoder_scales_its_features_exactly_but_not_the_disparity():
    torch.manual_seed(0)
    encoder = MotionEncoder(18, (8, 8, 16))
    disp, geo = torch.rand(1, 1, 6, 8) * 20, torch.randn(1, 18, 6, 8)
    before = encoder(disp, geo)
    encoder.rescale_output(0.25)
    after = encoder(disp, geo)
    assert torch.allclose(after[:, :-1], 0.25 * before[:, :-1], atol=1e-6)
    assert torch.equal(after[:, -1], disp[:, 0])
    assert before[:, :-1].abs().sum() > 0


def test_a_detached_upsampling_mask_keeps_its_values_but_not_its_gradient_into_the_gru():
    config = DRStereoConfig.lite()
    grads, masks = {}, {}
    for detach in (False, True):
        torch.manual_seed(0)
        block = DRStereo(config).update_block
        block.detach_mask_state = detach
        dims = config.hidden_dims
        hidden = [torch.rand(1, dims[0], 8, 12) * 2 - 1, torch.rand(1, dims[1], 4, 6) * 2 - 1]
        context = [tuple(torch.randn(1, dims[i], *hidden[i].shape[2:]) for _ in range(3))
                   for i in range(2)]
        geo = torch.randn(1, config.geo_channels, 8, 12)
        _, mask_feat, _ = block(hidden, context, geo, torch.rand(1, 1, 8, 12) * 10)
        mask_feat.sum().backward()
        masks[detach] = mask_feat.detach()
        grad = block.gru04.convq.weight.grad
        grads[detach] = 0.0 if grad is None else float(grad.abs().sum())
        assert block.mask_feat_4[0].weight.grad.abs().sum() > 0
    assert torch.equal(masks[True], masks[False])
    assert grads[False] > 0
    assert grads[True] == 0
