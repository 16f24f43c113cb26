"""Multi-scale matching features: a MobileNetV2 or EfficientNet-Lite0 encoder, U-Net decoder."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Sequence, Tuple

import torch
from torch import nn

from .config import FeatureEncoder
from .efficientnet_lite import (EfficientNetLite0, EfficientNetLite0Trunk, IMAGENET_MEAN,
                                IMAGENET_STD, load_imagenet_weights)
from .layers import ConvInAct, UpConcat


class DepthwiseSeparable(nn.Module):
    """3x3 depthwise conv, BN, ReLU6, 1x1 projection, BN (timm's first MBv2 block)."""

    def __init__(self, in_ch: int, out_ch: int) -> None:
        """Create the block."""
        super().__init__()
        self.conv_dw = nn.Conv2d(in_ch, in_ch, 3, padding=1, groups=in_ch, bias=False)
        self.bn1 = nn.BatchNorm2d(in_ch)
        self.conv_pw = nn.Conv2d(in_ch, out_ch, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_ch)
        self.has_skip = in_ch == out_ch

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply the block."""
        y = torch.clamp(self.bn1(self.conv_dw(x)), 0.0, 6.0)
        y = self.bn2(self.conv_pw(y))
        return x + y if self.has_skip else y


class InvertedResidual(nn.Module):
    """MobileNetV2 inverted residual: expand 1x1, depthwise 3x3, project 1x1."""

    def __init__(self, in_ch: int, out_ch: int, stride: int, expand: int = 6) -> None:
        """Create the block."""
        super().__init__()
        mid = in_ch * expand
        self.conv_pw = nn.Conv2d(in_ch, mid, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(mid)
        self.conv_dw = nn.Conv2d(mid, mid, 3, stride=stride, padding=1, groups=mid,
                                 bias=False)
        self.bn2 = nn.BatchNorm2d(mid)
        self.conv_pwl = nn.Conv2d(mid, out_ch, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(out_ch)
        self.has_skip = stride == 1 and in_ch == out_ch

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply the block."""
        y = torch.clamp(self.bn1(self.conv_pw(x)), 0.0, 6.0)
        y = torch.clamp(self.bn2(self.conv_dw(y)), 0.0, 6.0)
        y = self.bn3(self.conv_pwl(y))
        return x + y if self.has_skip else y


# (output channels, repeats, first stride) of MobileNetV2-100's inverted-residual
# stages, up to the 160-channel stage (the 320-channel one is unused, as in IGEV).
_MBV2_STAGES: Sequence[Tuple[int, int, int]] = (
    (24, 2, 2), (32, 3, 2), (64, 4, 2), (96, 3, 1), (160, 3, 2))


def _mobilenetv2_stages() -> List[nn.Sequential]:
    """Return block stages 0..5 of MobileNetV2-100 (timm's ``blocks[0:6]``)."""
    stages = [nn.Sequential(DepthwiseSeparable(32, 16))]
    in_ch = 16
    for out_ch, repeats, stride in _MBV2_STAGES:
        blocks = []
        for i in range(repeats):
            blocks.append(InvertedResidual(in_ch, out_ch, stride if i == 0 else 1))
            in_ch = out_ch
        stages.append(nn.Sequential(*blocks))
    return stages


#: Channels at 1/2, 1/4, 1/8, 1/16 and 1/32 that the decoder expects
#: (MobileNetV2-100's).
_DECODER_INPUTS: Tuple[int, int, int, int, int] = (16, 24, 32, 96, 160)


class FeatureNetwork(nn.Module):
    """
    Features at 1/4, 1/8, 1/16 and 1/32 (48, 64, 192, 160 channels) of an image in [-1, 1].

    With EfficientNet-Lite0, 1x1 adapters map the encoder to MobileNetV2's channel counts.
    """

    out_channels: Tuple[int, int, int, int] = (48, 64, 192, 160)

    def __init__(self, encoder: FeatureEncoder = FeatureEncoder.MOBILENETV2) -> None:
        """Create the network with random weights (no download)."""
        super().__init__()
        self.encoder_kind = FeatureEncoder(encoder)
        chans = _DECODER_INPUTS
        if self.encoder_kind is FeatureEncoder.MOBILENETV2:
            # IGEV-Stereo's names: ``feature.conv_stem``, ``feature.block0``...
            stages = _mobilenetv2_stages()
            self.conv_stem = nn.Conv2d(3, 32, 3, stride=2, padding=1, bias=False)
            self.bn1 = nn.BatchNorm2d(32)
            self.block0 = nn.Sequential(*stages[0:1])
            self.block1 = nn.Sequential(*stages[1:2])
            self.block2 = nn.Sequential(*stages[2:3])
            self.block3 = nn.Sequential(*stages[3:5])
            self.block4 = nn.Sequential(*stages[5:6])
        else:
            self.encoder = EfficientNetLite0Trunk()
            self.encoder.requires_grad_(False)
            lite = EfficientNetLite0Trunk.out_channels
            self.adapters = nn.ModuleList(
                nn.Conv2d(lite[i], chans[i], 1) for i in range(1, 5))
            mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
            std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
            # [-1, 1] -> ImageNet normalisation: x01 = (x + 1) / 2; (x01 - mean) / std.
            self.register_buffer('input_scale', 0.5 / std, persistent=False)
            self.register_buffer('input_shift', (0.5 - mean) / std, persistent=False)
        self.deconv32_16 = UpConcat(chans[4], chans[3], deconv=True, instance_norm=True)
        self.deconv16_8 = UpConcat(chans[3] * 2, chans[2], deconv=True, instance_norm=True)
        self.deconv8_4 = UpConcat(chans[2] * 2, chans[1], deconv=True, instance_norm=True)
        self.conv4 = ConvInAct(chans[1] * 2, chans[1] * 2, kernel_size=3, stride=1,
                               padding=1)

    def train(self, mode: bool = True) -> 'FeatureNetwork':
        """Set the mode; a pretrained encoder stays in eval mode (frozen BatchNorms)."""
        super().train(mode)
        if self.encoder_kind is FeatureEncoder.EFFICIENTNET_LITE0:
            self.encoder.eval()
        return self

    def load_imagenet_encoder(self, source: Optional[Path] = None) -> None:
        """Load the ImageNet weights into the EfficientNet-Lite0 encoder (else ValueError)."""
        if self.encoder_kind is not FeatureEncoder.EFFICIENTNET_LITE0:
            msg = f'the {self.encoder_kind.value} encoder has no ImageNet weights here'
            raise ValueError(msg)
        trunk = EfficientNetLite0Trunk(load_imagenet_weights(EfficientNetLite0(), source))
        self.encoder.load_state_dict(trunk.state_dict(), strict=True)

    def _encode(self, x: torch.Tensor) -> List[torch.Tensor]:
        """Return the encoder's 1/4, 1/8, 1/16 and 1/32 outputs at the decoder's widths."""
        if self.encoder_kind is FeatureEncoder.MOBILENETV2:
            x = torch.clamp(self.bn1(self.conv_stem(x)), 0.0, 6.0)
            x4 = self.block1(self.block0(x))
            x8 = self.block2(x4)
            x16 = self.block3(x8)
            return [x4, x8, x16, self.block4(x16)]
        x = x * self.input_scale + self.input_shift
        stages = self.encoder(x)[1:]
        return [adapter(f) for adapter, f in zip(self.adapters, stages)]

    def forward(self, x: torch.Tensor) -> List[torch.Tensor]:
        """Return ``[f4, f8, f16, f32]`` for an image scaled to [-1, 1]."""
        x4, x8, x16, x32 = self._encode(x)
        x16 = self.deconv32_16(x32, x16)
        x8 = self.deconv16_8(x16, x8)
        x4 = self.deconv8_4(x8, x4)
        return [self.conv4(x4), x8, x16, x32]
