"""
The DR loss of DR-Stereo (paper §3.3-3.4).

``L_init + L_UDR + L_UDC + sum_i L_UEC(d_UDC^i)``, disparity terms weighted by
``w_DR = exp(-alpha |d - d_gt|) + beta``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict

import torch
import torch.nn.functional as F

from ..model import DRStereoOutput


@dataclass(frozen=True)
class DRLossConfig:
    """
    Constants of the DR loss; the defaults are the paper's.

    :ivar gamma: iteration i of T is weighted ``gamma ** (T - i)``.
    :ivar uncertainty_slope: a, ``uncertainty_threshold``: thr of U_gt = sigmoid(a e - thr).
    :ivar uncertainty_weight: weight of the UEC term (the reported ``'uec'`` is unweighted).
    :ivar max_disparity: GT at or above it is ignored; ``probe_weight``: UEC at the probes.
    """

    alpha: float = 1.0 / 8.0
    beta: float = 1.0 / 10.0
    gamma: float = 0.9
    uncertainty_slope: float = 1.5
    uncertainty_threshold: float = 3.0
    uncertainty_weight: float = 1.0
    max_disparity: float = 192.0
    probe_weight: float = 0.0


def rectification_weight(disp: torch.Tensor, gt: torch.Tensor, alpha: float,
                         beta: float) -> torch.Tensor:
    """Return w_DR = exp(-alpha |d - d_gt|) + beta (treated as a constant weight)."""
    return (torch.exp(-alpha * (disp - gt).abs()) + beta).detach()


def uncertainty_target(disp: torch.Tensor, gt: torch.Tensor, slope: float = 1.5,
                       threshold: float = 3.0) -> torch.Tensor:
    """Return U_gt(d) = sigmoid(a |d_gt - d| - thr), the soft 'is wrong' label."""
    return torch.sigmoid(slope * (gt - disp.detach()).abs() - threshold)


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    count = mask.sum()
    return (values * mask).sum() / count.clamp_min(1.0)


def dr_loss(output: DRStereoOutput, gt: torch.Tensor, valid: torch.Tensor,
            config: DRLossConfig = DRLossConfig()) -> Dict[str, torch.Tensor]:
    """
    Compute the DR loss and its parts for one training forward pass.

    :param output: the training-mode output; ``gt``, ``valid``: (B, 1, H, W).
    :return: 'total', 'init', 'udr', 'udc', 'uec' (probes included) and 'epe' (logging).
    :raises ValueError: if the output lacks the training intermediates.
    """
    if output.disparity_init is None or output.disparity_udr is None:
        msg = 'dr_loss needs a training-mode output (call model.train() first)'
        raise ValueError(msg)
    mask = (valid.bool() & (gt < config.max_disparity) & torch.isfinite(gt)).float()
    gt = torch.where(mask.bool(), gt, torch.zeros_like(gt))
    a, b = config.alpha, config.beta

    def weighted_smooth_l1(d: torch.Tensor) -> torch.Tensor:
        per_pixel = F.smooth_l1_loss(d, gt, reduction='none')
        return _masked_mean(rectification_weight(d, gt, a, b) * per_pixel, mask)

    loss_init = weighted_smooth_l1(output.disparity_init)
    loss_udr = weighted_smooth_l1(output.disparity_udr)
    iterations = output.disparity_iterations
    total_iters = len(iterations)
    loss_udc = gt.new_zeros(())
    for i, d in enumerate(iterations, start=1):
        weight = config.gamma ** (total_iters - i)
        per_pixel = rectification_weight(d, gt, a, b) * (d - gt).abs()
        loss_udc = loss_udc + weight * _masked_mean(per_pixel, mask)
    loss_uec = gt.new_zeros(())
    for d, u in zip(iterations, output.uncertainty_iterations):
        target = uncertainty_target(d, gt, config.uncertainty_slope,
                                    config.uncertainty_threshold)
        per_pixel = F.smooth_l1_loss(u, target, reduction='none')
        loss_uec = loss_uec + _masked_mean(per_pixel, mask)
    loss_probe = gt.new_zeros(())
    if config.probe_weight and output.uncertainty_probes is not None:
        for sign, u in zip((-1.0, 1.0), output.uncertainty_probes):
            probe = output.disparity_init + sign * output.probe_offset
            target = uncertainty_target(probe, gt, config.uncertainty_slope,
                                        config.uncertainty_threshold)
            per_pixel = F.smooth_l1_loss(u, target, reduction='none')
            loss_probe = loss_probe + _masked_mean(per_pixel, mask)
    loss_uec = loss_uec + config.probe_weight * loss_probe
    total = loss_init + loss_udr + loss_udc + config.uncertainty_weight * loss_uec
    with torch.no_grad():
        epe = _masked_mean((output.disparity - gt).abs(), mask)
    return {'total': total, 'init': loss_init, 'udr': loss_udr, 'udc': loss_udc,
            'uec': loss_uec, 'epe': epe}


def distillation_loss(output: DRStereoOutput, teacher: DRStereoOutput, *,
                      max_disparity: float = 192.0,
                      uncertainty_weight: float = 0.5) -> Dict[str, torch.Tensor]:
    """
    Compute the loss of a student against a teacher's inference output on the same pair.

    Smooth L1 of the student's final and initial disparities against the teacher's
    disparity, plus ``uncertainty_weight`` x smooth L1 of the uncertainties, over every
    pixel where the teacher's disparity is finite and below ``max_disparity``.

    :return: 'distill' (weighted sum), 'distill_disparity' and 'distill_uncertainty'.
    """
    target = teacher.disparity.detach().float()
    mask = (torch.isfinite(target) & (target < max_disparity) & (target >= 0)).float()
    target = torch.where(mask.bool(), target, torch.zeros_like(target))
    disparity = _masked_mean(F.smooth_l1_loss(output.disparity, target, reduction='none'),
                             mask)
    if output.disparity_init is not None:
        init = F.smooth_l1_loss(output.disparity_init, target, reduction='none')
        disparity = disparity + 0.5 * _masked_mean(init, mask)
    uncertainty = _masked_mean(F.smooth_l1_loss(output.uncertainty,
                                                teacher.uncertainty.detach().float(),
                                                reduction='none'), mask)
    return {'distill': disparity + uncertainty_weight * uncertainty,
            'distill_disparity': disparity, 'distill_uncertainty': uncertainty}
