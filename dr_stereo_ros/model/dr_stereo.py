"""DR-Stereo: IGEV-Stereo with UEC, UDR and UDC (paper §3)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import torch
from torch import nn
import torch.nn.functional as F

from .backbone import FeatureNetwork
from .config import DRStereoConfig
from .context import ContextEncoder
from .cost_volume import (CostAggregation, disparity_regression, GeometryLookup,
                          groupwise_correlation_volume)
from .layers import (compute_dtype, ConvBnAct, ConvInAct, FeatureAttention,
                     InstanceNorm2d, UpConcat)
from .uncertainty import ImageCue, udc_update, udr_probes, UncertaintyEstimator
from .update import MultiLevelUpdate
from .upsample import convex_upsample


#: The modules of the uncertainty head: UEC and, where the config has one, its
#: image cue (:attr:`DRStereo.uec_image` is None otherwise).
UNCERTAINTY_HEAD = ('uec', 'uec_image')


@dataclass
class DRStereoOutput:
    """
    What :meth:`DRStereo.forward` returns: (B, 1, H, W) maps at input resolution.

    :ivar disparity: the final left-view disparity in px.
    :ivar uncertainty: its UEC uncertainty in [0, 1].
    :ivar disparity_init: soft-argmin disparity d_0 (all stages kept, else None).
    :ivar disparity_udr: d_0 after UDR (all stages kept, else None).
    :ivar disparity_iterations: disparity after each update (only the last at inference).
    :ivar uncertainty_iterations: U of each of ``disparity_iterations``.
    :ivar uncertainty_probes: U at the UDR probes (all stages kept, with UDR; else None).
    :ivar probe_offset: the probes' distance s from d_0, in full-resolution px.
    """

    disparity: torch.Tensor
    uncertainty: torch.Tensor
    disparity_init: Optional[torch.Tensor] = None
    disparity_udr: Optional[torch.Tensor] = None
    disparity_iterations: List[torch.Tensor] = field(default_factory=list)
    uncertainty_iterations: List[torch.Tensor] = field(default_factory=list)
    uncertainty_probes: Optional[Tuple[torch.Tensor, torch.Tensor]] = None
    probe_offset: float = 0.0

    def stages(self) -> Dict[str, torch.Tensor]:
        """Return the kept stages' disparities: 'init', 'udr', 'update k'..., or only 'final'."""
        if self.disparity_init is None or self.disparity_udr is None:
            return {'final': self.disparity}
        out = {'init': self.disparity_init, 'udr': self.disparity_udr}
        for k, disparity in enumerate(self.disparity_iterations, start=1):
            out[f'update {k}'] = disparity
        return out


def check_pair_inputs(left: torch.Tensor, right: torch.Tensor) -> None:
    """Raise ValueError unless both are (B, 3, H, W) of one shape, H and W multiples of 32."""
    if left.dim() != 4 or left.shape[1] != 3:
        msg = f'expected (B, 3, H, W) images, got {tuple(left.shape)}'
        raise ValueError(msg)
    if left.shape != right.shape:
        msg = f'left {tuple(left.shape)} and right {tuple(right.shape)} differ'
        raise ValueError(msg)
    if left.shape[-2] % 32 or left.shape[-1] % 32:
        msg = (f'image size {tuple(left.shape[-2:])} must be a multiple of 32; '
               'pad it (StereoEstimator does this for you)')
        raise ValueError(msg)


def _in_block(in_ch: int, out_ch: int, stride: int) -> nn.Sequential:
    """Stem/spx block: conv-IN-LeakyReLU then conv-IN-ReLU (IGEV's ``stem_*``)."""
    return nn.Sequential(
        ConvInAct(in_ch, out_ch, kernel_size=3, stride=stride, padding=1),
        nn.Conv2d(out_ch, out_ch, 3, 1, 1, bias=False),
        InstanceNorm2d(out_ch), nn.ReLU())


