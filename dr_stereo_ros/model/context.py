"""Context encoder: initial GRU hidden states and per-level context features."""

from __future__ import annotations

from typing import Sequence, Tuple

import torch
from torch import nn

from .layers import InstanceNorm2d, ResidualBlock


class ContextEncoder(nn.Module):
    """Residual encoder with two heads per GRU level (IGEV's ``MultiBasicEncoder``)."""

    def __init__(self, dims: Sequence[int], *, levels: int,
                 widths: Tuple[int, int, int] = (64, 96, 128), stem_stride: int = 1,
                 norm: str = 'batch') -> None:
        """Create the encoder for ``levels`` GRU levels with ``dims`` channels each."""
        super().__init__()
        w1, w2, w3 = widths
        self.levels = levels
        self.conv1 = nn.Conv2d(3, w1, kernel_size=7, stride=stem_stride, padding=3)
        self.norm1 = nn.BatchNorm2d(w1) if norm == 'batch' else InstanceNorm2d(w1)
        self.layer1 = _stage(w1, w1, 1, norm)
        self.layer2 = _stage(w1, w2, 2, norm)
        self.layer3 = _stage(w2, w3, 2 if stem_stride == 1 else 1, norm)
        # Two heads per level: index 0 -> hidden state, 1 -> context.
        self.outputs04 = nn.ModuleList(
            nn.Sequential(ResidualBlock(w3, w3, norm=norm), nn.Conv2d(w3, dims[0], 3,
                                                                      padding=1))
            for _ in range(2))
        if levels >= 2:
            self.layer4 = _stage(w3, w3, 2, norm)
            self.outputs08 = nn.ModuleList(
                nn.Sequential(ResidualBlock(w3, w3, norm=norm),
                              nn.Conv2d(w3, dims[1], 3, padding=1))
                for _ in range(2))
        if levels >= 3:
            self.layer5 = _stage(w3, w3, 2, norm)
            self.outputs16 = nn.ModuleList(
                nn.Conv2d(w3, dims[2], 3, padding=1) for _ in range(2))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode='fan_out', nonlinearity='relu')

    def forward(self, image: torch.Tensor) -> Tuple[Tuple[torch.Tensor, torch.Tensor], ...]:
        """Return ``(hidden, context)`` pre-activation per level, finest (1/4) first, as tuples."""
        x = torch.relu(self.norm1(self.conv1(image)))
        x = self.layer3(self.layer2(self.layer1(x)))
        out = [(self.outputs04[0](x), self.outputs04[1](x))]
        if self.levels >= 2:
            y = self.layer4(x)
            out.append((self.outputs08[0](y), self.outputs08[1](y)))
            if self.levels >= 3:
                z = self.layer5(y)
                out.append((self.outputs16[0](z), self.outputs16[1](z)))
        return tuple(out)


def _stage(in_ch: int, out_ch: int, stride: int, norm: str) -> nn.Sequential:
    """Two residual blocks, the first one strided."""
    return nn.Sequential(ResidualBlock(in_ch, out_ch, norm=norm, stride=stride),
                         ResidualBlock(out_ch, out_ch, norm=norm))
