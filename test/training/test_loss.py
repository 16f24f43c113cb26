"""The DR loss, its weights and the uncertainty target against hand-computed values."""

import math

from dr_stereo_ros.model import DRStereoOutput
from dr_stereo_ros.training.loss import (dr_loss, DRLossConfig, rectification_weight,
                                         uncertainty_target)
import pytest
import torch


def _smooth_l1(x):
    x = abs(x)
    return 0.5 * x * x if x < 1.0 else x - 0.5


def _sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


def test_rectification_weight_values():
    d = torch.tensor([2.0, 10.0, 18.0])
    gt = torch.tensor([2.0, 2.0, 2.0])
    w = rectification_weight(d, gt, 1 / 8, 1 / 10)
    assert torch.allclose(w, torch.tensor([1.1, math.exp(-1) + 0.1, math.exp(-2) + 0.1]))
    assert not w.requires_grad


def test_uncertainty_target_values():
    d = torch.tensor([5.0, 7.0, 1.0])
    gt = torch.tensor([5.0, 5.0, 5.0])
    u = uncertainty_target(d, gt)
    expected = [_sigmoid(-3.0), _sigmoid(1.5 * 2 - 3.0), _sigmoid(1.5 * 4 - 3.0)]
    assert torch.allclose(u, torch.tensor(expected))
    assert float(u[1]) == pytest.approx(0.5)


def _map(*values):
    return torch.tensor(values, dtype=torch.float32).view(1, 1, 1, -1)


def test_dr_loss_matches_hand_computation():
    gt = _map(10.0, 20.0, 30.0)
    valid = _map(1, 1, 0).bool()  # the third pixel has no ground truth
    d0, dr = _map(12.0, 20.5, 0.0), _map(11.0, 20.0, 0.0)
    it1, it2 = _map(10.5, 23.0, 0.0), _map(10.0, 21.0, 0.0)
    u1, u2 = _map(0.2, 0.9, 0.5), _map(0.1, 0.4, 0.5)
    out = DRStereoOutput(disparity=it2, uncertainty=u2, disparity_init=d0,
                         disparity_udr=dr, disparity_iterations=[it1, it2],
                         uncertainty_iterations=[u1, u2])
    parts = dr_loss(out, gt, valid)

    def w(e):
        return math.exp(-abs(e) / 8) + 0.1

    def mean2(a, b):
        return (a + b) / 2

    init = mean2(w(2) * _smooth_l1(2), w(0.5) * _smooth_l1(0.5))
    udr = mean2(w(1) * _smooth_l1(1), w(0) * _smooth_l1(0))
    udc = 0.9 * mean2(w(0.5) * 0.5, w(3) * 3) + 1.0 * mean2(w(0) * 0, w(1) * 1)

    def target(e):
        return _sigmoid(1.5 * abs(e) - 3)

    uec = mean2(_smooth_l1(0.2 - target(0.5)), _smooth_l1(0.9 - target(3))) + \
        mean2(_smooth_l1(0.1 - target(0)), _smooth_l1(0.4 - target(1)))
    assert float(parts['init']) == pytest.approx(init, rel=1e-5)
    assert float(parts['udr']) == pytest.approx(udr, rel=1e-5)
    assert float(parts['udc']) == pytest.approx(udc, rel=1e-5)
    assert float(parts['uec']) == pytest.approx(uec, rel=1e-5)
    assert float(parts['total']) == pytest.approx(init + udr + udc + uec, rel=1e-5)
    assert float(parts['epe']) == pytest.approx(0.5)
    weighted = dr_loss(out, gt, valid, DRLossConfig(uncertainty_weight=10.0))
    assert float(weighted['uec']) == pytest.approx(uec, rel=1e-5)  # reported unweighted
    assert float(weighted['total']) == pytest.approx(init + udr + udc + 10 * uec, rel=1e-5)


def test_dr_loss_masks_disparities_beyond_the_maximum():
    gt = _map(10.0, 500.0)
    valid = _map(1, 1).bool()
    pred = _map(10.0, 0.0)
    out = DRStereoOutput(disparity=pred, uncertainty=pred * 0, disparity_init=pred,
                         disparity_udr=pred, disparity_iterations=[pred],
                         uncertainty_iterations=[pred * 0 + _sigmoid(-3.0)])
    parts = dr_loss(out, gt, valid, DRLossConfig(max_disparity=192))
    assert float(parts['total']) == pytest.approx(0.0, abs=1e-6)


def test_dr_loss_requires_training_output():
    pred = _map(1.0)
    out = DRStereoOutput(disparity=pred, uncertainty=pred)
    with pytest.raises(ValueError, match='training-mode'):
        dr_loss(out, pred, pred.bool())


