"""GT-free adaptation losses; maps (B, 1, H, W), images (B, 3, H, W) in [0, 255]."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Dict, Optional

import torch
import torch.nn.functional as F

#: Census window (pixels on a side) and the soft-sign constant of its descriptor.
CENSUS_SIZE = 7
_CENSUS_EPS = 0.81
_CENSUS_DISTANCE_EPS = 0.1
#: Weight of SSIM against L1 in the SSIM+L1 photometric term (Monodepth's 0.85).
SSIM_WEIGHT = 0.85


class Photometric(enum.Enum):
    """How a left pixel is compared with its reprojection from the right image."""

    CENSUS = 'census'    #: soft ternary census; unchanged by each camera's gain/gamma
    SSIM_L1 = 'ssim_l1'  #: 0.85 (1 - SSIM) / 2 + 0.15 |L1| on [0, 1] intensities


@dataclass(frozen=True)
class LossWeights:
    """
    Weights and thresholds of :func:`adaptation_loss`.

    :ivar confident: U at or below which the initial model's pixel is a pseudo-label.
    :ivar proxy_slope: a, and ``proxy_threshold`` thr, of the UEC target sigmoid(a e - thr).
    :ivar occlusion_px: L-R disagreement (px) masked when ``left_right_mask`` is set.
    """

    photometric: float = 1.0
    smoothness: float = 0.02
    distillation: float = 0.1
    confident: float = 0.1
    uncertainty: float = 1.0
    proxy_slope: float = 1.5
    proxy_threshold: float = 3.0
    occlusion_px: float = 1.0
    left_right_mask: bool = False


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Return the mean of ``values`` where ``mask`` (0 when the mask is empty)."""
    mask = mask.to(values.dtype)
    return (values * mask).sum() / mask.sum().clamp_min(1.0)


def warp_from_right(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """Bilinearly sample ``right`` (B, C, H, W) at ``x - d(x)``; zero outside."""
    _, _, height, width = right.shape
    xs = torch.arange(width, dtype=disparity.dtype, device=disparity.device)
    ys = torch.arange(height, dtype=disparity.dtype, device=disparity.device)
    x_src = xs.view(1, 1, width) - disparity[:, 0]
    y_src = ys.view(1, height, 1).expand_as(x_src)
    grid = torch.stack((2.0 * x_src / max(width - 1, 1) - 1.0,
                        2.0 * y_src / max(height - 1, 1) - 1.0), dim=-1)
    return F.grid_sample(right, grid.to(right.dtype), mode='bilinear',
                         padding_mode='zeros', align_corners=True)


def in_view(disparity: torch.Tensor) -> torch.Tensor:
    """Return the (B, 1, H, W) mask of left pixels whose reprojection is inside the right view."""
    width = disparity.shape[-1]
    xs = torch.arange(width, dtype=disparity.dtype, device=disparity.device).view(1, 1, 1, -1)
    x_src = xs - disparity
    return (x_src >= 0) & (x_src <= width - 1)


def mirrored(image: torch.Tensor) -> torch.Tensor:
    """Flip (B, C, H, W) left-right: the right view of the mirrored pair becomes the left."""
    return torch.flip(image, dims=(-1,))


def left_right_difference(disparity_left: torch.Tensor,
                          disparity_right: torch.Tensor) -> torch.Tensor:
    """Return ``|d_L(x) - d_R(x - d_L(x))|`` per left pixel (``d_R``: right-view coordinates)."""
    return (disparity_left - warp_from_right(disparity_right, disparity_left)).abs()


def occlusion_mask(disparity_left: torch.Tensor, disparity_right: torch.Tensor,
                   threshold: float = 1.0) -> torch.Tensor:
    """Return the left pixels in the right view whose L-R disagreement is <= ``threshold``."""
    agree = left_right_difference(disparity_left, disparity_right) <= threshold
    return agree & in_view(disparity_left)


def hidden_in_right_view(disparity: torch.Tensor, margin: float = 0.5) -> torch.Tensor:
    """Return the left pixels hidden by a nearer surface in the right view (from ``d`` alone)."""
    width = disparity.shape[-1]
    reach = min(width - 1, int(torch.ceil(disparity.detach().max()).item()) + 1)
    hidden = torch.zeros_like(disparity, dtype=torch.bool)
    for k in range(1, max(reach, 0) + 1):
        ahead = disparity[..., k:] - disparity[..., :-k]
        hidden[..., :-k] |= ahead >= k + margin
    return hidden


def _gray(image: torch.Tensor) -> torch.Tensor:
    weights = image.new_tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1)
    return (image * weights).sum(dim=1, keepdim=True) / 255.0


