"""Multi-level ConvGRU update operator (IGEV-Stereo's ``BasicMultiUpdateBlock``)."""

from __future__ import annotations

from typing import List, Sequence, Tuple

import torch
from torch import nn
import torch.nn.functional as F

from .layers import cat_channels, compute_dtype


class ConvGRU(nn.Module):
    """Convolutional GRU cell with additive context biases for z, r and q."""

    def __init__(self, hidden: int, inputs: int) -> None:
        """Create a cell with ``hidden`` state and ``inputs`` input channels."""
        super().__init__()
        self.convz = nn.Conv2d(hidden + inputs, hidden, 3, padding=1)
        self.convr = nn.Conv2d(hidden + inputs, hidden, 3, padding=1)
        self.convq = nn.Conv2d(hidden + inputs, hidden, 3, padding=1)

    def forward(self, h: torch.Tensor, context: Sequence[torch.Tensor],
                *inputs: torch.Tensor) -> torch.Tensor:
        """Return the updated ``h`` (dtype kept) from ``inputs`` and the (cz, cr, cq) context."""
        cz, cr, cq = context
        dtype = compute_dtype(h, self.convz)
        x = cat_channels(inputs, dtype)
        hx = cat_channels((h, x), dtype)
        z = torch.sigmoid(self.convz(hx) + cz)
        r = torch.sigmoid(self.convr(hx) + cr)
        q = torch.tanh(self.convq(cat_channels((r * h, x), dtype)) + cq)
        return (1 - z) * h + z * q


class MotionEncoder(nn.Module):
    """Encode G_f(d) and the current disparity into GRU input features."""

    def __init__(self, geo_channels: int, dims: Tuple[int, int, int]) -> None:
        """Create the encoder; ``dims`` = (cost branch, disparity branch, output)."""
        super().__init__()
        c_dim, d_dim, out_dim = dims
        self.convc1 = nn.Conv2d(geo_channels, c_dim, 1)
        self.convc2 = nn.Conv2d(c_dim, c_dim, 3, padding=1)
        self.convd1 = nn.Conv2d(1, d_dim, 7, padding=3)
        self.convd2 = nn.Conv2d(d_dim, d_dim, 3, padding=1)
        self.conv = nn.Conv2d(c_dim + d_dim, out_dim - 1, 3, padding=1)
        self.out_channels = out_dim

    def rescale_output(self, factor: float) -> None:
        """
        Multiply the encoded features (all but the appended disparity) by ``factor`` > 0.

        The last convolution's weight and bias are scaled; its ReLU keeps the result exact.
        """
        with torch.no_grad():
            self.conv.weight.mul_(factor)
            self.conv.bias.mul_(factor)

    def forward(self, disp: torch.Tensor, geo: torch.Tensor) -> torch.Tensor:
        """Return (B, out_dim, H, W) features, disparity appended, in the convolutions' dtype."""
        dtype = compute_dtype(geo, self.convc1)
        cost = F.relu(self.convc2(F.relu(self.convc1(geo.to(dtype)))))
        d = F.relu(self.convd2(F.relu(self.convd1(disp.to(dtype)))))
        out = F.relu(self.conv(cat_channels((cost, d), cost.dtype)))
        return cat_channels((out, disp), out.dtype)


class DisparityHead(nn.Module):
    """Two 3x3 convolutions from the 1/4 hidden state to a disparity update."""

    def __init__(self, hidden: int, mid: int, leak: float = 0.0) -> None:
        """Create the head; ``leak`` is its activation's negative slope (0: ReLU)."""
        super().__init__()
        self.leak = leak
        self.conv1 = nn.Conv2d(hidden, mid, 3, padding=1)
        self.conv2 = nn.Conv2d(mid, 1, 3, padding=1)

    def restart(self, seed: int) -> None:
        """
        Re-initialise the head so that it is trainable and its updates start as no-ops.

        ``conv1`` gets PyTorch's default initialisation drawn from ``seed`` (live ReLUs),
        ``conv2`` zeros (Delta d = 0 until training moves it).
        """
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.conv1.reset_parameters()
        nn.init.zeros_(self.conv2.weight)
        nn.init.zeros_(self.conv2.bias)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        """Return the raw update Delta d (B, 1, H, W)."""
        x = self.conv1(h.to(compute_dtype(h, self.conv1)))
        return self.conv2(F.leaky_relu(x, self.leak) if self.leak else F.relu(x))


def _pool2x(x: torch.Tensor) -> torch.Tensor:
    return F.avg_pool2d(x, 3, stride=2, padding=1)


def _resize_like(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x.float(), ref.shape[2:], mode='bilinear',
                         align_corners=True).to(x.dtype)


class MultiLevelUpdate(nn.Module):
    """ConvGRUs at 1/16, 1/8 and 1/4 exchanging state coarse-to-fine and back."""

    def __init__(self, *, geo_channels: int, hidden_dims: Sequence[int], levels: int,
                 motion_dims: Tuple[int, int, int], head_dim: int,
                 head_leak: float = 0.0) -> None:
        """Create the operator for ``levels`` GRU levels (1..3); ``head_leak``: see the head."""
        super().__init__()
        self.levels = levels
        h4, h8, h16 = hidden_dims
        self.encoder = MotionEncoder(geo_channels, motion_dims)
        enc = self.encoder.out_channels
        self.gru04 = ConvGRU(h4, enc + (h8 if levels > 1 else 0))
        if levels > 1:
            self.gru08 = ConvGRU(h8, h4 + (h16 if levels == 3 else 0))
        if levels > 2:
            self.gru16 = ConvGRU(h16, h8)
        self.disp_head = DisparityHead(h4, head_dim, head_leak)
        self.mask_feat_4 = nn.Sequential(nn.Conv2d(h4, 32, 3, padding=1), nn.ReLU())
        #: Training only: the upsampling mask reads the 1/4 state through ``detach()``,
        #: so its loss trains the mask but does not reach the GRU (same values either way).
        self.detach_mask_state = False

    def forward(self, hidden: List[torch.Tensor], context: List[Sequence[torch.Tensor]],
                geo: torch.Tensor, disp: torch.Tensor
                ) -> Tuple[List[torch.Tensor], torch.Tensor, torch.Tensor]:
        """One update; returns (new hidden states, mask features, raw Delta d)."""
        hidden = list(hidden)
        if self.levels == 3:
            hidden[2] = self.gru16(hidden[2], context[2], _pool2x(hidden[1]))
        if self.levels >= 2:
            extra = [_resize_like(hidden[2], hidden[1])] if self.levels == 3 else []
            hidden[1] = self.gru08(hidden[1], context[1], _pool2x(hidden[0]), *extra)
        motion = self.encoder(disp, geo)
        extra = [_resize_like(hidden[1], hidden[0])] if self.levels >= 2 else []
        hidden[0] = self.gru04(hidden[0], context[0], motion, *extra)
        # One cast for both heads (mask_feat_4[0] is its convolution).
        finest = hidden[0].to(compute_dtype(hidden[0], self.mask_feat_4[0]))
        mask_input = finest.detach() if self.detach_mask_state else finest
        return hidden, self.mask_feat_4(mask_input), self.disp_head(finest)
