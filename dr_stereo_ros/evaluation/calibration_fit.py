"""Fit the monotone U -> P(|e| > 2 px) map: equal-mass bins, isotonic, pair bootstrap."""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Sequence, Tuple

import numpy as np

from ..inference.uncertainty_map import knots_from_points, MAX_KNOTS


@dataclass(frozen=True)
class PixelSample:
    """The counted pixels of one pair: (N,) raw ``uncertainty`` in [0, 1], (N,) bool ``bad``."""

    uncertainty: np.ndarray
    bad: np.ndarray


def isotonic(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Return the weighted least-squares non-decreasing fit of (N,) ``values`` (PAVA)."""
    means: List[float] = []
    totals: List[float] = []
    sizes: List[int] = []
    for value, weight in zip(np.asarray(values, np.float64), np.asarray(weights, np.float64)):
        means.append(value)
        totals.append(weight)
        sizes.append(1)
        while len(means) > 1 and means[-2] > means[-1]:
            weight = totals[-2] + totals[-1]
            mean = (means[-2] * totals[-2] + means[-1] * totals[-1]) / weight
            size = sizes[-2] + sizes[-1]
            del means[-1], totals[-1], sizes[-1]
            means[-1], totals[-1], sizes[-1] = mean, weight, size
    return np.repeat(means, sizes)


def bin_edges(samples: Sequence[PixelSample], bins: int) -> np.ndarray:
    """Return ``bins + 1`` edges of equal-mass U bins over all ``samples`` (0 and 1 outside)."""
    pooled = np.concatenate([s.uncertainty for s in samples])
    inner = np.unique(np.quantile(pooled, np.linspace(0, 1, bins + 1)[1:-1]))
    return np.concatenate(([-np.inf], inner, [np.inf]))


def _binned(samples: Sequence[PixelSample], edges: np.ndarray
            ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pair and bin: pixel count, bad count and sum of U (arrays pairs x bins)."""
    nbins = edges.size - 1
    counts = np.zeros((len(samples), nbins))
    bad = np.zeros_like(counts)
    u_sum = np.zeros_like(counts)
    for row, sample in enumerate(samples):
        index = np.clip(np.searchsorted(edges, sample.uncertainty, side='right') - 1,
                        0, nbins - 1)
        counts[row] = np.bincount(index, minlength=nbins)
        bad[row] = np.bincount(index, weights=sample.bad.astype(np.float64), minlength=nbins)
        u_sum[row] = np.bincount(index, weights=sample.uncertainty.astype(np.float64),
                                 minlength=nbins)
    return counts, bad, u_sum


def fit_curve(samples: Sequence[PixelSample], *, bins: int = 100, quantile: float = 0.5,
              bootstrap: int = 200, seed: int = 0) -> Tuple[np.ndarray, np.ndarray]:
    """
    Fit the monotone curve: (bin-centre U, calibrated probability), both increasing.

    :param quantile: 0.5: the pooled rate; above: that quantile of ``bootstrap``
        resamplings of whole pairs.
    :raises ValueError: without samples, or for a quantile outside (0, 1).
    """
    if not samples:
        msg = 'no calibration pixels'
        raise ValueError(msg)
    if not 0.0 < quantile < 1.0:
        msg = f'quantile must be in (0, 1), got {quantile}'
        raise ValueError(msg)
    edges = bin_edges(samples, bins)
    counts, bad, u_sum = _binned(samples, edges)
    total = counts.sum(0)
    keep = total > 0
    counts, bad, u_sum, total = counts[:, keep], bad[:, keep], u_sum[:, keep], total[keep]
    centres = u_sum.sum(0) / total
    if quantile == 0.5:
        rates = isotonic(bad.sum(0) / total, total)
    else:
        rng = np.random.default_rng(seed)
        curves = []
        for _ in range(bootstrap):
            pick = np.bincount(rng.integers(0, len(samples), len(samples)),
                               minlength=len(samples)).astype(np.float64)
            n = pick @ counts
            b = pick @ bad
            # A bin no resampled pair reaches borrows the pooled rate.
            rate = np.where(n > 0, b / np.maximum(n, 1), bad.sum(0) / total)
            curves.append(isotonic(rate, np.maximum(n, 1)))
        rates = isotonic(np.quantile(np.stack(curves), quantile, axis=0), total)
    return centres, np.clip(rates, 0.0, 1.0)


#: Weight of the identity mixed into the fitted map, so that it rises strictly.
RANKING_MIX = 1e-3


def fit_knots(samples: Sequence[PixelSample], *, max_knots: int = MAX_KNOTS, **kwargs
              ) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    """Return :func:`fit_curve`'s thinned knots (u, p), mixed with the identity (rising)."""
    centres, rates = fit_curve(samples, **kwargs)
    centres, index = np.unique(centres, return_index=True)
    u, p = knots_from_points(centres, rates[index], max_knots)
    u = np.asarray(u)
    return tuple(u.tolist()), tuple(((1 - RANKING_MIX) * np.asarray(p) + RANKING_MIX * u).tolist())
