"""
Cost-volume uncertainty (UEC) and the two uncertainty-driven disparity updates.

Paper §3.1-3.2: ``U(d) = sigmoid(conv1x1(Res(Res(G_f(d)))))`` (UEC),
``d + s * (U(d - s) - U(d + s))`` (UDR) and
``d + m * tanh(Delta / m) * (1 + 0.5 * U(d))`` (UDC).

Our addition, off in the paper's preset: an image cue (:class:`ImageCue`) lets
UEC see the left view as well as G_f(d).
"""

from __future__ import annotations

from typing import Callable, Optional, Tuple

import torch
from torch import nn
import torch.nn.functional as F

from .layers import ResidualBlock


class UncertaintyEstimator(nn.Module):
    """
    UEC: per-pixel probability that the disparity a G_f(d) was sampled at is wrong.

    Two residual blocks (``geo_channels -> dims[0] -> dims[1]``, BatchNorm) and a
    1x1 convolution with a sigmoid; 171,137 parameters for the paper's 162 channels.
    """

    def __init__(self, geo_channels: int, dims: Tuple[int, int] = (64, 32)) -> None:
        """Create the head for ``geo_channels``-channel G_f features."""
        super().__init__()
        self.res1 = ResidualBlock(geo_channels, dims[0], norm='batch')
        self.res2 = ResidualBlock(dims[0], dims[1], norm='batch')
        self.head = nn.Conv2d(dims[1], 1, 1)

    def forward(self, geo: torch.Tensor,
                image_term: Optional[torch.Tensor] = None) -> torch.Tensor:
        """
        Return U in [0, 1], shape (B, 1, H, W), for G_f features (B, C, H, W).

        :param image_term: :class:`ImageCue`'s output for the pair, (b, dims[0], H, W),
            added to the first block's normalised first convolution. ``geo`` may
            stack several disparity probes of the same ``b`` pairs along dim 0 (B a
            multiple of b, probe-major, as UDR does); the term is repeated to match.
        """
        if image_term is not None:
            if geo.shape[0] % image_term.shape[0]:
                msg = (f'{geo.shape[0]} G_f maps are not whole probes of the '
                       f'{image_term.shape[0]} pairs the image term is for')
                raise ValueError(msg)
            image_term = image_term.repeat(geo.shape[0] // image_term.shape[0], 1, 1, 1)
        return torch.sigmoid(self.head(self.res2(self.res1(geo, image_term))))


class ImageCue(nn.Module):
    """
    UEC's view of the left image: where matching is hard, whatever the disparity.

    G_f(d) says how well the views match at ``d``; it cannot say that a pixel lies
    on a texture-less wall or next to a depth edge, where a good-looking match is
    still often wrong. This cue maps the left view's 1/4-resolution features to a
    per-pixel term of UEC's first block (``1x1 conv -> ReLU -> 1x1 conv``). It does
    not depend on ``d``, so it is computed once per pair and reused by every UEC
    evaluation (the UDR probes and each update). Its last convolution starts at
    zero, so a head warm-started from one without the cue computes what it did; the
    first one receives gradients once the last has moved from zero.
    """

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
    """
    Return UEC's uncertainty at the two UDR probes, ``(U(d - s), U(d + s))``.

    Both probes go through one UEC call (in training, one set of BatchNorm statistics
    for both, as at inference).

    :param disp: disparity (B, 1, H, W) in the units ``step`` is given in.
    :param uncertainty_of: maps a disparity map to its UEC uncertainty (same shape).
    :param step: the fine-tuning magnitude s (> 0).
    """
    below, above = uncertainty_of(torch.cat((disp - step, disp + step), 0)).chunk(2)
    return below, above


def udr_update(disp: torch.Tensor, uncertainty_of: Callable[[torch.Tensor], torch.Tensor],
               step: float) -> torch.Tensor:
    """
    Uncertainty-based disparity rectification (UDR).

    ``d + s * (U(d - s) - U(d + s))``: move each pixel towards whichever of the two
    probes the UEC finds more certain, by at most ``s``.

    :param disp: disparity (B, 1, H, W) in the units ``step`` is given in.
    :param uncertainty_of: maps a disparity map to its UEC uncertainty (same shape).
    :param step: the fine-tuning magnitude s; 0 returns ``disp``.
    """
    if step == 0:
        return disp
    below, above = udr_probes(disp, uncertainty_of, step)
    return disp + step * (below - above)


def udc_update(disp: torch.Tensor, delta: torch.Tensor, uncertainty: torch.Tensor,
               modulation: float) -> torch.Tensor:
    """
    Uncertainty-based disparity update conditioning (UDC).

    ``d + m * tanh(Delta / m) * (1 + 0.5 * U(d))``. ``m * tanh(. / m)`` is the identity
    for small updates and saturates at ``m``, so one update moves a pixel by at most
    ``1.5 m``; uncertain pixels are allowed larger steps than certain ones.

    We use ``m = 2`` (1/4-resolution pixels; the paper gives no value). G_f(d) looks
    up the cost volume only within the radius ``r = 4`` around ``d``: an update
    larger than the window the GRU has seen is a guess. With ``m = 2`` the largest
    step, ``1.5 m = 3``, stays inside that window, so UDC splits a large correction
    into steps the GRU can verify at the next lookup (the paper's intent), while
    typical refinements (< 0.5 px at 1/4 scale) pass through almost unchanged
    (``2 tanh(0.25) = 0.49``). The authors' later code uses the same value.
    """
    return disp + modulation * torch.tanh(delta / modulation) * (1.0 + 0.5 * uncertainty)
