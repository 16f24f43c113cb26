"""Cost volumes: group-wise correlation, its 3-D regularisation, and G_f(d) lookups."""

from __future__ import annotations

from typing import List, Optional, Tuple

import torch
from torch import nn
import torch.nn.functional as F

from .layers import ConvBnAct, FeatureAttention, is_channels_last


#: Image columns per band product in :func:`groupwise_correlation_volume`.
_CORRELATION_CHUNK = 32


def tracing() -> bool:
    """Return True while the network is traced (ONNX export, ``torch.jit.trace``)."""
    return torch.jit.is_tracing() or torch.onnx.is_in_onnx_export()


def _band(products: torch.Tensor, span: int) -> torch.Tensor:
    """Return the view ``band[r, i, d] = products[r, i, t - 1 - i + d]``, ``d < span``."""
    rows, t, length = products.shape
    if t == 1:
        return products
    flat = products.reshape(rows, t * length)[:, t - 1:t - 1 + t * (length - 1)]
    return flat.reshape(rows, t, length - 1)[:, :, :span]


def groupwise_correlation_volume(left: torch.Tensor, right: torch.Tensor, bins: int,
                                 groups: int) -> torch.Tensor:
    """
    Return the (B, groups, bins, H, W) group-wise correlation of left-view features.

    ``volume[:, g, d, y, x]`` is the mean over group ``g``'s channels of
    ``left[..., y, x] * right[..., y, x - d]``, zero where ``x - d < 0``; in the layout of
    ``left``. ValueError if the channels do not split into ``groups``.
    """
    b, c, h, w = left.shape
    if c % groups != 0:
        msg = f'{c} feature channels cannot be split into {groups} groups'
        raise ValueError(msg)
    per_group = c // groups
    span = min(bins, w)
    rows = b * groups * h
    # (rows, W, c/g) left; (rows, c/g, W + span - 1) right with its columns reversed,
    # zero-padded after them: column k is the right view's W - 1 - k.
    lg = left.reshape(b, groups, per_group, h, w).permute(0, 1, 3, 4, 2)
    lg = lg.reshape(rows, w, per_group) * (1.0 / per_group)
    rg = right.reshape(b, groups, per_group, h, w).permute(0, 1, 3, 2, 4)
    rg = F.pad(rg.reshape(rows, per_group, w).flip(-1), (0, span - 1))
    layout = torch.channels_last_3d if is_channels_last(left) else torch.contiguous_format
    bands = []
    for x0 in range(0, w, _CORRELATION_CHUNK):
        t = min(_CORRELATION_CHUNK, w - x0)
        first = w - x0 - t  # reversed column of right pixel x0 + t - 1
        products = torch.bmm(lg[:, x0:x0 + t], rg[:, :, first:first + t + span - 1])
        # products[r, i, t - 1 - i + d]: left pixel x0 + i against right x0 + i - d.
        bands.append(_band(products, span))
    if tracing():  # concatenated and padded: no writes into views (see tracing)
        volume = torch.cat(bands, dim=1).view(b, groups, h, w, span).permute(0, 1, 4, 2, 3)
        if bins > span:
            volume = F.pad(volume, (0, 0, 0, 0, 0, bins - span))
        return volume.contiguous(memory_format=layout)
    volume = torch.empty((b, groups, bins, h, w), dtype=lg.dtype, device=lg.device,
                         memory_format=layout)
    if bins > span:
        volume[:, :, span:].zero_()
    target = volume[:, :, :span].permute(0, 1, 3, 4, 2)  # (B, groups, H, W, span) view
    x0 = 0
    for band in bands:
        t = band.shape[1]
        target[:, :, :, x0:x0 + t] = band.view(b, groups, h, t, span)
        x0 += t
    return volume


class CostAggregation(nn.Module):
    """3-D hourglass regularising the cost volume, guided by image features."""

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


