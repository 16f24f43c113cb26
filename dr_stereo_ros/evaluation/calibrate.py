"""Fit the uncertainty calibration on synthetic pairs and score fits (``dr-stereo-calibrate``)."""

from __future__ import annotations

import time
from typing import Any, Callable, Dict, List, Sequence

import numpy as np

from .calibration_data import (CALIBRATION_SEEDS, domain_config, domain_pairs,
                               HELD_OUT_SEEDS, SyntheticDomain)
from .calibration_fit import fit_knots, PixelSample
from .metrics import _errors_and_uncertainty, expected_calibration_error

#: The shipped fit: isotonic, each knot at this quantile of pair-bootstrapped curves
#: (0.5: the pooled rate). docs/uncertainty.md says how it was chosen.
DEFAULT_QUANTILE = 0.9
DEFAULT_BINS = 100
#: Quantiles compared by --leave-one-domain-out and --compare-quantiles.
LODO_QUANTILES = (0.5, 0.7, 0.8, 0.9, 0.95)
#: The gate target of the leave-one-domain-out overshoot (the node's default).
LODO_TARGET = 0.03
#: Gate targets scored on the proxy.
PROXY_TARGETS = (0.02, 0.03, 0.05, 0.1)
ERROR_THRESHOLD_PX = 2.0


def collect_samples(estimator: Any, domains: Dict[SyntheticDomain, int], *,
                    held_out: bool = False,
                    progress: Callable[[str], None] = lambda line: None
                    ) -> Dict[SyntheticDomain, List[PixelSample]]:
    """
    Run ``estimator`` (raw U) on each domain's calibration or held-out pairs; return their pixels.

    :param domains: pairs per domain; ``progress`` receives one line per domain.
    """
    seeds = HELD_OUT_SEEDS if held_out else CALIBRATION_SEEDS
    samples: Dict[SyntheticDomain, List[PixelSample]] = {}
    for domain, count in domains.items():
        started = time.perf_counter()
        rows = []
        for pair in domain_pairs(domain, count, held_out=held_out):
            result = estimator.estimate(pair.left, pair.right)
            err, _, u = _errors_and_uncertainty(result.disparity, pair.disparity,
                                                result.uncertainty, pair.valid)
            finite = np.isfinite(u)
            rows.append(PixelSample(u[finite].astype(np.float32),
                                    err[finite] > ERROR_THRESHOLD_PX))
        samples[domain] = rows
        bad = np.concatenate([r.bad for r in rows]).mean()
        progress(f'{domain.value}{" held out" if held_out else ""}: {count} pairs '
                 f'(seed {seeds[domain]}), '
                 f'bad-2 {bad:.1%}, {time.perf_counter() - started:.0f} s')
    return samples


def score_map(u: Sequence[float], p: Sequence[float], samples: Sequence[PixelSample],
              targets: Sequence[float] = PROXY_TARGETS) -> Dict[str, Any]:
    """
    Score the map (u, p) on pixels with ground truth it was not fitted on.

    :return: ``ece`` (10 equal-mass bins) and ``gate``: (target, achieved bad-2 of the
        kept pixels, kept fraction) per target of the per-frame error-rate gate.
    """
    from ..inference.uncertainty_map import error_rate_gate

    gate = []
    for target in targets:
        kept = bad = total = 0
        for sample in samples:
            mask = error_rate_gate(np.interp(sample.uncertainty, u, p), target)
            kept += int(mask.sum())
            bad += int(sample.bad[mask].sum())
            total += mask.size
        gate.append((float(target), bad / kept if kept else 0.0, kept / max(total, 1)))
    raw = np.concatenate([s.uncertainty for s in samples])
    is_bad = np.concatenate([s.bad for s in samples])
    return {'ece': expected_calibration_error(np.interp(raw, u, p), is_bad), 'gate': gate}


def compare_quantiles(samples: Dict[SyntheticDomain, List[PixelSample]],
                      proxy: Sequence[PixelSample], *,
                      quantiles: Sequence[float] = LODO_QUANTILES,
                      bins: int = DEFAULT_BINS) -> List[Dict[str, Any]]:
    """Fit on all domains at each quantile; :func:`score_map` each fit on ``proxy``."""
    pooled = [s for rows in samples.values() for s in rows]
    rows = []
    for quantile in quantiles:
        u, p = fit_knots(pooled, quantile=quantile, bins=bins)
        rows.append({'quantile': quantile, **score_map(u, p, proxy)})
    return rows


def fit_calibration(samples: Dict[SyntheticDomain, List[PixelSample]], *,
                    quantile: float = DEFAULT_QUANTILE, bins: int = DEFAULT_BINS,
                    source: str = ''):
    """
    Fit the map on all domains' pixels together.

    :param samples: :func:`collect_samples` output; ``source`` goes to ``fitted_on``.
    :return: the :class:`~dr_stereo_ros.inference.UncertaintyCalibration` and a report
        (per-domain ECE before/after on the fit pixels, knot count).
    """
    from ..inference.uncertainty_map import UncertaintyCalibration

    pooled = [s for rows in samples.values() for s in rows]
    u, p = fit_knots(pooled, quantile=quantile, bins=bins)
    ece = {}
    for domain, rows in samples.items():
        raw = np.concatenate([r.uncertainty for r in rows])
        bad = np.concatenate([r.bad for r in rows])
        ece[domain.value] = (expected_calibration_error(raw, bad),
                             expected_calibration_error(np.interp(raw, u, p), bad))
    fitted_on = {
        'method': ('isotonic, pooled' if quantile == 0.5 else
                   f'isotonic, q{quantile:g} pair bootstrap'),
        'data': 'synthetic only: ' + ', '.join(
            f'{d.value} seed {CALIBRATION_SEEDS[d]} x{len(rows)} '
            f'({domain_config(d).height}x{domain_config(d).width})'
            for d, rows in samples.items()),
        'bins': int(bins), 'quantile': float(quantile), 'source': source,
        'ece_raw_calibrated_on_fit_data': {k: [round(a, 4), round(b, 4)]
                                           for k, (a, b) in ece.items()},
    }
    calibration = UncertaintyCalibration(u, p, ERROR_THRESHOLD_PX, fitted_on)
    return calibration, {'ece': ece, 'knots': len(u)}


def leave_one_domain_out(samples: Dict[SyntheticDomain, List[PixelSample]], *,
                         quantiles: Sequence[float] = LODO_QUANTILES,
                         target: float = LODO_TARGET, bins: int = DEFAULT_BINS
                         ) -> List[Dict[str, Any]]:
    """
    Fit on all domains but one and check on that one, for each quantile.

    :return: rows of ``quantile``, mean ``ece``, worst achieved/``target`` ``overshoot``
        and ``per_domain`` (domain -> (ECE, achieved, kept)).
    """
    rows = []
    for quantile in quantiles:
        per_domain = {}
        for held_out, test in samples.items():
            fit = [s for d, rows_ in samples.items() if d != held_out for s in rows_]
            u, p = fit_knots(fit, quantile=quantile, bins=bins)
            score = score_map(u, p, test, (target,))
            per_domain[held_out.value] = (score['ece'],) + score['gate'][0][1:]
        rows.append({'quantile': quantile,
                     'ece': float(np.mean([v[0] for v in per_domain.values()])),
                     'overshoot': max(v[1] for v in per_domain.values()) / target,
                     'per_domain': per_domain})
    return rows
