"""Full-frame outputs of a network for both views: the teacher maps and the guard's."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Optional, Tuple, Union

import torch

from .frames import padded, StereoFrame, to_tensor
from .losses import mirrored, Reference
from ..inference.tone_correction import ToneCorrection
from ..model import DRStereo


@dataclass(frozen=True)
class FrameTensors:
    """
    A frame as (1, 3, H, W) float tensors with the network's outputs on it.

    :ivar left: left image as the network sees it; ``right`` the same.
    :ivar reference: disparity and U of the left view, and the right view's disparity.
    :ivar guard_pair: the (left, right) images the guard scores, when not ``left``/``right``.
    """

    left: torch.Tensor
    right: torch.Tensor
    reference: Reference
    guard_pair: Optional[Tuple[torch.Tensor, torch.Tensor]] = None

    @property
    def scored_pair(self) -> Tuple[torch.Tensor, torch.Tensor]:
        """Return the (left, right) images the guard's photometric error compares."""
        return (self.left, self.right) if self.guard_pair is None else self.guard_pair

    def crop(self, y: int, x: int, height: int, width: int) -> 'FrameTensors':
        """Return the window of ``height`` x ``width`` at (y, x) of every map."""
        def cut(t: torch.Tensor) -> torch.Tensor:
            return t[..., y:y + height, x:x + width]

        ref = self.reference
        scored = (None if self.guard_pair is None
                  else (cut(self.guard_pair[0]), cut(self.guard_pair[1])))
        return FrameTensors(cut(self.left), cut(self.right),
                            Reference(cut(ref.disparity), cut(ref.uncertainty),
                                      cut(ref.disparity_right)), scored)


@torch.no_grad()
def run_both_views(model: DRStereo, left: torch.Tensor, right: torch.Tensor) -> Reference:
    """
    Run ``model`` (eval mode) on a pair and on its mirror (the right view's disparity).

    :param left: (1, 3, H, W) in [0, 255], any size (padded here); ``right`` the same.
    """
    height, width = left.shape[-2:]
    out = model(padded(left), padded(right))
    # Mirror, then pad: the padding must stay at the right and bottom.
    out_r = model(padded(mirrored(right)), padded(mirrored(left)))
    disparity_right = mirrored(out_r.disparity[..., :height, :width])
    return Reference(out.disparity[..., :height, :width].float(),
                     out.uncertainty[..., :height, :width].float(),
                     disparity_right.float())


class Scoring(enum.Enum):
    """Which images the guard scores a frame on, when not named by a correction."""

    AS_INPUT = 'as input'  #: the network's own input pair


def corrected_pair(frame: StereoFrame, tone: Optional[ToneCorrection]
                   ) -> Tuple[torch.Tensor, torch.Tensor]:
    """Return the frame's (left, right) through ``tone`` (as recorded when None) as tensors."""
    left, right = (frame.left, frame.right) if tone is None else tone.apply(frame.left,
                                                                            frame.right)
    return to_tensor(left), to_tensor(right)


def as_scored_by_input(frame: FrameTensors) -> FrameTensors:
    """Return ``frame`` scored on its network input pair (no separate guard pair)."""
    return FrameTensors(frame.left, frame.right, frame.reference)


def frame_tensors(model: DRStereo, frame: StereoFrame,
                  tone: Optional[ToneCorrection] = None,
                  guard_tone: Union[ToneCorrection, None, Scoring] = Scoring.AS_INPUT
                  ) -> FrameTensors:
    """
    Return ``frame`` as tensors with ``model``'s outputs for both views.

    :param tone: the correction of the network's input (None: none).
    :param guard_tone: the correction of the pair the guard scores (None: as recorded;
        default: the network's input).
    """
    left, right = corrected_pair(frame, tone)
    same = guard_tone is Scoring.AS_INPUT or guard_tone is tone
    scored = None if same else corrected_pair(frame, guard_tone)  # type: ignore[arg-type]
    was_training = model.training
    model.eval()
    try:
        return FrameTensors(left, right, run_both_views(model, left, right), scored)
    finally:
        model.train(was_training)