def test_dr_loss_ignores_non_finite_ground_truth_like_an_invalid_pixel():
    """A NaN or inf GT at a 'valid' pixel gives the loss of that pixel marked invalid."""
    pred = _map(10.0, 3.0)
    unc = _map(0.2, 0.7)

    def parts_for(gt, valid):
        out = DRStereoOutput(disparity=pred, uncertainty=unc, disparity_init=pred,
                             disparity_udr=pred, disparity_iterations=[pred],
                             uncertainty_iterations=[unc])
        return dr_loss(out, gt, valid)

    reference = parts_for(_map(9.0, 0.0), _map(1, 0).bool())
    for bad in (math.nan, math.inf):
        parts = parts_for(_map(9.0, bad), _map(1, 1).bool())
        for key in ('total', 'init', 'udr', 'udc', 'uec', 'epe'):
            assert math.isfinite(float(parts[key])), key
            assert float(parts[key]) == pytest.approx(float(reference[key]), rel=1e-6), key


def test_uncertainty_loss_does_not_reach_the_disparity():
    """U_gt is a label: the UEC loss trains the uncertainty, never the disparity."""
    gt = _map(10.0, 2.0)
    disp = _map(9.0, 5.0).requires_grad_()
    unc = _map(0.3, 0.6).requires_grad_()
    target = uncertainty_target(disp, gt)
    assert not target.requires_grad
    out = DRStereoOutput(disparity=disp, uncertainty=unc, disparity_init=disp.detach(),
                         disparity_udr=disp.detach(), disparity_iterations=[disp],
                         uncertainty_iterations=[unc])
    dr_loss(out, gt, _map(1, 1).bool())['uec'].backward()
    assert disp.grad is None
    assert unc.grad is not None and float(unc.grad.abs().sum()) > 0


def test_the_probe_term_supervises_uec_at_both_udr_probes():
    gt = _map(10.0, 20.0)
    valid = _map(1, 1).bool()
    d0 = _map(11.0, 20.0)
    below, above = _map(0.3, 0.6), _map(0.8, 0.2)
    out = DRStereoOutput(disparity=d0, uncertainty=d0 * 0, disparity_init=d0,
                         disparity_udr=d0, disparity_iterations=[d0],
                         uncertainty_iterations=[d0 * 0],
                         uncertainty_probes=(below, above), probe_offset=2.0)
    without = dr_loss(out, gt, valid)
    with_probes = dr_loss(out, gt, valid, DRLossConfig(probe_weight=0.5))

    def term(u, e):
        return _smooth_l1(u - _sigmoid(1.5 * abs(e) - 3.0))

    # Probes at d0 - 2 = (9, 18) and d0 + 2 = (13, 22): errors (-1, -2) and (3, 2).
    probes = ((term(0.3, 1.0) + term(0.6, 2.0)) / 2 + (term(0.8, 3.0) + term(0.2, 2.0)) / 2)
    assert float(with_probes['uec'] - without['uec']) == pytest.approx(0.5 * probes, rel=1e-5)
    difference = float(with_probes['total'] - without['total'])
    assert difference == pytest.approx(0.5 * probes, rel=1e-5)


def test_distillation_loss_is_zero_on_the_teacher_and_smooth_l1_off_it():
    from dr_stereo_ros.training.loss import distillation_loss
    teacher = DRStereoOutput(disparity=torch.tensor([[[[10.0, 20.0, 300.0]]]]),
                             uncertainty=torch.tensor([[[[0.2, 0.4, 0.9]]]]))
    same = distillation_loss(teacher, teacher)
    assert float(same['distill']) == 0.0
    # Off by 0.5 px and 3 px; the teacher's 300 px pixel is past max_disparity: ignored.
    student = DRStereoOutput(disparity=torch.tensor([[[[10.5, 23.0, 0.0]]]]),
                             uncertainty=torch.tensor([[[[0.2, 0.8, 0.0]]]]))
    parts = distillation_loss(student, teacher, uncertainty_weight=0.5)
    disparity = (_smooth_l1(0.5) + _smooth_l1(3.0)) / 2
    uncertainty = (0.0 + _smooth_l1(0.4)) / 2
    assert math.isclose(float(parts['distill_disparity']), disparity, rel_tol=1e-6)
    assert math.isclose(float(parts['distill_uncertainty']), uncertainty, rel_tol=1e-5)
    assert math.isclose(float(parts['distill']), disparity + 0.5 * uncertainty, rel_tol=1e-5)
