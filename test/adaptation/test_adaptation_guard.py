"""The guard on a real network: an unchanged one passes, a damaged one is refused."""

from dr_stereo_ros.adaptation.frames import StereoFrame
from dr_stereo_ros.adaptation.guard import GuardTolerance, score_frames
from dr_stereo_ros.adaptation.loop import guard_check
from dr_stereo_ros.adaptation.reference import frame_tensors
from dr_stereo_ros.adaptation.run import split_frames
from dr_stereo_ros.data.synthetic.domain_shift import DomainShift, render_shifted
from dr_stereo_ros.inference import BUNDLED_WEIGHTS
from dr_stereo_ros.model.checkpoint import load_checkpoint
import pytest
import torch


def test_guard_refuses_a_damaged_network_and_passes_the_unchanged_one():
    torch.manual_seed(0)
    model, _ = load_checkpoint(BUNDLED_WEIGHTS)
    sample = render_shifted(DomainShift.none(), 4, 0, height=64, width=96,
                            max_disparity=16.0)
    held = [frame_tensors(model, StereoFrame(sample.left, sample.right, 'test', '0'))]
    initial = score_frames(held)
    assert initial.inconsistent < 0.2
    equal = GuardTolerance(photometric=0.0, inconsistent=0.0)
    assert guard_check(model, held, initial, equal).accepted
    # Damage the refinement until the disparity drifts (noise of twice the weights' mean
    # size; at half of it the bundled weights drift too little for every seed).
    with torch.no_grad():
        for param in model.update_block.parameters():
            param.add_(2.0 * torch.randn_like(param) * param.abs().mean())
    verdict = guard_check(model, held, initial, equal)
    assert not verdict.accepted
    assert any('left-right inconsistent' in reason for reason in verdict.reasons)


@pytest.mark.parametrize('count, trained, held', [
    (1, [0], [0]), (2, [0], [1]), (5, [0, 1, 3, 4], [2]), (10, [0, 1, 3, 4, 5, 6, 8, 9], [2, 7]),
])
def test_held_back_frames_spread_over_the_input(count, trained, held):
    assert split_frames(count) == (trained, held)
