"""Cost-volume uncertainty (UEC), the UDR and UDC disparity updates, and UEC's image cue."""

from __future__ import annotations

from typing import Callable, Optional, Tuple

import torch
from torch import nn
import torch.nn.functional as F

from .layers import ResidualBlock


class UncertaintyEstimator(nn.Module):
    """UEC: per-pixel probability that the disparity a G_f(d) was sampled at is wrong."""

    def __init__(self, geo_channels: int, dims: Tuple[int, int] = (64, 32)) -> None:
        """Create the head for ``geo_channels``-channel G_f features."""
        super().__init__()
        self.res1 = ResidualBlock(geo_channels, dims[0], norm='batch')
        self.res2 = ResidualBlock(dims[0], dims[1], norm='batch')
        self.head = nn.Conv2d(dims[1], 1, 1)

    def forward(self, geo: torch.Tensor,
                image_term: Optional[torch.Tensor] = None) -> torch.Tensor:
        """
        Return U in [0, 1], (B, 1, H, W), for G_f features (B, C, H, W).

        ``image_term``: :class:`ImageCue`'s (b, dims[0], H, W) output; B may be a multiple of b
        (probe-major), else ValueError.
        """
        if image_term is not None:
            if geo.shape[0] % image_term.shape[0]:
                msg = (f'{geo.shape[0]} G_f maps are not whole probes of the '
                       f'{image_term.shape[0]} pairs the image term is for')
                raise ValueError(msg)
            image_term = image_term.repeat(geo.shape[0] // image_term.shape[0], 1, 1, 1)
        return torch.sigmoid(self.head(self.res2(self.res1(geo, image_term))))


class ImageCue(nn.Module):
    """UEC's per-pair term from the left view's 1/4-res features (last convolution starts at 0)."""

    def __init__(self, feature_channels: int, hidden: int, out_channels: int) -> None:
        """Map ``feature_channels`` to ``out_channels`` through ``hidden`` channels."""
        super().__init__()
        self.reduce = nn.Conv2d(feature_channels, hidden, 1)
        self.expand = nn.Conv2d(hidden, out_channels, 1)
        nn.init.zeros_(self.expand.weight)
        nn.init.zeros_(self.expand.bias)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Return the term (B, out_channels, H, W) for features (B, C, H, W)."""
        return self.expand(F.relu(self.reduce(features)))


def udr_probes(disp: torch.Tensor, uncertainty_of: Callable[[torch.Tensor], torch.Tensor],
               step: float) -> Tuple[torch.Tensor, torch.Tensor]:
    """Return ``(U(d - s), U(d + s))`` from one ``uncertainty_of`` call on both probes."""
    below, above = uncertainty_of(torch.cat((disp - step, disp + step), 0)).chunk(2)
    return below, above


def udr_update(disp: torch.Tensor, uncertainty_of: Callable[[torch.Tensor], torch.Tensor],
               step: float) -> torch.Tensor:
    """Return the UDR update ``d + s * (U(d - s) - U(d + s))``; ``step`` 0 returns ``disp``."""
    if step == 0:
        return disp
    below, above = udr_probes(disp, uncertainty_of, step)
    return disp + step * (below - above)


def udc_update(disp: torch.Tensor, delta: torch.Tensor, uncertainty: torch.Tensor,
               modulation: float) -> torch.Tensor:
    """Return the UDC update ``d + m * tanh(Delta / m) * (1 + 0.5 * U(d))`` (at most 1.5 m)."""
    return disp + modulation * torch.tanh(delta / modulation) * (1.0 + 0.5 * uncertainty)