def _window_lookup(store: torch.Tensor, start: torch.Tensor, offsets: torch.Tensor,
                   bounds: torch.Tensor, taps: int) -> torch.Tensor:
    """
    Return (N, K, taps, C): ``taps`` rows of ``store`` interpolated from each window's start.

    :param store: (N, L, C) contiguous pyramid store (:func:`_level_store`).
    :param start: (N, K) fractional start of each window, in rows of its level.
    :param offsets: (K,) store row of each window's level row 0.
    :param bounds: (2, K) first and last store row a window may start at (reads zeros).
    """
    if not store.is_contiguous():
        msg = 'the store must be contiguous (as _level_store makes it): windows are runs of it'
        raise ValueError(msg)
    n, length, channels = store.shape
    k = start.shape[1]
    row0 = torch.floor(start)
    weight = (start - row0).to(store.dtype).view(n, k, 1, 1)
    first = torch.clamp(row0.long() + offsets, bounds[0], bounds[1])
    first = first + (torch.arange(n, device=store.device) * length).view(n, 1)
    if tracing() or (torch.is_grad_enabled() and store.requires_grad):
        # One index per row: fast backward, and traceable.
        rows = first.unsqueeze(-1) + torch.arange(taps + 1, device=store.device)
        samples = store.reshape(n * length, channels).index_select(0, rows.view(-1))
    else:
        # Overlapping windows: window j is the span values from row j of the store.
        windows = store.as_strided((n * length - taps, (taps + 1) * channels),
                                   (channels, 1), store.storage_offset())
        samples = windows.index_select(0, first.view(-1))
    samples = samples.view(n, k, taps + 1, channels)
    return torch.lerp(samples[:, :, :taps], samples[:, :, 1:], weight)


