"""The GT-free guard: does an adapted network look worse than its start on held-back frames."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Dict, Sequence

import numpy as np
import torch

from .losses import census_distance, in_view, left_right_difference, warp_from_right
from .reference import FrameTensors
from ..evaluation.metrics import sparsification_auc

#: Left-right disagreement (px) above which a pixel counts as inconsistent.
INCONSISTENT_PX = 2.0


@dataclass(frozen=True)
class GuardScore:
    """
    GT-free quality of a network on the held-back frames (lower is better).

    :ivar photometric: mean census distance; ``inconsistent``: share failing 2 px L-R.
    :ivar uncertainty_ranking: AUC of the inconsistent pixels by U (0 perfect, 1 random).
    """

    photometric: float
    inconsistent: float
    uncertainty_ranking: float

    def to_dict(self) -> Dict[str, float]:
        """Return the score as a dict (for metadata and reports)."""
        return asdict(self)


@dataclass(frozen=True)
class GuardTolerance:
    """
    How an adapted network must compare with the start to be kept (negative: improve).

    :ivar photometric: relative change allowed; ``inconsistent``: absolute change allowed.
    :ivar uncertainty_ranking: absolute increase of the relative AUC allowed.
    """

    photometric: float = -0.01
    inconsistent: float = -0.005
    uncertainty_ranking: float = 0.02


@dataclass(frozen=True)
class GuardVerdict:
    """The guard's decision: ``accepted``, the ``initial`` and ``adapted`` scores, ``reasons``."""

    accepted: bool
    initial: GuardScore
    adapted: GuardScore
    reasons: tuple

    def to_dict(self) -> Dict[str, Any]:
        """Return the verdict as a dict (for metadata and reports)."""
        return {'accepted': self.accepted, 'initial': self.initial.to_dict(),
                'adapted': self.adapted.to_dict(), 'reasons': list(self.reasons)}


def score_frames(frames: Sequence[FrameTensors]) -> GuardScore:
    """Score the network whose outputs ``frames`` hold; ValueError when there are none."""
    if not frames:
        msg = 'the guard needs at least one held-back frame'
        raise ValueError(msg)
    photo_sum, photo_count = 0.0, 0.0
    errors, scores = [], []
    for frame in frames:
        ref = frame.reference
        with torch.no_grad():
            inside = in_view(ref.disparity)
            scored_left, scored_right = frame.scored_pair
            rebuilt = warp_from_right(scored_right, ref.disparity)
            photo = census_distance(scored_left, rebuilt)
            lr = left_right_difference(ref.disparity, ref.disparity_right)
        photo_sum += float(photo[inside].sum())
        photo_count += float(inside.sum())
        errors.append((lr[inside] > INCONSISTENT_PX).numpy())
        scores.append(ref.uncertainty[inside].numpy())
    is_error = np.concatenate(errors) if errors else np.zeros(0, bool)
    score = np.concatenate(scores) if scores else np.zeros(0)
    if is_error.size == 0:
        return GuardScore(float('inf'), 1.0, 1.0)
    rate = float(is_error.mean())
    oracle = sparsification_auc(is_error, is_error.astype(np.float64))
    ranking = ((sparsification_auc(is_error, score) - oracle) / (rate - oracle)
               if rate > oracle else 0.0)
    return GuardScore(photo_sum / max(photo_count, 1.0), rate, float(ranking))


def judge(initial: GuardScore, adapted: GuardScore,
          tolerance: GuardTolerance = GuardTolerance()) -> GuardVerdict:
    """Accept ``adapted`` unless a score misses ``initial``'s by more than ``tolerance``."""
    reasons = []
    limit = initial.photometric * (1.0 + tolerance.photometric)
    if adapted.photometric > limit:
        reasons.append(f'photometric error {adapted.photometric:.4f} > {limit:.4f} '
                       f'(start {initial.photometric:.4f})')
    limit = initial.inconsistent + tolerance.inconsistent
    if adapted.inconsistent > limit:
        reasons.append(f'left-right inconsistent pixels {100 * adapted.inconsistent:.2f} % > '
                       f'{100 * limit:.2f} % (start {100 * initial.inconsistent:.2f} %)')
    if adapted.uncertainty_ranking > initial.uncertainty_ranking + \
            tolerance.uncertainty_ranking:
        reasons.append(f'U ranks the inconsistent pixels worse ({adapted.uncertainty_ranking:.3f}'
                       f' > {initial.uncertainty_ranking:.3f} of random)')
    return GuardVerdict(not reasons, initial, adapted, tuple(reasons))
