"""The adaptation's GT-free losses and guard on hand-made arrays."""

from dr_stereo_ros.adaptation.guard import GuardScore, GuardTolerance, judge, score_frames
from dr_stereo_ros.adaptation.losses import (adaptation_loss, census_distance,
                                             edge_aware_smoothness, hidden_in_right_view,
                                             in_view,
                                             left_right_difference, occlusion_mask,
                                             Photometric, photometric_error,
                                             proxy_uncertainty_target, Reference,
                                             warp_from_right)
from dr_stereo_ros.adaptation.reference import FrameTensors
import numpy as np
import pytest
import torch

H, W, D = 24, 40, 5


def textured(seed=0, height=H, width=W):
    """Return a (1, 3, H, W) random texture in [0, 255]."""
    rng = np.random.default_rng(seed)
    return torch.from_numpy(rng.uniform(0, 255, (1, 3, height, width))).float()


def shifted_pair(gain=1.0, gamma=1.0):
    """Return (left, right) where right(x) = camera(left(x + D)): disparity D everywhere."""
    wide = textured(0, H, W + D)
    left = wide[..., :W]
    right = 255.0 * (wide[..., D:D + W] / 255.0) ** gamma * gain
    return left, right


def constant(value):
    """Return a (1, 1, H, W) map of ``value``."""
    return torch.full((1, 1, H, W), float(value))


@pytest.mark.parametrize('kind', list(Photometric))
def test_perfect_disparity_gives_zero_photometric_error(kind):
    left, right = shifted_pair()
    error = photometric_error(left, right, constant(D), kind)
    inside = in_view(constant(D))
    assert not inside[..., :D].any() and inside[..., D:].all()
    core = error[..., 4:-4, D + 4:-4]  # away from the census window's zero padding
    assert float(core.max()) < 1e-4
    wrong = photometric_error(left, right, constant(D + 2), kind)[..., 4:-4, D + 6:-4]
    assert float(wrong.mean()) > 0.1


def test_census_ignores_each_cameras_gain_and_gamma():
    left, right = shifted_pair(gain=0.7, gamma=1.4)
    census = census_distance(left, warp_from_right(right, constant(D)))[..., 4:-4, D + 4:-4]
    wrong = census_distance(left, warp_from_right(right, constant(D + 2)))[..., 4:-4, D + 6:-4]
    # Each channel's gamma moves the gray level a little, never its ordering much.
    assert float(census.mean()) < 0.1 < 0.3 < float(wrong.mean())
    l1 = (left - warp_from_right(right, constant(D))).abs()[..., D:] / 255.0
    assert float(l1.mean()) > 0.1  # what an L1 term would see instead


def test_warp_samples_right_at_x_minus_d():
    right = torch.arange(W, dtype=torch.float32).view(1, 1, 1, W).expand(1, 1, H, W)
    out = warp_from_right(right, constant(2.5))
    assert torch.allclose(out[0, 0, 3, 10:], torch.arange(10, W) - 2.5)
    assert float(out[0, 0, 3, 0]) == 0.0  # outside the view


def test_left_right_check_finds_the_occluded_strip():
    left_d = constant(4.0)
    right_d = constant(4.0)
    right_d[..., 10:14] = 9.0  # a nearer object in the right view at x_r 10..13
    diff = left_right_difference(left_d, right_d)
    # Left pixels 14..17 reproject onto it: their disparity disagrees by 5 px.
    assert torch.allclose(diff[0, 0, 0, 14:18], torch.full((4,), 5.0))
    assert float(diff[0, 0, 0, 20:].max()) == 0.0
    mask = occlusion_mask(left_d, right_d, threshold=1.0)
    row = mask[0, 0, 0]
    assert not row[:4].any()         # out of the right view
    assert not row[14:18].any()      # occluded
    assert row[4:14].all() and row[18:].all()


