"""The GRU update block's disparity head: restarting it for refinement training."""

from dr_stereo_ros.model.update import DisparityHead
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
