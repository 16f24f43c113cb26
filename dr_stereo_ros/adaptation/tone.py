"""Fit the cameras' tone difference without ground truth (see docs/adaptation.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
import torch

from .frames import padded, StereoFrame, to_tensor
from .losses import in_view, warp_from_right
from ..evaluation.calibration_fit import isotonic
from ..inference.tone_correction import LEVELS, ToneCorrection
from ..model import DRStereo

#: Right levels seen fewer times than this get no median of their own (interpolated).
MIN_LEVEL_COUNT = 20
#: The network's raw U at or below which a pixel's match counts as a correspondence.
CONFIDENT_U = 0.1


@dataclass(frozen=True)
class ToneFit:
    """
    A fitted correction and how it was found.

    :ivar correction: both views' tables; ``right_to_left``: the (3, 256) map ``T``.
    :ivar rounds: correspondence rounds run; ``pixels``: correspondences of the last one.
    """

    correction: ToneCorrection
    right_to_left: np.ndarray
    rounds: int
    pixels: int


def histogram_tables(pairs: Sequence[Tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Return (3, 256) tables histogram-matching right onto left over uint8 ``pairs``."""
    tables = np.zeros((3, LEVELS))
    for channel in range(3):
        right = np.concatenate([r[..., channel].ravel() for _, r in pairs])
        left = np.concatenate([lf[..., channel].ravel() for lf, _ in pairs])
        counts = np.bincount(right, minlength=LEVELS).astype(np.float64)
        middle = (np.cumsum(counts) - counts / 2.0) / right.size
        tables[channel] = np.quantile(left, np.clip(middle, 0.0, 1.0))
    return tables


def monotone_table(right: np.ndarray, left: np.ndarray,
                   min_count: int = MIN_LEVEL_COUNT) -> Optional[np.ndarray]:
    """
    Return the non-decreasing 256-entry table mapping ``right`` values onto ``left`` ones.

    :return: the table, or None when fewer than two levels have ``min_count`` samples.
    """
    level = np.clip(np.rint(right), 0, LEVELS - 1).astype(np.int64)
    counts = np.bincount(level, minlength=LEVELS)
    seen = np.flatnonzero(counts >= min_count)
    if seen.size < 2:
        return None
    order = np.argsort(level, kind='stable')
    starts = np.concatenate([[0], np.cumsum(counts)])
    sorted_left = left[order]
    medians = np.array([np.median(sorted_left[starts[v]:starts[v + 1]]) for v in seen])
    fitted = isotonic(medians, counts[seen])
    table = np.interp(np.arange(LEVELS), seen, fitted)
    return _extend_by_power_law(table, seen, fitted, counts[seen])


def _extend_by_power_law(table: np.ndarray, seen: np.ndarray, fitted: np.ndarray,
                         weights: np.ndarray) -> np.ndarray:
    """Continue ``table`` past the levels seen with a fitted ``a * x ** g``."""
    usable = (seen > 0) & (fitted > 0)
    if usable.sum() < 2:
        return table
    x = np.log(seen[usable] / (LEVELS - 1.0))
    y = np.log(fitted[usable] / (LEVELS - 1.0))
    gamma, log_gain = np.polyfit(x, y, 1, w=np.sqrt(weights[usable]))
    if not gamma > 0:
        return table

    def power(v: np.ndarray) -> np.ndarray:
        return (LEVELS - 1.0) * np.exp(log_gain) * (v / (LEVELS - 1.0)) ** gamma

    levels = np.arange(LEVELS, dtype=np.float64)
    low, high = int(seen[0]), int(seen[-1])
    out = table.copy()
    out[:low] = fitted[0] + power(levels[:low]) - power(np.float64(low))
    out[high + 1:] = fitted[-1] + power(levels[high + 1:]) - power(np.float64(high))
    return np.maximum.accumulate(np.clip(out, 0.0, LEVELS - 1.0))


@torch.no_grad()
def correspondences(model: DRStereo, frames: Sequence[StereoFrame],
                    correction: ToneCorrection, tau: float = CONFIDENT_U
                    ) -> Tuple[np.ndarray, np.ndarray]:
    """Return (right, left) recorded values (N, 3) at confident matches of the corrected pairs."""
    model.eval()
    rights, lefts = [], []
    for frame in frames:
        left = to_tensor(frame.left)
        raw_right = to_tensor(frame.right)
        height, width = frame.size
        seen_left, seen_right = correction.apply(frame.left, frame.right)
        out = model(padded(to_tensor(seen_left)), padded(to_tensor(seen_right)))
        disparity = out.disparity[..., :height, :width].float()
        uncertainty = out.uncertainty[..., :height, :width].float()
        warped = warp_from_right(raw_right, disparity)
        keep = (uncertainty <= tau) & in_view(disparity)
        keep &= torch.isfinite(disparity)
        mask = keep[0, 0]
        rights.append(warped[0][:, mask].T.numpy())
        lefts.append(left[0][:, mask].T.numpy())
    return np.concatenate(rights), np.concatenate(lefts)


def fit_tone_correction(model: DRStereo, frames: Sequence[StereoFrame], *, rounds: int = 2,
                        tau: float = CONFIDENT_U) -> ToneFit:
    """
    Fit the tone correction of raw ``frames`` (histogram match, then ``rounds`` rounds).

    :raises ValueError: for no frames or a negative ``rounds``.
    """
    if not frames:
        msg = 'a tone fit needs at least one frame'
        raise ValueError(msg)
    if rounds < 0:
        msg = f'rounds must be >= 0, got {rounds}'
        raise ValueError(msg)
    info = {'method': 'histogram match, then confident-correspondence medians',
            'frames': [f.name for f in frames], 'confident_u': tau}
    forward = histogram_tables([(f.left, f.right) for f in frames])
    correction = ToneCorrection.meeting_halfway(forward, {**info, 'rounds': 0})
    pixels = 0
    done = 0
    for _ in range(rounds):
        right, left = correspondences(model, frames, correction, tau)
        tables = [monotone_table(right[:, c], left[:, c]) for c in range(3)]
        if any(t is None for t in tables):
            break
        done += 1
        pixels = int(right.shape[0])
        forward = np.stack(tables)
        correction = ToneCorrection.meeting_halfway(
            forward, {**info, 'rounds': done, 'correspondences': pixels})
    return ToneFit(correction, forward, done, pixels)
