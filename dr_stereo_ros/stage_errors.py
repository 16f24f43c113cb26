"""Per-stage disparity errors over a set of pairs (numpy only; training and ``dr-stereo-eval``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Mapping

import numpy as np

#: Every how many counted pixel a pair keeps for the median signed error.
_MEDIAN_STRIDE = 4


@dataclass(frozen=True)
class StageScore:
    """Errors of one stage: ``epe`` (px), ``bad1``/``bad2`` fractions, signed ``median_error``."""

    epe: float
    bad1: float
    bad2: float
    median_error: float


@dataclass
class StageErrors:
    """Accumulates :class:`StageScore` per stage name, pair by pair."""

    _sums: Dict[str, np.ndarray] = field(default_factory=dict)
    _signed: Dict[str, List[np.ndarray]] = field(default_factory=dict)

    def add(self, stages: Mapping[str, np.ndarray], gt: np.ndarray,
            valid: np.ndarray) -> None:
        """
        Add one pair: ``stages`` name -> (H, W) disparity, ``gt`` and bool ``valid`` (H, W).

        :raises ValueError: when a map's shape differs from ``gt``'s.
        """
        for name, disparity in stages.items():
            disparity = np.asarray(disparity, np.float64)
            if disparity.shape != gt.shape:
                msg = f'stage {name!r} has shape {disparity.shape}, ground truth {gt.shape}'
                raise ValueError(msg)
            signed = disparity[valid] - gt[valid]
            err = np.abs(signed)
            row = np.array([err.sum(), (err > 1.0).sum(), (err > 2.0).sum(), err.size])
            self._sums[name] = self._sums.get(name, 0) + row
            self._signed.setdefault(name, []).append(signed[::_MEDIAN_STRIDE])

    def scores(self) -> Dict[str, StageScore]:
        """Return each stage's score, in the order the stages were first added."""
        out = {}
        for name, (abs_sum, bad1, bad2, count) in self._sums.items():
            count = max(count, 1.0)
            signed = np.concatenate(self._signed[name])
            out[name] = StageScore(float(abs_sum / count), float(bad1 / count),
                                   float(bad2 / count),
                                   float(np.median(signed)) if signed.size else float('nan'))
        return out


def format_stage_table(scores: Mapping[str, StageScore]) -> str:
    """Return a Markdown table of ``scores`` (EPE, bad-1 %, bad-2 %, median error)."""
    lines = ['| stage | EPE (px) | bad-1 (%) | bad-2 (%) | median d - gt (px) |',
             '|---|---|---|---|---|']
    for name, s in scores.items():
        lines.append(f'| {name} | {s.epe:.3f} | {100 * s.bad1:.2f} | {100 * s.bad2:.2f} '
                     f'| {s.median_error:+.3f} |')
    return '\n'.join(lines)
