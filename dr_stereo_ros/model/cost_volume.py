"""
Cost volumes: group-wise correlation, its 3-D regularisation, and G_f(d) lookups.

The combined geometry encoding volume is built once per image pair and sampled at
every update (as in RAFT-Stereo's ``CorrBlock1D`` and IGEV-Stereo).
"""

from __future__ import annotations

from typing import List

import torch
from torch import nn
import torch.nn.functional as F

from .layers import ConvBnAct, FeatureAttention, is_channels_last


#: Image columns per band product in :func:`groupwise_correlation_volume`.
_CORRELATION_CHUNK = 32


def groupwise_correlation_volume(left: torch.Tensor, right: torch.Tensor, bins: int,
                                 groups: int) -> torch.Tensor:
    """
    Group-wise correlation volume (B, groups, bins, H, W) of left-view features.

    ``volume[:, g, d, y, x]`` is the mean over group ``g``'s channels of
    ``left[..., y, x] * right[..., y, x - d]``; zero where ``x - d < 0``.

    Computed as matrix products: for every row and group, a chunk of ``T`` left
    pixels against the ``T + bins - 1`` right pixels they can match, whose band of
    ``bins`` diagonals is the volume. That is several times faster in bf16 on the
    CPU than one product and channel mean per disparity (README, Speed), and equal
    to rounding. The volume comes out in the layout of ``left`` (channels-last 3-D
    for channels-last features, else contiguous).
    """
    b, c, h, w = left.shape
    if c % groups != 0:
        msg = f'{c} feature channels cannot be split into {groups} groups'
        raise ValueError(msg)
    per_group = c // groups
    span = min(bins, w)
    rows = b * groups * h
    # (rows, W, c/g) left and (rows, c/g, span - 1 + W) right, zero-padded on the left
    # so that column x + e of the padded right view is x - d for e = span - 1 - d.
    lg = left.reshape(b, groups, per_group, h, w).permute(0, 1, 3, 4, 2)
    lg = lg.reshape(rows, w, per_group)
    rg = right.reshape(b, groups, per_group, h, w).permute(0, 1, 3, 2, 4)
    rg = F.pad(rg.reshape(rows, per_group, w), (span - 1, 0))
    band = lg.new_empty((rows, w, span))
    for x0 in range(0, w, _CORRELATION_CHUNK):
        t = min(_CORRELATION_CHUNK, w - x0)
        products = torch.bmm(lg[:, x0:x0 + t], rg[:, :, x0:x0 + t + span - 1])
        # products[r, i, i + e] for e in [0, span): the diagonals of the chunk.
        s_r, s_i, s_j = products.stride()
        band[:, x0:x0 + t] = products.as_strided((rows, t, span), (s_r, s_i + s_j, s_j),
                                                 products.storage_offset())
    volume = band.view(b, groups, h, w, span).flip(-1).permute(0, 1, 4, 2, 3)
    layout = torch.channels_last_3d if is_channels_last(left) else torch.contiguous_format
    volume = volume.contiguous(memory_format=layout) * (1.0 / per_group)
    if bins > span:
        volume = F.pad(volume, (0, 0, 0, 0, 0, bins - span))
    return volume