def perturb_disparity(disp: torch.Tensor, amplitude: float) -> torch.Tensor:
    """
    Return ``disp`` (B, 1, h, w) plus a smooth random offset, clamped at 0.

    The offset is uniform in [-amplitude, amplitude] on a grid 4 times coarser than
    ``disp``, bilinearly upsampled; it is drawn from torch's global generator.
    """
    b, _, h, w = disp.shape
    coarse = (torch.rand(b, 1, max(1, h // 4), max(1, w // 4), device=disp.device) * 2 - 1)
    offset = F.interpolate(coarse * amplitude, size=(h, w), mode='bilinear',
                           align_corners=False)
    return (disp + offset.to(disp.dtype)).clamp_min(0.0)


class DRStereo(nn.Module):
    """Iterative stereo network estimating disparity and uncertainty (IGEV's module names)."""

    def __init__(self, config: Optional[DRStereoConfig] = None) -> None:
        """Build the network with random weights (nothing is downloaded)."""
        super().__init__()
        self.config = config or DRStereoConfig.paper()
        cfg = self.config
        levels = cfg.n_gru_layers
        hidden = tuple(cfg.hidden_dims)

        self.feature = FeatureNetwork(cfg.feature_encoder)
        self.stem_2 = _in_block(3, 32, 2)
        self.stem_4 = _in_block(32, 48, 2)
        self.conv = ConvInAct(96, 96, kernel_size=3, padding=1, stride=1)
        self.desc = nn.Conv2d(96, 96, kernel_size=1)

        g = cfg.gwc_groups
        self.corr_stem = ConvBnAct(g, 8, three_d=True, kernel_size=3, stride=1, padding=1)
        self.corr_feature_att = FeatureAttention(8, 96)
        self.cost_agg = CostAggregation(8, FeatureNetwork.out_channels)
        self.classifier = nn.Conv3d(8, 1, 3, 1, 1, bias=False)

        self.cnet = ContextEncoder(hidden, levels=levels, widths=cfg.context_widths,
                                   stem_stride=cfg.context_stem_stride)
        self.context_zqr_convs = nn.ModuleList(
            nn.Conv2d(hidden[i], hidden[i] * 3, 3, padding=1) for i in range(levels))
        geo_ch = cfg.geo_channels
        self.update_block = MultiLevelUpdate(
            geo_channels=geo_ch, hidden_dims=hidden, levels=levels,
            motion_dims=cfg.motion_dims, head_dim=cfg.disp_head_dim,
            head_leak=cfg.disp_head_leak)
        self.uec = UncertaintyEstimator(geo_ch, cfg.uec_dims)
        # The cue reads the matching features' input at 1/4: feature[0] and stem_4.
        self.uec_image: Optional[ImageCue] = (
            ImageCue(FeatureNetwork.out_channels[0] + 48, cfg.uec_image_channels,
                     cfg.uec_dims[0]) if cfg.uec_image_channels else None)

        self.spx = nn.Sequential(nn.ConvTranspose2d(64, 9, kernel_size=4, stride=2,
                                                    padding=1))
        self.spx_2 = UpConcat(24, 32, deconv=True, instance_norm=True)
        self.spx_4 = _in_block(96, 24, 1)
        self.spx_2_gru = UpConcat(32, 32, deconv=True, instance_norm=False)
        self.spx_gru = nn.Sequential(nn.ConvTranspose2d(64, 9, kernel_size=4, stride=2,
                                                        padding=1))
        #: Training only: amplitude (1/4-resolution px) of the smooth random offset that
        #: :func:`perturb_disparity` adds to the disparity the GRU updates start from.
        self.state_noise = 0.0

    def forward(self, left: torch.Tensor, right: torch.Tensor,
                iters: Optional[int] = None, *, stages: bool = False) -> DRStereoOutput:
        """
        Estimate disparity and uncertainty for a rectified pair.

        :param left: (B, 3, H, W) RGB in [0, 255], H and W multiples of 32.
        :param right: same shape as ``left``.
        :param iters: GRU updates (default: the config's train or valid count).
        :param stages: keep every stage at inference, as training does.
        :raises ValueError: for images of the wrong shape.
        """
        check_pair_inputs(left, right)
        cfg = self.config
        iters = iters or (cfg.train_iters if self.training else cfg.valid_iters)
        features_left, stem_2x, match_left, match_right = self._encode(left, right)
        disp, geo_volume = self._initial_disparity(match_left, match_right, features_left)

        # Training (also its BatchNorm recompute, without gradients) samples fp32.
        geo = GeometryLookup(match_left, match_right, geo_volume,
                             levels=cfg.corr_levels, radius=cfg.corr_radius,
                             bf16_stores=not self.training)

        # The image cue does not depend on d: once per pair, for every UEC call.
        image_term = (None if self.uec_image is None
                      else self.uec_image(features_left[0]))

        def uec(geo_feat: torch.Tensor) -> torch.Tensor:
            if image_term is None:
                return self.uec(geo_feat).float()
            return self.uec(geo_feat, image_term).float()

        def uncertainty_of(d: torch.Tensor) -> torch.Tensor:
            # ``d`` may stack several probes of the batch along dim 0.
            feats = [geo.lookup(chunk) for chunk in d.split(left.shape[0])]
            return uec(torch.cat(feats, 0))

        out = DRStereoOutput(disparity=disp, uncertainty=disp)
        every_stage = self.training or stages
        if every_stage:
            spx = self.spx(self.spx_2(self.spx_4(features_left[0]), stem_2x))
            spx_weights = F.softmax(spx.float(), dim=1)
            out.disparity_init = convex_upsample(disp * 4.0, spx_weights)
        if cfg.udr_step:
            below, above = udr_probes(disp, uncertainty_of, cfg.udr_step)
            disp = disp + cfg.udr_step * (below - above)
            if every_stage:
                out.uncertainty_probes = (convex_upsample(below, spx_weights),
                                          convex_upsample(above, spx_weights))
                out.probe_offset = 4.0 * cfg.udr_step
        if every_stage:
            out.disparity_udr = convex_upsample(disp * 4.0, spx_weights)

        if self.training and self.state_noise > 0:
            disp = perturb_disparity(disp, self.state_noise)
        hidden, context = self._context(left)
        pending_mask: Optional[torch.Tensor] = None
        for k in range(iters):
            disp = disp.detach()
            geo_feat = geo.lookup(disp)
            # Cast once for its two readers (the UEC and the motion encoder), whose
            # first layers are convolutions that autocast would feed the same values.
            geo_feat = geo_feat.to(compute_dtype(geo_feat))
            unc = uec(geo_feat)
            if pending_mask is not None:  # U(d_k) of the previous iteration's d_k
                # The upsampling weights are the disparity's: the uncertainty loss
                # must not shape them.
                out.uncertainty_iterations.append(
                    convex_upsample(unc, pending_mask.detach()))
            hidden, mask_feat, delta = self.update_block(hidden, context, geo_feat, disp)
            disp = udc_update(disp, delta.float(), unc, cfg.udc_modulation)
            if every_stage or k == iters - 1:
                pending_mask = self._upsample_weights(mask_feat, stem_2x)
                out.disparity_iterations.append(convex_upsample(disp * 4.0, pending_mask))
        final_unc = uncertainty_of(disp.detach())
        out.uncertainty_iterations.append(convex_upsample(final_unc, pending_mask.detach()))
        out.disparity = out.disparity_iterations[-1]
        out.uncertainty = out.uncertainty_iterations[-1]
        return out

    def _encode(self, left: torch.Tensor, right: torch.Tensor):
        """Return (left features per level, left 1/2 stem, left and right matching features)."""
        image1 = 2.0 * (left / 255.0) - 1.0
        image2 = 2.0 * (right / 255.0) - 1.0
        # Both views through the shared encoders in one batch.
        both = torch.cat((image1, image2), dim=0)
        feats = self.feature(both)
        stem_2 = self.stem_2(both)
        stem_4 = self.stem_4(stem_2)
        b = left.shape[0]
        feats[0] = torch.cat((feats[0], stem_4), dim=1)
        match = self.desc(self.conv(feats[0]))
        return [f[:b] for f in feats], stem_2[:b], match[:b], match[b:]

    def _initial_disparity(self, match_left: torch.Tensor, match_right: torch.Tensor,
                           features_left: List[torch.Tensor]):
        """Return (d_0 at 1/4 resolution, the aggregated geometry volume)."""
        cfg = self.config
        volume = groupwise_correlation_volume(match_left, match_right,
                                              cfg.disparity_bins, cfg.gwc_groups)
        volume = self.corr_stem(volume)
        volume = self.corr_feature_att(volume, features_left[0])
        geo_volume = self.cost_agg(volume, features_left)
        del volume
        prob = F.softmax(self.classifier(geo_volume).squeeze(1).float(), dim=1)
        return disparity_regression(prob), geo_volume

    def _context(self, left: torch.Tensor):
        """Return the initial hidden states and (z, r, q) context biases per level."""
        image1 = 2.0 * (left / 255.0) - 1.0
        hidden, context = [], []
        for (h, c), conv in zip(self.cnet(image1), self.context_zqr_convs):
            # fp32 even under bf16: the GRU blends small updates into it every iteration.
            hidden.append(torch.tanh(h).float())
            context.append(conv(torch.relu(c)).chunk(3, dim=1))
        return hidden, context

    def _upsample_weights(self, mask_feat: torch.Tensor,
                          stem_2x: torch.Tensor) -> torch.Tensor:
        """Convex-upsampling weights (B, 9, H, W) from the GRU's mask features."""
        return F.softmax(self.spx_gru(self.spx_2_gru(mask_feat, stem_2x)).float(), dim=1)
