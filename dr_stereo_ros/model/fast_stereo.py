"""The ``fast`` DR-Stereo network: a 1/8 cost volume, 2-D aggregation, refinement at 1/4."""

from __future__ import annotations

from typing import Optional, Tuple

import torch
from torch import nn
import torch.nn.functional as F

from .config import DRStereoConfig
from .cost_volume import disparity_regression, groupwise_correlation_volume
from .dr_stereo import check_pair_inputs, DRStereoOutput
from .uncertainty import udc_update, udr_probes, UncertaintyEstimator

#: Channels of :class:`FastFeatures` at 1/2, 1/4, 1/8 and 1/16.
FEATURE_WIDTHS = (16, 24, 48, 64)
#: Channels of the 2-D aggregation of the 1/8 cost volume.
AGGREGATION_WIDTH = 64


def _conv_relu(in_ch: int, out_ch: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    """3x3 convolution, BatchNorm (folded away at inference), ReLU."""
    return nn.Sequential(nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=dilation,
                                   dilation=dilation, bias=False),
                         nn.BatchNorm2d(out_ch), nn.ReLU(inplace=True))


def _upsample2(x: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, scale_factor=2.0, mode='bilinear', align_corners=False)


class ResidualConv(nn.Module):
    """
    A 3x3 convolution (dilated) and BatchNorm with an identity shortcut, then ReLU.

    ``conv`` feeds ``norm`` directly, so inference folds the BatchNorm into it
    (:func:`~dr_stereo_ros.inference.batch_norm_folding.fold_batch_norms`).
    """

    def __init__(self, channels: int, dilation: int) -> None:
        """Create the block for ``channels`` in and out, the convolution at ``dilation``."""
        super().__init__()
        self.conv = nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation,
                              bias=False)
        self.norm = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return ``relu(x + norm(conv(x)))``, the shape of ``x``."""
        return F.relu(x + self.norm(self.conv(x)))


def volume_lookup(volume: torch.Tensor, disp: torch.Tensor, radius: int) -> torch.Tensor:
    """
    Return ``volume`` read at ``d + k`` for k in [-r, r], linearly between its bins.

    :param volume: (B, D, H, W) correlation, bin ``i`` at disparity ``i``.
    :param disp: (B, 1, H, W) disparity in the volume's pixels.
    :return: (B, 2r + 1, H, W), channels-last; positions outside [0, D - 1] read 0.
    """
    bins = volume.shape[1]
    # Every tap has d's fractional part: 2r + 2 bins from floor(d) - r serve them all,
    # read in (B, H, W, bins) order so that each pixel's reads are adjacent.
    position = disp.float().permute(0, 2, 3, 1)
    low = torch.floor(position)
    frac = position - low
    offsets = torch.arange(-radius, radius + 2, device=disp.device)
    index = low.long() + offsets
    inside = (index >= 0) & (index < bins)
    values = torch.gather(volume.float().permute(0, 2, 3, 1), 3, index.clamp(0, bins - 1))
    values = values * inside
    taps = values[..., :-1] * (1.0 - frac) + values[..., 1:] * frac
    return taps.permute(0, 3, 1, 2)


def upsample4(low: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """
    Upsample ``low`` (B, 1, h, w) by 4: each output pixel a convex blend of a 3x3 patch.

    :param weights: (B, h, w, 9, 16) softmax weights over the edge-replicated patch
        (dim 3), for each of the 16 output pixels of a low-resolution pixel (row-major).
    :return: (B, 1, 4h, 4w); scale a disparity by 4 first.
    """
    b, _, h, w = low.shape
    patches = F.unfold(F.pad(low.float(), (1, 1, 1, 1), mode='replicate'), 3)
    patches = patches.view(b, 9, h, w).permute(0, 2, 3, 1).unsqueeze(-1)
    blended = (weights * patches).sum(dim=3).view(b, h, w, 4, 4)
    return blended.permute(0, 1, 3, 2, 4).reshape(b, 1, 4 * h, 4 * w)


class FastFeatures(nn.Module):
    """Matching features of an image in [-1, 1]: ``(f4, f8)``, a small U-Net to 1/16."""

    def __init__(self, widths: Tuple[int, int, int, int] = FEATURE_WIDTHS) -> None:
        """Create the encoder; ``widths``: channels at 1/2, 1/4, 1/8 and 1/16."""
        super().__init__()
        c2, c4, c8, c16 = widths
        self.down2 = _conv_relu(3, c2, stride=2)
        self.down4 = nn.Sequential(_conv_relu(c2, c4, stride=2), ResidualConv(c4, 1))
        self.down8 = nn.Sequential(_conv_relu(c4, c8, stride=2), ResidualConv(c8, 1),
                                   ResidualConv(c8, 1))
        self.down16 = nn.Sequential(_conv_relu(c8, c16, stride=2), ResidualConv(c16, 1),
                                    ResidualConv(c16, 1))
        self.up8 = _conv_relu(c16 + c8, c8)
        self.up4 = _conv_relu(c8 + c4, c4)
        self.out8 = nn.Conv2d(c8, c8, 3, padding=1)
        self.out4 = nn.Conv2d(c4, c4, 3, padding=1)

    def forward(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Return ``(f4, f8)`` for (B, 3, H, W) input, H and W multiples of 16."""
        x4 = self.down4(self.down2(x))
        x8 = self.down8(x4)
        x16 = self.down16(x8)
        x8 = self.up8(torch.cat((x8, _upsample2(x16)), dim=1))
        x4 = self.up4(torch.cat((x4, _upsample2(x8)), dim=1))
        return self.out4(x4), self.out8(x8)


