"""Convolution building blocks shared by the sub-networks (attribute names: IGEV's keys)."""

from __future__ import annotations

from typing import Optional, Sequence

import torch
from torch import nn
import torch.nn.functional as F


def _conv(in_ch: int, out_ch: int, *, transposed: bool, three_d: bool,
          **kwargs: object) -> nn.Module:
    """Build a bias-free (transposed) 2-D or 3-D convolution."""
    if three_d:
        cls = nn.ConvTranspose3d if transposed else nn.Conv3d
    else:
        cls = nn.ConvTranspose2d if transposed else nn.Conv2d
    return cls(in_ch, out_ch, bias=False, **kwargs)


def compute_dtype(x: torch.Tensor, conv: Optional[nn.Module] = None) -> torch.dtype:
    """Return the dtype convolutions compute ``x`` in: autocast's, else ``conv``'s or ``x``'s."""
    device_type = x.device.type
    if torch.is_autocast_enabled(device_type):
        return torch.get_autocast_dtype(device_type)
    if conv is not None:
        return conv.weight.dtype
    return x.dtype


def cat_channels(tensors: Sequence[torch.Tensor], dtype: torch.dtype) -> torch.Tensor:
    """Concatenate (B, C, H, W) tensors along C in ``dtype``; channels-last if any input is."""
    if any(is_channels_last(t) for t in tensors):
        tensors = [t.to(dtype) if is_channels_last(t) else _to_channels_last(t, dtype)
                   for t in tensors]
        return torch.cat(tensors, dim=1)
    return torch.cat([t.to(dtype) for t in tensors], dim=1)


def is_channels_last(x: torch.Tensor) -> bool:
    """Return True for a (B, C, H, W[, D]) tensor, C > 1, in channels-last memory."""
    return x.dim() >= 4 and x.shape[1] > 1 and x.stride(1) == 1