def _level_store(first: torch.Tensor, levels: int, taps: int,
                 dtype: Optional[torch.dtype] = None
                 ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Return (store, offsets, bounds) of zero-separated, average-pooled levels of ``first``."""
    padding = taps + 1
    n, length, channels = first.shape
    lengths = [length]
    for _ in range(levels - 1):
        lengths.append(lengths[-1] // 2)
    offsets = [padding + sum(lengths[:i]) + padding * i for i in range(levels)]
    ends = [o + size for o, size in zip(offsets, lengths)]  # first zero row after
    dtype = first.dtype if dtype is None else dtype
    device = first.device
    bounds = torch.tensor([[o - padding for o in offsets], ends], device=device)
    offsets_t = torch.tensor(offsets, device=device)
    if tracing():  # the same rows, concatenated (see tracing)
        zeros = first.new_zeros((n, padding, channels), dtype=dtype)
        level = first.to(dtype)
        parts = [zeros, level, zeros]
        for size in lengths[1:]:
            level = torch.lerp(level[:, 0:2 * size:2], level[:, 1:2 * size:2], 0.5)
            parts += [level, zeros]
        return torch.cat(parts, dim=1), offsets_t, bounds
    store = first.new_empty((n, ends[-1] + padding, channels), dtype=dtype)
    store[:, :padding].zero_()
    store[:, padding:padding + length].copy_(first)
    for i in range(1, levels):
        finer = store[:, offsets[i - 1]:offsets[i - 1] + 2 * lengths[i]]
        # The mean of each pair.
        pooled = torch.lerp(finer[:, 0::2], finer[:, 1::2], 0.5)
        store[:, offsets[i]:offsets[i] + lengths[i]] = pooled
    for end in ends:  # the zero rows after each level (before the next one)
        store[:, end:end + padding].zero_()
    return store, offsets_t, bounds


class GeometryLookup:
    """
    Pyramid of the geometry encoding volume and all-pairs correlation, sampled as G_f.

    ``lookup(disp)`` returns, per level ``i`` and tap ``k`` in [-r, r], the geometry
    channels at ``disp / 2**i + k`` (channel ``c * (2r + 1) + t``), then the correlation at
    ``(x - disp) / 2**i + k``, level by level (IGEV-Stereo's order).
    """

    def __init__(self, match_left: torch.Tensor, match_right: torch.Tensor,
                 geo_volume: torch.Tensor, *, levels: int, radius: int,
                 bf16_stores: bool = False) -> None:
        """Build the pyramids of 1/4-res features and volume (bf16 stores where allowed)."""
        self.channels_last = is_channels_last(match_left)
        needs_grad = torch.is_grad_enabled() and any(
            t.requires_grad for t in (match_left, match_right, geo_volume))
        low_precision = (bf16_stores and geo_volume.dtype == torch.bfloat16
                         and not needs_grad)
        self.dtype = torch.bfloat16 if low_precision else torch.float32
        with torch.autocast(geo_volume.device.type, enabled=False):
            self._build(match_left.to(self.dtype), match_right.to(self.dtype), geo_volume,
                        levels, radius)

    def _build(self, match_left: torch.Tensor, match_right: torch.Tensor,
               geo_volume: torch.Tensor, levels: int, radius: int) -> None:
        b, c, d, h, w = geo_volume.shape
        self.levels = levels
        self.radius = radius
        self.shape = (b, h, w)
        # Pixel-major stores: per pixel, the volume's C channels at each disparity
        # and the correlation with each right-view column, level after level.
        geo = geo_volume.permute(0, 3, 4, 2, 1).reshape(b * h * w, d, c)
        corr = torch.einsum('bchx,bchy->bhxy', match_left, match_right)
        taps = 2 * radius + 1
        self._geo, self._geo_offsets, self._geo_bounds = _level_store(
            geo, levels, taps, self.dtype)
        self._corr, self._corr_offsets, self._corr_bounds = _level_store(
            corr.reshape(b * h * w, w, 1), levels, taps, self.dtype)
        self._inv_scales = (0.5 ** torch.arange(levels, device=geo.device,
                                                dtype=torch.float32)).view(1, levels)
        self.x_coords = torch.arange(w, device=geo.device, dtype=torch.float32).view(
            1, 1, w).expand(b, h, w).reshape(-1, 1)

    @property
    def channels(self) -> int:
        """Return the number of channels :meth:`lookup` produces."""
        return self.levels * (2 * self.radius + 1) * (self._geo.shape[2] + 1)

    def lookup(self, disp: torch.Tensor) -> torch.Tensor:
        """Return G_f(disp), (B, channels, H, W) in :attr:`dtype`, laid out like the features."""
        with torch.autocast(disp.device.type, enabled=False):
            return self._lookup(disp)

    def _lookup(self, disp: torch.Tensor) -> torch.Tensor:
        b, h, w = self.shape
        n = b * h * w
        d = disp.float().reshape(-1, 1)
        r = self.radius
        taps = 2 * r + 1
        channels = self._geo.shape[2]
        # (N, levels, taps, C) and (N, levels, taps, 1); scaling by 2**-i is exact.
        geo = _window_lookup(self._geo, d * self._inv_scales - r, self._geo_offsets,
                             self._geo_bounds, taps)
        corr = _window_lookup(self._corr, (self.x_coords - d) * self._inv_scales - r,
                              self._corr_offsets, self._corr_bounds, taps)
        # Joined channel-major per level: geometry channel c tap t, then the taps of
        # the correlation. Without autograd both are copied straight into place.
        if tracing() or (torch.is_grad_enabled()
                         and (geo.requires_grad or corr.requires_grad)):
            out = torch.cat((geo.transpose(2, 3).reshape(n, self.levels, -1),
                             corr.reshape(n, self.levels, taps)), dim=2)
        else:
            out = geo.new_empty((n, self.levels, (channels + 1) * taps))
            out[:, :, :channels * taps].view(n, self.levels, channels, taps).copy_(
                geo.transpose(2, 3))
            out[:, :, channels * taps:].copy_(corr.view(n, self.levels, taps))
        # (B, C, H, W) over the pixel-major memory the samples were gathered in:
        # channels-last with no transposing copy, or transposed to contiguous.
        out = out.view(b, h, w, -1).permute(0, 3, 1, 2)
        return out if self.channels_last else out.contiguous()