def census_descriptor(image: torch.Tensor) -> torch.Tensor:
    """Return the soft ternary census of (B, 3, H, W) [0, 255]: (B, 49, H, W) in (-1, 1)."""
    gray = 255.0 * _gray(image)  # gray levels: the soft sign saturates over a few levels
    size = CENSUS_SIZE
    patches = F.unfold(gray, size, padding=size // 2)
    patches = patches.view(gray.shape[0], size * size, *gray.shape[-2:])
    diff = patches - gray
    return diff / torch.sqrt(_CENSUS_EPS + diff ** 2)


def census_distance(left: torch.Tensor, reconstructed: torch.Tensor) -> torch.Tensor:
    """Return the soft Hamming distance (B, 1, H, W) in [0, 1) between two images' census."""
    d = (census_descriptor(left) - census_descriptor(reconstructed)) ** 2
    return (d / (_CENSUS_DISTANCE_EPS + d)).mean(dim=1, keepdim=True)


def ssim_l1_distance(left: torch.Tensor, reconstructed: torch.Tensor) -> torch.Tensor:
    """Return ``0.85 (1 - SSIM) / 2 + 0.15 L1`` per pixel (B, 1, H, W), 3x3 windows."""
    x, y = left / 255.0, reconstructed / 255.0
    pool = torch.nn.AvgPool2d(3, 1, padding=1, count_include_pad=False)
    mu_x, mu_y = pool(x), pool(y)
    sigma_x = pool(x * x) - mu_x ** 2
    sigma_y = pool(y * y) - mu_y ** 2
    sigma_xy = pool(x * y) - mu_x * mu_y
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    ssim = ((2 * mu_x * mu_y + c1) * (2 * sigma_xy + c2)
            / ((mu_x ** 2 + mu_y ** 2 + c1) * (sigma_x + sigma_y + c2)))
    ssim_term = ((1 - ssim) / 2).clamp(0, 1).mean(dim=1, keepdim=True)
    l1 = (x - y).abs().mean(dim=1, keepdim=True)
    return SSIM_WEIGHT * ssim_term + (1 - SSIM_WEIGHT) * l1


def photometric_error(left: torch.Tensor, right: torch.Tensor, disparity: torch.Tensor,
                      kind: Photometric = Photometric.CENSUS) -> torch.Tensor:
    """Return the per-pixel error (B, 1, H, W) of the left view rebuilt from the right one."""
    reconstructed = warp_from_right(right, disparity)
    if kind is Photometric.CENSUS:
        return census_distance(left, reconstructed)
    return ssim_l1_distance(left, reconstructed)


def edge_aware_smoothness(disparity: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Return the first-order smoothness of ``disparity / mean``, weighted by exp(-|grad I|)."""
    norm = disparity / disparity.mean(dim=(2, 3), keepdim=True).clamp_min(1e-3)
    gray = _gray(image)
    dx = (norm[..., :, 1:] - norm[..., :, :-1]).abs()
    dy = (norm[..., 1:, :] - norm[..., :-1, :]).abs()
    wx = torch.exp(-10.0 * (gray[..., :, 1:] - gray[..., :, :-1]).abs())
    wy = torch.exp(-10.0 * (gray[..., 1:, :] - gray[..., :-1, :]).abs())
    return (dx * wx).mean() + (dy * wy).mean()


def proxy_uncertainty_target(proxy_error: torch.Tensor, slope: float,
                             threshold: float) -> torch.Tensor:
    """Return the UEC target ``sigmoid(slope * e - threshold)`` of a GT-free error ``e``."""
    return torch.sigmoid(slope * proxy_error - threshold)


@dataclass(frozen=True)
class Reference:
    """The frozen initial model's ``disparity``, ``uncertainty`` and ``disparity_right``."""

    disparity: torch.Tensor
    uncertainty: torch.Tensor
    disparity_right: torch.Tensor


def adaptation_loss(left: torch.Tensor, right: torch.Tensor, disparity: torch.Tensor,
                    uncertainty: torch.Tensor, reference: Reference,
                    weights: LossWeights = LossWeights(),
                    kind: Photometric = Photometric.CENSUS,
                    valid: Optional[torch.Tensor] = None) -> Dict[str, torch.Tensor]:
    """
    Return the adaptation loss and its parts for one crop.

    :param disparity: the adapted model's left disparity; ``uncertainty`` its U (grads).
    :param reference: the frozen model's outputs; ``valid``: optional pixel mask.
    :return: 'total', 'photometric', 'smoothness', 'distillation', 'uncertainty',
        'occluded' (share of masked pixels).
    """
    valid = torch.ones_like(disparity, dtype=torch.bool) if valid is None else valid.bool()
    with torch.no_grad():
        lr_error = left_right_difference(disparity.detach(), reference.disparity_right)
        visible = ~hidden_in_right_view(disparity.detach()) & in_view(disparity.detach()) & valid
        if weights.left_right_mask:
            visible &= lr_error <= weights.occlusion_px
        confident = (reference.uncertainty <= weights.confident) & valid
        target = proxy_uncertainty_target(lr_error, weights.proxy_slope,
                                          weights.proxy_threshold)
        checkable = in_view(disparity.detach()) & valid
    photo = masked_mean(photometric_error(left, right, disparity, kind), visible)
    smooth = edge_aware_smoothness(disparity, left)
    distill = masked_mean((disparity - reference.disparity).abs(), confident)
    unc = masked_mean(F.smooth_l1_loss(uncertainty, target, reduction='none'), checkable)
    total = (weights.photometric * photo + weights.smoothness * smooth
             + weights.distillation * distill + weights.uncertainty * unc)
    occluded = 1.0 - visible.float().sum() / valid.float().sum().clamp_min(1.0)
    return {'total': total, 'photometric': photo, 'smoothness': smooth,
            'distillation': distill, 'uncertainty': unc, 'occluded': occluded}