def _to_channels_last(x: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    # Unlike ``.contiguous(memory_format=torch.channels_last)``, this also restrides a
    # single-channel tensor, for which both layouts hold the same data.
    return torch.empty_like(x, dtype=dtype, memory_format=torch.channels_last).copy_(x)


class ConvBnAct(nn.Module):
    """Convolution, optional BatchNorm, optional LeakyReLU (IGEV's ``BasicConv``)."""

    def __init__(self, in_ch: int, out_ch: int, *, transposed: bool = False,
                 three_d: bool = False, bn: bool = True, act: bool = True,
                 **kwargs: object) -> None:
        """Create the block; ``kwargs`` go to the convolution."""
        super().__init__()
        self.conv = _conv(in_ch, out_ch, transposed=transposed, three_d=three_d, **kwargs)
        self.bn = nn.BatchNorm3d(out_ch) if three_d else nn.BatchNorm2d(out_ch)
        self.use_bn = bn
        self.use_act = act

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply conv, norm and activation."""
        x = self.conv(x)
        if self.use_bn:
            x = self.bn(x)
        if self.use_act:
            x = F.leaky_relu(x, 0.01)
        return x


class InstanceNorm2d(nn.InstanceNorm2d):
    """``nn.InstanceNorm2d`` (no affine, no running statistics), computed as GroupNorm."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalise each channel of each (B, C, H, W) image over its pixels."""
        if self.affine or self.track_running_stats or x.dim() != 4:
            return super().forward(x)
        # CUDA autocast runs group_norm in fp32 (not instance_norm): keep x's dtype.
        # The group count is the constructor's (not x.shape[1]): an ONNX export needs
        # it constant, and a traced shape is not where a padding came before.
        return F.group_norm(x, self.num_features, eps=self.eps).to(x.dtype)


class ConvInAct(nn.Module):
    """Convolution, InstanceNorm, LeakyReLU (IGEV's ``BasicConv_IN``)."""

    def __init__(self, in_ch: int, out_ch: int, *, transposed: bool = False,
                 norm: bool = True, act: bool = True, **kwargs: object) -> None:
        """Create the block; ``kwargs`` go to the convolution."""
        super().__init__()
        self.conv = _conv(in_ch, out_ch, transposed=transposed, three_d=False, **kwargs)
        self.IN = InstanceNorm2d(out_ch)  # noqa: N815 (checkpoint key)
        self.use_norm = norm
        self.use_act = act

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply conv, norm and activation."""
        x = self.conv(x)
        if self.use_norm:
            x = self.IN(x)
        if self.use_act:
            x = F.leaky_relu(x, 0.01)
        return x


class UpConcat(nn.Module):
    """2x (de)convolution, resize to the skip, concatenate, 3x3 conv: ``2 * out_ch`` channels."""

    def __init__(self, in_ch: int, out_ch: int, *, deconv: bool,
                 instance_norm: bool) -> None:
        """Create the block (``deconv``: transposed 4x4 stride 2, else 3x3 stride 2)."""
        super().__init__()
        kernel = 4 if deconv else 3
        if instance_norm:
            self.conv1 = ConvInAct(in_ch, out_ch, transposed=deconv, kernel_size=kernel,
                                   stride=2, padding=1)
            self.conv2 = ConvInAct(out_ch * 2, out_ch * 2, kernel_size=3, stride=1,
                                   padding=1)
        else:
            self.conv1 = ConvBnAct(in_ch, out_ch, transposed=deconv, kernel_size=kernel,
                                   stride=2, padding=1)
            self.conv2 = ConvBnAct(out_ch * 2, out_ch * 2, kernel_size=3, stride=1,
                                   padding=1)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """Upsample ``x`` to ``skip``'s size and fuse both."""
        x = self.conv1(x)
        if x.shape[-2:] != skip.shape[-2:]:
            x = F.interpolate(x, size=skip.shape[-2:], mode='nearest')
        return self.conv2(torch.cat((x, skip), dim=1))


class ResidualBlock(nn.Module):
    """Two 3x3 convolutions with a (projected) identity shortcut."""

    def __init__(self, in_ch: int, out_ch: int, *, norm: str = 'batch',
                 stride: int = 1) -> None:
        """Create the block; ``norm`` is 'batch', 'instance' or 'none'."""
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, out_ch, kernel_size=3, padding=1, stride=stride)
        self.conv2 = nn.Conv2d(out_ch, out_ch, kernel_size=3, padding=1)
        self.norm1 = _norm2d(norm, out_ch)
        self.norm2 = _norm2d(norm, out_ch)
        self.downsample: Optional[nn.Module] = None
        if stride != 1 or in_ch != out_ch:
            self.norm3 = _norm2d(norm, out_ch)
            self.downsample = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, kernel_size=1, stride=stride), self.norm3)

    def forward(self, x: torch.Tensor, inner: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Apply the block; ``inner`` (out_ch channels) is added before the first activation."""
        y = self.norm1(self.conv1(x))
        y = F.relu(y if inner is None else y + inner)
        y = F.relu(self.norm2(self.conv2(y)))
        if self.downsample is not None:
            x = self.downsample(x)
        return F.relu(x + y)


def _norm2d(kind: str, channels: int) -> nn.Module:
    """Return a 2-D normalisation layer of the given kind."""
    if kind == 'batch':
        return nn.BatchNorm2d(channels)
    if kind == 'instance':
        return InstanceNorm2d(channels)
    if kind == 'none':
        return nn.Identity()
    msg = f'unknown norm {kind!r}'
    raise ValueError(msg)


class FeatureAttention(nn.Module):
    """Excite a cost volume with a sigmoid gate computed from image features."""

    def __init__(self, volume_ch: int, feature_ch: int) -> None:
        """Create the gate (IGEV's ``FeatureAtt``)."""
        super().__init__()
        self.feat_att = nn.Sequential(
            ConvBnAct(feature_ch, feature_ch // 2, kernel_size=1, stride=1, padding=0),
            nn.Conv2d(feature_ch // 2, volume_ch, 1))

    def forward(self, volume: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """Gate ``volume`` (B, C, D, H, W) with ``features`` (B, F, H, W)."""
        gate = torch.sigmoid(self.feat_att(features)).unsqueeze(2)
        return gate * volume


class FrozenBatchNorm2d(nn.BatchNorm2d):
    """A BatchNorm2d that always normalises as in eval mode (``train()`` keeps it in eval)."""

    def train(self, mode: bool = True) -> 'FrozenBatchNorm2d':
        """Stay in eval mode whatever ``mode`` asks."""
        return super().train(False)