class CostAggregation(nn.Module):
    """
    3-D hourglass regularising the cost volume, guided by image features.

    Downsamples the volume three times (to 1/32 of the image), gating each scale with
    the matching-feature pyramid, then upsamples back to 8 channels at 1/4
    (IGEV-Stereo's ``hourglass``).
    """

    def __init__(self, ch: int = 8, feature_channels: tuple = (48, 64, 192, 160)) -> None:
        """Create the hourglass for a ``ch``-channel volume."""
        super().__init__()

        def down(i: int, o: int) -> nn.Sequential:
            return nn.Sequential(
                ConvBnAct(i, o, three_d=True, kernel_size=3, padding=1, stride=2),
                ConvBnAct(o, o, three_d=True, kernel_size=3, padding=1, stride=1))

        def fuse(i: int, o: int) -> nn.Sequential:
            return nn.Sequential(
                ConvBnAct(i, o, three_d=True, kernel_size=1, padding=0, stride=1),
                ConvBnAct(o, o, three_d=True, kernel_size=3, padding=1, stride=1),
                ConvBnAct(o, o, three_d=True, kernel_size=3, padding=1, stride=1))

        def up(i: int, o: int, last: bool = False) -> ConvBnAct:
            return ConvBnAct(i, o, transposed=True, three_d=True, bn=not last,
                             act=not last, kernel_size=4, padding=1, stride=2)

        _, f8, f16, f32 = feature_channels
        self.conv1 = down(ch, ch * 2)
        self.conv2 = down(ch * 2, ch * 4)
        self.conv3 = down(ch * 4, ch * 6)
        self.conv3_up = up(ch * 6, ch * 4)
        self.conv2_up = up(ch * 4, ch * 2)
        # Like IGEV-Stereo's, the last deconvolution owns a BatchNorm it never applies
        # (``bn=False``); it stays so that IGEV checkpoints load strictly.
        self.conv1_up = up(ch * 2, 8, last=True)
        self.agg_0 = fuse(ch * 8, ch * 4)
        self.agg_1 = fuse(ch * 4, ch * 2)
        self.feature_att_8 = FeatureAttention(ch * 2, f8)
        self.feature_att_16 = FeatureAttention(ch * 4, f16)
        self.feature_att_32 = FeatureAttention(ch * 6, f32)
        self.feature_att_up_16 = FeatureAttention(ch * 4, f16)
        self.feature_att_up_8 = FeatureAttention(ch * 2, f8)

    def forward(self, volume: torch.Tensor, features: List[torch.Tensor]) -> torch.Tensor:
        """Regularise ``volume`` (B, ch, D, H/4, W/4) with features [f4, f8, f16, f32]."""
        c1 = self.feature_att_8(self.conv1(volume), features[1])
        c2 = self.feature_att_16(self.conv2(c1), features[2])
        c3 = self.feature_att_32(self.conv3(c2), features[3])
        c2 = self.agg_0(torch.cat((self.conv3_up(c3), c2), dim=1))
        c2 = self.feature_att_up_16(c2, features[2])
        c1 = self.agg_1(torch.cat((self.conv2_up(c2), c1), dim=1))
        c1 = self.feature_att_up_8(c1, features[1])
        return self.conv1_up(c1)


def disparity_regression(probability: torch.Tensor) -> torch.Tensor:
    """Soft-argmin: expected disparity (B, 1, H, W) of a (B, D, H, W) distribution."""
    bins = torch.arange(probability.shape[1], dtype=probability.dtype,
                        device=probability.device).view(1, -1, 1, 1)
    return (probability * bins).sum(dim=1, keepdim=True)


def _window_lookup(values: torch.Tensor, start: torch.Tensor, taps: int) -> torch.Tensor:
    """
    Sample ``values`` (N, C, L) at ``start + k`` for ``k = 0..taps-1`` -> (N, C, taps).

    ``start`` (N, 1) is fractional; linear interpolation between the two neighbouring
    samples, a neighbour outside ``[0, L-1]`` contributing zero (grid_sample's
    ``zeros`` padding with ``align_corners=True``). The taps are one sample apart, so
    they share one interpolation weight and ``taps + 1`` gathered samples serve all
    of them (half the gathers of interpolating each tap on its own).
    """
    n, c, length = values.shape
    x0 = torch.floor(start)
    frac = (start - x0).unsqueeze(1)  # (N, 1, 1): the same for every tap
    idx = x0.long() + torch.arange(taps + 1, device=values.device)
    inside = ((idx >= 0) & (idx < length)).to(values.dtype).unsqueeze(1)
    samples = torch.gather(values, 2,
                           idx.clamp(0, length - 1).unsqueeze(1).expand(n, c, taps + 1))
    samples = samples * inside
    return samples[..., :taps] * (1.0 - frac) + samples[..., 1:] * frac