class FastDRStereo(nn.Module):
    """
    DR-Stereo for CPU budgets: the same outputs and losses as :class:`DRStereo`.

    Uses of the config: ``max_disp``, ``hidden_dims[0]`` (refinement width),
    ``corr_radius``, ``uec_dims``, ``udr_step``, ``udc_modulation``, ``train_iters``,
    ``valid_iters``; the other widths are :data:`FEATURE_WIDTHS` and
    :data:`AGGREGATION_WIDTH`.
    """

    def __init__(self, config: DRStereoConfig) -> None:
        """Build the network with random weights (nothing is downloaded)."""
        super().__init__()
        self.config = config
        width = config.hidden_dims[0]
        agg = AGGREGATION_WIDTH
        bins = config.max_disp // 8
        self.feature = FastFeatures(FEATURE_WIDTHS)
        c4, c8 = FEATURE_WIDTHS[1:3]
        self.aggregate = nn.Sequential(
            _conv_relu(bins + c8, agg), ResidualConv(agg, 1), ResidualConv(agg, 2),
            ResidualConv(agg, 4), ResidualConv(agg, 1), nn.Conv2d(agg, bins, 3, padding=1))
        # The raw correlation, scaled, is added to the aggregation's logits.
        self.correlation_gain = nn.Parameter(torch.tensor(4.0))
        taps = 2 * config.corr_radius + 1
        self.uec = UncertaintyEstimator(taps, config.uec_dims)
        self.refine_in = _conv_relu(taps + c4 + 2, width)
        self.refine = nn.Sequential(ResidualConv(width, 1), ResidualConv(width, 2))
        self.delta = nn.Conv2d(width, 1, 3, padding=1)
        self.mask = nn.Conv2d(width, 9 * 16, 1)

    def forward(self, left: torch.Tensor, right: torch.Tensor,
                iters: Optional[int] = None, *, stages: bool = False) -> DRStereoOutput:
        """
        Estimate disparity and uncertainty for a rectified pair (see :meth:`DRStereo.forward`).

        :param left: (B, 3, H, W) RGB in [0, 255], H and W multiples of 32.
        :raises ValueError: for images of the wrong shape.
        """
        check_pair_inputs(left, right)
        cfg = self.config
        iters = iters or (cfg.train_iters if self.training else cfg.valid_iters)
        b = left.shape[0]
        both = torch.cat((left, right), dim=0).mul_(2.0 / 255.0).sub_(1.0)
        f4, f8 = self.feature(both)
        f4l = f4[:b]
        corr8 = groupwise_correlation_volume(f8[:b], f8[b:], cfg.max_disp // 8, 1).squeeze(1)
        logits = (self.aggregate(torch.cat((corr8, f8[:b]), dim=1))
                  + self.correlation_gain * corr8)
        prob = F.softmax(logits.float(), dim=1)
        disp = 2.0 * F.interpolate(disparity_regression(prob), scale_factor=2.0,
                                   mode='bilinear', align_corners=False)
        radius = cfg.corr_radius
        volume = groupwise_correlation_volume(f4[:b], f4[b:], cfg.max_disp // 4, 1).squeeze(1)

        def uncertainty_of(d: torch.Tensor) -> torch.Tensor:
            feats = [volume_lookup(volume, chunk, radius) for chunk in d.split(b)]
            return self.uec(torch.cat(feats, 0)).float()

        out = DRStereoOutput(disparity=disp, uncertainty=disp)
        every_stage = self.training or stages
        if every_stage:
            out.disparity_init = 4.0 * F.interpolate(disp, scale_factor=4.0, mode='bilinear',
                                                     align_corners=False)
        if cfg.udr_step:
            below, above = udr_probes(disp, uncertainty_of, cfg.udr_step)
            disp = disp + cfg.udr_step * (below - above)
            if every_stage:
                out.uncertainty_probes = tuple(
                    F.interpolate(u, scale_factor=4.0, mode='bilinear', align_corners=False)
                    for u in (below, above))
                out.probe_offset = 4.0 * cfg.udr_step
        if every_stage:
            out.disparity_udr = 4.0 * F.interpolate(disp, scale_factor=4.0, mode='bilinear',
                                                    align_corners=False)
        weights: Optional[torch.Tensor] = None
        scale = 1.0 / max(cfg.max_disp / 4.0, 1.0)  # d at 1/4 resolution, about [0, 1]
        for k in range(iters):
            disp = disp.detach() if self.training else disp
            corr = volume_lookup(volume, disp, radius)
            unc = self.uec(corr).float()
            if weights is not None:
                out.uncertainty_iterations.append(upsample4(unc, weights.detach()))
            x = self.refine(self.refine_in(torch.cat((corr, f4l, disp * scale, unc), 1)))
            disp = udc_update(disp, self.delta(x).float(), unc, cfg.udc_modulation)
            if every_stage or k == iters - 1:
                # (B, h, w, 144) is the convolution's own layout where it runs channels-last.
                mask = self.mask(x).float().permute(0, 2, 3, 1)
                weights = F.softmax(mask.reshape(*mask.shape[:3], 9, 16), dim=3)
                out.disparity_iterations.append(upsample4(disp * 4.0, weights))
        final = uncertainty_of(disp.detach())
        out.uncertainty_iterations.append(upsample4(final, weights.detach()))
        out.disparity = out.disparity_iterations[-1]
        out.uncertainty = out.uncertainty_iterations[-1]
        return out