def test_occlusion_from_the_left_disparity_alone():
    disparity = constant(4.0)
    disparity[..., 20:26] = 9.0  # a nearer object: it lands on right x 11..16
    hidden = hidden_in_right_view(disparity)[0, 0, 0]
    # Background pixels 15..19 land on 11..15 too; 15 only just (within the margin).
    assert hidden[16:20].all()
    assert not hidden[:15].any() and not hidden[20:].any()
    assert not hidden_in_right_view(constant(4.0)).any()


def test_smoothness_is_zero_for_constant_and_lower_at_edges():
    image = textured(1)
    assert float(edge_aware_smoothness(constant(7.0), image)) == 0.0
    step = constant(4.0)
    step[..., W // 2:] = 8.0
    flat = torch.zeros_like(image)
    edge = flat.clone()
    edge[..., W // 2:] = 255.0
    assert float(edge_aware_smoothness(step, edge)) < 0.01 * float(
        edge_aware_smoothness(step, flat))


def test_proxy_target_follows_the_disagreement():
    target = proxy_uncertainty_target(torch.tensor([0.0, 2.0, 10.0]), 1.5, 3.0)
    assert torch.allclose(target, torch.sigmoid(torch.tensor([-3.0, 0.0, 12.0])))


def test_adaptation_loss_parts():
    left, right = shifted_pair()
    reference = Reference(disparity=constant(D), uncertainty=constant(0.05),
                          disparity_right=constant(D))
    disparity = constant(D + 1.0).requires_grad_(True)
    uncertainty = constant(0.5).requires_grad_(True)
    parts = adaptation_loss(left, right, disparity, uncertainty, reference)
    assert float(parts['distillation'].detach()) == pytest.approx(1.0)  # |D + 1 - D|
    # LR disagreement 1 px: target sigmoid(1.5 - 3); U = 0.5 is too high.
    parts['total'].backward()
    assert float(uncertainty.grad.sum()) > 0
    assert parts['photometric'] > 0.05
    unconfident = Reference(constant(D), constant(0.9), constant(D))
    assert float(adaptation_loss(left, right, disparity.detach(), uncertainty,
                                 unconfident)['distillation']) == 0.0


def frame_of(disparity, uncertainty, disparity_right):
    """Return a FrameTensors of the shifted pair with the given maps."""
    left, right = shifted_pair()
    return FrameTensors(left, right, Reference(disparity, uncertainty, disparity_right))


def test_guard_scores_a_right_disparity_better_and_catches_a_collapsed_u():
    good = score_frames([frame_of(constant(D), constant(0.1), constant(D))])
    wrong_d = constant(D)
    wrong_d[..., :, 20:] = D + 4
    u = constant(0.1)
    u[..., :, 20:] = 0.9  # U marks the wrong half
    bad = score_frames([frame_of(wrong_d, u, constant(D))])
    assert good.photometric < 0.02 and good.inconsistent == 0.0  # borders only
    assert bad.photometric > good.photometric + 0.1
    assert bad.inconsistent == pytest.approx(20 / (W - D), abs=0.05)
    assert bad.uncertainty_ranking < 0.1  # U ranks the inconsistent pixels first
    collapsed = score_frames([frame_of(wrong_d, constant(0.0), constant(D))])
    assert collapsed.uncertainty_ranking == pytest.approx(1.0, abs=0.05)
    verdict = judge(bad, collapsed, GuardTolerance(0.0, 0.0, 0.02))
    assert not verdict.accepted and verdict.reasons == (
        'U ranks the inconsistent pixels worse (1.000 > 0.000 of random)',)
    assert judge(bad, good).accepted and not judge(good, good).accepted
    assert not judge(good, bad).accepted and len(judge(good, bad).reasons) == 2


def test_guard_demands_a_clear_improvement_by_default():
    score = GuardScore(0.2, 0.05, 0.3)
    assert judge(score, score, GuardTolerance(0.0, 0.0, 0.0)).accepted
    assert not judge(score, score).accepted  # equal is not enough
    slightly = GuardScore(0.1999, 0.0488, 0.3)  # a measured run that was worse on GT
    assert not judge(score, slightly).accepted
    assert judge(score, GuardScore(0.197, 0.044, 0.31)).accepted