class GeometryLookup:
    """
    Pyramid of the geometry encoding volume and all-pairs correlation.

    ``lookup(disp)`` returns G_f(disp): for each pyramid level i and tap
    ``k in [-r, r]``, the ``C`` geometry channels at disparity ``disp / 2**i + k`` and
    the correlation of the left pixel with the right pixel at
    ``(x - disp) / 2**i + k``; channels ordered level by level, geometry first (the
    order IGEV-Stereo's motion encoder expects).
    """

    def __init__(self, match_left: torch.Tensor, match_right: torch.Tensor,
                 geo_volume: torch.Tensor, *, levels: int, radius: int) -> None:
        """
        Build the pyramids from 1/4-resolution features and volume (float32).

        :meth:`lookup` returns its features in the memory layout of
        ``match_left``, as a convolution would: channels-last for a network converted
        to it (see :mod:`dr_stereo_ros.inference.memory_format`), else contiguous.
        """
        self.channels_last = is_channels_last(match_left)
        with torch.autocast(geo_volume.device.type, enabled=False):
            self._build(match_left.float(), match_right.float(), geo_volume.float(), levels,
                        radius)

    def _build(self, match_left: torch.Tensor, match_right: torch.Tensor,
               geo_volume: torch.Tensor, levels: int, radius: int) -> None:
        b, c, d, h, w = geo_volume.shape
        self.levels = levels
        self.radius = radius
        self.shape = (b, h, w)
        geo = geo_volume.permute(0, 3, 4, 1, 2).reshape(b * h * w, c, d)
        corr = torch.einsum('bchx,bchy->bhxy', match_left, match_right)
        corr = corr.reshape(b * h * w, 1, w)
        self.geo_pyramid = [geo]
        self.corr_pyramid = [corr]
        for _ in range(levels - 1):
            geo = F.avg_pool1d(geo, 2, stride=2)
            corr = F.avg_pool1d(corr, 2, stride=2)
            self.geo_pyramid.append(geo)
            self.corr_pyramid.append(corr)
        self.x_coords = torch.arange(w, device=geo.device, dtype=torch.float32).view(
            1, 1, w).expand(b, h, w).reshape(-1, 1)

    @property
    def channels(self) -> int:
        """Return the number of channels :meth:`lookup` produces."""
        return self.levels * (2 * self.radius + 1) * (self.geo_pyramid[0].shape[1] + 1)

    def lookup(self, disp: torch.Tensor) -> torch.Tensor:
        """
        Return G_f(disp) as (B, channels, H, W) for a (B, 1, H, W) disparity (fp32).

        The result is fp32, channels-last when the matching features were.
        """
        with torch.autocast(disp.device.type, enabled=False):
            return self._lookup(disp)

    def _lookup(self, disp: torch.Tensor) -> torch.Tensor:
        b, h, w = self.shape
        d = disp.float().reshape(-1, 1)
        r = self.radius
        taps = 2 * r + 1
        parts = []
        for i in range(self.levels):
            scale = 2.0 ** i
            geo = _window_lookup(self.geo_pyramid[i], d / scale - r, taps)
            corr = _window_lookup(self.corr_pyramid[i], (self.x_coords - d) / scale - r, taps)
            parts.append(geo.reshape(b * h * w, -1))
            parts.append(corr.reshape(b * h * w, -1))
        out = torch.cat(parts, dim=1)
        # (B, C, H, W) over the pixel-major memory the samples were gathered in:
        # channels-last with no transposing copy, or transposed to contiguous.
        out = out.view(b, h, w, -1).permute(0, 3, 1, 2)
        return out if self.channels_last else out.contiguous()
