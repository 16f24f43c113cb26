"""Full-frame outputs of a network for both views: the teacher maps and the guard's."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .frames import padded, StereoFrame, to_tensor
from .losses import mirrored, Reference
from ..model import DRStereo


@dataclass(frozen=True)
class FrameTensors:
    """
    A frame as (1, 3, H, W) float tensors with the network's outputs on it.

    :ivar left: left image.
    :ivar right: right image.
    :ivar reference: disparity and U of the left view and the right view's disparity.
    """

    left: torch.Tensor
    right: torch.Tensor
    reference: Reference

    def crop(self, y: int, x: int, height: int, width: int) -> 'FrameTensors':
        """Return the window of ``height`` x ``width`` at (y, x) of every map."""
        def cut(t: torch.Tensor) -> torch.Tensor:
            return t[..., y:y + height, x:x + width]

        ref = self.reference
        return FrameTensors(cut(self.left), cut(self.right),
                            Reference(cut(ref.disparity), cut(ref.uncertainty),
                                      cut(ref.disparity_right)))


@torch.no_grad()
def run_both_views(model: DRStereo, left: torch.Tensor, right: torch.Tensor) -> Reference:
    """
    Run ``model`` (eval mode) on a pair and on its mirror (the right view's disparity).

    The mirrored pair (flipped right image as the left one, flipped left image as
    the right one) is an ordinary rectified pair whose left disparity, flipped
    back, is the right view's disparity.

    :param left: (1, 3, H, W) in [0, 255], any size (padded here).
    :param right: the same shape.
    """
    height, width = left.shape[-2:]
    out = model(padded(left), padded(right))
    # Mirror, then pad: the padding must stay at the right and bottom.
    out_r = model(padded(mirrored(right)), padded(mirrored(left)))
    disparity_right = mirrored(out_r.disparity[..., :height, :width])
    return Reference(out.disparity[..., :height, :width].float(),
                     out.uncertainty[..., :height, :width].float(),
                     disparity_right.float())


def frame_tensors(model: DRStereo, frame: StereoFrame) -> FrameTensors:
    """Return ``frame`` as tensors with ``model``'s outputs for both views."""
    left, right = to_tensor(frame.left), to_tensor(frame.right)
    was_training = model.training
    model.eval()
    try:
        return FrameTensors(left, right, run_both_views(model, left, right))
    finally:
        model.train(was_training)
