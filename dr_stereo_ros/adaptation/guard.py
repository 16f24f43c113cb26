"""
The GT-free guard: does an adapted network look worse than the one it started from.

Both networks are scored on the same held-back frames (never trained on) by what
can be measured without ground truth:

- the photometric (census) error of the left view rebuilt from the right one
  through the predicted disparity, over the pixels that reproject into the view.
  Every state of a run is scored on the same images (``guard_pair``): when a
  fitted tone correction is judged or was accepted, the pair through it, whatever
  correction the state's own network input went through, since the census of
  tone-matched views tells disparities apart better;
- the left-right inconsistency: the share of those pixels whose disparity
  disagrees with the right view's (the network on the mirrored pair) by more
  than 2 px;
- how well U ranks those inconsistent pixels (the sparsification AUC over the
  inconsistency rate, scaled so that 0 is the perfect ranking and 1 a random
  one), so that a U that collapsed to "everything certain" is caught.
"""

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

    :ivar photometric: mean census distance (0 = identical neighbourhoods).
    :ivar inconsistent: share of pixels failing the 2 px left-right check.
    :ivar uncertainty_ranking: sparsification AUC of the inconsistent pixels by U,
        scaled between the perfect ranking (0) and a random one (1).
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
    How an adapted network must compare with the start to be kept.

    A negative value demands an improvement. The defaults demand a clear one, because
    a measured run improved both proxies a little (photometric -0.1 %, left-right
    -0.13 points) while its bad-2 on held-back frames with ground truth got worse
    (30.7 -> 31.6 %): small proxy gains are no evidence.

    :ivar photometric: relative change of the photometric error allowed (-0.01: it
        must drop by 1 %).
    :ivar inconsistent: absolute change of the inconsistent share allowed (-0.005:
        it must drop by half a point).
    :ivar uncertainty_ranking: absolute increase of the relative AUC allowed.
    """

    photometric: float = -0.01
    inconsistent: float = -0.005
    uncertainty_ranking: float = 0.02


@dataclass(frozen=True)
class GuardVerdict:
    """
    The guard's decision.

    :ivar accepted: True when the adapted network passes the tolerance.
    :ivar initial: the starting network's score.
    :ivar adapted: the adapted network's score.
    :ivar reasons: what looked worse (empty when accepted).
    """

    accepted: bool
    initial: GuardScore
    adapted: GuardScore
    reasons: tuple

    def to_dict(self) -> Dict[str, Any]:
        """Return the verdict as a dict (for metadata and reports)."""
        return {'accepted': self.accepted, 'initial': self.initial.to_dict(),
                'adapted': self.adapted.to_dict(), 'reasons': list(self.reasons)}


def score_frames(frames: Sequence[FrameTensors]) -> GuardScore:
    """
    Score the network whose outputs ``frames`` hold (their ``reference`` maps).

    :raises ValueError: when ``frames`` is empty.
    """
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
