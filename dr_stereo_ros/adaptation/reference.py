"""Full-frame outputs of a network for both views: the teacher maps and the guard's."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from .frames import padded, StereoFrame, to_tensor
from .losses import mirrored, Reference
from ..inference.tone_correction import ToneCorrection
from ..model import DRStereo


@dataclass(frozen=True)
class FrameTensors:
    """
    A frame as (1, 3, H, W) float tensors with the network's outputs on it.

    :ivar left: left image.
    :ivar right: right image as the network sees it (tone-corrected when a
        correction is in effect).
    :ivar reference: disparity and U of the left view and the right view's disparity.
    :ivar guard_right: the right image the guard rebuilds the left view from, when
        it is not ``right``: every state of a run is scored on the same pixels,
        whatever tone correction its network input went through (None: ``right``).
    """

    left: torch.Tensor
    right: torch.Tensor
    reference: Reference
    guard_right: Optional[torch.Tensor] = None

    @property
    def scored_right(self) -> torch.Tensor:
        """Return the right image the guard's photometric error compares with."""
        return self.right if self.guard_right is None else self.guard_right

    def crop(self, y: int, x: int, height: int, width: int) -> 'FrameTensors':
        """Return the window of ``height`` x ``width`` at (y, x) of every map."""
        def cut(t: torch.Tensor) -> torch.Tensor:
            return t[..., y:y + height, x:x + width]

        ref = self.reference
        scored = None if self.guard_right is None else cut(self.guard_right)
        return FrameTensors(cut(self.left), cut(self.right),
                            Reference(cut(ref.disparity), cut(ref.uncertainty),
                                      cut(ref.disparity_right)), scored)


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


def corrected_right(frame: StereoFrame, tone: Optional[ToneCorrection]) -> torch.Tensor:
    """Return the frame's right image through ``tone`` (as recorded when None), as a tensor."""
    return to_tensor(frame.right if tone is None else tone.apply(frame.right))


def frame_tensors(model: DRStereo, frame: StereoFrame,
                  tone: Optional[ToneCorrection] = None,
                  guard_tone: Optional[ToneCorrection] = None) -> FrameTensors:
    """
    Return ``frame`` as tensors with ``model``'s outputs for both views.

    :param tone: the correction the network's right input goes through.
    :param guard_tone: the correction of the right image the guard scores with,
        when it is not ``tone``.
    """
    left = to_tensor(frame.left)
    right = corrected_right(frame, tone)
    scored = None if guard_tone is tone else corrected_right(frame, guard_tone)
    was_training = model.training
    model.eval()
    try:
        return FrameTensors(left, right, run_both_views(model, left, right), scored)
    finally:
        model.train(was_training)
